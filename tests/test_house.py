"""House rules a contributor relies on: libraries leave the matplotlib backend alone, configs
reject unknown keys, one definition per shared constant/helper, and delta policies invert
exactly."""

import ast
import json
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
from geopeg.objects.catalogue import ShowConfig, run_show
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
    from geopeg.evaluate.run_folder import run_label
    from geopeg.train.config import preset

    data = make_dataset(tmp_path / "d.hdf5", num_demos=4, length=(3, 4), size=8)
    with h5py.File(data, "a") as f:  # a half-written demo (no num_samples) does not count
        f["data"].create_group("demo_9")
    cfg = preset("cpu")
    cfg.data, cfg.seed = data, 7
    save_config(cfg, tmp_path / "run" / "config.json")
    label = run_label(tmp_path / "run")
    assert label == {"encoder": "resnet18-slim", "policy": "bc-mlp", "preset": "cpu",
                     "seed": 7, "num_demos": 4}  # fmt: skip
    assert run_label(tmp_path / "nothing")["num_demos"] is None


# --- point 12 ---------------------------------------------------------------------------


def _trees() -> dict[str, ast.Module]:
    return {f: ast.parse(text) for f, text in _sources().items()}


def _literal_tuples(tree: ast.AST) -> list[tuple]:
    """Every tuple or list literal made only of constants."""
    return [
        tuple(e.value for e in node.elts)
        for node in ast.walk(tree)
        if isinstance(node, ast.Tuple | ast.List) and node.elts
        and all(isinstance(e, ast.Constant) for e in node.elts)
    ]  # fmt: skip


def _defines(tree: ast.AST, name: str) -> bool:
    """Whether a module defines (def, or assigns at top level) ``name``."""
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef) and node.name == name:
            return True
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            return True
    return False


def _imports_from(tree: ast.AST, name: str) -> set[str]:
    """The modules a module imports ``name`` from (``from M import name``)."""
    return {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
            for a in node.names if a.name == name}  # fmt: skip


def _calls(tree: ast.AST, attr: str) -> bool:
    """Whether a module calls ``<something>.attr(...)``."""
    return any(isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
               and n.func.attr == attr for n in ast.walk(tree))  # fmt: skip


def test_shared_constants_and_helpers_are_defined_once():
    """Read from the code's syntax, not its spelling: each shared constant is written out and
    each helper defined in one module; the others import it from there."""
    trees = _trees()
    views = [f for f, t in trees.items() if any(set(v) == {"top", "left_wrist", "right_wrist"}
                                                for v in _literal_tuples(t))]  # fmt: skip
    assert views == ["sim/layout.py"] and _defines(trees["sim/layout.py"], "VIEWS")
    paper = [f for f, t in trees.items()
             if any({"XT", "ZT", "YR", "ZR"} <= set(v) for v in _literal_tuples(t))]  # fmt: skip
    assert paper == ["envs/config.py"]
    for name, home, module in (("plain", "provenance.py", "geopeg.provenance"),
                               ("shape_key", "evaluate/results.py", "geopeg.evaluate.results"),
                               ("save_video", "video.py", "geopeg.video")):  # fmt: skip
        defined = [f for f, t in trees.items() if _defines(t, name) or _defines(t, f"_{name}")]
        assert defined == [home], name
        sources = set().union(*(_imports_from(t, name) for t in trees.values()))
        assert sources <= {module, module.rsplit(".", 1)[0]}, (name, sources)
    writers = [f for f, t in trees.items() if _calls(t, "mimsave") or _calls(t, "get_writer")]
    assert writers == ["video.py"]
    order = [f for f, t in trees.items() if any(
        isinstance(n, ast.Attribute) and n.attr == "index" and isinstance(n.value, ast.Name)
        and n.value.id == "SHAPE_ORDER" for n in ast.walk(t))]  # fmt: skip
    assert order == ["evaluate/results.py"]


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


# The shared base modules: any stage may import them, they import no stage.
BASE = ("geometry", "errors", "validate", "paths", "provenance", "resume", "parallel", "video")


def _stage(module: str) -> str | None:
    """A geopeg module's stage (``base`` for the shared top-level modules; ``package`` for
    ``geopeg`` itself), else None. An unplaced top-level module is its own name: it fails."""
    parts = module.split(".")
    if parts[0] != "geopeg":
        return None
    if len(parts) == 1 or parts[1].startswith("__"):  # geopeg, its __init__/__version__
        return "package"
    return "base" if parts[1] in BASE else parts[1]


def _imported(module: str, is_package: bool, node: ast.AST) -> list[str]:
    """The absolute module names one import statement of ``module`` names (relative ones
    resolved against it)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if not isinstance(node, ast.ImportFrom):
        return []
    if node.level == 0:
        base = node.module or ""
    else:
        parts = module.split(".")
        base = ".".join(parts[: len(parts) - node.level + (1 if is_package else 0)])
        base = f"{base}.{node.module}" if node.module else base
    return [f"{base}.{a.name}" for a in node.names]  # a submodule or a name: same stage


def upward_imports(sources: dict[str, str]) -> list[str]:
    """``"M imports N"`` for every import (function-local ones too) that goes from a stage to
    a later one, from the base to any stage, or from/to a module placed nowhere."""
    found = []
    for path, text in sources.items():
        rel = Path(path).with_suffix("")
        is_package = rel.name == "__init__"
        module = ".".join(("geopeg", *(rel.parent.parts if is_package else rel.parts)))
        me = _stage(module)
        if me not in (*STAGES, "base", "package"):
            found.append(f"{module} is placed in no stage")
        for node in ast.walk(ast.parse(text)):
            for name in _imported(module, is_package, node):
                other = _stage(name)
                if other in (None, "base", me):
                    continue
                if me == "package" and other != "package":
                    continue  # geopeg/__init__.py may name the stages it documents
                if other not in STAGES or me not in (*STAGES, "base"):
                    continue  # said once above, for the module placed in no stage
                if me == "base" or STAGES.index(other) > STAGES.index(me):
                    found.append(f"{module} imports {name}")
    return found


def test_no_module_imports_a_later_stage():
    """The whole package's import graph follows the stage order, cli.py on top."""
    assert upward_imports(_sources()) == []


def test_the_import_walk_finds_each_kind_of_wrong_import():
    """upward_imports is not vacuous: an upward absolute, relative or function-local import,
    a base module importing a stage and an unplaced module are all found; a downward
    absolute or relative import and the cli importing a stage are not."""
    bad = {
        "data/reader.py": "from geopeg.train.loop import train",
        "policies/x.py": "def f():\n    from ..evaluate import rollout",
        "objects/y.py": "from . import shapes\nimport geopeg.cli",
        "geometry.py": "from geopeg.envs import config",
        "newthing.py": "import numpy",
        "sim/z.py": "from geopeg import newthing",
    }
    assert set(upward_imports(bad)) == {
        "geopeg.data.reader imports geopeg.train.loop.train",
        "geopeg.policies.x imports geopeg.evaluate.rollout",
        "geopeg.objects.y imports geopeg.cli",
        "geopeg.geometry imports geopeg.envs.config",
        "geopeg.newthing is placed in no stage",
    }
    assert upward_imports({"train/ok.py": "from geopeg.data import reader\nfrom . import state",
                           "cli.py": "from geopeg.pipeline import grid"}) == []  # fmt: skip
