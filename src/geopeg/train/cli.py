"""``geopeg train``: parse a TrainConfig (preset first, then the policy, then flags) and run it.

    geopeg train --data data/zr_100.hdf5 --policy bc-mlp --encoder resnet18 \
        --steps 50000 --out runs/NAME [--preset NAME]   # --help lists the presets

``--preset`` picks the defaults that the other flags then override, so it is read first;
``--policy`` is read next because it decides which policy config (and so which flags) the
rest of the command line is parsed against. A preset of another policy lends its shared
fields (encoder, views, image size) and training settings; the policy's own fields start
at their defaults.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Annotated

import tyro

from geopeg.policies import POLICIES, with_policy
from geopeg.train.config import TrainConfig, preset, presets
from geopeg.train.loop import train


def _take(argv: list[str], flag: str) -> tuple[str | None, list[str]]:
    """The value of ``flag`` (``--flag V`` or ``--flag=V``; the last wins) and argv without it."""
    value, rest, i = None, [], 0
    while i < len(argv):
        arg = argv[i]
        if arg == flag and i + 1 < len(argv):
            value, i = argv[i + 1], i + 2
            continue
        if arg.startswith(flag + "="):
            value = arg.split("=", 1)[1]
        else:
            rest.append(arg)
        i += 1
    return value, rest


def _typed(model_cls: type) -> type:
    """TrainConfig with ``model`` typed as ``model_cls``, so tyro offers that policy's flags."""
    return dataclasses.make_dataclass(
        "TrainConfig",
        [("model", Annotated[model_cls, tyro.conf.OmitArgPrefixes],
          dataclasses.field(default_factory=model_cls))],
        bases=(TrainConfig,),
    )  # fmt: skip


def parse(argv: list[str]) -> TrainConfig:
    """TrainConfig from command-line arguments (``--preset``, then ``--policy``, applied first)."""
    name, rest = _take(argv, "--preset")
    name = name or "paper"
    policy, rest = _take(rest, "--policy")
    base = preset(name)
    base.model = with_policy(base.model, policy or base.model.policy)
    typed = _typed(type(base.model))
    fields = [f.name for f in dataclasses.fields(TrainConfig)]
    default = typed(**{f: getattr(base, f) for f in fields})
    desc = (
        f"Train a policy. Presets: {', '.join(presets())}; policies: {', '.join(POLICIES)} "
        f"(this help shows preset '{name}', policy '{base.model.policy}')."
    )
    cfg = tyro.cli(typed, args=rest, default=default, description=desc)
    out = TrainConfig(**{f: getattr(cfg, f) for f in fields})
    out.preset = name
    return out


def given_settings(argv: list[str], cfg: TrainConfig) -> set[str]:
    """The settings a command line typed, as dotted config names (``steps``,
    ``model.encoder``, ``progress`` for ``--no-progress``): what ``--resume`` checks."""
    top = {f.name for f in dataclasses.fields(TrainConfig)} - {"model"}
    model = {f.name for f in dataclasses.fields(type(cfg.model))}
    given = set()
    for arg in argv:
        if not arg.startswith("--"):
            continue
        name = arg[2:].split("=", 1)[0].replace("-", "_")
        for key in (name, name.removeprefix("no_")):
            if key in top:
                given.add(key)
                break
            if key in model:
                given.add(f"model.{key}")
                break
    return given


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    cfg = parse(argv)
    run = train(cfg, given=given_settings(argv, cfg))
    print(f"geopeg train: done; run folder {run} (checkpoints/best, checkpoints/last)")
    return 0
