"""geopeg.objects export: printable meshes, URDFs that PyBullet loads, caching, the CLI."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest
import shapely
import trimesh

from geopeg.cli import main as geopeg_main
from geopeg.errors import GeopegError
from geopeg.geometry import make_transform
from geopeg.objects import (
    PLA_DENSITY,
    SHAPES,
    ObjectSpec,
    base_pose_from_body,
    body_from_base_pose,
    export_pair,
    hole_convex_pieces,
    load_body,
    make_shape,
    peg_convex_pieces,
    pocket_profile,
    symmetric_inserts,
)
from geopeg.objects.cli import main as objects_main

SPEC = ObjectSpec()


@pytest.fixture(scope="module")
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Every pair of the default spec, exported once for the module (STL)."""
    out = tmp_path_factory.mktemp("objects")
    return {name: export_pair(make_shape(name), SPEC, out) for name in SHAPES}


@pytest.mark.parametrize("name", list(SHAPES))
def test_exported_meshes_are_printable(name, exported):
    shape, paths = make_shape(name), exported[name]
    expected = {
        "peg_mesh": SPEC.cube**3 + shape.polygon.area * SPEC.depth,
        "hole_mesh": SPEC.cube**3 - pocket_profile(shape, SPEC).area * SPEC.depth,
    }
    for key, volume in expected.items():
        mesh = trimesh.load(paths[key], force="mesh")
        assert mesh.is_watertight and mesh.is_winding_consistent
        # Binary STL stores float32 vertices: 1e-9 m rounding on 4e-2 m coordinates.
        assert mesh.volume == pytest.approx(volume, rel=1e-5)
        assert mesh.extents.max() <= SPEC.cube + SPEC.depth + 1e-6  # metres, not mm


@pytest.mark.parametrize("name", list(SHAPES))
def test_urdfs_load_in_pybullet_with_pieces_and_mass(name, exported, client):
    shape, paths = make_shape(name), exported[name]
    for body, pieces_fn in (("peg", peg_convex_pieces), ("hole", hole_convex_pieces)):
        pieces = pieces_fn(shape, SPEC)
        urdf = paths[f"{body}_urdf"]
        root = ET.parse(urdf).getroot()
        assert len(root.findall("link/collision")) == len(pieces)
        for mesh in root.iter("mesh"):
            assert (urdf.parent / mesh.get("filename")).is_file()
        uid, com = load_body(urdf, client)
        try:
            assert len(p.getCollisionShapeData(uid, -1, physicsClientId=client)) == len(pieces)
            info = p.getDynamicsInfo(uid, -1, physicsClientId=client)
            volume = sum(piece.volume for piece in pieces)
            assert info[0] == pytest.approx(volume * PLA_DENSITY, rel=1e-6)
            assert 0.4 < info[0] < 0.9  # kg: an 80 mm PLA cube is 0.63 kg
            assert np.allclose(info[4], [0, 0, 0, 1])  # inertial frame is axis-aligned
            assert np.allclose(com, trimesh.load(paths[f"{body}_mesh"]).center_mass, atol=1e-6)
            assert abs(com[2]) > 1e-4  # the feature moves the centre of mass off the cube's
            assert len(p.getVisualShapeData(uid, physicsClientId=client)) == 2
        finally:
            p.removeBody(uid, physicsClientId=client)


def _min_distance(a: int, b: int, client: int) -> float:
    p.performCollisionDetection(physicsClientId=client)
    points = p.getClosestPoints(a, b, 0.05, physicsClientId=client)
    return min(c[8] for c in points)


@pytest.mark.parametrize("name", ["circle", "plus", "key", "u", "diamond"])
def test_pybullet_sees_the_exact_clearance(name, exported, client):
    """Peg at each symmetric insert: no penetration; shifted by half the clearance: none
    either; shifted by 3x the clearance: PyBullet and shapely agree that it collides."""
    shape, paths = make_shape(name), exported[name]
    hole, _ = load_body(paths["hole_urdf"], client)
    peg, peg_com = load_body(paths["peg_urdf"], client)
    pocket = pocket_profile(shape, SPEC)
    try:
        for insert in symmetric_inserts(shape, SPEC):
            for shift, collides in ((0.0, False), (0.5, False), (3.0, True)):
                dx = shift * SPEC.clearance
                t = make_transform([dx, 0.0, 0.0], np.eye(3)) @ insert
                pos, quat = base_pose_from_body(t, peg_com)
                p.resetBasePositionAndOrientation(peg, pos, quat, physicsClientId=client)
                mapped = shapely.affinity.translate(
                    shapely.affinity.scale(shape.polygon, 1, -1, origin=(0, 0)), dx
                )
                assert (not mapped.within(pocket)) == collides  # shapely's verdict
                dist = _min_distance(peg, hole, client)
                if collides:
                    assert dist < -1e-3
                else:
                    assert dist > -1e-6  # faces touch (0), never penetrate
                got = body_from_base_pose(*p.getBasePositionAndOrientation(peg, client), peg_com)
                assert np.allclose(got, t, atol=1e-7)
    finally:
        p.removeBody(peg, physicsClientId=client)
        p.removeBody(hole, physicsClientId=client)


