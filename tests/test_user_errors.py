"""What a user hits with bad input: one line on stderr naming the path and a fix, no
traceback; a real bug still shows one. Each test drives the command as a user types it."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from dataset_factory import make_dataset
from geopeg import cli, paths
from geopeg.errors import GeopegError


def _run(capsys, *argv: str) -> tuple[int, str]:
    """``geopeg ARGV`` in-process: (exit code, stderr stripped)."""
    code = cli.main(list(map(str, argv)))
    return code, capsys.readouterr().err.strip()


def _one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert "\n" not in err and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)


@pytest.fixture
def read_only(tmp_path, monkeypatch):
    """A folder this process may not write in. Root ignores mode bits, so ``os.access`` is
    made to honour them for this folder (what it reports for any other user)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    real = os.access
    monkeypatch.setattr(
        paths.os, "access", lambda p, mode: False if str(p) == str(folder) else real(p, mode)
    )
    yield folder
    folder.chmod(0o755)


@pytest.fixture
def dataset(tmp_path):
    return make_dataset(tmp_path / "d.hdf5", num_demos=3, length=(4, 6), size=16)


# --- point 1: output paths checked where configs are resolved ----------------------------


def test_output_path_helper(tmp_path, read_only):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(GeopegError, match="is a file, not a folder"):
        paths.check_output_dir(tmp_path / "afile")
    with pytest.raises(GeopegError, match="is a folder"):
        paths.check_output_file(tmp_path)
    with pytest.raises(GeopegError, match="afile is a file, not a folder"):
        paths.check_output_file(tmp_path / "afile" / "x.hdf5")
    with pytest.raises(GeopegError, match=f"folder {read_only} is not writable"):
        paths.check_output_dir(read_only / "new" / "deeper")
    assert paths.check_output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()  # checking creates nothing


def test_outputs_in_a_read_only_folder_are_one_line(capsys, read_only, dataset, tmp_path):
    code, err = _run(capsys, "collect", "--variation", "XT", "--num-demos", "1",
                     "--out", read_only / "x.hdf5", "--no-progress")  # fmt: skip
    _one_line_error(code, err, "geopeg collect: error:", f"{read_only} is not writable")
    code, err = _run(capsys, "objects", "export", "--out", read_only / "objs")
    _one_line_error(code, err, "is not writable")
    code, err = _run(capsys, "report", "--paper", "wrist_view", "--out", read_only / "rep")
    _one_line_error(code, err, "is not writable")
    code, err = _run(capsys, "train", "--data", dataset, "--out", read_only / "run")
    _one_line_error(code, err, "is not writable")
    assert os.listdir(read_only) == []


def test_an_existing_file_as_output_folder_is_one_line(capsys, tmp_path, dataset):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    for argv in (
        ("objects", "export", "--out", afile),
        ("report", "--paper", "wrist_view", "--out", afile),
        ("train", "--data", dataset, "--out", afile, "--steps", "1"),
    ):
        code, err = _run(capsys, *argv)
        _one_line_error(code, err, f"--out {afile} is a file, not a folder")
    assert afile.read_text() == "not a folder"


