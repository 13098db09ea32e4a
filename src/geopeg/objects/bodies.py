"""Peg and hole bodies: the spec, the pocket, the insertion transform, meshes, convex pieces.

Body frame (both bodies): origin at the cube centre, feature face = the +Z face at
z = cube/2. The peg's extrusion fills z in [cube/2, cube/2 + depth]; the hole's pocket
fills z in [cube/2 - depth, cube/2]. The peg is inserted when its pose in the hole frame
is ``INSERTED_PEG_IN_HOLE(spec) @ rot_z(k * 2 pi / order)``. That transform turns the peg
over about x, which maps (x, y) to (x, -y), so the pocket is the peg profile mirrored in
y and then grown by the clearance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import shapely
import trimesh
from shapely import affinity
from shapely.geometry import Polygon, box

from geopeg.errors import GeopegError
from geopeg.geometry import make_transform, rot_x, rot_z
from geopeg.objects.decompose import convex_decompose
from geopeg.objects.shapes import SLIVER, Shape
from geopeg.validate import Limit, Limits, check_fields

# Thinnest wall (m) left between the pocket and the cube's side faces or its bottom face.
MIN_WALL = 0.002


@dataclass(frozen=True)
class ObjectSpec:
    """Sizes of a peg/hole pair (metres)."""

    cube: float = 0.08
    """Edge length of both cubes."""
    depth: float = 0.02
    """Length of the peg's extrusion, which is also the depth of the hole's pocket."""
    clearance: float = 0.004
    """Radial gap between peg and pocket: the pocket is the profile grown by this much."""

    LIMITS: ClassVar[Limits] = {
        "cube": Limit(gt=0, unit="m; sizes are positive, e.g. 0.08"),
        "depth": Limit(gt=0, unit="m; sizes are positive, e.g. 0.02"),
        "clearance": Limit(
            ge=0,
            unit="m, e.g. 0.002 or 0.004; a negative one makes the pocket smaller than the peg",
        ),
    }

    def __post_init__(self) -> None:
        check_fields(self, prefix="ObjectSpec.")  # the largest clearance depends on the shape
        if self.depth > self.cube - MIN_WALL:
            raise GeopegError(
                f"depth {self.depth} m leaves no pocket floor in a {self.cube} m cube; "
                f"use depth <= cube - {MIN_WALL}"
            )

    @property
    def tag(self) -> str:
        """Short name of the sizes in millimetres, e.g. ``"c80-d20-cl4"`` (for cache folders)."""
        mm = [f"{round(v * 1000, 4):g}" for v in (self.cube, self.depth, self.clearance)]
        return f"c{mm[0]}-d{mm[1]}-cl{mm[2]}"


def face_square(spec: ObjectSpec) -> Polygon:
    """The feature face as a polygon in the face plane: the square of side ``spec.cube``."""
    h = spec.cube / 2
    return box(-h, -h, h, h)


def _grow(poly: Polygon, clearance: float) -> Polygon:
    """``poly`` grown by ``clearance`` with mitre joins (edges move out by exactly that)."""
    if clearance <= 0:
        return poly
    return poly.buffer(clearance, join_style="mitre", mitre_limit=10.0)


def _reach(poly: Polygon) -> float:
    x0, y0, x1, y1 = poly.bounds
    return max(-x0, -y0, x1, y1)


def max_clearance(shape: Shape, spec: ObjectSpec) -> float:
    """Largest clearance (m, rounded down to 0.1 mm) whose pocket leaves ``MIN_WALL``."""
    limit = spec.cube / 2 - MIN_WALL
    lo, hi = 0.0, spec.cube
    for _ in range(40):  # bisection: the pocket's reach grows monotonically with clearance
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _reach(_grow(shape.polygon, mid)) <= limit else (lo, mid)
    return math.floor(lo * 1e4) / 1e4


def pocket_profile(shape: Shape, spec: ObjectSpec) -> Polygon:
    """The pocket's outline in the hole frame: the profile mirrored in y, grown by clearance.

    Mitre joins keep the grown outline's edges parallel to the profile's at exactly the
    clearance, and its corners sharp. Raises if the pocket leaves no wall on the face.
    """
    half = spec.cube / 2
    if _reach(shape.polygon) > half - MIN_WALL:
        raise GeopegError(
            f"shape {shape.label!r} does not fit a {spec.cube} m face; use a larger cube"
        )
    mirrored = affinity.scale(shape.polygon, 1.0, -1.0, origin=(0.0, 0.0))
    pocket = shapely.geometry.polygon.orient(_grow(mirrored, spec.clearance).simplify(SLIVER), 1.0)
    reach = _reach(pocket)
    if reach > half - MIN_WALL:
        raise GeopegError(
            f"clearance {spec.clearance} m leaves a {1000 * (half - reach):.1f} mm wall around "
            f"the {shape.label!r} pocket; need >= {1000 * MIN_WALL:g} mm, so use a clearance "
            f"<= {max_clearance(shape, spec):.4f} m"
        )
    return pocket


def INSERTED_PEG_IN_HOLE(spec: ObjectSpec) -> np.ndarray:  # noqa: N802 (name fixed by DESIGN.md)
    """Pose ``(4, 4)`` of the peg in the hole frame when inserted: faces touching, peg over."""
    return make_transform([0.0, 0.0, spec.cube], rot_x(math.pi))


def symmetric_inserts(shape: Shape, spec: ObjectSpec) -> list[np.ndarray]:
    """All ``symmetry_order`` inserted poses ``(4, 4)`` of the peg in the hole frame."""
    base = INSERTED_PEG_IN_HOLE(spec)
    n = shape.symmetry_order
    return [base @ make_transform(np.zeros(3), rot_z(2 * math.pi * k / n)) for k in range(n)]


# ----------------------------------------------------------------------------- meshes


def _prism(poly: Polygon, z0: float, z1: float) -> trimesh.Trimesh:
    """Watertight extrusion of ``poly`` (holes allowed) over z in [z0, z1]."""
    mesh = trimesh.creation.extrude_polygon(poly, z1 - z0)
    mesh.apply_translation([0.0, 0.0, z0])
    return mesh


def _convex_prism(poly: Polygon, z0: float, z1: float) -> trimesh.Trimesh:
    """Convex hull of a convex polygon's prism over z in [z0, z1] (convex by construction)."""
    xy = np.asarray(poly.exterior.coords)[:-1]
    pts = np.vstack([np.c_[xy, np.full(len(xy), z0)], np.c_[xy, np.full(len(xy), z1)]])
    return trimesh.convex.convex_hull(pts)