def test_export_is_cached_per_shape_and_spec(tmp_path):
    shape = make_shape("plus", turned45=True)
    first = export_pair(shape, SPEC, tmp_path, fmt="obj")
    stamp = first["peg_urdf"].stat().st_mtime_ns
    again = export_pair(shape, SPEC, tmp_path, fmt="obj")
    assert again == first and again["peg_urdf"].stat().st_mtime_ns == stamp
    record = json.loads(first["manifest"].read_text())
    assert record["turned45"] and record["symmetry_order"] == 4 and record["fmt"] == "obj"
    other = export_pair(shape, ObjectSpec(clearance=0.002), tmp_path, fmt="obj")
    assert other["dir"] != first["dir"] and other["hole_mesh"].suffix == ".obj"
    flat = export_pair(make_shape("plus"), SPEC, tmp_path, fmt="obj")
    assert flat["dir"] != first["dir"]
    forced = export_pair(shape, SPEC, tmp_path, fmt="obj", force=True)
    assert forced["peg_urdf"].stat().st_mtime_ns != stamp
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]  # no temp folders


def test_export_rejects_bad_format(tmp_path):
    with pytest.raises(GeopegError, match="valid formats: stl, obj"):
        export_pair(make_shape("u"), SPEC, tmp_path, fmt="ply")


def test_cli_export_writes_pairs_that_load(tmp_path, client):
    argv = ["export", "--out", str(tmp_path), "--shapes", "key", "hexagon", "--format", "obj"]
    assert objects_main(argv + ["--clearance", "0.002", "--turned45", "--print-mm"]) == 0
    dirs = sorted(d.name for d in tmp_path.iterdir())
    assert dirs == ["hexagon_t45-c80-d20-cl2-obj", "key_t45-c80-d20-cl2-obj"]
    for d in tmp_path.iterdir():
        for body in ("peg", "hole"):
            mesh = trimesh.load(d / f"{body}.obj", force="mesh")
            assert mesh.is_watertight
            printed = trimesh.load(d / f"{body}_mm.obj", force="mesh")
            assert printed.is_watertight
            assert printed.volume == pytest.approx(mesh.volume * 1e9, rel=1e-6)
            uid, _ = load_body(d / f"{body}.urdf", client)
            p.removeBody(uid, physicsClientId=client)


def test_cli_show_writes_a_contact_sheet(tmp_path):
    out = tmp_path / "sheet.png"
    assert objects_main(["show", "--out", str(out)]) == 0
    from PIL import Image

    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape[0] > 500 and image.shape[1] > 1000
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # drawn, not blank


@pytest.mark.parametrize(
    "args, words",
    [
        (["--shapes", "hexagn"], "unknown shape 'hexagn'"),
        (["--clearance", "-0.001"], "smaller than the peg"),
        (["--clearance", "0.02"], "wall"),
        (["--cube", "0"], "positive"),
    ],
)
def test_cli_bad_input_is_one_line_error(tmp_path, capsys, args, words):
    assert geopeg_main(["objects", "export", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_inserted_pose_faces_touch(exported, client):
    """At the insert, the peg's cube face rests on the hole's face: distance exactly 0."""
    shape, paths = make_shape("minus"), exported["minus"]
    hole, _ = load_body(paths["hole_urdf"], client)
    lifted = make_transform([0, 0, 0.001], np.eye(3)) @ symmetric_inserts(shape, SPEC)[1]
    peg, _ = load_body(paths["peg_urdf"], client, body_pose=lifted)
    try:
        assert _min_distance(peg, hole, client) == pytest.approx(0.001, abs=1e-6)
    finally:
        p.removeBody(peg, physicsClientId=client)
        p.removeBody(hole, physicsClientId=client)
