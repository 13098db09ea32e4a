"""train's checks before the first step: each numeric range lives once, in TrainConfig.LIMITS
(a config changed after it was built is refused with the same line as a bad flag), and
validate() keeps only the rules between fields and the named choices."""

import dataclasses

import pytest

from geopeg.errors import GeopegError
from geopeg.train.config import TrainConfig
from geopeg.train.loop import validate


def _cfg(tmp_path, **changes) -> TrainConfig:
    cfg = TrainConfig(data=tmp_path / "missing.hdf5", out=tmp_path / "run", steps=10)
    for name, value in changes.items():  # after construction: __post_init__ never sees it
        setattr(cfg, name, value)
    return cfg


@pytest.mark.parametrize(
    ("changes", "line"),
    [
        ({"lr": float("nan")}, "--lr nan is not a finite number; give a finite number > 0"),
        ({"steps": 0}, "--steps 0 is out of range; give an integer >= 1"),
        ({"warmup_steps": -1}, "--warmup-steps -1 is out of range; give an integer >= 0"),
        ({"snapshot_steps": (0,)}, "--snapshot-steps (0,): 0 is out of range"),
    ],
)
def test_a_changed_config_is_refused_with_the_flags_line(tmp_path, changes, line):
    with pytest.raises(GeopegError) as built:  # the same value given where it is built
        dataclasses.replace(_cfg(tmp_path), **changes)
    with pytest.raises(GeopegError) as checked:
        validate(_cfg(tmp_path, **changes))
    assert str(checked.value) == str(built.value) and str(checked.value).startswith(line)


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"warmup_steps": 10}, "warmup_steps=10 must be in [0, steps=10)"),
        ({"snapshot_steps": (5, 11)}, "--snapshot-steps [11] outside 1..--steps 10"),
        ({"optimizer": "sgd"}, "unknown optimizer 'sgd'; valid: adam, adamw"),
        ({"lr_schedule": "linear"}, "unknown lr_schedule 'linear'"),
        ({"amp": "fp8"}, "unknown amp 'fp8'; valid: auto, bf16, none"),
        ({"device": "tpu"}, "unknown device 'tpu'"),
    ],
)
def test_rules_between_fields_and_choices_are_one_line(tmp_path, changes, words):
    with pytest.raises(GeopegError) as err:
        validate(_cfg(tmp_path, **changes))
    assert str(err.value).startswith(words) and "\n" not in str(err.value)
