"""House rules a contributor relies on: libraries leave the matplotlib backend alone, configs
reject unknown keys, one definition per shared constant/helper, and delta policies invert
exactly."""

import json
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from dataset_factory import make_dataset
from geopeg import geometry
from geopeg.errors import GeopegError
from geopeg.provenance import plain, save_config

SRC = Path(__file__).resolve().parents[1] / "src" / "geopeg"


def _sources() -> dict[str, str]:
    return {str(p.relative_to(SRC)): p.read_text() for p in SRC.rglob("*.py")}


# --- point 11 ---------------------------------------------------------------------------


def test_library_plots_keep_the_callers_matplotlib_backend(tmp_path):
    code = f"""
import matplotlib
matplotlib.use("svg")
from geopeg.objects.cli import ShowConfig, run_show
from geopeg.report import plots
from geopeg.report.entries import Entry
plots.plot_by_variation([Entry("m", "XT", 10, 0.5, 0.1)], r"{tmp_path / "v.png"}")
run_show(ShowConfig(out=__import__("pathlib").Path(r"{tmp_path / "s.png"}"), shapes=("plus",)))
print(matplotlib.get_backend())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == "svg"
    assert (tmp_path / "v.png").stat().st_size > 0 and (tmp_path / "s.png").stat().st_size > 0


def test_train_config_from_dict_rejects_unknown_keys():
    from geopeg.provenance import config_to_dict
    from geopeg.train.config import config_from_dict, preset

    d = config_to_dict(preset("cpu"))
    assert config_from_dict(d) == preset("cpu")
    with pytest.raises(GeopegError, match=r"unknown TrainConfig field\(s\) \['stesp'\]"):
        config_from_dict({**d, "stesp": 10})


def test_run_label_reads_the_typed_config_and_counts_complete_demos(tmp_path):
    from geopeg.evaluate.cli import run_label
    from geopeg.train.config import preset

    data = make_dataset(tmp_path / "d.hdf5", num_demos=4, length=(3, 4), size=8)
    with h5py.File(data, "a") as f:  # a half-written demo (no num_samples) does not count
        f["data"].create_group("demo_9")
    cfg = preset("cpu")
    cfg.data = data
    save_config(cfg, tmp_path / "run" / "config.json")
    label = run_label(tmp_path / "run")
    assert label == {"encoder": "resnet18-slim", "policy": "bc-mlp", "preset": "cpu",
                     "num_demos": 4}  # fmt: skip
    assert run_label(tmp_path / "nothing")["num_demos"] is None


# --- point 12 ---------------------------------------------------------------------------


def test_shared_constants_and_helpers_are_defined_once():
    src = _sources()
    views = [f for f, s in src.items() if '("top", "left_wrist", "right_wrist")' in s]
    assert views == ["sim/layout.py"]
    paper = [f for f, s in src.items() if re.search(r'"XT", "ZT", "YR", "ZR"', s)]
    assert paper == ["envs/config.py"]
    plains = [f for f, s in src.items() if re.search(r"^def _?plain\(", s, re.M)]
    assert plains == ["provenance.py"]
    writers = [f for f, s in src.items() if "imageio" in s and "mimsave" in s]
    assert writers == ["video.py"]
    keys = [f for f, s in src.items() if "SHAPE_ORDER.index" in s]
    assert keys == ["evaluate/results.py"]


def test_one_shape_order_for_summaries_tables_and_plots():
    from geopeg.evaluate.results import shape_key
    from geopeg.report.tables import objects_table

    names = ["key", "circle45", "zzz", "circle", "plus"]
    assert sorted(names, key=shape_key) == ["circle", "circle45", "plus", "key", "zzz"]
    cell = {"mean": 1.0, "std": 0.0}
    summary = {"label": {"model": "m", "variation": "XT", "num_demos": 3},
               "success": cell, "by_shape": {n: cell for n in names}}  # fmt: skip
    rows = objects_table([summary]).rows
    assert rows[: len(names)] == ["circle", "circle45", "plus", "key", "zzz"]


def test_plain_makes_env_info_and_hdf5_attrs_json_able(tmp_path):
    value = {1: np.float32(0.5), "a": (np.int64(3), b"xt"), "p": tmp_path, "arr": np.eye(2)}
    got = plain(value)
    assert got == {"1": 0.5, "a": [3, "xt"], "p": str(tmp_path), "arr": [[1, 0], [0, 1]]}
    assert json.loads(json.dumps(got)) == got


def test_save_video_refuses_a_zero_frame_rate(tmp_path):
    from geopeg.video import save_video

    frames = [np.zeros((8, 8, 3), np.uint8)] * 2
    with pytest.raises(GeopegError, match="give a rate >= 1"):
        save_video(frames, tmp_path / "v.gif", 0)
    assert save_video(frames, tmp_path / "v.gif", 5).stat().st_size > 0


# --- point 14: the delta policy inverts its prediction exactly --------------------------


def test_delta_policy_turns_a_known_delta_into_that_absolute_target():
    import torch

    from geopeg.policies import compute_stats, make_policy

    p = make_policy(encoder="resnet18-slim", encoder_width=8, image_size=32, hidden=(16,),
                    views=("top",), action="delta", load_weights=False)  # fmt: skip
    rng = np.random.default_rng(0)
    pose = np.tile(np.r_[0.1, 0.0, 0.4, 1, 0, 0, 0, 1, 0], 2)
    prop = pose + 0.01 * rng.normal(size=(16, 18))
    stats = compute_stats(prop, prop + 0.01, "delta")
    d = np.array([0.01, -0.02, 0.03, -0.01, 0.02, 0.005], np.float32)
    stats["pos_mean"] = d  # the network's zero output now means "move by d, do not turn"
    p.set_normalization(stats)
    last = [m for m in p.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0, 0, 0, 1, 0, 0, 0, 1, 0] * 2, dtype=torch.float32))
    p.eval()
    obs = {"top": rng.integers(0, 256, (32, 32, 3), dtype=np.uint8),
           "proprio": prop[3].astype(np.float32)}  # fmt: skip
    a = p.act(obs)
    delta = np.r_[d[:3], 1, 0, 0, 0, 1, 0, d[3:], 1, 0, 0, 0, 1, 0]
    want = geometry.absolute_from_delta(obs["proprio"].astype(np.float64), delta)
    np.testing.assert_allclose(a, want, atol=1e-5)
    # Zero delta: the target is the current pose itself (its rotation orthonormalised).
    stats["pos_mean"] = np.zeros(6, np.float32)
    p.set_normalization(stats)
    here = obs["proprio"].astype(np.float64).copy()
    for arm in (here[:9], here[9:]):
        arm[3:9] = geometry.matrix_to_6d(geometry.gram_schmidt(arm[3:9]))
    np.testing.assert_allclose(p.act(obs), here, atol=1e-5)


# --- the stage order ---------------------------------------------------------------------
STAGES = ("objects", "sim", "envs", "expert", "data", "policies", "train", "evaluate", "probe",
          "report", "pipeline", "cli")  # fmt: skip


def _stage(module: str) -> str | None:
    """A geopeg module's stage (``base`` for the shared top-level modules), else None."""
    parts = module.split(".")
    if parts[0] != "geopeg" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in STAGES else "base"


def test_no_module_imports_a_later_stage():
    """Every import statement (function-local ones too) of every module goes to its own
    stage, an earlier one or the base; the base imports no stage."""
    import ast

    upward = []
    for path in SRC.rglob("*.py"):
        module = ".".join(path.relative_to(SRC.parent).with_suffix("").parts)
        me = _stage(module.removesuffix(".__init__"))
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                other = _stage(name)
                if other in (None, "base", me):
                    continue
                if me == "base" or STAGES.index(other) > STAGES.index(me):
                    upward.append(f"{module} imports {name}")
    assert upward == []
