"""Write a peg/hole pair to disk: printable meshes, convex collision pieces and URDFs.

Layout of one pair, in ``out_dir/<label>-<spec.tag>-<fmt>/`` (e.g. ``plus_t45-c80-d20-cl4-stl``)::

    peg.stl  hole.stl                       printable watertight bodies (metres)
    peg_body.stl  peg_feature.stl ...       visual parts (two tones per body)
    peg_col_00.stl ...  hole_col_00.stl ... one convex collision piece per file
    peg.urdf  hole.urdf                     one link each; PyBullet loads them
    pair.json                               manifest, written last: the cache marker

``export_pair`` is cheap to call again: when the manifest exists it only returns the paths.
A pair is written into a temporary folder and renamed into place, so parallel workers that
share a cache folder never see half-written files.

Loading into PyBullet (``load_body``). Two PyBullet defaults would bend the geometry:

- every convex collision piece is inflated by a 1 mm collision margin, which turns the 2 mm
  clearance set into a press fit; ``load_body`` sets the margin to ``collision_margin``;
- without ``URDF_USE_INERTIA_FROM_FILE`` PyBullet replaces the URDF's inertia with one
  guessed from the collision shapes' bounding box.

And one convention to respect: PyBullet's *base pose* (``resetBasePositionAndOrientation``,
``getBasePositionAndOrientation``) is the pose of the centre of mass, not of the URDF link
frame (the body frame of docs/DESIGN.md). ``base_pose_from_body`` / ``body_from_base_pose``
convert with the ``com`` that ``load_body`` returns.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import uuid
from pathlib import Path

import numpy as np
import trimesh

from geopeg.errors import GeopegError
from geopeg.geometry import make_transform, transform_to_pose
from geopeg.objects.bodies import (
    ObjectSpec,
    hole_convex_pieces,
    hole_mesh,
    hole_parts,
    peg_convex_pieces,
    peg_mesh,
    peg_parts,
)
from geopeg.objects.shapes import Shape

PLA_DENSITY = 1240.0  # kg/m^3, printed PLA at full infill
FORMATS = ("stl", "obj")
# RGBA per body and part: the feature (peg extrusion, pocket floor) contrasts with the body
# so that the shape and its orientation are visible to the cameras.
COLORS: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "peg": {"body": (0.93, 0.55, 0.15, 1.0), "feature": (0.55, 0.20, 0.05, 1.0)},
    "hole": {"body": (0.30, 0.55, 0.90, 1.0), "feature": (0.08, 0.15, 0.40, 1.0)},
}


def _check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        raise GeopegError(f"unknown mesh format {fmt!r}; valid formats: {', '.join(FORMATS)}")
    return fmt


def _write_mesh(mesh: trimesh.Trimesh, path: Path) -> str:
    mesh.export(path)
    return path.name


def body_inertial(mesh: trimesh.Trimesh) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass kg, centre of mass (3,) in the body frame, principal moments (3,) kg m^2)``
    of a solid PLA body.

    The products of inertia (at most ~1% of the moments for these near-symmetric blocks)
    are dropped, so the URDF's inertial frame is axis-aligned with the body frame:
    otherwise PyBullet, which diagonalises the tensor, would turn its base frame to the
    principal axes (by 45 deg for some turned shapes).
    """
    solid = mesh.copy()
    solid.density = PLA_DENSITY
    return float(solid.mass), np.asarray(solid.center_mass), np.diag(solid.moment_inertia).copy()


def _inertial_xml(mesh: trimesh.Trimesh) -> str:
    """URDF <inertial>: mass, centre of mass, diagonal inertia about it."""
    mass, com, i = body_inertial(mesh)
    return (
        "    <inertial>\n"
        f'      <origin xyz="{com[0]:.9g} {com[1]:.9g} {com[2]:.9g}" rpy="0 0 0"/>\n'
        f'      <mass value="{mass:.9g}"/>\n'
        f'      <inertia ixx="{i[0]:.9g}" ixy="0" ixz="0" iyy="{i[1]:.9g}" iyz="0" '
        f'izz="{i[2]:.9g}"/>\n'
        "    </inertial>\n"
    )


def _mesh_xml(tag: str, filename: str, rgba: tuple[float, ...] | None = None) -> str:
    material = ""
    if rgba is not None:
        color = " ".join(f"{c:g}" for c in rgba)
        material = (
            f'      <material name="{Path(filename).stem}"><color rgba="{color}"/></material>\n'
        )
    return (
        f"    <{tag}>\n"
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><mesh filename="{filename}" scale="1 1 1"/></geometry>\n'
        f"{material}"
        f"    </{tag}>\n"
    )


