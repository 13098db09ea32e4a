"""Rollouts on the real env (kinematic, 16 px) with a scripted stand-in policy."""

import json

import numpy as np
import pytest

from geopeg import geometry as g
from geopeg.envs.config import EnvConfig
from geopeg.errors import GeopegError
from geopeg.evaluate import (
    EvalConfig,
    evaluate_policy,
    read_jsonl,
    run_eval,
    summarize,
)
from geopeg.evaluate.results import EVAL_SEED_BASE


class ExpertReplay:
    """Interpolates from the start to env.unwrapped.expert_targets(0) in ``steps`` steps,
    except for shapes of symmetry order ``stall_order``: those stop 5 cm short (failures),
    so results mix successes and failures."""

    def __init__(self, steps: int = 4, stall_order: int = 1) -> None:
        self.steps, self.stall_order, self.env = steps, stall_order, None

    def bind_env(self, env) -> None:
        self.env = env

    def reset(self) -> None:
        self.t, self.start = 0, None

    def act(self, obs):
        u = self.env.unwrapped
        if self.start is None:
            self.start = np.asarray(obs["proprio"], dtype=np.float64)
        sep = 0.05 if u.episode.shape.symmetry_order == self.stall_order else 0.0
        goal = u.expert_targets(sep)
        self.t += 1
        s = min(1.0, self.t / self.steps)
        arms = []
        for a, b in zip(g.split_arms(self.start), g.split_arms(goal), strict=True):
            t = g.interpolate_transform(g.vec9_to_transform(a), g.vec9_to_transform(b), s)
            arms.append(g.transform_to_vec9(t))
        return np.concatenate(arms).astype(np.float32)


ENV = EnvConfig(variation="ZR", physics="kinematic", image_size=16, views=("top",))


def test_same_seeds_same_results_and_mixed_outcomes():
    a = evaluate_policy(ExpertReplay(), ENV, seeds=(0, 100), episodes=6, max_steps=8)
    b = evaluate_policy(ExpertReplay(), ENV, seeds=(0, 100), episodes=6, max_steps=8)
    assert a == b
    assert [r.key for r in a] == [(s, i) for s in (0, 100) for i in range(6)]
    assert a[0].episode_seed == EVAL_SEED_BASE and a[6].episode_seed == EVAL_SEED_BASE + 100_000
    for r in a:  # the stand-in fails exactly on order-1 shapes, by 5 cm
        assert r.success == (r.symmetry_order != 1)
        assert (r.trans_err < 0.01) == r.success
        assert r.steps == 8 if r.symmetry_order == 1 else 4 <= r.steps < 8  # joint speed limits
        assert set(r.grasp) == {"left", "right"} and r.peg_arm in ("left", "right")
    # different seed runs draw different episodes
    assert [r.shape for r in a[:6]] != [r.shape for r in a[6:]] or [r.grasp for r in a[:6]] != [
        r.grasp for r in a[6:]
    ]
    s = summarize(a)
    succ = np.mean([r.success for r in a if r.seed_run == 0])
    assert s["success"]["per_seed"]["0"] == pytest.approx(succ)
    if "1" in s["by_symmetry_order"]:
        assert s["by_symmetry_order"]["1"]["mean"] == 0.0


def test_skip_leaves_out_done_episodes():
    out = evaluate_policy(ExpertReplay(), ENV, seeds=(0,), episodes=4, max_steps=8,
                          skip={(0, 0), (0, 2)})  # fmt: skip
    assert [r.index for r in out] == [1, 3]


def _fake_run(tmp_path, monkeypatch):
    """A run folder whose checkpoint 'loads' as the stand-in (the train stage is not needed)."""
    run = tmp_path / "run"
    (run / "checkpoints" / "best").mkdir(parents=True)
    (run / "checkpoints" / "best" / "config.json").write_text("{}")
    env_args = {"env_name": "geopeg/PegInHole-v1", "env_version": 1, "type": "geopeg",
                "env_kwargs": ENV.to_dict() | {"variation": "XT"}}  # fmt: skip
    (run / "env_args.json").write_text(json.dumps(env_args))
    (run / "config.json").write_text(json.dumps({"config": {"model": {"encoder": "resnet18"}}}))
    monkeypatch.setattr("geopeg.evaluate.run._load_run_policy", lambda path: ExpertReplay())
    return run


def test_run_eval_writes_files_and_resumes(tmp_path, monkeypatch, capsys):
    run = _fake_run(tmp_path, monkeypatch)
    cfg = EvalConfig(run=run, variation="ZR", episodes=3, seeds=(0, 100), max_steps=8,
                     out=tmp_path / "ev", num_demos=100, videos=4)  # fmt: skip
    s1 = run_eval(cfg)
    lines = (tmp_path / "ev" / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 6 and s1["episodes"] == 6
    assert s1["label"]["model"] == "resnet18" and s1["label"]["variation"] == "ZR"
    saved = json.loads((tmp_path / "ev" / "eval_config.json").read_text())
    assert saved["env_config"]["variation"] == "ZR" and "git_commit" in saved["provenance"]
    vids = sorted((tmp_path / "ev" / "videos").glob("*.mp4"))
    assert [v.name.split("_")[:2] for v in vids] == [  # the first four episodes
        ["seed0", "ep000"], ["seed0", "ep001"], ["seed0", "ep002"], ["seed100", "ep000"]]  # fmt: skip
    assert vids[0].stat().st_size > 1000

    # Resume: drop two episodes; a re-run must run exactly those two and append them.
    kept = lines[:2] + lines[4:]
    (tmp_path / "ev" / "episodes.jsonl").write_text("\n".join(kept) + "\n")
    capsys.readouterr()
    s2 = run_eval(cfg)
    err = capsys.readouterr().err
    assert "resuming, 4/6" in err and err.count("eval: [") == 2
    assert len(read_jsonl(tmp_path / "ev" / "episodes.jsonl")) == 6
    assert s2["success"] == s1["success"] and s2["by_shape"] == s1["by_shape"]

    # Extending to more episodes per seed run only runs the new ones.
    capsys.readouterr()
    run_eval(EvalConfig(**{**cfg.__dict__, "episodes": 4, "videos": 0}))
    assert capsys.readouterr().err.count("eval: [") == 2

    # A different environment in the same folder is refused.
    with pytest.raises(GeopegError, match="--variation 'ZR' saved, 'XT' requested"):
        run_eval(EvalConfig(**{**cfg.__dict__, "variation": "XT"}))


def test_gif_video(tmp_path):
    out = evaluate_policy(ExpertReplay(), ENV, seeds=(0,), episodes=1, max_steps=8, videos=1,
                          video_dir=tmp_path, video_format="gif")  # fmt: skip
    assert out[0].video and out[0].video.endswith(".gif")
    import imageio.v2 as imageio

    frames = imageio.mimread(out[0].video)
    # Pillow merges identical consecutive frames, so count only a lower bound
    assert len(frames) >= 3 and frames[0].shape[0] % 16 == 0 and frames[0].shape[0] >= 224


def test_ray_workers_give_the_in_process_results():
    ray = pytest.importorskip("ray")
    import sys

    # Ray workers cannot import this test module: ship the stand-in class by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    kw = dict(seeds=(0, 100), episodes=3, max_steps=8)
    assert evaluate_policy(ExpertReplay(), ENV, workers=2, **kw) == evaluate_policy(
        ExpertReplay(), ENV, **kw
    )
