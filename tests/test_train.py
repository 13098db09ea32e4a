"""Training: the loop learns (overfits a small synthetic dataset), the run folder follows
docs/DESIGN.md, and bad configs fail in one line before any training starts (--resume after
a SIGKILL: test_train_sigkill.py, its own file so that xdist's loadfile runs it beside this
one)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from dataset_factory import make_dataset
from geopeg.cli import main as geopeg_main
from geopeg.policies import load_policy, make_policy_config
from geopeg.train import TrainConfig, train
from geopeg.train.cli import parse
from geopeg.train.loop import learning_rate, window_loss

TINY = {"encoder": "resnet18-slim", "encoder_width": 8, "encoder_pool": "avg"}
HEAD = {"bc-mlp": {"hidden": (64, 64)}}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("data") / "synthetic.hdf5", num_demos=6, size=48)


def _cfg(data: Path, out: Path, **kw) -> TrainConfig:
    fields = {**TINY, "image_size": 32, "shift_pad": 0, **kw.pop("model", {})}
    policy = fields.pop("policy", "bc-mlp")
    model = make_policy_config(policy, **{**HEAD.get(policy, {}), **fields})
    base = dict(steps=40, batch_size=8, lr=1e-3, log_every=1, eval_every=20, checkpoint_every=10)
    return TrainConfig(data=data, out=out, model=model, threads=1, progress=False, **{**base, **kw})


def _metrics(run: Path) -> dict[int, dict]:
    """Last record per step (a resumed run re-logs the steps after its checkpoint)."""
    out: dict[int, dict] = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if "loss" in rec:
            out[rec["step"]] = rec
    return out


def test_overfits_small_dataset_and_writes_run_folder(dataset, tmp_path):
    run = train(_cfg(dataset, tmp_path / "run", steps=250, eval_every=125, checkpoint_every=125))
    m = _metrics(run)
    first = sum(m[s]["loss"] for s in range(1, 6)) / 5
    last = sum(m[s]["loss"] for s in range(241, 251)) / 10
    assert last < first / 10, (first, last)
    assert m[250]["rot_err_deg"] < m[1]["rot_err_deg"]
    for path in (
        "config.json",
        "env_args.json",
        "checkpoints/last/train_state",
        "tb",
        "checkpoints/last",
        "checkpoints/best",
    ):
        assert (run / path).exists(), path
    cfg = json.loads((run / "config.json").read_text())
    assert (
        cfg["config"]["model"]["encoder"] == "resnet18-slim" and "git_commit" in cfg["provenance"]
    )
    assert json.loads((run / "env_args.json").read_text())["env_name"] == "geopeg/PegInHole-v2"
    assert any(p.name.startswith("events.out.tfevents") for p in (run / "tb").iterdir())
    policy = load_policy(run / "checkpoints" / "best")
    assert json.loads((run / "checkpoints/last/trainer.json").read_text())["step"] == 250
    import h5py

    with h5py.File(dataset) as f:
        demo = f["data/demo_2"]
        obs = {k: demo["obs"][k][3] for k in ("top", "left_wrist", "right_wrist", "proprio")}
        target = demo["actions"][3]
    act = policy.act(obs)
    assert act.shape == (18,) and abs(act - target)[[0, 1, 2, 9, 10, 11]].max() < 0.05


def test_bc_rnn_trains_on_windows(dataset, tmp_path):
    cfg = _cfg(
        dataset,
        tmp_path / "rnn",
        steps=30,
        eval_every=30,
        checkpoint_every=30,
        model={"policy": "bc-rnn", "seq_len": 4, "rnn_hidden": 32, "views": ("top",)},
    )
    m = _metrics(train(cfg))
    assert m[30]["loss"] < m[1]["loss"]


def test_without_valid_demos_best_tracks_the_windows_mean_training_loss(tmp_path):
    """``val_loss`` of a file with no valid demos is the mean training loss of the steps since
    the last validation (here the same 4 steps the logged ``loss`` averages), not the last's."""
    # One demo: the factory gives it to train, none to valid.
    data = make_dataset(tmp_path / "novalid.hdf5", num_demos=1, length=(20, 24), size=48)
    with pytest.warns(UserWarning, match="no mask/valid demos"):
        run = train(_cfg(data, tmp_path / "run", steps=8, log_every=4, eval_every=4))
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    logged = {r["step"]: r["loss"] for r in lines if "loss" in r}
    val = {r["step"]: r["val_loss"] for r in lines if "val_loss" in r}
    assert sorted(val) == [4, 8]
    for step in (4, 8):
        assert val[step] == pytest.approx(logged[step], rel=1e-6)
    best = json.loads((run / "checkpoints" / "best" / "trainer.json").read_text())
    assert best["val_loss"] == pytest.approx(min(val.values()), rel=1e-6)
    assert window_loss([torch.tensor(1.0), torch.tensor(2.0), torch.tensor(6.0)]) == 3.0


