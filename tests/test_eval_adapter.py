"""`geopeg eval --adapter`: an external policy, fed LeRobot-style observations, is scored by
the normal protocol. The stand-in adapter replays the expert (through the privileged
``bind_env``) from ``observation.state``, so its results must equal those of the same replay
run as a geopeg policy on the raw observations."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from geopeg import geometry as g
from geopeg.cli import main
from geopeg.envs.config import EnvConfig
from geopeg.errors import GeopegError
from geopeg.evaluate import evaluate_policy, read_jsonl
from geopeg.evaluate.adapters import AdapterPolicy, ExampleAdapter, load_adapter_class

ENV = EnvConfig(variation="ZR", physics="kinematic", image_size=16, views=("top",))

STAND_IN = textwrap.dedent('''
    import numpy as np
    from geopeg import geometry as g

    class StandIn:
        """Expert replay over LeRobot keys; fails on order-1 shapes by stopping 5 cm short."""

        def __init__(self, steps="4"):
            self.steps, self.env, self.seen = int(steps), None, []

        def bind_env(self, env):
            self.env = env

        def reset(self):
            self.t, self.start = 0, None

        def act(self, obs):
            img = obs["observation.images.top"]
            assert img.shape == (3, 16, 16) and img.dtype == np.float32
            assert 0.0 <= img.min() and img.max() <= 1.0 and img.max() > 0
            assert obs["observation.state"].shape == (18,)
            assert obs["observation.joints"].shape == (12,)
            assert obs["task"].startswith("insert the ") and "(ZR grasp variation)" in obs["task"]
            assert obs["task"].split()[2] == self.env.unwrapped.episode.shape.name
            u = self.env.unwrapped
            if self.start is None:
                self.start = np.asarray(obs["observation.state"], np.float64)
            goal = u.expert_targets(0.05 if u.episode.shape.symmetry_order == 1 else 0.0)
            self.t += 1
            s = min(1.0, self.t / self.steps)
            arms = []
            for a, b in zip(g.split_arms(self.start), g.split_arms(goal), strict=True):
                t = g.interpolate_transform(g.vec9_to_transform(a), g.vec9_to_transform(b), s)
                arms.append(g.transform_to_vec9(t))
            return np.concatenate(arms).astype(np.float32)[None]  # (1, 18), as from a batch
''')


class RawReplay:
    """The same replay as a geopeg policy (raw obs: ``proprio``)."""

    def __init__(self):
        self.env = None

    def bind_env(self, env):
        self.env = env

    def reset(self):
        self.t, self.start = 0, None

    def act(self, obs):
        u = self.env.unwrapped
        if self.start is None:
            self.start = np.asarray(obs["proprio"], np.float64)
        goal = u.expert_targets(0.05 if u.episode.shape.symmetry_order == 1 else 0.0)
        self.t += 1
        s = min(1.0, self.t / 4)
        arms = []
        for a, b in zip(g.split_arms(self.start), g.split_arms(goal), strict=True):
            t = g.interpolate_transform(g.vec9_to_transform(a), g.vec9_to_transform(b), s)
            arms.append(g.transform_to_vec9(t))
        return np.concatenate(arms).astype(np.float32)


@pytest.fixture()
def setup(tmp_path):
    (tmp_path / "stand_in.py").write_text(STAND_IN)
    env_args = {"env_name": "geopeg/PegInHole-v1", "env_kwargs": ENV.to_dict()}
    (tmp_path / "env_args.json").write_text(json.dumps(env_args))
    return tmp_path


def test_adapter_eval_matches_the_same_policy_run_natively(setup, capsys):
    out = setup / "eval"
    argv = ["eval", "--adapter", f"{setup / 'stand_in.py'}:StandIn", "--adapter-arg", "4",
            "--env-from", str(setup / "env_args.json"), "--episodes", "6", "--seeds", "0",
            "--max-steps", "8", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    got = read_jsonl(out / "episodes.jsonl")
    want = evaluate_policy(RawReplay(), ENV, seeds=(0,), episodes=6, max_steps=8)
    assert [(r.key, r.success, r.steps, r.shape) for r in got] == [
        (r.key, r.success, r.steps, r.shape) for r in want
    ]
    assert {r.success for r in got} == {True, False}  # a mix: order-1 shapes fail
    summary = json.loads((out / "summary.json").read_text())
    assert summary["label"]["model"] == "StandIn"
    saved = json.loads((out / "eval_config.json").read_text())
    assert saved["resume_key"]["adapter"].endswith("stand_in.py:StandIn")
    assert main(argv) == 0  # a re-run resumes: nothing new to run
    assert len(read_jsonl(out / "episodes.jsonl")) == 6


def test_example_adapter_by_module_name(setup):
    out = setup / "example"
    argv = ["eval", "--adapter", "geopeg.evaluate.adapters:ExampleAdapter", "--env-from",
            str(setup / "env_args.json"), "--episodes", "2", "--seeds", "0", "--max-steps",
            "3", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    results = read_jsonl(out / "episodes.jsonl")
    assert len(results) == 2 and not any(r.success for r in results)  # holding still fails
    assert all(r.steps == 3 for r in results)


def test_bad_adapters_are_one_line_errors(setup, capsys):
    base = ["eval", "--env-from", str(setup / "env_args.json"), "--out", str(setup / "x")]
    cases = {
        "nocolon": "expected module:Class",
        f"{setup / 'missing.py'}:A": "does not exist",
        "geopeg.nonexistent_module:A": "cannot be imported",
        "geopeg.evaluate.adapters:Nope": "has no 'Nope'",
    }
    for spec, message in cases.items():
        assert main([*base, "--adapter", spec]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, err
    assert main(["eval", "--adapter", "geopeg.evaluate.adapters:ExampleAdapter"]) == 2
    assert "--env-from" in capsys.readouterr().err
    with pytest.raises(GeopegError, match="has no act"):
        AdapterPolicy(object(), "ZR")


def test_adapter_policy_checks_the_action():
    class Wrong:
        def act(self, obs):
            return np.zeros(7)

    policy = AdapterPolicy(Wrong(), "XT")
    policy.on_reset({"shape": "plus"})
    obs = {"top": np.zeros((8, 8, 3), np.uint8), "proprio": np.zeros(18, np.float32)}
    with pytest.raises(GeopegError, match=r"Wrong.act returned \(7,\); expected finite \(18,\)"):
        policy.act(obs)
    assert load_adapter_class("geopeg.evaluate.adapters:ExampleAdapter") is ExampleAdapter
    held = AdapterPolicy(ExampleAdapter(), "XT")
    held.reset()
    obs["proprio"] = np.arange(18, dtype=np.float32)
    assert np.array_equal(held.act(obs), obs["proprio"])
