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
