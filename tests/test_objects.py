"""geopeg.objects: profiles, symmetry, spec validation, meshes, convex pieces, insertion fit."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import shapely
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from geopeg.errors import GeopegError
from geopeg.geometry import make_transform, rot_x
from geopeg.objects import (
    INSERTED_PEG_IN_HOLE,
    SHAPES,
    ObjectSpec,
    convex_decompose,
    face_square,
    hole_convex_pieces,
    hole_mesh,
    hole_slab_pieces,
    make_shape,
    peg_convex_pieces,
    peg_mesh,
    peg_profile_pieces,
    pocket_profile,
    symmetric_inserts,
    symmetry_order,
)

# The paper's table of symmetry orders: the computed orders must reproduce it.
PAPER_ORDER = {
    "circle": 4, "plus": 4,
    "minus": 2, "diamond": 2, "hexagon": 2,
    "arrow": 1, "key": 1, "u": 1, "pentagon": 1,
}  # fmt: skip
SPECS = [ObjectSpec(), ObjectSpec(clearance=0.002)]
TURNS = [False, True]


def _vertex_set_order(poly: Polygon) -> int:
    """Symmetry order by a second method: does a quarter turn map the vertex set onto itself?"""
    pts = np.asarray(poly.exterior.coords)[:-1]

    def same(k: int) -> bool:
        c, s = round(math.cos(k * math.pi / 2)), round(math.sin(k * math.pi / 2))
        turned = pts @ np.array([[c, s], [-s, c]])
        dist = np.linalg.norm(turned[:, None, :] - pts[None, :, :], axis=-1)
        return bool(np.all(dist.min(axis=1) < 1e-9))

    return 4 if same(1) else 2 if same(2) else 1


def _volume(mesh: trimesh.Trimesh) -> float:
    """Signed volume without trimesh's mass properties (which warn on empty results)."""
    if len(mesh.faces) == 0:
        return 0.0
    v = mesh.vertices[mesh.faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6)


def _prism(poly: Polygon, z0: float, z1: float) -> trimesh.Trimesh:
    mesh = trimesh.creation.extrude_polygon(poly, z1 - z0)
    mesh.apply_translation([0, 0, z0])
    return mesh


# ---------------------------------------------------------------------------- shapes


@pytest.mark.parametrize("name", list(SHAPES))
def test_symmetry_order_matches_paper_table(name):
    shape = make_shape(name)
    assert shape.symmetry_order == PAPER_ORDER[name]
    assert shape.zr_turns == tuple(range(4 // PAPER_ORDER[name]))
    assert _vertex_set_order(shape.polygon) == shape.symmetry_order


@pytest.mark.parametrize("name", list(SHAPES))
def test_turned45_symmetry_is_computed_on_the_turned_profile(name):
    flat, turned = make_shape(name), make_shape(name, turned45=True)
    assert turned.turned45 and turned.label == f"{name}_t45"
    # The profile really is turned: 45 deg back gives the original.
    back = shapely.affinity.rotate(turned.polygon, -45, origin=(0, 0))
    assert shapely.symmetric_difference(back, flat.polygon).area < 1e-12
    if name != "circle":  # a 48-gon turned 45 deg (6 vertex steps) is the same polygon
        assert shapely.symmetric_difference(turned.polygon, flat.polygon).area > 1e-5
    # Independent method on the turned vertices, and the group theory: 45 deg commutes
    # with quarter turns, so the order is unchanged.
    assert turned.symmetry_order == _vertex_set_order(turned.polygon) == flat.symmetry_order


def test_symmetry_order_detects_asymmetry():
    assert symmetry_order(box(-1, -1, 1, 1)) == 4
    assert symmetry_order(box(-2, -1, 2, 1)) == 2
    assert symmetry_order(Polygon([(-1, -1), (1, -1), (1, 1), (-0.99, 1)])) == 1
    square_with_notch = box(-1, -1, 1, 1).difference(box(0.9, -0.1, 1.1, 0.1))
    assert symmetry_order(square_with_notch) == 1


@pytest.mark.parametrize("turned45", TURNS)
@pytest.mark.parametrize("name", list(SHAPES))
def test_profiles_are_valid_centred_and_fit_the_face(name, turned45):
    poly = make_shape(name, turned45).polygon
    assert poly.is_valid and not poly.interiors and poly.exterior.is_ccw
    x0, y0, x1, y1 = poly.bounds
    if not turned45:
        assert max(x1 - x0, y1 - y0) <= 0.060 + 1e-12
        assert abs(x0 + x1) < 1e-12 and abs(y0 + y1) < 1e-12
    assert 5e-4 < poly.area < 0.060**2
    assert max(np.hypot(*np.asarray(poly.exterior.coords).T)) < 0.034


def test_make_shape_typo_lists_valid_names():
    with pytest.raises(GeopegError) as err:
        make_shape("hexagn")
    msg = str(err.value)
    assert "hexagn" in msg and all(n in msg for n in SHAPES) and "\n" not in msg
    assert make_shape("U").name == "u"


def test_circle_is_the_papers_radius():
    coords = np.asarray(make_shape("circle").polygon.exterior.coords)
    assert np.allclose(np.hypot(coords[:, 0], coords[:, 1]), 0.028)


# ------------------------------------------------------------------------------ spec


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"cube": 0.0}, "positive"),
        ({"cube": -0.08}, "positive"),
        ({"depth": 0.0}, "positive"),
        ({"clearance": -0.001}, "smaller than the peg"),
        ({"clearance": float("nan")}, "finite"),
        ({"depth": 0.08}, "floor"),
    ],
)
def test_bad_spec_is_one_line_error(kwargs, words):
    with pytest.raises(GeopegError) as err:
        ObjectSpec(**kwargs)
    assert words in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("name", list(SHAPES))
