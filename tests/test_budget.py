"""One reader of a checkpoint's training budget: what ``checkpoint_budget`` writes into an eval
label, ``label_budget`` reads back, and the learning curves and the HTML report's
success-against-samples plot both read it through ``label_budget``."""

import json
from pathlib import Path

from geopeg.evaluate.run_folder import Budget, checkpoint_budget, label_budget
from geopeg.report import curves
from geopeg.report.html_sources import EvalSource
from geopeg.report.html_training import train_samples

RUN_CONFIG = {"config": {"batch_size": 8, "steps": 30}}


def _summary(folder: Path, label: dict) -> Path:
    folder.mkdir(parents=True)
    summary = {"label": {"policy": "bc-mlp", "variation": "ZR", "num_demos": 4, **label},
               "success": {"mean": 0.5, "std": 0.1}}  # fmt: skip
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder / "summary.json"


def test_the_label_a_checkpoint_gets_reads_back_as_its_budget(tmp_path):
    ckpt = tmp_path / "run" / "checkpoints" / "step_10"
    ckpt.mkdir(parents=True)
    (tmp_path / "run" / "config.json").write_text(json.dumps(RUN_CONFIG))
    (ckpt / "trainer.json").write_text(json.dumps({"step": 10, "train_seconds": 1.5}))
    label = checkpoint_budget(tmp_path / "run", ckpt)
    assert label == {"train_step": 10, "train_samples": 80, "train_seconds": 1.5}
    assert label_budget(label) == Budget(10, 80, 1.5) == label_budget(label, RUN_CONFIG)
    (ckpt / "trainer.json").write_text(json.dumps({"step": 10}))  # written before it kept time
    assert checkpoint_budget(tmp_path / "run", ckpt) == {"train_step": 10, "train_samples": 80}
    assert checkpoint_budget(tmp_path / "run", tmp_path / "nothing") == {}


def test_an_older_label_is_completed_from_the_run_config():
    assert label_budget({"train_step": 10}, RUN_CONFIG) == Budget(10, 80, None)
    assert label_budget({"train_step": 10}) == Budget(10, None, None)  # no batch size known
    assert label_budget({"checkpoint": "last"}, RUN_CONFIG) == Budget(30, 240, None)
    assert label_budget({"checkpoint": "best"}, RUN_CONFIG) == Budget()  # best: step unknown
    assert Budget(30, 240, None).to_label() == {"train_step": 30, "train_samples": 240}


def test_the_curves_and_the_html_plot_read_the_same_samples(tmp_path):
    """A grid's snapshot label without ``train_samples`` and a cell's ``last`` eval without
    any budget: both readers give steps x batch, and the run's --steps for ``last``."""
    cell = "bc-mlp__resnet18__ZR__4"
    (tmp_path / "cells" / cell / "run").mkdir(parents=True)
    (tmp_path / "cells" / cell / "run" / "config.json").write_text(json.dumps(RUN_CONFIG))
    snap = _summary(tmp_path / "curves" / cell / "step_10", {"train_step": 10})
    last = _summary(tmp_path / "cells" / cell / "eval", {"checkpoint": "last"})
    points = curves.load_curves(tmp_path)[cell]
    assert [(p.step, p.samples) for p in points] == [(10, 80), (30, 240)]
    sources = [EvalSource(summary_path=p, summary=json.loads(p.read_text()), episodes=[],
                          eval_config={}, run_config=RUN_CONFIG, env_args={})
               for p in (snap, last)]  # fmt: skip
    assert [train_samples(s) for s in sources] == [p.samples for p in points]


def _curve_grid(root: Path, policy: str, variation: str) -> str:
    """A grid folder with one curve cell: a snapshot at step 10 and the last step's eval."""
    cell = f"{policy}__resnet18__{variation}__4"
    (root / "cells" / cell / "run").mkdir(parents=True)
    (root / "cells" / cell / "run" / "config.json").write_text(json.dumps(RUN_CONFIG))
    label = {"policy": policy, "variation": variation}
    for folder, budget in ((root / "curves" / cell / "step_10", {"train_step": 10}),
                           (root / "cells" / cell / "eval", {"checkpoint": "last"})):  # fmt: skip
        path = _summary(folder, {**label, **budget})
        summary = json.loads(path.read_text())
        summary["by_symmetry_order"] = {"4": {"successes": 3, "episodes": 4},
                                        "1": {"successes": 1, "episodes": 4}}  # fmt: skip
        path.write_text(json.dumps(summary))
    return cell


def test_report_curves_puts_several_grids_on_one_plot_a_variation(tmp_path):
    """``geopeg report --curves``: two grids' learners on YRZR share curve_YRZR.png and one
    table; a folder without snapshots, or a cell in two grids, is refused before writing."""
    import pytest

    from geopeg.errors import GeopegError
    from geopeg.report.results import ReportConfig, write_report

    _curve_grid(tmp_path / "a", "bc-mlp", "YRZR")
    _curve_grid(tmp_path / "b", "diffusion", "YRZR")
    md = write_report(ReportConfig(out=tmp_path / "out", results=(tmp_path / "a", tmp_path / "b"),
                                   curves=True))  # fmt: skip
    text = md.read_text()
    assert "bc-mlp / YRZR x 4 @ 0k (10 steps)" in text and "diffusion / YRZR x 4" in text
    assert text.count(" / YRZR x 4 @ ") == 4  # two points a run
    assert (tmp_path / "out" / "curve_YRZR.png").stat().st_size > 5000
    assert (tmp_path / "out" / "curve_YRZR_by_order.png").stat().st_size > 5000
    assert "| 0.250 | 0.750 |" in text  # order 1 and order 4, pooled
    assert sorted(p.name for p in (tmp_path / "out").glob("curve_*")) == [
        "curve_YRZR.png", "curve_YRZR_by_order.png"]  # fmt: skip
    (tmp_path / "empty").mkdir()
    with pytest.raises(GeopegError, match="empty has no evaluated snapshots"):
        write_report(ReportConfig(out=tmp_path / "o2", results=(tmp_path / "empty",), curves=True))
    _curve_grid(tmp_path / "c", "bc-mlp", "YRZR")
    with pytest.raises(GeopegError, match="more than one of"):
        write_report(ReportConfig(out=tmp_path / "o3", results=(tmp_path / "a", tmp_path / "c"),
                                  curves=True))  # fmt: skip
    assert not (tmp_path / "o3").exists()
