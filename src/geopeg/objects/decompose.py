"""Exact convex decomposition of a 2-D polygon (holes allowed): Hertel-Mehlhorn.

The region is cut into triangles by a constrained Delaunay triangulation (which only
uses the polygon's own vertices, so shared edges match bit for bit), then neighbouring
pieces are merged greedily, longest shared edge first, whenever the merged piece is
still convex. The result tiles the region exactly and has at most four times the
minimum number of convex pieces; PyBullet's cost grows with the piece count.
"""

from __future__ import annotations

import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

Point2 = tuple[float, float]

# Turn (cross product, m^2) below which three vertices count as collinear. Profile
# coordinates are ~1e-2 m, so float noise in a cross product is ~1e-19.
_COLLINEAR = 1e-14


def _cross(o: Point2, a: Point2, b: Point2) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _is_convex(ring: list[Point2]) -> bool:
    """True if the CCW ring (no closing repeat) turns left or goes straight at every vertex."""
    n = len(ring)
    return all(_cross(ring[i - 1], ring[i], ring[(i + 1) % n]) >= -_COLLINEAR for i in range(n))


def _drop_collinear(ring: list[Point2]) -> list[Point2]:
    """The ring without vertices that lie on the segment between their neighbours."""
    out = list(ring)
    changed = True
    while changed and len(out) > 3:
        changed = False
        for i in range(len(out)):
            if abs(_cross(out[i - 1], out[i], out[(i + 1) % len(out)])) <= _COLLINEAR:
                del out[i]
                changed = True
                break
    return out


def _merge(p: list[Point2], q: list[Point2], a: Point2, b: Point2) -> list[Point2]:
    """Join CCW rings ``p`` (holding edge a->b) and ``q`` (holding b->a) along that edge."""
    i = p.index(b)
    p_walk = p[i:] + p[:i]  # starts at b, ends at a
    j = q.index(a)
    q_walk = q[j:] + q[:j]  # starts at a, ends at b
    return p_walk[:-1] + q_walk[:-1]


def _triangles(poly: Polygon) -> list[list[Point2]]:
    tris = shapely.constrained_delaunay_triangles(poly)
    out = []
    for tri in shapely.get_parts(tris):
        if tri.area <= 0:
            continue
        ring = [tuple(map(float, c)) for c in orient(tri, 1.0).exterior.coords[:-1]]
        out.append(ring)
    return out


def convex_decompose(poly: Polygon) -> list[Polygon]:
    """Convex CCW polygons that tile ``poly`` exactly (areas sum to its area, no overlaps)."""
    poly = orient(poly.simplify(0.0), 1.0)
    if not poly.interiors and poly.convex_hull.area - poly.area <= 1e-12 * poly.area:
        return [poly]
    pieces: dict[int, list[Point2]] = dict(enumerate(_triangles(poly)))
    while True:
        # Directed edge -> piece id; an edge whose reverse is in another piece is a diagonal.
        owner: dict[tuple[Point2, Point2], int] = {}
        for pid, ring in pieces.items():
            for k in range(len(ring)):
                owner[(ring[k], ring[(k + 1) % len(ring)])] = pid
        diagonals = [
            (a, b, pid, owner[(b, a)])
            for (a, b), pid in owner.items()
            if (b, a) in owner and pid < owner[(b, a)]
        ]
        diagonals.sort(key=lambda d: (d[0][0] - d[1][0]) ** 2 + (d[0][1] - d[1][1]) ** 2)
        merged = False
        for a, b, pid, qid in reversed(diagonals):  # longest first
            joined = _merge(pieces[pid], pieces[qid], a, b)
            if _is_convex(joined):
                pieces[pid] = joined
                del pieces[qid]
                merged = True
                break
        if not merged:
            break
    return [orient(Polygon(_drop_collinear(r)), 1.0) for r in pieces.values()]