def test_clearance_that_leaves_no_wall_is_refused_with_the_limit(name):
    shape = make_shape(name, turned45=True)
    with pytest.raises(GeopegError) as err:
        pocket_profile(shape, ObjectSpec(clearance=0.02))
    msg = str(err.value)
    assert "wall" in msg and "\n" not in msg
    largest = float(msg.rsplit("<= ", 1)[1].split()[0])
    pocket_profile(shape, ObjectSpec(clearance=largest - 1e-4))  # the suggestion works
    with pytest.raises(GeopegError):
        pocket_profile(shape, ObjectSpec(clearance=largest + 2e-4))


@pytest.mark.parametrize("name", ["plus", "arrow", "circle"])
def test_any_valid_clearance_is_the_gap_between_pocket_wall_and_peg(name):
    """The pocket is the mirrored profile grown by exactly the clearance: every wall point is
    at least ``c`` from the profile, most exactly ``c``, and ``c = 0`` is the profile itself
    (a pocket merely larger, or grown by another amount, fails)."""
    shape = make_shape(name)
    mirrored = Polygon(np.asarray(shape.polygon.exterior.coords) * [1.0, -1.0])
    for clearance in (0.0, 0.0005, 0.0025, 0.004):
        pocket = pocket_profile(shape, ObjectSpec(clearance=clearance))
        assert mirrored.within(pocket.buffer(1e-12))
        wall = shapely.segmentize(pocket.exterior, 2e-4)
        gaps = shapely.distance(shapely.points(np.asarray(wall.coords)), mirrored)
        assert gaps.min() >= clearance - 1e-9
        assert np.median(gaps) == pytest.approx(clearance, abs=1e-6 if name == "circle" else 1e-9)
        if clearance == 0.0:
            assert shapely.symmetric_difference(pocket, mirrored).area < 1e-9 * mirrored.area


# ---------------------------------------------------------------------------- meshes


@pytest.fixture(scope="module")
def bodies():
    """``(name, turned45, spec)`` -> the shape, pocket, meshes and convex pieces, each built
    once for this module (the mesh and piece tests share them; nothing mutates them)."""

    @functools.cache
    def build(name: str, turned45: bool, spec: ObjectSpec) -> dict:
        shape = make_shape(name, turned45)
        return {
            "shape": shape,
            "pocket": pocket_profile(shape, spec),
            "peg": peg_mesh(shape, spec),
            "hole": hole_mesh(shape, spec),
            "peg_pieces": peg_convex_pieces(shape, spec),
            "hole_pieces": hole_convex_pieces(shape, spec),
        }

    return build


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.tag)
@pytest.mark.parametrize("turned45", TURNS)
@pytest.mark.parametrize("name", list(SHAPES))
def test_meshes_watertight_with_expected_volume(name, turned45, spec, bodies):
    b = bodies(name, turned45, spec)
    shape, peg, hole = b["shape"], b["peg"], b["hole"]
    pocket_area = b["pocket"].area
    assert pocket_area > shape.polygon.area
    for mesh in (peg, hole):
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert peg.volume == pytest.approx(spec.cube**3 + shape.polygon.area * spec.depth, rel=1e-9)
    assert hole.volume == pytest.approx(spec.cube**3 - pocket_area * spec.depth, rel=1e-9)
    h = spec.cube / 2
    assert np.allclose(peg.bounds[:, 2], [-h, h + spec.depth])
    assert np.allclose(hole.bounds, [[-h, -h, -h], [h, h, h]])


