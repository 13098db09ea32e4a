"""Adding an encoder and adding a shape, each a throwaway registered in a fixture (nothing
else edited): the encoder trains under a policy, saves and loads, and the report names it
and finds its paper row by its registry entry; the shape is measured, meshed and played by
the env. (A throwaway policy: tests/test_registry.py.)"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from shapely.geometry import Polygon
from torch import nn

from geopeg.envs.peg_in_hole import PegInHoleEnv
from geopeg.objects import bodies, shapes
from geopeg.policies import compute_stats, load_policy, make_policy
from geopeg.policies.encoders import ENCODERS, Encoder, EncoderEntry
from geopeg.report.entries import load_paper, summary_entry
from geopeg.report.tables import comparison_table, models_table
from test_policy_contract import _obs, _poses, random_batch


def _toy_cnn(frozen, weights, image_size, load_weights, **_) -> Encoder:
    net = nn.Sequential(nn.Conv2d(3, 4, 5, stride=4), nn.ReLU(), nn.AdaptiveAvgPool2d(1),
                        nn.Flatten())  # fmt: skip
    return Encoder("toy-cnn", net, 4, frozen=frozen)


@pytest.fixture
def toy_encoder(monkeypatch):
    # Compared with the paper's from-scratch ResNet-18 row, under its own display name.
    entry = EncoderEntry(_toy_cnn, False, "Toy CNN", "Non-pretrained ResNet-18")
    monkeypatch.setitem(ENCODERS, "toy-cnn", entry)
    return entry


def test_a_registered_encoder_trains_saves_loads_and_is_named_by_the_report(toy_encoder, tmp_path):
    torch.manual_seed(0)
    p = make_policy(policy="bc-mlp", encoder="toy-cnn", views=("top", "left_wrist"),
                    image_size=64, shift_pad=2, hidden=(8,))  # fmt: skip
    rng = np.random.default_rng(0)
    p.set_normalization(compute_stats(_poses(rng, 32), _poses(rng, 32), p.cfg.action))
    p.train()
    before = [q.detach().clone() for q in p.encoders.parameters()]
    opt = torch.optim.Adam(p.parameters(), lr=1e-2)
    p.loss(random_batch(p))["loss"].backward()
    opt.step()
    assert any(not torch.equal(a, b) for a, b in zip(before, p.encoders.parameters(), strict=True))
    p.save_pretrained(tmp_path / "pol")
    q = load_policy(tmp_path / "pol")
    p.eval(), p.reset(), q.reset()
    np.testing.assert_array_equal(p.act(_obs(1)), q.act(_obs(1)))

    summary = {"label": {"model": "toy-cnn", "encoder": "toy-cnn", "policy": "bc-mlp",
                         "variation": "XT", "num_demos": 100},
               "success": {"mean": 0.5, "std": 0.1}}  # fmt: skip
    entry = summary_entry(summary)
    assert (entry.model, entry.paper_row) == ("Toy CNN", "Non-pretrained ResNet-18")
    ours = models_table([entry], ["XT"], 100)
    paper = [e for e in load_paper("wrist_view") if e.num_demos == 100]
    both = comparison_table(ours, models_table(paper, ["XT"], 100))
    expected = next(e.mean for e in paper if e.model == "Non-pretrained ResNet-18")
    assert both.cells[("Toy CNN", "XT paper")].mean == expected


def _wedge() -> Polygon:
    """A right triangle (no quarter-turn symmetry), 44 mm legs, centred by its bbox."""
    return shapes._clean(Polygon([(0, 0), (0.044, 0), (0, 0.044)]))


@pytest.fixture
def toy_shape(monkeypatch):
    monkeypatch.setitem(shapes.SHAPES, "wedge", _wedge)
    return "wedge"


def test_a_registered_shape_is_measured_meshed_and_played(toy_shape):
    shape = shapes.make_shape(toy_shape)
    assert (shape.symmetry_order, shape.zr_turns) == (1, (0, 1, 2, 3))
    assert toy_shape in [s.name for s in shapes.all_shapes()]
    from geopeg.objects import ObjectSpec

    spec = ObjectSpec()
    assert bodies.peg_mesh(shape, spec).is_watertight
    assert bodies.hole_mesh(shape, spec).is_watertight
    env = PegInHoleEnv(physics="kinematic", objects=(toy_shape,), variation="none",
                       image_size=32, views=("top",))  # fmt: skip
    _, info = env.reset(seed=0)
    assert env.unwrapped.episode.shape.name == toy_shape and info["symmetry_order"] == 1
    env.close()