def test_collect_overwrite_or_resume_on_a_folder(capsys, tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    for flag in ("--overwrite", "--resume"):
        code, err = _run(capsys, "collect", "--num-demos", "1", "--out", folder, flag)
        _one_line_error(code, err, f"--out {folder} is a folder")
        assert "does not exist" not in err
    assert folder.is_dir()


def test_data_view_fps_zero(capsys, dataset, tmp_path):
    code, err = _run(capsys, "data", "view", dataset, "--fps", "0", "--out", tmp_path / "v.gif")
    _one_line_error(code, err, "--fps 0 is out of range; give an integer >= 1")
    assert not (tmp_path / "v.gif").exists()


def test_encoder_weights_that_are_not_weights(tmp_path):
    import torch
    import torchvision

    from geopeg.policies import make_encoder

    text = tmp_path / "notes.pth"
    text.write_text("hello, not a state dict")
    with pytest.raises(GeopegError, match=f"weights file {text} .*: not weights"):
        make_encoder("imagenet-resnet50", weights=str(text))
    other = tmp_path / "resnet18.pth"  # a real state dict, of another network
    torch.save(torchvision.models.resnet18(weights=None).state_dict(), other)
    with pytest.raises(GeopegError, match="shape mismatch: layer1.0.conv1.weight"):
        make_encoder("imagenet-resnet50", weights=str(other))


def test_missing_weights_name_the_cli_flag(tmp_path, monkeypatch):
    from geopeg.policies import make_encoder

    monkeypatch.setenv("GEOPEG_WEIGHTS", str(tmp_path / "none"))
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    with pytest.raises(GeopegError, match="--encoder-weights PATH") as err:
        make_encoder("imagenet-resnet50")
    assert "weights=PATH" not in str(err.value)


def test_truncated_safetensors_checkpoint(tmp_path):
    from geopeg.policies import compute_stats, load_policy, make_policy

    p = make_policy(encoder="resnet18-slim", encoder_width=8, image_size=32, hidden=(16,),
                    views=("top",))  # fmt: skip
    prop = np.tile(np.r_[0.1, 0, 0.4, 1, 0, 0, 0, 1, 0], 2)[None].repeat(4, 0)
    p.set_normalization(compute_stats(prop + np.arange(4)[:, None] * 1e-3, prop, "absolute"))
    p.save_pretrained(tmp_path / "ckpt")
    weights = tmp_path / "ckpt" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:500])
    with pytest.raises(GeopegError, match=f"{weights} is not a readable safetensors"):
        load_policy(tmp_path / "ckpt")
    (tmp_path / "ckpt" / "config.json").write_text("{ torn")
    with pytest.raises(GeopegError, match="config.json is not a readable policy config"):
        load_policy(tmp_path / "ckpt")


def test_malformed_summary_in_report(capsys, tmp_path):
    (tmp_path / "ev").mkdir()
    (tmp_path / "ev" / "summary.json").write_text('{"success": ')
    code, err = _run(capsys, "report", "--results", tmp_path / "ev", "--out", tmp_path / "r")
    _one_line_error(code, err, "summary.json is not a readable eval summary", "geopeg eval")


def test_broken_pipe_exits_quietly(dataset):
    proc = subprocess.run(
        f"{sys.executable} -m geopeg.cli data info {dataset} --json | head -c 1",
        shell=True, capture_output=True, text=True,
    )  # fmt: skip
    assert proc.stdout == "{" and proc.stderr == "", proc.stderr


def test_a_real_bug_keeps_its_traceback(monkeypatch):
    monkeypatch.setitem(cli.COMMANDS, "data", ("json:loads", "a stand-in that fails like a bug"))
    with pytest.raises(TypeError):  # not swallowed into a one-line "error:"
        cli.main(["data", "info", "x"])


# --- point 5: messages that say what is wrong -------------------------------------------


def test_argument_errors_are_one_line(capsys):
    code, err = _run(capsys, "collect", "--bogus")
    _one_line_error(code, err, "geopeg collect: error: Unrecognized options: --bogus",
                    "geopeg collect --help")  # fmt: skip
    code, err = _run(capsys, "collect", "--num-demos", "abc")
    _one_line_error(code, err, "Error parsing --num-demos", "'abc'")
    code, err = _run(capsys, "collect", "--num_demo", "3")
    _one_line_error(code, err, "Perhaps you meant: --num-demos")
    code, err = _run(capsys, "report", "--results", "x")
    _one_line_error(code, err, "Missing from geopeg report: --out")
    assert "│" not in err and "╭" not in err


