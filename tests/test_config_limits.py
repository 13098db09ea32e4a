"""Every numeric field of every config is checked where the config is built: a value that
is not finite, not an integer where one belongs, or out of its range is a one-line
GeopegError naming the field as the command line spells it (geopeg.validate)."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import pytest

from geopeg.data.cli import ViewArgs
from geopeg.data.collect import CollectConfig
from geopeg.envs.config import EnvConfig
from geopeg.errors import GeopegError
from geopeg.evaluate.run import EvalConfig
from geopeg.expert.measure import MeasureConfig
from geopeg.expert.scripted import ExpertConfig
from geopeg.objects.bodies import ObjectSpec
from geopeg.objects.catalogue import ExportConfig, ShowConfig
from geopeg.pipeline.grid import BenchmarkConfig
from geopeg.pipeline.grids import GridSpec
from geopeg.pipeline.quickstart import QuickstartConfig
from geopeg.policies import POLICY_CONFIGS, PolicyConfig
from geopeg.policies.bc import BCConfig
from geopeg.probe.config import ProbeConfig
from geopeg.train.config import TrainConfig
from geopeg.validate import (
    COUNT,
    FRACTION,
    SEED,
    Limit,
    check_value,
    limits_of,
    numeric_fields,
    spell,
)

SRC = Path(__file__).resolve().parents[1] / "src" / "geopeg"

# (config class, the arguments it cannot do without, how its fields are spelled in messages)
CONFIGS = [
    (TrainConfig, {}, "--"),
    (PolicyConfig, {}, "--"),
    (BCConfig, {}, "--"),
    *[(cls, {}, "--") for cls in POLICY_CONFIGS.values()],
    (CollectConfig, {}, "--"),
    (ExpertConfig, {}, "--expert."),
    (EnvConfig, {}, ""),
    (EvalConfig, {}, "--"),
    (BenchmarkConfig, {"grid": "tiny", "out": Path("g")}, "--"),
    (
        GridSpec,
        {"name": "t", "encoders": ("resnet18",), "variations": ("XT",), "num_demos": (3,)},
        "--",
    ),
    (QuickstartConfig, {}, "--"),
    (ObjectSpec, {}, "ObjectSpec."),
    (ExportConfig, {"out": Path("o")}, "--"),
    (ShowConfig, {}, "--"),
    (ViewArgs, {"file": Path("d.hdf5")}, "--"),
    (MeasureConfig, {}, "--"),
    (ProbeConfig, {}, "--"),
]
FIELDS = [(cls, name, args, prefix) for cls, args, prefix in CONFIGS for name in limits_of(cls)]


def _ids(case) -> str:
    return f"{case[0].__name__}.{case[1]}"


def _shaped(cls, name: str, args: dict, value):
    """``value`` in the shape the field holds: alone, in a tuple, or in a dict's tuple."""
    default = args.get(name)
    if default is None:
        f = next(f for f in dataclasses.fields(cls) if f.name == name)
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    if isinstance(default, dict):
        return {"ZR": (value,)}
    if isinstance(default, tuple) or "tuple" in str(
        next(f.type for f in dataclasses.fields(cls) if f.name == name)
    ):
        return (value,)
    return value


def _config_classes_in_src() -> set[str]:
    """``module:Class`` of every dataclass in src/geopeg named *Config, *Args or *Spec that
    declares a numeric field: what CONFIGS must list."""
    found = set()
    for path in SRC.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.ClassDef) or not node.name.endswith(
                ("Config", "Args", "Spec")
            ):
                continue
            if not any("dataclass" in ast.unparse(d) for d in node.decorator_list):
                continue
            annotations = [
                ast.unparse(s.annotation) for s in node.body if isinstance(s, ast.AnnAssign)
            ]
            words = {
                w
                for a in annotations
                for w in a.replace("[", " ")
                .replace("]", " ")
                .replace(",", " ")
                .replace("|", " ")
                .split()
            }
            if {"int", "float"} & words:
                module = ".".join(path.relative_to(SRC.parent).with_suffix("").parts)
                found.add(f"{module}:{node.name}")
    return found


