"""Training on the HTML report: a run's metrics.jsonl as plots (on a run this test trains),
and success against training samples for several checkpoints of one run, beside the
paper's YRZR curve when the report compares with the paper."""

import base64
import json
import re
from pathlib import Path

import pytest

from dataset_factory import make_dataset
from geopeg.report import curves, html
from geopeg.report.html_lines import Series, _fmt, line_plot
from report_factory import make_eval, parse_html, table_rows


def _svg(img_src: str) -> str:
    return base64.b64decode(img_src.split(",", 1)[1]).decode()


def _figures(doc, section: str) -> dict[str, tuple[str, str]]:
    """caption -> (alt text, SVG) of the figures in a section."""
    out = {}
    for fig in doc.by_id(section).find_all("figure"):
        img = fig.find_all("img")[0]
        out[fig.find_all("figcaption")[0].text()] = (img.attrs["alt"], _svg(img.attrs["src"]))
    return out


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    from geopeg.policies import make_policy_config
    from geopeg.train import TrainConfig, train

    root = tmp_path_factory.mktemp("trained")
    data = make_dataset(root / "d.hdf5", num_demos=4, size=32, views=("top",))
    model = make_policy_config("bc-mlp", encoder="resnet18-slim", encoder_width=4,
                               encoder_pool="avg", image_size=32, shift_pad=0, hidden=(16,),
                               views=("top",))  # fmt: skip
    cfg = TrainConfig(data=data, out=root / "run", model=model, steps=6, batch_size=4,
                      log_every=2, eval_every=3, checkpoint_every=3, threads=1, progress=False)  # fmt: skip
    return Path(train(cfg) or root / "run")


def test_the_page_plots_the_runs_metrics(trained, tmp_path):
    records = [json.loads(x) for x in (trained / "metrics.jsonl").read_text().splitlines()]
    train_recs = [r for r in records if "loss" in r]
    val = [r for r in records if "val_loss" in r]
    assert [r["step"] for r in train_recs] == [2, 4, 6] and [r["step"] for r in val] == [3, 6]
    summary = make_eval(tmp_path / "ev" / "eval")
    s = json.loads(summary.read_text())
    s["label"]["run"] = str(trained)  # the eval of this run
    summary.write_text(json.dumps(s))
    page = html.write_html_report([tmp_path / "ev" / "eval"], tmp_path / "report")
    doc = parse_html(page.read_text())
    figs = _figures(doc, "training")
    assert set(figs) == {"Loss against step", "Learning rate", "Training speed"}
    alt, svg = figs["Loss against step"]
    want = ", ".join(f"{r['step']}: {_fmt(r['loss'])}" for r in train_recs)
    assert f"training loss: {want}" in alt and "(log scale)" in alt
    for part in ("pos_loss", "rot_loss"):  # BC-MLP's parts of its loss
        assert f"{part}: " + ", ".join(f"{r['step']}: {_fmt(r[part])}" for r in train_recs) in alt
    assert (
        "validation loss: " + ", ".join(f"{r['step']}: {_fmt(r['val_loss'])}" for r in val) in alt
    )
    lines = re.findall(r'<polyline points="([^"]+)"', svg)
    assert [len(p.split()) for p in lines] == [3, 3, 3, 2]  # loss, two parts, validation
    lr_alt = figs["Learning rate"][0]
    assert ", ".join(f"{r['step']}: {_fmt(r['lr'])}" for r in train_recs) in lr_alt
    sps = figs["Training speed"][0]
    assert f"6: {_fmt(train_recs[-1]['samples_per_s'])}" in sps
    rel = doc.by_id("training").find_all("p")[0].text()
    assert "metrics.jsonl: 5 records up to step 6" in rel and str(tmp_path) not in rel


def test_no_metrics_says_so(tmp_path):
    make_eval(tmp_path / "e" / "eval")  # its run folder has no metrics.jsonl
    doc = parse_html(html.write_html_report([tmp_path / "e" / "eval"], tmp_path / "r").read_text())
    assert doc.by_id("training").text().startswith("Training No training metrics")


