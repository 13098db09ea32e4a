"""The policy registry is the one place a policy is named: the train presets, the grids'
per-policy presets, the report's labels and the CLI help derive from it. A throwaway policy
registered in a fixture (nothing else edited) trains, saves, loads and shows up in each; the
presets of the shipped policies resolve to the values recorded before they moved into the
policy folders (tests/fixtures/train_presets.json)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch
from torch import nn

from dataset_factory import make_dataset
from geopeg.errors import GeopegError
from geopeg.pipeline.grids import GRIDS
from geopeg.policies import (
    POLICIES,
    POLICY_CONFIGS,
    POLICY_ENTRIES,
    PolicyEntry,
    TrainPreset,
    load_policy,
    policy_display,
    policy_presets,
    register_policy,
    unregister_policy,
)
from geopeg.policies.bc import BCConfig, BCPolicy
from geopeg.provenance import config_to_dict
from geopeg.report.entries import display_row, summary_row
from geopeg.train import preset, presets, train
from geopeg.train.cli import parse

RECORDED = json.loads((Path(__file__).parent / "fixtures" / "train_presets.json").read_text())


def test_every_preset_resolves_to_its_recorded_values():
    assert list(presets()) == [
        "paper", "cpu", "cpu-recipe", "diffusion", "diffusion-cpu", "act", "act-cpu"
    ]  # fmt: skip
    for name, recorded in RECORDED["presets"].items():
        cfg = preset(name)
        assert {"model_class": type(cfg.model).__name__, **config_to_dict(cfg)} == recorded, name


def test_cpu_recipe_preset_is_what_the_recipe_grids_trained(tmp_path):
    """The named preset and the published recipe cells (results/recipe/) are one config:
    ``geopeg train --preset cpu-recipe`` trains what recipe-256k-s0 trained."""
    from geopeg.pipeline.cells import train_config
    from geopeg.pipeline.grids import make_grid

    cell = train_config(make_grid("recipe-256k-s0"), "bc-mlp", "resnet18-slim", "d.hdf5",
                        tmp_path, None)  # fmt: skip
    mine = preset("cpu-recipe")
    drop = {"preset", "data", "out", "progress"}
    assert {k: v for k, v in config_to_dict(mine).items() if k not in drop} == {
        k: v for k, v in config_to_dict(cell).items() if k not in drop
    }
    recipe = (mine.steps * mine.batch_size, mine.model.shift_pad, mine.model.turn_mixture)
    assert recipe == (256_000, 0, True)


def test_policy_switch_keeps_the_fields_the_two_configs_share():
    """``--preset cpu-recipe --policy bc-rnn`` keeps the recipe's BC fields (the turn head and
    mixture live in BCConfig, which BC-RNN shares); a switch to a policy outside BC keeps
    PolicyConfig's fields and takes that policy's own defaults."""
    rnn = parse(["--preset", "cpu-recipe", "--policy", "bc-rnn"]).model
    recipe = preset("cpu-recipe").model
    assert type(rnn).__name__ == "BCRNNConfig"
    assert (rnn.turn_aux_weight, rnn.turn_mixture, rnn.shift_pad) == (0.1, True, 0)
    assert rnn.seq_len == type(rnn)().seq_len != 1
    diffusion = parse(["--preset", "cpu-recipe", "--policy", "diffusion"]).model
    assert not hasattr(diffusion, "turn_mixture")
    assert (diffusion.shift_pad, diffusion.image_size) == (0, recipe.image_size)


def test_every_grid_keeps_its_recorded_policy_presets():
    assert {g: s.policy_presets for g, s in GRIDS.items()} == RECORDED["grid_policy_presets"]


@dataclass
class ToyConfig(BCConfig):
    """A linear BC head: the smallest policy the contract allows."""

    policy: str = "toy"


class ToyPolicy(BCPolicy):
    cfg: ToyConfig

    def _build_head(self, in_dim: int, out_dim: int) -> None:
        self.head = nn.Linear(in_dim, out_dim)

    def _head(self, feats: torch.Tensor) -> torch.Tensor:
        return self.head(feats)


SMALL = {"encoder": "resnet18-slim", "encoder_width": 4, "image_size": 32, "shift_pad": 0}
TOY = PolicyEntry(
    "toy",
    "Toy Policy",
    ToyConfig,
    ToyPolicy,
    (
        TrainPreset("toy", "paper", SMALL, {"steps": 3, "batch_size": 4, "lr": 1e-4}),
        TrainPreset("toy-cpu", "cpu", SMALL, {"steps": 1, "batch_size": 4, "eval_every": 1}),
    ),
)


@pytest.fixture
def toy():
    register_policy(TOY)
    try:
        yield TOY
    finally:
        unregister_policy("toy")
        assert "toy" not in POLICIES and "toy" not in POLICY_CONFIGS and "toy-cpu" not in presets()


def test_a_registered_policy_trains_saves_and_loads(toy, tmp_path):
    cfg = preset("toy-cpu")
    assert (type(cfg.model), cfg.steps, cfg.model.encoder_width) == (ToyConfig, 1, 4)
    cfg.data = make_dataset(tmp_path / "d.hdf5", num_demos=3, length=(12, 14), size=32)
    cfg.out, cfg.threads, cfg.progress = tmp_path / "run", 1, False
    run = train(cfg)
    steps = [json.loads(line)["step"] for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert max(steps) == 1
    policy = load_policy(run / "checkpoints" / "last")
    assert type(policy) is ToyPolicy and policy.cfg.policy == "toy"


def test_a_registered_policy_appears_in_presets_grids_labels_and_help(toy, capsys):
    assert list(presets())[-2:] == ["toy", "toy-cpu"]
    assert policy_presets("cpu")["toy"] == "toy-cpu" and policy_presets("paper")["toy"] == "toy"
    assert policy_display("toy") == "Toy Policy"
    assert display_row("CLIP ResNet-50", "toy") == "CLIP ResNet-50, Toy Policy"
    summary = {"label": {"model": "resnet18-slim", "policy": "toy"}}
    assert summary_row(summary) == "Non-pretrained ResNet-18 (slim), Toy Policy"
    with pytest.raises(SystemExit):
        parse(["--preset", "toy-cpu", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "toy-cpu" in text and "act, toy" in text


def test_registering_refuses_clashes():
    bad_name = PolicyEntry("toy2", "Toy", ToyConfig, ToyPolicy)  # its config says "toy"
    with pytest.raises(GeopegError, match="defaults to 'toy', not 'toy2'"):
        register_policy(bad_name)
    taken = PolicyEntry(
        "toy", "Toy", ToyConfig, ToyPolicy, (TrainPreset("act-cpu", "cpu", {}, {}),)
    )
    with pytest.raises(GeopegError, match="preset names \\['act-cpu'\\] are taken"):
        register_policy(taken)
    with pytest.raises(GeopegError, match="unknown sizing 'gpu'"):
        TrainPreset("toy-gpu", "gpu", {}, {})
    assert "toy" not in POLICY_ENTRIES


def test_a_preset_with_an_unknown_train_field_fails_in_one_line(toy, monkeypatch):
    bad = PolicyEntry(
        "toy", "Toy", ToyConfig, ToyPolicy, (TrainPreset("toy-x", "cpu", {}, {"stpes": 1}),)
    )
    monkeypatch.setitem(POLICY_ENTRIES, "toy", bad)
    with pytest.raises(GeopegError, match="sets unknown TrainConfig field\\(s\\) \\['stpes'\\]"):
        preset("toy-x")
