"""The nine peg profiles as exact 2-D shapely polygons, and their computed symmetry.

Every profile is in metres, in the feature-face plane (XY of the body frame), centred
on the origin (bounding-box centre) and inside a 60 mm box, so that even the 4 mm
clearance pocket leaves a wall of several millimetres on the 80 mm face.

The symmetry order under quarter turns is *measured*: the profile is rotated by
k * 90 degrees and compared with itself by the area of the symmetric difference.
Nothing about symmetry is typed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import shapely
from shapely import affinity
from shapely.geometry import Point, Polygon, box

from geopeg.errors import GeopegError

# Relative area of the symmetric difference below which two profiles count as equal.
# Float noise is ~1e-15; a real asymmetry (the smallest here, the key's teeth) is > 1e-2.
SYMMETRY_TOL = 1e-9
# Polygon segments per quarter circle. 12 (a 48-gon, 0.06 mm chord error at r = 28 mm) keeps
# the hole's convex decomposition small: a convex piece can hold only one edge of a convex
# pocket wall, so the hole of a circle needs about one piece per polygon edge.
CIRCLE_QUAD_SEGS = 12
# Vertices closer than this (m) to the line through their neighbours are dropped: unions and
# buffers leave near-duplicate vertices (1e-18 m apart) that break the meshes' triangulation.
SLIVER = 1e-9


def _clean(poly: Polygon) -> Polygon:
    """Valid CCW polygon without repeated or collinear vertices, centred on its bbox centre."""
    poly = shapely.make_valid(poly).simplify(SLIVER)
    if not isinstance(poly, Polygon):
        raise AssertionError(f"profile is not a single polygon: {poly.geom_type}")
    x0, y0, x1, y1 = poly.bounds
    poly = affinity.translate(poly, -(x0 + x1) / 2, -(y0 + y1) / 2)
    return shapely.geometry.polygon.orient(poly, 1.0)


def _regular(n: int, radius: float, phase: float) -> Polygon:
    """Regular n-gon of circumradius ``radius`` with a vertex at angle ``phase``."""
    angles = [phase + 2 * math.pi * i / n for i in range(n)]
    return Polygon([(radius * math.cos(a), radius * math.sin(a)) for a in angles])


def circle() -> Polygon:
    """Circle of radius 28 mm (the paper's circle peg) as a 48-gon with vertices on it."""
    return _clean(Point(0.0, 0.0).buffer(0.028, quad_segs=CIRCLE_QUAD_SEGS))


def plus() -> Polygon:
    """Plus sign: two 56 x 20 mm bars crossed at right angles."""
    return _clean(
        shapely.union(box(-0.028, -0.010, 0.028, 0.010), box(-0.010, -0.028, 0.010, 0.028))
    )


def minus() -> Polygon:
    """Minus sign: a 56 x 18 mm bar along x."""
    return _clean(box(-0.028, -0.009, 0.028, 0.009))


def diamond() -> Polygon:
    """Rhombus (not a square) with diagonals 52 mm along x and 32 mm along y.

    Its 63 deg tips reach out 1.9x the clearance when the pocket is grown, so the long
    diagonal is kept shorter than the other shapes' 56 mm.
    """
    return _clean(Polygon([(0.026, 0.0), (0.0, 0.016), (-0.026, 0.0), (0.0, -0.016)]))


def hexagon() -> Polygon:
    """Regular hexagon of circumradius 28 mm, vertices on the x axis (6-fold, so 180 deg)."""
    return _clean(_regular(6, 0.028, 0.0))


def pentagon() -> Polygon:
    """Regular pentagon of circumradius 29 mm with a vertex pointing along +y."""
    return _clean(_regular(5, 0.029, math.pi / 2))


def arrow() -> Polygon:
    """Arrow pointing along +x: a 14 mm-wide shaft and a 40 mm-wide triangular head."""
    shaft = box(-0.028, -0.007, 0.006, 0.007)
    head = Polygon([(0.004, -0.020), (0.028, 0.0), (0.004, 0.020)])
    return _clean(shapely.union(shaft, head))


def key() -> Polygon:
    """Key: round 24 mm bow, 10 mm-wide shaft along +x, two teeth hanging below it."""
    bow = Point(-0.016, 0.0).buffer(0.012, quad_segs=6)
    shaft = box(-0.008, -0.005, 0.028, 0.005)
    teeth = [box(0.010, -0.014, 0.016, -0.004), box(0.020, -0.014, 0.028, -0.004)]
    return _clean(shapely.union_all([bow, shaft, *teeth]))


def u() -> Polygon:
    """Letter U opening towards +y: 40 mm wide, 42 mm tall, 10 mm-thick legs and base.

    Kept smaller than the bars so that its corners (29 mm out) still leave a wall of 5 mm
    when the shape is turned 45 deg and grown by the 4 mm clearance.
    """
    outer = box(-0.020, -0.021, 0.020, 0.021)
    slot = box(-0.010, -0.011, 0.010, 0.022)
    return _clean(outer.difference(slot))


SHAPES: dict[str, Callable[[], Polygon]] = {
    "arrow": arrow,
    "key": key,
    "u": u,
    "pentagon": pentagon,
    "minus": minus,
    "hexagon": hexagon,
    "diamond": diamond,
    "plus": plus,
    "circle": circle,
}


def rotate(poly: Polygon, angle: float) -> Polygon:
    """``poly`` rotated by ``angle`` radians about the origin."""
    return affinity.rotate(poly, angle, origin=(0.0, 0.0), use_radians=True)


def symmetry_order(poly: Polygon, tol: float = SYMMETRY_TOL) -> int:
    """Order (1, 2 or 4) of the profile's symmetry group under quarter turns about the origin.

    The smallest k in {1, 2} with ``rotate(poly, k * 90 deg)`` equal to ``poly`` (relative
    symmetric-difference area below ``tol``) gives order 4 // k; neither gives 1.
    """
    for k in (1, 2):
        diff = shapely.symmetric_difference(poly, rotate(poly, k * math.pi / 2)).area
        if diff <= tol * poly.area:
            return 4 // k
    return 1


@dataclass(frozen=True)
class Shape:
    """A peg profile with its computed symmetry.

    ``polygon`` is in metres in the face plane, centred on the origin. ``zr_turns`` are the
    quarter turns (0..3) that give distinct appearances: ``(0,)`` for order 4, ``(0, 1)`` for
    order 2, ``(0, 1, 2, 3)`` for order 1.
    """

    name: str
    polygon: Polygon = field(repr=False)
    symmetry_order: int
    zr_turns: tuple[int, ...]
    turned45: bool = False

    @property
    def label(self) -> str:
        """File-system-friendly name: ``"plus"`` or ``"plus_t45"`` for the turned set."""
        return f"{self.name}_t45" if self.turned45 else self.name


def make_shape(name: str, turned45: bool = False) -> Shape:
    """The named shape (case-insensitive), optionally turned 45 deg about the face normal."""
    key_ = str(name).strip().lower()
    if key_ not in SHAPES:
        raise GeopegError(f"unknown shape {name!r}; valid shapes: {', '.join(SHAPES)}")
    poly = SHAPES[key_]()
    if turned45:
        poly = shapely.geometry.polygon.orient(rotate(poly, math.pi / 4), 1.0)
    order = symmetry_order(poly)
    return Shape(
        name=key_,
        polygon=poly,
        symmetry_order=order,
        zr_turns=tuple(range(4 // order)),
        turned45=bool(turned45),
    )


def all_shapes(turned45: bool = False) -> list[Shape]:
    """Every shape of ``SHAPES`` in registry order."""
    return [make_shape(name, turned45) for name in SHAPES]
