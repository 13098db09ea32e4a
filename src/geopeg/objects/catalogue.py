"""The object set as a whole: ``run_export(ExportConfig)`` writes the requested pairs to disk
(``export_pair`` each), ``run_show(ShowConfig)`` draws their contact sheet. ``geopeg objects
export|show`` parses the configs and runs these (``geopeg.objects.cli``)::

    geopeg objects export --out DIR [--clearance 0.002] [--format stl|obj] [--shapes key u]
    geopeg objects show --out sheet.png [--turned45]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal

import trimesh

from geopeg.errors import GeopegError
from geopeg.objects.bodies import (
    ObjectSpec,
    face_square,
    hole_slab_pieces,
    peg_profile_pieces,
    pocket_profile,
)
from geopeg.objects.export import COLORS, export_pair
from geopeg.objects.shapes import SHAPES, Shape, make_shape
from geopeg.paths import check_output_dir, check_output_file
from geopeg.validate import Limits, check_fields


@dataclass
class ExportConfig:
    """Write printable meshes, convex collision pieces and a URDF per body for each pair."""

    out: Path
    """Folder to write into; each pair gets a sub-folder <shape>-<sizes>-<format>."""
    clearance: float = 0.004
    """Gap between peg and pocket (m); the paper's sets use 0.004 and 0.002."""
    cube: float = 0.08
    """Cube edge length (m)."""
    depth: float = 0.02
    """Extrusion length = pocket depth (m)."""
    format: Literal["stl", "obj"] = "stl"
    """Mesh file format."""
    shapes: tuple[str, ...] = tuple(SHAPES)
    """Shapes to export (default: all nine)."""
    turned45: bool = False
    """Use the supplement's extra set: the same shapes turned 45 degrees."""
    force: bool = False
    """Rewrite pairs that are already in the folder."""
    print_mm: bool = False
    """Also write peg_mm/hole_mm meshes scaled to millimetres, the unit slicers assume."""

    LIMITS: ClassVar[Limits] = ObjectSpec.LIMITS

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass
class ShowConfig:
    """Draw a contact sheet PNG: each pair's peg face and hole face seen from above."""

    out: Path = Path("objects.png")
    """PNG file to write."""
    clearance: float = 0.004
    """Gap between peg and pocket (m)."""
    cube: float = 0.08
    """Cube edge length (m)."""
    depth: float = 0.02
    """Extrusion length = pocket depth (m)."""
    shapes: tuple[str, ...] = tuple(SHAPES)
    """Shapes to draw (default: all nine)."""
    turned45: bool = False
    """Draw the extra set turned 45 degrees."""

    LIMITS: ClassVar[Limits] = ObjectSpec.LIMITS

    def __post_init__(self) -> None:
        check_fields(self)


def _spec(cfg: ExportConfig | ShowConfig) -> ObjectSpec:
    return ObjectSpec(cube=cfg.cube, depth=cfg.depth, clearance=cfg.clearance)


def _shapes(cfg: ExportConfig | ShowConfig) -> list[Shape]:
    if not cfg.shapes:
        raise GeopegError(f"--shapes is empty; give one or more of: {', '.join(SHAPES)}")
    return [make_shape(name, cfg.turned45) for name in cfg.shapes]


def run_export(cfg: ExportConfig) -> list[dict[str, Path]]:
    """Export every requested pair; returns ``export_pair``'s paths for each."""
    spec = _spec(cfg)
    shapes = _shapes(cfg)
    check_output_dir(cfg.out)
    for shape in shapes:  # validate all before writing any
        pocket_profile(shape, spec)
    results = []
    for shape in shapes:
        paths = export_pair(shape, spec, cfg.out, cfg.format, force=cfg.force)
        if cfg.print_mm:
            for body in ("peg", "hole"):
                mesh = trimesh.load(paths[f"{body}_mesh"], force="mesh")
                mesh.apply_scale(1000.0)
                mesh.export(paths["dir"] / f"{body}_mm.{cfg.format}")
        print(f"{shape.label:<13} order {shape.symmetry_order}  {paths['dir']}")
        results.append(paths)
    return results


def _draw_poly(ax, poly, **kw) -> None:  # noqa: ANN001 (matplotlib axes)
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    rings = [poly.exterior, *poly.interiors]
    verts, codes = [], []
    for ring in rings:
        xy = [(1000 * x, 1000 * y) for x, y in ring.coords]
        verts += xy
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(xy) - 2) + [MplPath.CLOSEPOLY]
    ax.add_patch(PathPatch(MplPath(verts, codes), **kw))


def run_show(cfg: ShowConfig) -> Path:
    """Render the contact sheet; returns the PNG path.

    Per pair, left: the peg's feature face (profile in the peg frame, convex pieces
    outlined); right: the hole's face with the pocket (dark) and the inserted peg's
    outline (as ``INSERTED_PEG_IN_HOLE`` maps it: mirrored in y) showing the clearance.
    """
    import matplotlib.pyplot as plt
    from shapely import affinity

    spec = _spec(cfg)
    shapes = _shapes(cfg)
    check_output_file(cfg.out)
    cols = 3
    rows = (len(shapes) + cols - 1) // cols
    fig, axes = plt.subplots(rows, 2 * cols, figsize=(4.2 * cols, 2.7 * rows), squeeze=False)
    for ax in axes.flat:
        ax.set_axis_off()
    half = 500 * spec.cube
    peg_c, hole_c = COLORS["peg"], COLORS["hole"]
    for i, shape in enumerate(shapes):
        ax_peg, ax_hole = axes[i // cols, 2 * (i % cols)], axes[i // cols, 2 * (i % cols) + 1]
        pocket = pocket_profile(shape, spec)
        _draw_poly(ax_peg, face_square(spec), fc=peg_c["body"], ec="k", lw=0.8)
        for piece in peg_profile_pieces(shape):
            _draw_poly(ax_peg, piece, fc=peg_c["feature"], ec="w", lw=0.4)
        _draw_poly(ax_hole, face_square(spec), fc=hole_c["body"], ec="k", lw=0.8)
        for piece in hole_slab_pieces(shape, spec):
            _draw_poly(ax_hole, piece, fc="none", ec="w", lw=0.3, alpha=0.6)
        _draw_poly(ax_hole, pocket, fc=hole_c["feature"], ec="k", lw=0.6)
        inserted = affinity.scale(shape.polygon, 1.0, -1.0, origin=(0.0, 0.0))
        _draw_poly(ax_hole, inserted, fc="none", ec=peg_c["body"], lw=1.0, ls="--")
        n_peg = len(peg_profile_pieces(shape)) + 1
        n_hole = len(hole_slab_pieces(shape, spec)) + 1
        ax_peg.set_title(
            f"{shape.label} peg\norder {shape.symmetry_order}, {n_peg} pieces", fontsize=9
        )
        ax_hole.set_title(f"{shape.label} hole\nzr {shape.zr_turns}, {n_hole} pieces", fontsize=9)
        for ax in (ax_peg, ax_hole):
            ax.set_xlim(-half * 1.05, half * 1.05)
            ax.set_ylim(-half * 1.05, half * 1.05)
            ax.set_aspect("equal")
    title = "geopeg objects" + (" (turned 45 deg)" if cfg.turned45 else "")
    fig.suptitle(f"{title}: {spec.tag} (mm), top views of the feature faces", fontsize=11)
    fig.tight_layout()
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(cfg.out, dpi=110)
    plt.close(fig)
    return cfg.out