def test_no_pybullet_banner_on_stderr(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "geopeg.cli", "collect", "--num-demos", "0", "--out",
         str(tmp_path / "x.hdf5")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "pybullet build time" not in proc.stderr
    assert "--num-demos" in proc.stderr


def test_eval_seeds_without_values(capsys, tmp_path):
    code, err = _run(capsys, "eval", "--run", tmp_path, "--seeds")
    _one_line_error(code, err, "--seeds needs at least one value")
    assert "run the evaluation first" not in err


def test_verify_of_a_truncated_file_does_not_send_you_to_verify(capsys, dataset, tmp_path):
    cut = tmp_path / "cut.hdf5"
    cut.write_bytes(dataset.read_bytes()[:2000])
    assert cli.main(["data", "verify", str(cut)]) == 1
    err = capsys.readouterr().err
    assert "cannot be repaired" in err and "data verify" not in err


# --- point 6: wrong input refused, not accepted quietly ---------------------------------


def test_demos_shorter_than_a_transition_are_refused(dataset):
    from geopeg.train.data import check_dataset

    with h5py.File(dataset, "a") as f:  # demo_1 cut to one frame
        g = f["data/demo_1"]
        for key in list(g["obs"]):
            first = g["obs"][key][:1]
            del g["obs"][key]
            g["obs"].create_dataset(key, data=first)
        actions = g["actions"][:1]
        del g["actions"]
        g.create_dataset("actions", data=actions)
        g.attrs["num_samples"] = 1
    with pytest.raises(GeopegError, match=r"demo_1 \(1 frame\)"):
        check_dataset(dataset, ("top",))


def test_eval_warns_when_env_and_policy_image_sizes_differ(capsys, tmp_path):
    from geopeg.evaluate.run_folder import check_image_size

    (tmp_path / "config.json").write_text(json.dumps({"policy_config": {"image_size": 84}}))
    check_image_size(tmp_path, 224)
    err = capsys.readouterr().err
    assert "WARNING" in err and "224 px" in err and "84 px" in err
    check_image_size(tmp_path, 84)
    assert capsys.readouterr().err == ""


def test_a_failed_eval_leaves_no_eval_config(tmp_path, monkeypatch):
    from geopeg.envs.config import EnvConfig
    from geopeg.evaluate import run as eval_run

    def fail(*a, **k):
        raise GeopegError("the policy could not be loaded")

    monkeypatch.setattr(eval_run, "evaluate_policy", fail)
    cfg = eval_run.EvalConfig(run=tmp_path / "run", episodes=1, seeds=(0,))
    out = tmp_path / "ev"
    with pytest.raises(GeopegError, match="could not be loaded"):
        eval_run._score(cfg, EnvConfig(), None, out, {"run": "r"}, {"model": "m"})
    assert not (out / "eval_config.json").exists()


def test_benchmark_dry_run_validates_overrides(capsys, tmp_path):
    for flag, value, needle in (
        ("--train-steps", "0", "--train-steps 0 is out of range"),
        ("--image-size", "7", "--image-size 7 is out of range"),
        ("--eval-episodes", "0", "--eval-episodes 0 is out of range"),
    ):
        code, err = _run(capsys, "benchmark", "--grid", "tiny", "--out", tmp_path / "g",
                         "--dry-run", flag, value)  # fmt: skip
        _one_line_error(code, err, needle)
    assert not (tmp_path / "g").exists()


# --- issue 22, part 1: the last inputs that crashed or were ignored ----------------------


def _files(root) -> set:
    return {p.relative_to(root) for p in root.rglob("*")}


# (argv with {D} for a dataset and {O} for the output path, what the one line says)
NUMERIC_FLAGS = [
    (("train", "--data", "{D}", "--out", "{O}", "--lr", "nan"), "--lr nan is not a finite number"),
    (("train", "--data", "{D}", "--out", "{O}", "--lr", "-0.001"), "--lr -0.001 is out of range"),
    (("train", "--data", "{D}", "--out", "{O}", "--weight-decay", "-1"), "--weight-decay -1.0"),
    (("train", "--data", "{D}", "--out", "{O}", "--betas", "0.9", "1.5"), "--betas (0.9, 1.5): 1.5"),
    (("train", "--data", "{D}", "--out", "{O}", "--steps", "0"), "--steps 0 is out of range"),
    (("train", "--data", "{D}", "--out", "{O}", "--preset", "act-cpu", "--policy", "act",
      "--dropout", "1"), "--dropout 1.0 is out of range; give a finite number in [0, 1)"),
    (("train", "--data", "{D}", "--out", "{O}", "--preset", "diffusion-cpu", "--policy",
      "diffusion", "--ema-max-decay", "inf"), "--ema-max-decay inf is not a finite number"),
    (("collect", "--out", "{O}", "--clearance", "-0.001"), "--clearance -0.001 is out of range"),
    (("collect", "--out", "{O}", "--valid-fraction", "nan"), "--valid-fraction nan"),
    (("collect", "--out", "{O}", "--expert.jitter", "-1"), "--expert.jitter -1.0 is out of range"),
    (("collect", "--out", "{O}", "--variation", "custom", "--custom-xt", "0.5"),
     "--custom-xt 0.5 is out of range; give a finite number in [0, 0.03]"),
    (("eval", "--run", "{D}", "--out", "{O}", "--episodes", "0"), "--episodes 0 is out of range"),
    (("eval", "--run", "{D}", "--out", "{O}", "--seeds", "0", "-100"), "--seeds (0, -100): -100"),
    (("benchmark", "--grid", "tiny", "--out", "{O}", "--gpus-per-cell", "nan"), "--gpus-per-cell"),
    (("quickstart", "--out", "{O}", "--image-size", "7"), "--image-size 7 is out of range"),
    (("quickstart", "--out", "{O}", "--steps", "0"), "--steps 0 is out of range"),
    (("objects", "export", "--out", "{O}", "--clearance", "nan"), "--clearance nan"),
    (("objects", "show", "--out", "{O}", "--cube", "-0.08"), "--cube -0.08 is out of range"),
]  # fmt: skip


@pytest.mark.parametrize(
    "argv, needle", NUMERIC_FLAGS, ids=[f"{a[0]} {a[-2]} {a[-1]}" for a, _ in NUMERIC_FLAGS]
)
def test_numeric_flags_are_one_line_and_write_nothing(capsys, dataset, tmp_path, argv, needle):
    out = tmp_path / "out" / "x.png"
    before = _files(tmp_path)
    code, err = _run(capsys, *(a.format(D=dataset, O=out) for a in argv))
    _one_line_error(code, err, f"geopeg {argv[0]}: error:", needle, "give ")
    assert _files(tmp_path) == before


def _env_args(path, **env) -> None:
    from geopeg.envs.config import EnvConfig

    cfg = EnvConfig(image_size=16, views=("top",), physics="kinematic", **env)
    path.write_text(json.dumps({"env_name": "geopeg/PegInHole-v2", "env_version": 2,
                                "env_kwargs": cfg.to_dict()}))  # fmt: skip


def test_custom_variation_without_ranges_is_refused_everywhere(capsys, tmp_path):
    from geopeg.envs.config import EnvConfig

    code, err = _run(capsys, "collect", "--variation", "custom", "--out", tmp_path / "c.hdf5")
    _one_line_error(code, err, "--variation custom draws its grasp offsets from the --custom-*")
    code, err = _run(capsys, "collect", "--variation", "ZR", "--custom-xt", "0.01",
                     "--out", tmp_path / "c.hdf5")  # fmt: skip
    _one_line_error(code, err, "--custom-xt set the ranges of --variation custom, not of 'ZR'")
    code, err = _run(capsys, "quickstart", "--variation", "custom", "--out", tmp_path / "q")
    _one_line_error(code, err, "unknown variation 'custom' for the quickstart")
    (tmp_path / "run").mkdir()
    _env_args(tmp_path / "run" / "env_args.json", variation="XT")
    code, err = _run(capsys, "eval", "--run", tmp_path / "run", "--variation", "custom")
    _one_line_error(code, err, "variation 'custom' with every custom range at 0 perturbs no grasp")
    with pytest.raises(GeopegError, match="perturbs no grasp"):
        EnvConfig(variation="custom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_custom_collection_draws_the_ranges_it_is_given(tmp_path):
    from geopeg.data.collect import CollectConfig, collect_dataset

    out = tmp_path / "custom.hdf5"
    collect_dataset(CollectConfig(variation="custom", custom_xt=0.01, custom_yr_deg=5.0, num_demos=2,
                          out=out, physics="kinematic", image_size=16, views=("top",),
                          progress=False, valid_fraction=0.0))  # fmt: skip
    with h5py.File(out) as f:
        env = json.loads(f["data"].attrs["env_args"])["env_kwargs"]
        grasps = [json.loads(f["data"][d].attrs["grasp"]) for d in f["data"]]
    assert (env["variation"], env["custom_xt"], env["custom_yr_deg"]) == ("custom", 0.01, 5.0)
    arms = [g[arm] for g in grasps for arm in ("left", "right")]
    assert len(arms) == 4
    assert all(0 < abs(a["xt"]) <= 0.01 for a in arms)  # drawn, within the half-range
    assert all(0 < abs(a["yr"]) <= np.radians(5.0) + 1e-12 for a in arms)
    assert all(a["zt"] == 0 and a["zr"] == 0 for a in arms)  # the ranges left at 0 stay 0


def _garbage(path):
    path.write_bytes(b"\x07\x00garbage, not weights" * 8)
    return path


def test_encoder_weights_errors_stop_train_before_it_writes(capsys, dataset, tmp_path):
    run = tmp_path / "run"
    bad = _garbage(tmp_path / "w.safetensors")
    code, err = _run(capsys, "train", "--data", dataset, "--out", run, "--encoder",
                     "imagenet-resnet50", "--encoder-weights", bad)  # fmt: skip
    _one_line_error(code, err, f"weights file {bad} for encoder 'imagenet-resnet50': not weights",
                    "imagenet-resnet50 expects torchvision's ResNet-50")  # fmt: skip
    code, err = _run(capsys, "train", "--data", dataset, "--out", run, "--preset", "cpu",
                     "--encoder-weights", bad)  # fmt: skip
    _one_line_error(code, err, "encoder 'resnet18-slim' trains from scratch and loads no weights",
                    "choose a pretrained encoder (imagenet-resnet50")  # fmt: skip
    assert not run.exists()


BROKEN_ADAPTERS = """
import numpy as np

class BadInit:
    def __init__(self, checkpoint=None):
        raise FileNotFoundError(f"no policy in {checkpoint}")

    def act(self, obs):
        return np.zeros(18)

class BadAct:
    def act(self, obs):
        raise RuntimeError("the model's input has 4 channels, got 3")

class BadReset:
    def reset(self):
        return 1 / 0

    def act(self, obs):
        return np.zeros(18)
"""


@pytest.fixture
def adapters(tmp_path):
    (tmp_path / "broken.py").write_text(BROKEN_ADAPTERS)
    (tmp_path / "unimportable.py").write_text("import numpy\nvalue = undefined_name\n")
    _env_args(tmp_path / "env_args.json", variation="XT")
    return tmp_path


@pytest.mark.parametrize(
    "spec, arg, needle",
    [
        (
            "broken.py:BadInit",
            "ckpt",
            "BadInit('ckpt') raised FileNotFoundError: no policy in ckpt",
        ),
        ("broken.py:BadAct", None, "adapter BadAct: act() raised RuntimeError: the model's input"),
        ("broken.py:BadReset", None, "adapter BadReset: reset() raised ZeroDivisionError"),
        ("unimportable.py:A", None, "importing it raised NameError: name 'undefined_name'"),
    ],
)
def test_adapter_errors_are_one_line_and_leave_nothing(capsys, adapters, spec, arg, needle):
    out = adapters / "eval" / "x"
    argv = ["eval", "--adapter", f"{adapters / spec}", "--env-from", adapters / "env_args.json",
            "--episodes", "1", "--seeds", "0", "--max-steps", "2", "--out", out]  # fmt: skip
    code, err = _run(capsys, *argv, *(["--adapter-arg", arg] if arg else []))
    _one_line_error(code, err, needle, "fix it there (GEOPEG_DEBUG=1 shows the full traceback)")
    assert not (adapters / "eval").exists()


def test_geopeg_debug_shows_the_adapters_own_traceback(capsys, adapters, monkeypatch):
    monkeypatch.setenv("GEOPEG_DEBUG", "1")
    argv = ["eval", "--adapter", f"{adapters / 'broken.py'}:BadAct", "--env-from",
            adapters / "env_args.json", "--episodes", "1", "--seeds", "0", "--out",
            adapters / "ev"]  # fmt: skip
    with pytest.raises(RuntimeError, match="4 channels") as err:
        cli.main(list(map(str, argv)))
    assert err.traceback[-1].name == "act"  # raised in the adapter's own frame
    monkeypatch.setenv("GEOPEG_DEBUG", "0")
    assert _run(capsys, *argv)[0] == 2


def test_eval_help_documents_geopeg_debug(capsys):
    with pytest.raises(SystemExit):
        cli.main(["eval", "--help"])
    assert "GEOPEG_DEBUG=1" in capsys.readouterr().out


@pytest.mark.slow
def test_adapter_errors_from_ray_workers_are_one_line(capsys, adapters):
    for spec, needle in (("BadInit", "BadInit() raised FileNotFoundError"),
                         ("BadAct", "act() raised RuntimeError")):  # fmt: skip
        argv = ["eval", "--adapter", f"{adapters / 'broken.py'}:{spec}", "--env-from",
                adapters / "env_args.json", "--episodes", "2", "--seeds", "0", "--workers",
                "2", "--out", adapters / "ev"]  # fmt: skip
        code, err = _run(capsys, *argv)
        _one_line_error(code, err.splitlines()[-1] if err else err, needle)
        assert not (adapters / "ev").exists()
