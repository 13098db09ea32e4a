"""Representation probes: what an image encoder's features hold of the grasp.

``geopeg probe`` draws labelled resets of a variation (``labels``: the quarter turn the
peg and hole need, the peg arm, each arm's in-hand turn and offsets), encodes them with an
encoder stack built as a policy builds its own (``features``), and scores heads on the
features (``heads``, ``metrics``): on a frozen encoder (pretrained, or a random
initialisation as the floor), on a trained run's encoder, and on an encoder trained end to
end on the labels (the upper bound for these views, this size and this architecture).
``run_probe`` (``runner``) writes ``summary.json`` and the table (``tables``).

Importing this package is cheap (the report reads ``SUMMARY_KIND`` without torch); the
names below load their modules on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

SUMMARY_KIND = "geopeg-probe"  # summary.json's "kind": how a report tells it from an eval's

_LAZY = {
    "ProbeConfig": "geopeg.probe.config",
    "PROBES": "geopeg.probe.config",
    "CLASS_LABELS": "geopeg.probe.labels",
    "FACTOR_LABELS": "geopeg.probe.labels",
    "LabelledSet": "geopeg.probe.labels",
    "load_split": "geopeg.probe.labels",
    "run_probe": "geopeg.probe.runner",
}

__all__ = ["SUMMARY_KIND", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'geopeg.probe' has no attribute {name!r}")