def export_body_urdf(
    body: str, shape: Shape, spec: ObjectSpec, out_dir: str | Path, fmt: str = "stl"
) -> dict[str, Path]:
    """Write one body (``"peg"`` or ``"hole"``) into ``out_dir``; no caching.

    Returns ``{"mesh": printable mesh, "urdf": URDF}``. The URDF has one link whose
    visuals are the two-tone parts and whose collisions are the convex pieces, one
    ``<collision>`` per piece file; mesh paths in it are relative to the URDF.
    """
    _check_format(fmt)
    makers = {
        "peg": (peg_mesh, peg_parts, peg_convex_pieces),
        "hole": (hole_mesh, hole_parts, hole_convex_pieces),
    }
    if body not in makers:
        raise GeopegError(f"unknown body {body!r}; valid bodies: peg, hole")
    make_mesh, make_parts, make_pieces = makers[body]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mesh = make_mesh(shape, spec)
    mesh_path = out / f"{body}.{fmt}"
    _write_mesh(mesh, mesh_path)
    visuals = [
        _mesh_xml("visual", _write_mesh(part, out / f"{body}_{name}.{fmt}"), COLORS[body][name])
        for name, part in make_parts(shape, spec).items()
    ]
    collisions = [
        _mesh_xml("collision", _write_mesh(piece, out / f"{body}_col_{k:02d}.{fmt}"))
        for k, piece in enumerate(make_pieces(shape, spec))
    ]
    urdf = (
        '<?xml version="1.0"?>\n'
        f"<!-- geopeg {body} for shape {shape.label} ({spec.tag}, metres); "
        f"symmetry order {shape.symmetry_order} -->\n"
        f'<robot name="{body}_{shape.label}">\n'
        f'  <link name="{body}">\n'
        f"{_inertial_xml(mesh)}{''.join(visuals)}{''.join(collisions)}"
        "  </link>\n"
        "</robot>\n"
    )
    urdf_path = out / f"{body}.urdf"
    urdf_path.write_text(urdf)
    return {"mesh": mesh_path, "urdf": urdf_path}


def pair_dir(shape: Shape, spec: ObjectSpec, out_dir: str | Path, fmt: str = "stl") -> Path:
    """The folder ``export_pair`` uses for this pair: ``out_dir/<label>-<spec.tag>-<fmt>``."""
    return Path(out_dir) / f"{shape.label}-{spec.tag}-{_check_format(fmt)}"


def export_pair(
    shape: Shape, spec: ObjectSpec, out_dir: str | Path, fmt: str = "stl", force: bool = False
) -> dict[str, Path]:
    """Write (or find already written) the peg and hole of ``shape`` under ``out_dir``.

    Returns ``{"dir", "peg_urdf", "hole_urdf", "peg_mesh", "hole_mesh", "manifest"}``.
    A second call with the same (shape, turned45, spec, fmt) only checks that the
    manifest exists. ``force`` rewrites the pair.
    """
    _check_format(fmt)
    final = pair_dir(shape, spec, out_dir, fmt)
    manifest = final / "pair.json"
    if manifest.is_file() and not force:
        return _paths(final, json.loads(manifest.read_text()), manifest)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}-", dir=final.parent))
    try:
        record = {"shape": shape.name, "turned45": shape.turned45, "fmt": fmt}
        record.update({"cube": spec.cube, "depth": spec.depth, "clearance": spec.clearance})
        record["symmetry_order"] = shape.symmetry_order
        for body in ("peg", "hole"):
            paths = export_body_urdf(body, shape, spec, tmp, fmt)
            record[f"{body}_urdf"] = paths["urdf"].name
            record[f"{body}_mesh"] = paths["mesh"].name
        (tmp / manifest.name).write_text(json.dumps(record, indent=1))
        _install(tmp, final, replace=final.is_dir())
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return _paths(final, json.loads(manifest.read_text()), manifest)


def _install(tmp: Path, final: Path, replace: bool) -> None:
    """Move the finished folder into place; a parallel writer that got there first wins."""
    if replace and final.is_dir():
        old = final.with_name(f".{final.name}-old-{os.getpid()}-{uuid.uuid4().hex[:8]}")
        try:
            final.rename(old)
        except OSError:
            pass
        else:
            shutil.rmtree(old, ignore_errors=True)
    try:
        tmp.rename(final)
    except OSError:
        if not final.is_dir():
            raise


def _paths(final: Path, record: dict, manifest: Path) -> dict[str, Path]:
    keys = ("peg_urdf", "hole_urdf", "peg_mesh", "hole_mesh")
    return {"dir": final, **{k: final / record[k] for k in keys}, "manifest": manifest}


# ------------------------------------------------------------------ loading in PyBullet

# Margin (m) that load_body gives every convex piece. Zero makes PyBullet's distances exact
# (measured: 4.000 mm clearance reads as 4.000 mm; with the default 1 mm margin, 2.000 mm).
DEFAULT_COLLISION_MARGIN = 0.0


def load_body(
    urdf: str | Path,
    physics_client: int = 0,
    body_pose: np.ndarray | None = None,
    collision_margin: float = DEFAULT_COLLISION_MARGIN,
) -> tuple[int, np.ndarray]:
    """Load an exported peg/hole URDF; returns ``(body id, com (3,) in the body frame)``.

    ``body_pose`` is the ``(4, 4)`` pose of the body frame in the world (identity if None).
    """
    import pybullet as p

    body = p.loadURDF(str(urdf), flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=physics_client)
    p.changeDynamics(body, -1, collisionMargin=collision_margin, physicsClientId=physics_client)
    com = np.asarray(p.getDynamicsInfo(body, -1, physicsClientId=physics_client)[3], float)
    if body_pose is not None:
        pos, quat = base_pose_from_body(body_pose, com)
        p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=physics_client)
    return body, com


def base_pose_from_body(t_world_body: np.ndarray, com: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PyBullet base ``(pos (3,), quat (4,) xyzw)`` for a body-frame pose ``(4, 4)``."""
    return transform_to_pose(np.asarray(t_world_body) @ make_transform(com, np.eye(3)))


def body_from_base_pose(pos: np.ndarray, quat: np.ndarray, com: np.ndarray) -> np.ndarray:
    """Body-frame pose ``(4, 4)`` from PyBullet's base ``pos (3,)``, ``quat (4,)`` xyzw."""
    return make_transform(pos, quat) @ make_transform(-np.asarray(com), np.eye(3))
