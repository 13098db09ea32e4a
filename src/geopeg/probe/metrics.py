"""Scores of a probe's predictions on the held-out resets, and the chance levels beside them.

Classes: accuracy (the turn also on the turn-needed resets, ``turn != 0``, and per symmetry
order). Factors: R² (1 - squared error / the held-out variance) and the mean absolute error.

Chance levels, computed from the labels alone:

- ``majority``: always the training resets' most common class (for a factor, their mean);
- ``shape``: for the turn classes, the accuracy of knowing the shape but guessing its turn,
  ``1 / (4 / order)`` averaged over the resets (the distinct turns of a shape are equally
  likely, so no rule that sees only the shape does better). An encoder at this level sees
  the shape and not the turn.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from geopeg.probe.labels import CLASS_LABELS, FACTOR_LABELS, TURN_CLASSES, LabelledSet

ORDERS = (1, 2, 4)


def _acc(pred: np.ndarray, true: np.ndarray, mask: np.ndarray | None = None) -> float | None:
    if mask is not None:
        pred, true = pred[mask], true[mask]
    return float(np.mean(pred == true)) if len(true) else None


def class_scores(pred: np.ndarray, true: np.ndarray, orders: np.ndarray) -> dict[str, Any]:
    """Accuracy overall, on the resets whose class is not 0, and by symmetry order."""
    return {
        "accuracy": _acc(pred, true),
        "accuracy_nonzero": _acc(pred, true, true != 0),
        "accuracy_by_order": {
            str(o): _acc(pred, true, orders == o) for o in ORDERS if np.any(orders == o)
        },  # fmt: skip
    }


def factor_scores(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """R² against the held-out variance, and the mean absolute error (the factor's unit)."""
    sst = float(np.sum((true - true.mean()) ** 2))
    sse = float(np.sum((pred - true) ** 2))
    return {"r2": 1.0 - sse / sst if sst > 0 else None, "mae": float(np.mean(np.abs(pred - true)))}


def composed_turn(zr_left: np.ndarray, zr_right: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """The turn class from each arm's own turn, as ``task.relative_turn`` makes it."""
    return (zr_left + zr_right) % (4 // orders)


def score(pred: dict[str, np.ndarray], test: LabelledSet) -> dict[str, dict[str, Any]]:
    """Scores of every predicted label on the held-out resets, plus ``turn_from_arms``: the
    turn class composed from the two predicted in-hand turns (what the paper rule's arms,
    each undoing its own turn, act on)."""
    orders = test.labels["order"]
    out: dict[str, dict[str, Any]] = {}
    for k, p in pred.items():
        true = test.labels[k]
        out[k] = class_scores(p, true, orders) if k in CLASS_LABELS else factor_scores(p, true)
    if "zr_left" in pred and "zr_right" in pred:
        turn = composed_turn(pred["zr_left"], pred["zr_right"], orders)
        out["turn_from_arms"] = class_scores(turn, test.labels["turn"], orders)
    return out


def chance(train: LabelledSet, test: LabelledSet) -> dict[str, dict[str, Any]]:
    """``{"majority": scores, "shape": scores}`` of the two label-only predictors."""
    majority: dict[str, dict[str, Any]] = {}
    shape: dict[str, dict[str, Any]] = {}
    orders = test.labels["order"]
    n = len(test)
    for k in CLASS_LABELS:
        values, counts = np.unique(train.labels[k], return_counts=True)
        majority[k] = class_scores(np.full(n, values[counts.argmax()]), test.labels[k], orders)
        if k in TURN_CLASSES:
            guess = orders / 4.0  # 1 / (4 / order): one of the shape's distinct turns
            nonzero = test.labels[k] != 0
            shape[k] = {
                "accuracy": float(guess.mean()),
                "accuracy_nonzero": float(guess[nonzero].mean()) if nonzero.any() else None,
                "accuracy_by_order": {str(o): o / 4.0 for o in ORDERS if np.any(orders == o)},
            }
    for k in FACTOR_LABELS:
        majority[k] = factor_scores(np.full(n, train.labels[k].mean()), test.labels[k])
    # Composing two constant guesses: the majority turns of each arm, added.
    values = [np.bincount(train.labels[f"zr_{arm}"]).argmax() for arm in ("left", "right")]
    turn = composed_turn(np.full(n, values[0]), np.full(n, values[1]), orders)
    majority["turn_from_arms"] = class_scores(turn, test.labels["turn"], orders)
    shape["turn_from_arms"] = shape["turn"]
    return {"majority": majority, "shape": shape}


def _configs(data: LabelledSet) -> list[tuple]:
    """Each reset's grasp configuration: shape, peg arm, both turns and every offset."""
    keys = ("peg_arm", "zr_left", "zr_right", *FACTOR_LABELS)
    cols = [data.shapes, *(np.round(data.labels[k], 9) for k in keys)]
    return list(zip(*(c.tolist() for c in cols), strict=True))


def counts(train: LabelledSet, test: LabelledSet) -> dict[str, Any]:
    """How many held-out resets each number rests on, and how many of them repeat a training
    reset's exact configuration (all of them, nearly, where no offset varies: ZR has 156
    distinct scenes, so there a probe is scored on scenes it was fitted on). A held-out score
    rests on ``distinct_test_configs`` scenes as much as on ``test`` resets."""
    orders = test.labels["order"]
    seen, held = set(_configs(train)), _configs(test)
    return {
        "test": len(test),
        "turn_needed": int(np.sum(test.labels["turn"] != 0)),
        "by_order": {str(o): int(np.sum(orders == o)) for o in ORDERS if np.any(orders == o)},
        "distinct_train_configs": len(seen),
        "distinct_test_configs": len(set(held)),
        "test_configs_seen_in_training": int(sum(c in seen for c in held)),
    }