# ---------------------------------------------------------------------- convex pieces


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.tag)
@pytest.mark.parametrize("turned45", TURNS)
@pytest.mark.parametrize("name", list(SHAPES))
def test_convex_pieces_tile_the_bodies_exactly(name, turned45, spec, bodies):
    b = bodies(name, turned45, spec)
    shape, pocket = b["shape"], b["pocket"]
    h = spec.cube / 2
    cases = [
        (b["peg"], b["peg_pieces"], peg_profile_pieces(shape), shape.polygon),
        (b["hole"], b["hole_pieces"], hole_slab_pieces(shape, spec), face_square(spec) - pocket),
    ]
    for body, pieces, flat, region in cases:
        assert len(pieces) == len(flat) + 1  # the cube (peg) or the base below the pocket
        for piece in pieces:
            assert piece.is_watertight and piece.is_convex and piece.volume > 0
        assert sum(p.volume for p in pieces) == pytest.approx(body.volume, rel=1e-9)
        # Each piece lies inside the body, so equal total volume means an exact cover.
        for piece in pieces:
            inside = trimesh.boolean.intersection([piece, body], engine="manifold")
            assert _volume(inside) == pytest.approx(piece.volume, rel=1e-5)  # float32 booleans
        # The 2-D pieces tile their region with no overlap.
        assert shapely.symmetric_difference(shapely.union_all(flat), region).area < 1e-12
        assert sum(p.area for p in flat) == pytest.approx(region.area, rel=1e-9)
    cavity = _prism(pocket, h - spec.depth, h)
    for piece in b["hole_pieces"]:
        overlap = trimesh.boolean.intersection([piece, cavity], engine="manifold")
        assert abs(_volume(overlap)) < 1e-11  # float32 noise


def test_piece_counts_stay_small():
    spec = ObjectSpec()
    for name in SHAPES:
        shape = make_shape(name)
        assert len(peg_profile_pieces(shape)) <= 4
        # A convex piece holds at most one edge of a convex pocket wall: the circle's 48-gon
        # needs 48; everything else stays well below.
        assert len(hole_slab_pieces(shape, spec)) <= (48 if name == "circle" else 26)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.3, 1.0), min_size=5, max_size=14))
def test_convex_decompose_tiles_star_polygons(radii):
    n = len(radii)
    ring = [
        (r * math.cos(2 * math.pi * i / n), r * math.sin(2 * math.pi * i / n))
        for i, r in enumerate(radii)
    ]
    poly = Polygon(ring)
    pieces = convex_decompose(poly)
    assert sum(p.area for p in pieces) == pytest.approx(poly.area, rel=1e-9)
    assert shapely.symmetric_difference(shapely.union_all(pieces), poly).area < 1e-9
    for p in pieces:
        assert p.is_valid and p.convex_hull.area == pytest.approx(p.area, rel=1e-9)
    assert len(pieces) <= n - 2


def test_convex_decompose_of_an_l_is_two_pieces():
    pieces = convex_decompose(box(0, 0, 2, 1).union(box(0, 0, 1, 2)))
    assert len(pieces) == 2


# ------------------------------------------------------------------- insertion / fit


def test_inserted_transform_is_the_design_contract():
    spec = ObjectSpec(cube=0.1)
    assert np.allclose(INSERTED_PEG_IN_HOLE(spec), make_transform([0, 0, 0.1], rot_x(math.pi)))


def _apply(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ t[:3, :3].T + t[:3, 3]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.tag)
@pytest.mark.parametrize("turned45", TURNS)
@pytest.mark.parametrize("name", list(SHAPES))
def test_peg_fits_pocket_with_clearance_all_round(name, turned45, spec):
    shape = make_shape(name, turned45)
    pocket = pocket_profile(shape, spec)
    h, c = spec.cube / 2, spec.clearance
    xy = np.asarray(shape.polygon.exterior.coords)[:-1]
    inserts = symmetric_inserts(shape, spec)
    assert len(inserts) == shape.symmetry_order
    first = None
    for t in inserts:
        for z in (h, h + spec.depth):  # the extrusion's root and its tip
            pts = _apply(t, np.c_[xy, np.full(len(xy), z)])
            assert np.allclose(pts[:, 2], 2 * h - z)  # root at the face, tip at the floor
            mapped = Polygon(pts[:, :2])
            assert mapped.within(pocket)
            assert pocket.exterior.distance(mapped) >= c - 1e-9
            # Every point of the pocket wall is c (along the edges) to 2.5 c (at the sharpest
            # mitred corner, the arrow's 50 deg barbs) away from the peg.
            wall = shapely.segmentize(pocket.exterior, 2e-4)
            gaps = shapely.distance(shapely.points(np.asarray(wall.coords)), mapped)
            assert gaps.min() >= c - 1e-9 and gaps.max() <= 2.5 * c + 1e-9
            assert np.median(gaps) == pytest.approx(c, abs=1e-9)  # mostly exactly c
            # The pocket holds the peg grown by c (round corners) and lies within 2.5 c of it.
            assert mapped.buffer(c, quad_segs=16).difference(pocket).area < 1e-12
            assert pocket.difference(mapped.buffer(2.5 * c + 1e-9, quad_segs=16)).area < 1e-12
            if first is None:
                first = mapped
            assert shapely.symmetric_difference(mapped, first).area < 1e-9 * first.area
    if name == "circle":  # round pocket: the gap is c everywhere (to the 48-gon's chord)
        assert first.exterior.hausdorff_distance(pocket.exterior) == pytest.approx(c, abs=1e-4)