def test_cosine_schedule_decays_to_zero_and_is_logged(dataset, tmp_path):
    cfg = _cfg(dataset, tmp_path / "cos", steps=20, lr=2e-3, lr_schedule="cosine")
    assert learning_rate(cfg, 0) == pytest.approx(2e-3)
    assert learning_rate(cfg, 10) == pytest.approx(1e-3)
    assert learning_rate(cfg, 20) == pytest.approx(0.0, abs=1e-12)
    assert learning_rate(dataclasses.replace(cfg, lr_schedule="constant"), 15) == 2e-3
    logged = [m["lr"] for _, m in sorted(_metrics(train(cfg)).items())]
    assert len(logged) == 20 and logged[0] == pytest.approx(2e-3)  # step 1 used lr(0)
    assert all(b < a for a, b in zip(logged, logged[1:], strict=False))
    assert logged[-1] == pytest.approx(learning_rate(cfg, 19))


def test_cli_presets_and_overrides(tmp_path):
    cpu = parse(["--preset", "cpu", "--data", "d.hdf5", "--out", "r"])
    assert (cpu.preset, cpu.batch_size, cpu.model.image_size, cpu.model.encoder) == (
        "cpu",
        32,
        84,
        "resnet18-slim",
    )
    assert (cpu.model.encoder_width, cpu.lr_schedule, cpu.steps) == (16, "cosine", 2000)
    paper = parse(
        [
            "--data",
            "d.hdf5",
            "--out",
            "r",
            "--policy",
            "bc-rnn",
            "--encoder",
            "resnet50",
            "--steps",
            "7",
        ]
    )
    assert (paper.preset, paper.batch_size, paper.lr, paper.model.image_size) == (
        "paper",
        16,
        1e-3,
        224,
    )
    assert (paper.model.policy, paper.model.encoder, paper.steps) == ("bc-rnn", "resnet50", 7)


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--encoder", "resnet19"], "valid encoders"),
        (["--views", "top", "left_wrist"], "no obs/left_wrist"),
        (["--action", "delta", "--no-use-proprio"], "use_proprio=True"),
        (["--rot-loss", "geodesic-ish"], "valid: mse, frobenius, geodesic"),
        (["--encoder", "imagenet-resnet50"], "no pretrained weights"),
        (["--amp", "fp8"], "unknown amp"),
        (["--lr-schedule", "linear"], "unknown lr_schedule"),
        (["--resume"], "nothing to resume"),
    ],
)
def test_bad_configs_fail_in_one_line_before_training(tmp_path, capsys, monkeypatch, extra, match):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    data = make_dataset(
        tmp_path / "top_only.hdf5", num_demos=2, length=(4, 5), size=16, views=("top",)
    )
    out = tmp_path / "run"
    rc = geopeg_main(["train", "--data", str(data), "--out", str(out), "--views", "top", *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and match in err, err
    assert not out.exists()  # nothing started


def test_existing_run_needs_resume(dataset, tmp_path):
    run = train(_cfg(dataset, tmp_path / "run", steps=2, eval_every=2, checkpoint_every=2))
    with pytest.raises(Exception, match="pass --resume"):
        train(_cfg(dataset, run, steps=2))
    # Killed before its first checkpoint: nothing to keep, so it simply starts again.
    early = tmp_path / "early"
    early.mkdir()
    (early / "config.json").write_text("{}")
    (early / "metrics.jsonl").write_text('{"step": 99, "loss": 1.0}\n')
    assert max(_metrics(train(_cfg(dataset, early, steps=2)))) == 2


def test_snapshots_keep_the_weights_of_a_learning_curve(dataset, tmp_path):
    """--snapshot-steps keeps checkpoints/step_<N> (weights after N steps, their samples and
    time); they load, differ from each other, and a resume may add more; eval reads their
    budget; a snapshot past --steps is refused."""
    from geopeg.errors import GeopegError
    from geopeg.evaluate.run import EvalConfig
    from geopeg.evaluate.run_folder import checkpoint_budget

    run = train(_cfg(dataset, tmp_path / "run", steps=30, snapshot_steps=(10, 30)))
    ck = run / "checkpoints"
    assert sorted(p.name for p in ck.glob("step_*")) == ["step_10", "step_30"]
    info = json.loads((ck / "step_10" / "trainer.json").read_text())
    assert info["step"] == 10 and info["samples"] == 80 and info["train_seconds"] > 0
    w10, w30, last = (load_policy(ck / n).state_dict() for n in ("step_10", "step_30", "last"))
    assert all(torch.equal(w30[k], last[k]) for k in last)  # the last step's snapshot = last
    assert any(not torch.equal(w10[k], w30[k]) for k in w10 if w10[k].is_floating_point())
    assert checkpoint_budget(run, ck / "step_10") == {
        "train_step": 10, "train_samples": 80, "train_seconds": info["train_seconds"]}  # fmt: skip
    train(_cfg(dataset, run, steps=40, snapshot_steps=(35,), resume=True))
    assert sorted(p.name for p in ck.glob("step_*")) == ["step_10", "step_30", "step_35"]
    with pytest.raises(GeopegError, match="snapshot-steps"):
        train(_cfg(dataset, tmp_path / "bad", steps=10, snapshot_steps=(20,)))
    assert not (tmp_path / "bad").exists()
    with pytest.raises(GeopegError, match="not a checkpoint name"):
        EvalConfig(run=run, checkpoint="../last")


def test_turn_aux_head_learns_the_recorded_turns(tmp_path):
    """turn_aux_weight > 0: the sampler serves each frame's demo turns, the BC loss adds the
    head's cross-entropy, and on demos whose turn shows in the image the head's accuracy
    climbs well above chance; the saved policy loads and acts."""
    import h5py
    import numpy as np

    path = make_dataset(tmp_path / "turns.hdf5", num_demos=8, size=48)
    with h5py.File(path, "r+") as f:
        for i, name in enumerate(sorted(f["data"])):
            zr = [i % 4, (i // 2) % 4]
            f["data"][name].attrs["grasp"] = json.dumps(
                {
                    arm: {"xt": 0, "zt": 0, "yr": 0, "zr": z}
                    for arm, z in zip(("left", "right"), zr, strict=True)
                }
            )
            for view in ("top", "left_wrist", "right_wrist"):
                if f"obs/{view}" in f["data"][name]:
                    img = f["data"][name]["obs"][view]
                    img[..., 0] = 60 * zr[0]  # the turn written into the picture
                    img[..., 1] = 60 * zr[1]
    # One view holds the turn as well as three; validation and checkpoints once, at the end.
    model = {"turn_aux_weight": 1.0, "views": ("top",)}
    run = train(_cfg(path, tmp_path / "run", steps=120, eval_every=120, checkpoint_every=120,
                     model=model))  # fmt: skip
    m = _metrics(run)
    assert np.mean([m[s]["turn_acc"] for s in range(111, 121)]) > 0.6  # chance: 0.25
    assert m[120]["loss"] > m[120]["pos_loss"]  # the cross-entropy is in the loss
    # validation logs each loss term on the valid demos: the head's held-out accuracy too
    val = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    val = [r for r in val if "val_loss" in r]
    assert val and all({"val_turn_acc", "val_pos_loss", "val_turn_loss"} <= set(r) for r in val)
    assert all(0.0 <= r["val_turn_acc"] <= 1.0 for r in val)
    assert all(r["val_loss"] > r["val_pos_loss"] for r in val)
    policy = load_policy(run / "checkpoints" / "last")
    assert policy.cfg.turn_aux_weight == 1.0 and hasattr(policy, "turn_head")
