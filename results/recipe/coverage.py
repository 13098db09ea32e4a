"""How many of the evaluation episodes' draws the training demos contain (results/recipe/).

Under ZR the reset draws only discrete choices: the shape, the peg arm and each arm's
in-hand quarter turn (156 combinations over the nine shapes). This splits each evaluated
cell's episodes by whether their (shape, peg arm, zr left, zr right) appears in the cell's
dataset, and counts the wins on each side.

The datasets are not committed; the grid's collect stage re-makes them
(``geopeg benchmark --grid recipe-256k-zr1000-s0 --out runs/recipe/recipe-256k-zr1000-s0``).

    python results/recipe/coverage.py runs/recipe/recipe-256k-s0/data/ZR-100/demos.hdf5 \
        results/recipe/recipe-256k-s{0,1,2} results/recipe/recipe-512k-s{0,1,2}
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py


def draw(shape: str, peg_arm: str, grasp: dict) -> tuple:
    return (shape, peg_arm, int(grasp["left"]["zr"]), int(grasp["right"]["zr"]))


def dataset_draws(path: Path) -> tuple[set[tuple], int]:
    """The distinct draws of every demo in the file (training and validation demos)."""
    with h5py.File(path, "r") as f:
        demos = f["data"]
        draws = {draw(d.attrs["shape"], d.attrs["peg_arm"], json.loads(d.attrs["grasp"]))
                 for d in demos.values()}  # fmt: skip
        return draws, len(demos)


def main(dataset: str, *grids: str) -> None:
    draws, n = dataset_draws(Path(dataset))
    print(f"{dataset}: {n} demos, {len(draws)} distinct draws")
    for grid in grids:
        # Only the grid's ZR cells trained on this many demos (recipe-s<N> also has XTZR).
        for log in sorted(Path(grid).glob(f"cells/*__ZR__{n}/eval/episodes.jsonl")):
            eps = [json.loads(line) for line in log.read_text().splitlines() if line]
            split = {True: [0, 0], False: [0, 0]}  # draw in the demos -> [episodes, won]
            for e in eps:
                side = split[draw(e["shape"], e["peg_arm"], e["grasp"]) in draws]
                side[0] += 1
                side[1] += bool(e["success"])
            (n_in, won_in), (n_out, won_out) = split[True], split[False]
            print(
                f"  {grid}: {len(eps)} episodes; draw in the demos {n_in} (won {won_in}), "
                f"not in them {n_out} (won {won_out})"
            )


if __name__ == "__main__":
    main(*sys.argv[1:])
