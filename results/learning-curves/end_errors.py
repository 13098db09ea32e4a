"""How the episodes of each learning-curve point end, from its episode log: how many end
more than 10 cm off (the peg far from the hole), how many fail 45 degrees or more off (whole
wrong turns) within 10 cm, and how many fail nearer (near misses, with their median end
errors). Args: published grid folders (results/learning-curves/curves-*)."""

import json
import math
import statistics
import sys
from pathlib import Path

FAR_M, TURN_DEG = 0.10, 45.0

for grid in map(Path, sys.argv[1:]):
    for cell in sorted(p for p in (grid / "curves").iterdir() if p.is_dir()):
        snaps = sorted(cell.glob("step_*"), key=lambda p: int(p.name[5:]))
        for folder in [*snaps, grid / "cells" / cell.name / "eval"]:
            eps = [json.loads(line) for line in open(folder / "episodes.jsonl")]
            fails = [e for e in eps if not e["success"]]
            far = [e for e in eps if e["trans_err"] > FAR_M]
            near = [e for e in fails if e["trans_err"] <= FAR_M]
            turns = [e for e in near if math.degrees(e["rot_err"]) >= TURN_DEG]
            misses = [e for e in near if math.degrees(e["rot_err"]) < TURN_DEG]
            med = (
                f" (median {statistics.median(math.degrees(e['rot_err']) for e in misses):.1f} deg,"
                f" {statistics.median(100 * e['trans_err'] for e in misses):.1f} cm)"
                if misses
                else ""
            )
            print(f"{cell.name} {folder.name}: {len(eps)} episodes, {len(far)} end > 10 cm off, "
                  f"{len(turns)} fail >= 45 deg, {len(misses)} near misses{med}")  # fmt: skip