def test_log_axis_leaves_out_what_it_cannot_draw():
    fig = line_plot([Series("a", [1, 2, 3], [0.1, 0.0, float("nan")])], "t", "x", "y", log_y=True)
    alt = parse_html(fig).find_all("img")[0].attrs["alt"]
    assert "a: 1: 0.1" in alt and "nan" not in _svg(parse_html(fig).find_all("img")[0].attrs["src"])


def _curve_grid(root: Path, variation: str) -> Path:
    """A learning-curve grid's published layout: cells/<cell>/eval (the last step) and
    curves/<cell>/step_<N>/ (snapshots), every label naming the same run."""
    cell = f"bc-mlp__resnet18-slim__{variation}__1000"
    points = {1000: root / "curves" / cell / "step_1000", 3000: root / "curves" / cell / "step_3000",
              5000: root / "cells" / cell / "eval"}  # fmt: skip
    for k, (step, folder) in enumerate(points.items()):
        episodes = [("circle", 4, k > 0, 0.002, 0.01, 0.019), ("key", 1, k > 1, 0.003, 0.01, 0.019),
                    ("minus", 2, False, 0.09, 0.3, 0.0), ("plus", 4, True, 0.002, 0.01, 0.019)]  # fmt: skip
        path = make_eval(folder, variation=variation, num_demos=1000, episodes=episodes, videos=0)
        s = json.loads(path.read_text())
        s["label"].update(run="runs/c/cells/x/run", train_step=step, train_samples=step * 32,
                          checkpoint=f"step_{step}" if step < 5000 else "last")  # fmt: skip
        path.write_text(json.dumps(s))
    (root / "grid.json").write_text(json.dumps({"config": {"name": "curves-test"}}))
    return root / "cells"


def test_a_learning_curve_plots_success_against_samples_beside_the_papers(tmp_path):
    cells = _curve_grid(tmp_path / "g", "YRZR")
    make_eval(tmp_path / "g" / "cells" / "other" / "eval", variation="ZR", videos=0)  # no curve
    page = html.write_html_report([cells], tmp_path / "g" / "report", compare_paper="wrist_view")
    doc = parse_html(page.read_text())
    sums = {n: json.loads(p.read_text()) for n, p in
            ((n, next(tmp_path.glob(f"g/*/*/{d}/summary.json")))
             for n, d in ((32000, "step_1000"), (96000, "step_3000"), (160000, "eval")))}  # fmt: skip
    rows = table_rows(doc.by_id("curve-1"))
    assert list(rows) == ["32,000", "96,000", "160,000"]
    for n, s in sums.items():
        ok = s["success"]
        assert rows[f"{n:,}"][2] == f"{ok['mean']:.3f} ± {ok['std']:.3f}"
    ((alt, svg),) = _figures(doc, "curves").values()
    assert "ours, all shapes: 3.2e+04: 0.25" in alt.replace("32000", "3.2e+04")
    # The paper's YRZR curve: objects_yrzr.csv, steps x batch 16 on the same axis, dashed.
    assert "paper, order 4 (dashed): 1.6e+05: 0.025, 3.2e+05: 0.5" in alt
    assert "paper, order 1 (dashed)" in alt and 'stroke-dasharray="6 4"' in svg
    # The cell's own page carries its curve; the cell without one does not.
    pages = {p.name: p.read_text() for p in (tmp_path / "g" / "report" / "cells").glob("*.html")}
    assert sum('id="curve"' in t for t in pages.values()) == 1


def test_without_the_paper_or_off_yrzr_no_paper_curve(tmp_path):
    cells = _curve_grid(tmp_path / "g", "ZR")
    make_eval(tmp_path / "g" / "cells" / "other" / "eval", variation="XT", videos=0)
    page = html.write_html_report([cells], tmp_path / "g" / "report", compare_paper="wrist_view")
    ((alt, _),) = _figures(parse_html(page.read_text()), "curves").values()
    assert "ours, order 4" in alt and "paper" not in alt


def test_paper_batch_is_the_paper_presets():
    from geopeg.train.config import paper_preset

    assert curves.PAPER_BATCH == paper_preset().batch_size  # the x axis of the paper's curve
