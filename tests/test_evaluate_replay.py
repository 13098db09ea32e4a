"""Failure videos by replay. A rollout is a function of its reset seed and the policy, so an
episode run again (in a fresh worker, after other episodes or none) reproduces the final
state and outcome its log holds; ``geopeg eval`` replays the failures for their videos by
default and checks each replay against the log."""

import json

import numpy as np
import pytest
import torch

from geopeg.envs.config import EnvConfig
from geopeg.evaluate import EvalConfig, evaluate_policy, read_jsonl, run_eval
from geopeg.evaluate.replay import SAME, compare, pick_replays
from geopeg.evaluate.results import EpisodeResult
from geopeg.evaluate.rollout import RolloutPool
from test_evaluate import ExpertReplay, _fake_run

CONTACT = EnvConfig(variation="XT", physics="contact", image_size=16, views=("top",))


def _replay(policy, env_cfg, keys, max_steps, video_dir) -> dict[tuple[int, int], EpisodeResult]:
    """The episodes ``keys`` run again with video on, in a fresh runner, in the given order."""
    with RolloutPool(policy, env_cfg, max_steps, 1, None, str(video_dir), "mp4") as pool:
        return {r.key: r for r in pool.run([(s, i, True) for s, i in keys])}


def test_contact_episodes_replay_alone_in_a_fresh_worker(tmp_path):
    # The stand-in really inserts (contact, grasp constraints, the jaws' finite force).
    logged = evaluate_policy(ExpertReplay(), CONTACT, seeds=(0,), episodes=3, max_steps=10)
    again = _replay(ExpertReplay(), CONTACT, [(0, 2), (0, 0)], 10, tmp_path)
    for r in (logged[2], logged[0]):
        assert compare(r, again[r.key]) == SAME
        assert again[r.key].final_proprio == r.final_proprio and len(r.final_proprio) == 18
        assert (tmp_path / again[r.key].video.split("/")[-1]).stat().st_size > 1000
    assert any(r.insertion_depth for r in logged)  # the blocks touched: contact was at play
    assert compare(logged[0], logged[1]).startswith("differs: episode_seed")


def _saved(tmp_path, name: str, **kw):
    """A small untrained policy (weights seeded) with normalisation from the env's start
    poses, saved and loaded back as ``geopeg eval`` does: a factory, one load per runner."""
    from geopeg.envs.peg_in_hole import PegInHoleEnv
    from geopeg.policies import compute_stats, load_policy, make_policy

    torch.manual_seed(0)
    p = make_policy(policy=name, encoder="resnet18-slim", encoder_width=4, image_size=64,
                    views=("top",), load_weights=False, **kw)  # fmt: skip
    env = PegInHoleEnv(config=ENV64)
    prop = np.stack([env.reset(seed=s)[0]["proprio"] for s in range(6)])
    env.close()
    rng = np.random.default_rng(0)
    p.set_normalization(compute_stats(prop, prop + 0.02 * rng.normal(size=prop.shape), "absolute"))
    path = p.save_pretrained(tmp_path / name)
    return lambda: load_policy(str(path)).eval()


ENV64 = EnvConfig(variation="XT", physics="contact", image_size=64, views=("top",))
DIFFUSION = {"down_dims": (16, 32), "step_embed_dim": 16, "horizon": 8, "n_action_steps": 3,
             "num_inference_steps": 3}  # fmt: skip


@pytest.mark.parametrize("name", ["bc-mlp", "diffusion"])
def test_a_loaded_policy_replays_bitwise(tmp_path, name, monkeypatch):
    kw = DIFFUSION if name == "diffusion" else {"hidden": (16,)}
    factory = _saved(tmp_path, name, **kw)
    logged = evaluate_policy(factory, ENV64, seeds=(0,), episodes=2, max_steps=4)
    again = _replay(factory, ENV64, [(0, 1)], 4, tmp_path / "v")
    assert compare(logged[1], again[(0, 1)]) == SAME
    if name == "diffusion":
        # Its sampling noise is what a replay must reproduce: with a generator that is not
        # restarted at each reset, episode 1 alone draws other noise than after episode 0.
        from geopeg.policies.diffusion.model import DiffusionPolicy

        monkeypatch.setattr(DiffusionPolicy, "_reset", lambda self: self._queue.clear())
        logged = evaluate_policy(factory, ENV64, seeds=(0,), episodes=2, max_steps=4)
        again = _replay(factory, ENV64, [(0, 1)], 4, tmp_path / "w")
        assert compare(logged[1], again[(0, 1)]).startswith("differs")


