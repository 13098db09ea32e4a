"""Training runtime: precision chosen by what the machine can do (auto) or forced, the
device data path, the pickle-free trainer state (and the old one still resuming), and
``--resume`` refusing other settings except ``--steps`` (which extends a run)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
import torch

from dataset_factory import make_dataset
from geopeg.cli import main as geopeg_main
from geopeg.errors import GeopegError
from geopeg.policies import BCMLPConfig
from geopeg.train import TrainConfig, precision, train
from geopeg.train import state as train_state
from geopeg.train.loop import to_device
from geopeg.train.precision import CpuCaps, choose_amp

CPU = torch.device("cpu")
NO_BF16 = CpuCaps("Xeon (AVX-512 only)", 2, amx=False, avx512_bf16=False, avx512=True, avx2=True)
AMX = CpuCaps("Xeon (Sapphire Rapids)", 2, amx=True, avx512_bf16=True, avx512=True, avx2=True)
ZEN4 = CpuCaps("EPYC (Zen 4)", 2, amx=False, avx512_bf16=True, avx512=True, avx2=True)
AVX2 = CpuCaps("laptop", 2, amx=False, avx512_bf16=False, avx512=False, avx2=True)


@pytest.mark.parametrize(
    ("caps", "expected", "why"),
    [(AMX, "bf16", "AMX"), (ZEN4, "bf16", "AVX512-BF16"), (NO_BF16, "none", "emulated"),
     (AVX2, "none", "emulated")],
)  # fmt: skip
def test_auto_uses_bf16_only_where_the_cpu_has_it(caps, expected, why):
    amp, reason = choose_amp("auto", CPU, caps=caps)
    assert amp == expected and why in reason


def test_auto_on_cuda_follows_the_gpu_and_forced_choices_are_kept():
    cuda = torch.device("cuda")
    assert choose_amp("auto", cuda, cuda_bf16=True)[0] == "bf16"
    assert choose_amp("auto", cuda, cuda_bf16=False)[0] == "none"
    assert choose_amp("bf16", CPU, caps=NO_BF16) == ("bf16", "--amp bf16 (forced)")
    assert choose_amp("none", CPU, caps=AMX) == ("none", "--amp none (forced)")
    with pytest.raises(GeopegError, match="valid: auto, bf16, none"):
        choose_amp("fp8", CPU, caps=AMX)


def test_cpu_caps_reads_this_machine():
    caps = precision.cpu_caps()
    assert caps.cores >= 1 and caps.model
    assert caps.native_bf16 == (caps.amx or caps.avx512_bf16)
    line = precision.machine_line()
    assert f"x{caps.cores}" in line and "AMX" in line and "torch" in line


def test_cpu_batches_stay_where_they_are():
    batch = {"top": torch.zeros(2, 1, 8, 8, 3, dtype=torch.uint8)}
    assert to_device(batch, CPU)["top"] is batch["top"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("data") / "d.hdf5", num_demos=4, size=32)


def _cfg(data: Path, out: Path, **kw) -> TrainConfig:
    model = BCMLPConfig(encoder="resnet18-slim", encoder_width=4, encoder_pool="avg",
                         hidden=(16,), image_size=32, shift_pad=0, views=("top",))  # fmt: skip
    base = dict(steps=4, batch_size=4, log_every=2, eval_every=4, checkpoint_every=2)
    return TrainConfig(data=data, out=out, model=model, threads=1, progress=False, **{**base, **kw})


@pytest.mark.parametrize(("caps", "amp", "expected"),
                         [(AMX, "auto", "bf16"), (NO_BF16, "auto", "none"),
                          (AMX, "none", "none")])  # fmt: skip
def test_run_records_the_precision_it_chose(dataset, tmp_path, monkeypatch, caps, amp, expected):
    monkeypatch.setattr(precision, "cpu_caps", lambda: caps)
    seen = []
    real = precision.autocast
    monkeypatch.setattr("geopeg.train.loop.autocast", lambda p, d: seen.append(p) or real(p, d))
    run = train(_cfg(dataset, tmp_path / "run", amp=amp))
    runtime = json.loads((run / "config.json").read_text())["runtime"]
    assert runtime["amp"] == expected and runtime["device"] == "cpu"
    assert runtime["machine"]["model"] == caps.model
    assert set(seen) == {expected}  # every step and validation ran in that precision


def test_trainer_state_is_safetensors_and_json_inside_the_checkpoint(dataset, tmp_path):
    run = train(_cfg(dataset, tmp_path / "run"))
    folder = run / "checkpoints" / "last" / "train_state"
    assert not (run / "train_state.pt").exists()
    assert {p.name for p in folder.iterdir()} == {"tensors.safetensors", "state.json"}
    state = train_state.load_state(run)
    assert state["step"] == 4 and state["optimizer"]["state"]  # Adam moments came back
    (folder / "tensors.safetensors").write_bytes(b"\0" * 10)
    with pytest.raises(GeopegError, match="damaged"):
        train_state.load_state(run)


def test_a_kill_between_the_checkpoint_renames_still_resumes(dataset, tmp_path):
    run = train(_cfg(dataset, tmp_path / "run", steps=2))
    ck = run / "checkpoints"
    os.replace(ck / "last", ck / "last.old")  # the gap between the two renames
    train(TrainConfig(out=run, resume=True, steps=4, progress=False))
    assert train_state.load_state(run)["step"] == 4 and not (ck / "last.old").exists()


def test_a_run_with_the_old_train_state_pt_still_resumes(dataset, tmp_path):
    run = train(_cfg(dataset, tmp_path / "run", steps=2))
    legacy = train_state.load_state(run)
    torch.save(legacy, run / "train_state.pt")  # what geopeg 0.1 wrote
    shutil.rmtree(run / "checkpoints" / "last" / "train_state")
    train(TrainConfig(out=run, resume=True, steps=4, progress=False))
    assert train_state.load_state(run)["step"] == 4
    assert not (run / "train_state.pt").exists()


def _cli(*args: str) -> list[str]:
    return ["train", *args, "--threads", "1", "--no-progress"]


def test_resume_refuses_other_settings_and_extends_steps(dataset, tmp_path, capsys):
    run = tmp_path / "run"
    common = ["--out", str(run), "--views", "top", "--encoder", "resnet18-slim",
              "--encoder-width", "4", "--hidden", "16", "--image-size", "32",
              "--batch-size", "4", "--checkpoint-every", "2", "--eval-every", "2"]  # fmt: skip
    assert geopeg_main(_cli("--data", str(dataset), *common, "--steps", "2")) == 0
    capsys.readouterr()
    before = (run / "checkpoints" / "last" / "model.safetensors").read_bytes()
    for flags, name in ((["--encoder-width", "8"], "--encoder-width 4 saved, 8 requested"),
                        (["--image-size", "48"], "--image-size 32 saved, 48 requested"),
                        (["--lr", "0.1"], "--lr 0.001 saved, 0.1 requested")):  # fmt: skip
        rc = geopeg_main(_cli("--out", str(run), "--resume", *flags))
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and name in err, err
    other = make_dataset(tmp_path / "other.hdf5", num_demos=3, size=32)
    assert geopeg_main(_cli("--out", str(run), "--resume", "--data", str(other))) == 2
    assert "--data '" in capsys.readouterr().err
    assert (run / "checkpoints" / "last" / "model.safetensors").read_bytes() == before
    # Repeating the run's own settings is fine; --steps extends it and is recorded.
    assert geopeg_main(_cli(*common, "--resume", "--steps", "4")) == 0
    doc = json.loads((run / "config.json").read_text())
    assert doc["config"]["steps"] == 4 and doc["steps_extended"] == [{"from": 2, "to": 4}]
    assert train_state.load_state(run)["step"] == 4
    assert geopeg_main(_cli("--out", str(run), "--resume", "--steps", "3")) == 2
    assert "below the 4 steps" in capsys.readouterr().err
