"""Tables in the paper's layouts, rendered as Markdown, CSV and LaTeX (booktabs).

- ``models_table``: models x variations (Tables I/II), one number per cell (or mean ± std
  with ``with_std``), the best of each column in bold (every cell that ties the maximum at the shown precision).
- ``objects_table``: shapes (+ ``all``) x variations with mean ± std over seed runs
  (Table III), from eval summaries.
- ``comparison_table``: our numbers beside the paper's, column by column.
- ``paper_best_table``: our rows, then the paper's best row (``paper_best``) and our
  encoders' paper rows.
- ``failures_table``: episodes per failure mode (``geopeg.report.failures``) per (model,
  variation), integer counts.
- ``turns_table``: successes and episodes with and without a turn to correct, per (model,
  variation).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Collection, Mapping, Sequence
from typing import Any

from geopeg.errors import GeopegError
from geopeg.evaluate.results import shape_key
from geopeg.policies import is_paper_policy
from geopeg.report.entries import (
    Entry,
    format_header,
    model_order,
    summary_row,
    variation_order,
)
from geopeg.report.failures import MODES, TURN_GROUPS


@dataclasses.dataclass
class Cell:
    mean: float
    std: float | None = None


@dataclasses.dataclass
class Table:
    """Rows x columns of cells; ``cells[(row, column)]`` (missing cells render as a dash)."""

    title: str
    row_header: str
    rows: list[str]
    columns: list[str]
    cells: dict[tuple[str, str], Cell]
    decimals: int = 3
    bold_best: bool = True
    num_demos: int | None = None
    """Demo count of every column, if one: the CSV headers then read ``"XT (100)"``."""
    paper_rows: dict[str, str] = dataclasses.field(default_factory=dict)
    """Row -> the paper's row its encoder is compared with (``Entry.paper_row``)."""
    policies: dict[str, str | None] = dataclasses.field(default_factory=dict)
    """Row -> the policy of its numbers (``Entry.policy``)."""

    def text(self, row: str, col: str) -> str:
        c = self.cells.get((row, col))
        if c is None or math.isnan(c.mean):
            return "–"
        return f"{c.mean:.{self.decimals}f}" + (
            "" if c.std is None else f" ± {c.std:.{self.decimals}f}"
        )

    def best(self, col: str) -> set[str]:
        """Rows holding the column maximum (compared at the shown precision); none when the
        column has fewer than two distinct values."""
        vals = {
            r: round(self.cells[(r, col)].mean, self.decimals)
            for r in self.rows
            if (r, col) in self.cells and not math.isnan(self.cells[(r, col)].mean)
        }
        if not self.bold_best or len(set(vals.values())) < 2:
            return set()  # one row, or every row equal: nothing stands out
        top = max(vals.values())
        return {r for r, v in vals.items() if v == top}

    def to_markdown(self) -> str:
        best = {c: self.best(c) for c in self.columns}
        lines = [
            "| " + " | ".join([self.row_header, *self.columns]) + " |",
            "|" + "---|" + "---:|" * len(self.columns),
        ]
        for r in self.rows:
            cells = [
                f"**{self.text(r, c)}**" if r in best[c] else self.text(r, c) for c in self.columns
            ]
            lines.append("| " + " | ".join([r, *cells]) + " |")
        return "\n".join(lines) + "\n"

    def to_csv(self) -> str:
        """Paper-CSV format (re-loadable by ``load_wide_csv``); std as ``"<col> std"`` columns."""
        has_std = {
            c: any(self.cells.get((r, c), Cell(0)).std is not None for r in self.rows)
            for c in self.columns
        }
        header = [self.row_header]
        for c in self.columns:
            h = c if "(" in c else format_header(c, self.num_demos)
            header += [h] + ([f"{h} std"] if has_std[c] else [])
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        for r in self.rows:
            row = [r]
            for c in self.columns:
                cell = self.cells.get((r, c))
                row.append("" if cell is None else _num(cell.mean))
                if has_std[c]:
                    row.append("" if cell is None or cell.std is None else _num(cell.std))
            w.writerow(row)
        return buf.getvalue()

    def to_latex(self, caption: str | None = None, label: str | None = None) -> str:
        best = {c: self.best(c) for c in self.columns}

        def cell(r: str, c: str) -> str:
            t = self.text(r, c).replace(" ± ", r"$\pm$").replace("–", "--")
            return rf"\textbf{{{t}}}" if r in best[c] else t

        head = " & ".join(
            [_tex(self.row_header)]
            + [rf"\multicolumn{{1}}{{c}}{{\textbf{{{_tex(c)}}}}}" for c in self.columns]
        )
        body = [
            " & ".join([_tex(r)] + [cell(r, c) for c in self.columns]) + r" \\" for r in self.rows
        ]
        lines = [
            r"\begin{table}[h!]",
            r"\centering",
            r"\begin{tabular}{l" + "l" * len(self.columns) + "}",
            r"\toprule",
            head + r" \\",
            r"\midrule",
            *body,
            r"\bottomrule",
            r"\end{tabular}",
            rf"\caption{{{_tex(caption or self.title)}}}",
        ]
        if label:
            lines.append(rf"\label{{{label}}}")
        lines.append(r"\end{table}")
        return "\n".join(lines) + "\n"