def test_pick_replays_caps_failures_and_takes_the_first_successes(tmp_path):
    def r(i, ok, video=None):
        return EpisodeResult(0, i, i, "key", 1, "left", {}, ok, 0.1, 0.0, 60, video=video)

    (tmp_path / "v.mp4").write_bytes(b"x")
    rs = [r(5, False), r(0, True), r(1, False, str(tmp_path / "v.mp4")), r(2, True),
          r(3, False), r(4, True), r(6, False, str(tmp_path / "gone.mp4"))]  # fmt: skip
    assert pick_replays(rs, cap=3, successes=2) == [(0, 0), (0, 2), (0, 3), (0, 5)]
    assert pick_replays(rs, cap=9, successes=0) == [(0, 3), (0, 5), (0, 6)]  # 1 has its video
    assert pick_replays(rs, cap=0, successes=1) == [(0, 0)]


def test_eval_replays_every_failure_and_two_successes_by_default(tmp_path, monkeypatch, capsys):
    run = _fake_run(tmp_path, monkeypatch)  # the stand-in fails on order-1 shapes
    base = dict(run=run, variation="ZR", episodes=6, seeds=(0, 100), max_steps=8)
    plain = run_eval(EvalConfig(**base, out=tmp_path / "none", videos="none"))
    capsys.readouterr()
    summary = run_eval(EvalConfig(**base, out=tmp_path / "ev"))
    assert "eval: replaying" in capsys.readouterr().err
    eps = read_jsonl(tmp_path / "ev" / "episodes.jsonl")
    bare = read_jsonl(tmp_path / "none" / "episodes.jsonl")
    failed = [r for r in eps if not r.success]
    assert failed and len(failed) < len(eps) - 2  # mixed, with more than two successes
    assert all(r.video and r.video_replay == SAME for r in failed)
    assert [r.key for r in eps if r.success and r.video] == [r.key for r in eps if r.success][:2]
    assert all(r.video_replay == SAME for r in eps if r.video)
    # The log keeps the evaluation's own numbers; the videos came after.
    strip = lambda rs: [{**r.to_dict(), "video": None, "video_replay": None} for r in rs]  # noqa: E731
    assert strip(eps) == strip(bare)
    assert summary["success"] == plain["success"] and summary["video_seconds"] > 0
    assert plain["video_seconds"] == 0 and not (tmp_path / "none" / "videos").exists()

    # The cap; and an evaluation without videos gets them when re-run: no episode runs again.
    run_eval(EvalConfig(**base, out=tmp_path / "none", video_cap=1, video_successes=0))
    err = capsys.readouterr().err
    assert "eval: [" not in err and "replaying 1 episodes" in err
    eps = read_jsonl(tmp_path / "none" / "episodes.jsonl")
    assert [r.key for r in eps if r.video] == [failed[0].key]


class NoisyReplay(ExpertReplay):
    """The stand-in with noise from an unseeded RNG: a replay cannot reproduce it."""

    def reset(self) -> None:
        super().reset()
        self.rng = np.random.default_rng()

    def act(self, obs):
        return super().act(obs) + self.rng.normal(0, 1e-3, 18).astype(np.float32)


def test_a_replay_that_is_not_the_episode_is_marked_and_warned(tmp_path, monkeypatch, capsys):
    run = _fake_run(tmp_path, monkeypatch)
    monkeypatch.setattr("geopeg.evaluate.run._load_run_policy", lambda path: NoisyReplay())
    run_eval(EvalConfig(run=run, variation="ZR", episodes=2, seeds=(0,), max_steps=6,
                        out=tmp_path / "ev", video_successes=2))  # fmt: skip
    assert "WARNING: the replay of seed 0 ep 0 is not the logged episode" in capsys.readouterr().err
    eps = [json.loads(x) for x in (tmp_path / "ev" / "episodes.jsonl").read_text().splitlines()]
    assert all(e["video_replay"].startswith("differs") for e in eps)
    assert "final ee poses" in eps[0]["video_replay"]


@pytest.mark.slow
def test_replays_on_ray_workers_match(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    import sys

    ray.cloudpickle.register_pickle_by_value(sys.modules["test_evaluate"])
    run = _fake_run(tmp_path, monkeypatch)
    run_eval(EvalConfig(run=run, variation="ZR", episodes=4, seeds=(0, 100), max_steps=8,
                        out=tmp_path / "ev", workers=2))  # fmt: skip
    eps = read_jsonl(tmp_path / "ev" / "episodes.jsonl")
    assert [r for r in eps if r.video] and all(r.video_replay == SAME for r in eps if r.video)


@pytest.mark.slow
def test_videos_benchmark_runs_at_tiny_size(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/ at the root
    from benchmarks.__main__ import BenchConfig, run

    result = run(BenchConfig(quick=True, only="videos", json=tmp_path / "b.json"))
    (sec,) = result["sections"]
    names = {m["name"]: m for m in sec["measures"]}
    added = names["  seconds added by --videos failures (2 replays)"]
    assert added["median"] > 0 and added["note"] == "2/2 replays reproduce their episode"
    assert {"  CPU s added by --videos failures", "  CPU s added by --videos all"} <= set(names)
