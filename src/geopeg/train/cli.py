"""``geopeg train``: parse a TrainConfig (preset first, then the policy, then flags) and run it.

    geopeg train --data data/zr_100.hdf5 --policy bc-mlp --encoder resnet18 \
        --steps 50000 --out runs/NAME [--preset NAME]   # --help lists the presets

``--preset`` picks the defaults that the other flags then override, so it is read first;
``--policy`` is read next because it decides which policy config (and so which flags) the
rest of the command line is parsed against. A preset of another policy lends its shared
fields (encoder, views, image size) and training settings; the policy's own fields start
at their defaults. ``--resume`` without ``--preset`` reads the flags against the run's saved
config instead, so the command asks for the run's own settings but those typed, and
``train`` refuses the ones that would change what the run computes, as it does for a
``TrainConfig`` built in Python.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Annotated

import tyro

from geopeg.errors import GeopegError
from geopeg.policies import POLICIES, with_policy
from geopeg.train.config import TrainConfig, config_from_dict, preset, presets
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


def _saved_run(argv: list[str]) -> TrainConfig | None:
    """With ``--resume``, the saved config of the ``--out`` run (None where there is none:
    the resume then says there is nothing to resume)."""
    if "--resume" not in argv:
        return None
    out, _ = _take(argv, "--out")
    path = Path(out) / "config.json" if out else None
    if path is None or not path.is_file():
        return None
    try:
        return config_from_dict(json.loads(path.read_text())["config"])
    except (ValueError, KeyError, TypeError) as err:
        raise GeopegError(f"{path} is unreadable ({err}); choose another --out") from None


def parse(argv: list[str]) -> TrainConfig:
    """TrainConfig from command-line arguments (``--preset``, then ``--policy``, applied first;
    with ``--resume`` and no ``--preset``, the run's saved config gives the defaults)."""
    name, rest = _take(argv, "--preset")
    policy, rest = _take(rest, "--policy")
    saved = None if name else _saved_run(argv)
    name = name or (saved.preset if saved else "paper")
    base = saved or preset(name)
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


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    cfg = parse(argv)
    run = train(cfg)
    print(f"geopeg train: done; run folder {run} (checkpoints/best, checkpoints/last)")
    return 0