def test_every_config_with_numbers_is_listed_here():
    listed = {f"{cls.__module__}:{cls.__name__}" for cls, _, _ in CONFIGS}
    missing = _config_classes_in_src() - listed
    assert not missing, f"add these configs (with their LIMITS) to CONFIGS: {sorted(missing)}"


@pytest.mark.parametrize("cls", [c for c, _, _ in CONFIGS], ids=lambda c: c.__name__)
def test_every_numeric_field_has_a_rule(cls):
    names = {f.name for f in dataclasses.fields(cls)}
    limits = limits_of(cls)
    assert set(numeric_fields(cls)) <= set(limits), sorted(set(numeric_fields(cls)) - set(limits))
    assert set(limits) <= names, sorted(set(limits) - names)  # no rule for a field that is gone


@pytest.mark.parametrize("cls, name, args, prefix", FIELDS, ids=map(_ids, FIELDS))
def test_nan_is_refused_naming_the_field(cls, name, args, prefix):
    cls(**args)  # the defaults themselves pass
    with pytest.raises(GeopegError) as err:
        cls(**{**args, name: _shaped(cls, name, args, math.nan)})
    msg = str(err.value)
    assert msg.startswith(spell(name, prefix)) and "\n" not in msg, msg
    assert "not a finite number" in msg or "not an integer" in msg, msg
    assert "give " in msg  # ... and what would be valid


def _past_bounds(limit: Limit) -> list[float]:
    """Values just outside each bound of ``limit``."""
    step = 1 if limit.integer else 1e-6
    out = []
    if limit.ge is not None:
        out.append(limit.ge - step)
    if limit.gt is not None:
        out.append(limit.gt)
    if limit.le is not None:
        out.append(limit.le + step)
    if limit.lt is not None:
        out.append(limit.lt)
    if limit.integer:
        out.append(1.5)
    return out


BOUNDS = [(*case, v) for case in FIELDS for v in _past_bounds(limits_of(case[0])[case[1]])]


@pytest.mark.parametrize(
    "cls, name, args, prefix, value", BOUNDS, ids=[f"{_ids(c)}={c[4]}" for c in BOUNDS]
)
def test_every_bound_is_enforced(cls, name, args, prefix, value):
    with pytest.raises(GeopegError, match="out of range|not an integer") as err:
        cls(**{**args, name: _shaped(cls, name, args, value)})
    assert spell(name, prefix) in str(err.value)


def test_messages_say_what_is_valid():
    cases = [
        (
            math.nan,
            Limit(gt=0),
            "--lr",
            "--lr nan is not a finite number; give a finite number > 0",
        ),
        (-1, COUNT, "--steps", "--steps -1 is out of range; give an integer >= 1"),
        (
            (0.9, 1.5),
            FRACTION,
            "--betas",
            "--betas (0.9, 1.5): 1.5 is out of range; give a finite number in [0, 1)",
        ),
        (
            2**40,
            SEED,
            "--seed",
            "--seed 1099511627776 is out of range; give an integer in [0, 4294967295]",
        ),
        (
            -0.01,
            Limit(ge=0, unit="m"),
            "clearance",
            "clearance=-0.01 is out of range; give a finite number >= 0 (m)",
        ),
        ("x", COUNT, "--fps", "--fps 'x' is a str, not a number; give an integer >= 1"),
        (True, COUNT, "--fps", "--fps True is a bool, not a number; give an integer >= 1"),
    ]
    for value, limit, flag, message in cases:
        with pytest.raises(GeopegError) as err:
            check_value(value, limit, flag)
        assert str(err.value) == message
    check_value(None, COUNT.or_none(), "--steps")
    check_value("failures", Limit(integer=True, ge=0, also=("failures",)), "--videos")


def test_rules_between_fields_stay_with_the_config():
    from geopeg.policies import make_policy_config, validate_config

    with pytest.raises(GeopegError, match="--kernel-size 4 must be odd"):
        validate_config(make_policy_config("diffusion", kernel_size=4))
    with pytest.raises(GeopegError, match="--vit-size 200 is not a multiple of 16"):
        make_policy_config("bc-mlp", vit_size=200)