def _cube(spec: ObjectSpec) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=[spec.cube] * 3)


def _cap(poly: Polygon, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated flat face of ``poly`` (holes allowed) at height ``z``."""
    xy, faces = trimesh.creation.triangulate_polygon(poly)
    return np.c_[xy, np.full(len(xy), z)], faces


def _wall(poly: Polygon, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """Side wall of the exterior ring of ``poly`` between heights ``z0`` and ``z1``."""
    xy = np.asarray(poly.exterior.coords)[:-1]
    n = len(xy)
    verts = np.vstack([np.c_[xy, np.full(n, z0)], np.c_[xy, np.full(n, z1)]])
    i = np.arange(n)
    j = (i + 1) % n
    faces = np.vstack([np.c_[i, j, j + n], np.c_[i, j + n, i + n]])
    return verts, faces


def _feature_block(spec: ObjectSpec, profile: Polygon, z_end: float) -> trimesh.Trimesh:
    """The cube with ``profile`` extruded from its +Z face to ``z_end`` (out for the peg,
    in for the hole), built face by face in float64: boolean engines round to float32."""
    h = spec.cube / 2
    square = face_square(spec)
    parts = [
        _cap(square, -h),
        _wall(square, -h, h),
        _cap(square.difference(profile), h),
        _wall(profile, h, z_end),
        _cap(profile, z_end),
    ]
    verts, faces, offset = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    mesh = trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)  # identical floats meet exactly
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fix_normals(mesh)  # consistent winding, outward
    return mesh


def _check(mesh: trimesh.Trimesh, what: str) -> trimesh.Trimesh:
    if not (mesh.is_watertight and mesh.is_winding_consistent) or mesh.volume <= 0:
        raise AssertionError(f"{what} mesh is not a watertight solid")
    return mesh


def peg_mesh(shape: Shape, spec: ObjectSpec) -> trimesh.Trimesh:
    """Watertight peg body: the cube plus the profile's extrusion on its +Z face."""
    pocket_profile(shape, spec)  # validates that the shape fits this face
    mesh = _feature_block(spec, shape.polygon, spec.cube / 2 + spec.depth)
    return _check(mesh, f"peg {shape.label}")


def hole_mesh(shape: Shape, spec: ObjectSpec) -> trimesh.Trimesh:
    """Watertight hole body: the cube minus the pocket on its +Z face."""
    mesh = _feature_block(spec, pocket_profile(shape, spec), spec.cube / 2 - spec.depth)
    return _check(mesh, f"hole {shape.label}")


def peg_parts(shape: Shape, spec: ObjectSpec) -> dict[str, trimesh.Trimesh]:
    """The peg as two touching watertight parts, for two-tone rendering: cube and extrusion."""
    h = spec.cube / 2
    pocket_profile(shape, spec)
    return {"body": _cube(spec), "feature": _prism(shape.polygon, h, h + spec.depth)}


def hole_parts(shape: Shape, spec: ObjectSpec) -> dict[str, trimesh.Trimesh]:
    """The hole as two touching watertight parts: the face slab around the pocket, and the
    base below it (whose top is the pocket floor, so a contrasting colour shows the shape)."""
    h = spec.cube / 2
    slab = face_square(spec).difference(pocket_profile(shape, spec))
    base = trimesh.creation.box(
        extents=[spec.cube, spec.cube, spec.cube - spec.depth],
        transform=make_transform([0.0, 0.0, -spec.depth / 2], np.eye(3)),
    )
    return {"body": _prism(slab, h - spec.depth, h), "feature": base}


# ----------------------------------------------------------------------- convex pieces


def peg_profile_pieces(shape: Shape) -> list[Polygon]:
    """Convex polygons that tile the peg profile exactly."""
    return convex_decompose(shape.polygon)


def hole_slab_pieces(shape: Shape, spec: ObjectSpec) -> list[Polygon]:
    """Convex polygons that tile the face square minus the pocket exactly."""
    return convex_decompose(face_square(spec).difference(pocket_profile(shape, spec)))


def peg_convex_pieces(shape: Shape, spec: ObjectSpec) -> list[trimesh.Trimesh]:
    """Convex meshes whose union is exactly the peg: the cube, then one prism per piece."""
    h = spec.cube / 2
    pocket_profile(shape, spec)
    prisms = [_convex_prism(p, h, h + spec.depth) for p in peg_profile_pieces(shape)]
    return [_cube(spec), *prisms]


def hole_convex_pieces(shape: Shape, spec: ObjectSpec) -> list[trimesh.Trimesh]:
    """Convex meshes whose union is exactly the hole: the base below the pocket floor (one box),
    then one prism per convex piece of the face slab around the pocket."""
    h = spec.cube / 2
    base = _convex_prism(face_square(spec), -h, h - spec.depth)
    prisms = [_convex_prism(p, h - spec.depth, h) for p in hole_slab_pieces(shape, spec)]
    return [base, *prisms]