def _num(x: float) -> str:
    # Integer values (episode counts) exactly, not as 1.23457e+06.
    x = float(x)
    return str(int(x)) if x.is_integer() and abs(x) < 2**53 else f"{x:.6g}"


def _tex(s: str) -> str:
    for a, b in (
        ("\\", r"\textbackslash{}"),
        ("&", r"\&"),
        ("%", r"\%"),
        ("_", r"\_"),
        ("#", r"\#"),
    ):
        s = s.replace(a, b)
    return s


def models_table(
    entries: Sequence[Entry],
    variations: Sequence[str] | None = None,
    num_demos: int | None = None,
    models: Sequence[str] | None = None,
    title: str = "Success rate",
    row_header: str = "Model",
    with_std: bool = False,
) -> Table:
    """Models x variations. With ``num_demos`` the columns are plain variation names
    (as in Tables I/II); without, one column per (variation, demos) as ``"XT (100)"``."""
    sel = [e for e in entries if num_demos is None or e.num_demos == num_demos]
    if variations is not None:
        sel = [e for e in sel if e.variation in variations]
    if not sel:
        raise GeopegError(
            f"no results for variations {list(variations or [])} at {num_demos} demos; "
            "check --results or the paper table name"
        )
    rows = list(models) if models is not None else model_order(e.model for e in sel)
    var_cols = (
        list(variations) if variations is not None else variation_order(e.variation for e in sel)
    )

    def col(e: Entry) -> str:
        return e.variation if num_demos is not None else format_header(e.variation, e.num_demos)

    if num_demos is not None:
        columns = var_cols
    else:
        pairs = sorted({(e.num_demos or 0, var_cols.index(e.variation), col(e)) for e in sel})
        columns = list(dict.fromkeys(p[2] for p in pairs))
    cells: dict[tuple[str, str], Cell] = {}
    for e in sel:
        cells[(e.model, col(e))] = Cell(e.mean, e.std if with_std else None)
    paper_rows = {e.model: e.paper_row for e in sel if e.paper_row}
    policies = {e.model: e.policy for e in sel}
    # Three decimals either way: success rates over 40 episodes are multiples of 0.025.
    return Table(title, row_header, rows, columns, cells, 3, num_demos=num_demos,
                 paper_rows=paper_rows, policies=policies)  # fmt: skip


def objects_table(
    summaries: Sequence[dict[str, Any]], title: str | None = None, by: str = "by_shape"
) -> Table:
    """Shapes (or symmetry orders, ``by="by_symmetry_order"``) x variations, mean ± std.

    One summary per variation (all of one model); the last row ``all`` is the overall rate.
    """
    if not summaries:
        raise GeopegError("no eval summaries for an objects table; pass eval output folders")
    columns = variation_order(str(s["label"].get("variation")) for s in summaries)
    groups: list[str] = []
    cells: dict[tuple[str, str], Cell] = {}
    for s in summaries:
        var = str(s["label"].get("variation"))
        for g, st in s[by].items():
            name = g if by == "by_shape" else f"order {g}"
            groups.append(name)
            cells[(name, var)] = Cell(st["mean"], st["std"])
        cells[("all", var)] = Cell(s["success"]["mean"], s["success"]["std"])
    if by == "by_shape":
        uniq = sorted(set(groups), key=shape_key)
    else:
        uniq = sorted(set(groups), reverse=True)
    model = summary_row(summaries[0])
    return Table(
        title or f"Success by {'object' if by == 'by_shape' else 'symmetry order'} ({model})",
        "Objects",
        [*uniq, "all"],
        columns,
        cells,
        decimals=2,
        bold_best=False,
    )


def comparison_table(ours: Table, paper: Table, suffix: str = "paper") -> Table:
    """Our columns interleaved with the paper's (``"XT"``, ``"XT paper"``), on our rows: the
    paper's row of each row's encoder, for the rows of the paper's policy (BC-MLP) only."""
    rows = list(ours.rows)
    columns: list[str] = []
    cells: dict[tuple[str, str], Cell] = {}
    theirs = {r: ours.paper_rows.get(r) for r in rows if is_paper_policy(ours.policies.get(r))}
    for c in ours.columns:
        pc = f"{c} {suffix}"
        columns += [c, pc]
        for r in rows:
            if (r, c) in ours.cells:
                cells[(r, c)] = ours.cells[(r, c)]
            if (theirs.get(r), c) in paper.cells:
                cells[(r, pc)] = paper.cells[(theirs[r], c)]
    title = f"{ours.title} vs. the paper"
    return Table(
        title, ours.row_header, rows, columns, cells, ours.decimals, num_demos=ours.num_demos
    )


PAPER_BEST = "paper, best encoder"


def encoder_row(table: Table, row: str, paper_models: Collection[str]) -> str | None:
    """The paper's row for one of ``table``'s rows, whatever its policy: its encoder's
    ``paper_row``; None when ``paper_models`` has no such row."""
    name = table.paper_rows.get(row)
    return name if name in paper_models else None


def paper_best(
    paper_entries: Sequence[Entry], num_demos: int, variations: Collection[str]
) -> dict[str, float]:
    """Each of ``variations``' best paper number at ``num_demos`` demos: the maximum over
    all the paper's rows (the ``"paper, best encoder"`` row and the plots' dashed line)."""
    best: dict[str, float] = {}
    for e in paper_entries:
        if e.num_demos == num_demos and e.variation in variations:
            best[e.variation] = max(e.mean, best.get(e.variation, e.mean))
    return best


def paper_best_table(ours: Table, paper_entries: Sequence[Entry], num_demos: int) -> Table:
    """Our rows (cells unchanged, std included), then rows from the paper at ``num_demos``
    demos and our columns: ``"paper, best encoder"`` (each column's maximum over all the
    paper's rows) and ``"paper, <row>"`` for each paper row our encoders map to
    (``encoder_row``; none for an encoder the paper lacks)."""
    sel = [e for e in paper_entries if e.num_demos == num_demos and e.variation in ours.columns]
    cells = dict(ours.cells)
    rows = list(ours.rows)
    if sel:
        rows.append(PAPER_BEST)
    best = paper_best(paper_entries, num_demos, ours.columns)
    cells.update({(PAPER_BEST, v): Cell(mean) for v, mean in best.items()})
    models = {e.model for e in sel}
    for m in dict.fromkeys(m for r in ours.rows if (m := encoder_row(ours, r, models))):
        rows.append(f"paper, {m}")
        cells.update({(rows[-1], e.variation): Cell(e.mean) for e in sel if e.model == m})
    # Bold off: the table is read row against row (ours vs. the paper's). Bolding across all
    # rows would mostly mark "paper, best encoder", the column maximum by construction; bolding
    # our rows only would mark a cell "best" with a higher paper number right below it.
    title = f"{ours.title}, beside the paper's best"
    return Table(
        title,
        ours.row_header,
        rows,
        list(ours.columns),
        cells,
        ours.decimals,
        bold_best=False,
        num_demos=ours.num_demos,
    )


def _model_variation_rows(counts: Collection[tuple[str, str]]) -> tuple[list, list[str]]:
    """(row label, variation) keys in ``model_order`` then ``variation_order``, and their
    row labels ``"<row label> / <variation>"``."""
    models = model_order(m for m, _ in counts)
    variations = variation_order(v for _, v in counts)
    keys = sorted(counts, key=lambda k: (models.index(k[0]), variations.index(k[1])))
    return keys, [f"{m} / {v}" for m, v in keys]


def failures_table(counts: Mapping[tuple[str, str], Mapping[str, int]], title: str) -> Table:
    """Episodes per failure mode: ``counts[(row label, variation)]`` = ``count_modes(...)``
    -> one row ``"<row label> / <variation>"`` each (models in ``model_order``, then
    variations in ``variation_order``), columns ``MODES`` then ``"episodes"`` (their sum)."""
    keys, rows = _model_variation_rows(counts)
    cells: dict[tuple[str, str], Cell] = {}
    for row, key in zip(rows, keys, strict=True):
        for mode in MODES:
            cells[(row, mode)] = Cell(float(counts[key].get(mode, 0)))
        cells[(row, "episodes")] = Cell(float(sum(counts[key].get(m, 0) for m in MODES)))
    # Counts, not rates: no decimals, and no bold (the most jams is no "best").
    columns = [*MODES, "episodes"]
    return Table(title, "Model / variation", rows, columns, cells, decimals=0, bold_best=False)


def turns_table(
    counts: Mapping[tuple[str, str], Mapping[str, tuple[int, int]]],
    title: str,
    groups: Sequence[str] = TURN_GROUPS,
) -> Table:
    """``counts[(row label, variation)]`` = ``load_turn_counts(...)`` (or ``count_arm_turns``
    with ``groups=ARM_TURN_GROUPS``) -> one row each (as in ``failures_table``), columns
    "success" and "episodes" of each group."""
    keys, rows = _model_variation_rows(counts)
    columns = [f"{what}, {group}" for group in groups for what in ("success", "episodes")]
    cells: dict[tuple[str, str], Cell] = {}
    for row, key in zip(rows, keys, strict=True):
        for group in groups:
            won, total = counts[key][group]
            cells[(row, f"success, {group}")] = Cell(float(won))
            cells[(row, f"episodes, {group}")] = Cell(float(total))
    return Table(title, "Model / variation", rows, columns, cells, decimals=0, bold_best=False)
