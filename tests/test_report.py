"""Reports: the paper's tables from its CSVs and from our results files."""

import itertools
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from geopeg.errors import GeopegError
from geopeg.evaluate.results import EpisodeResult, read_jsonl, summarize
from geopeg.report import (
    PAPER_MODELS,
    display_model,
    load_paper,
    load_results,
    load_wide_csv,
    models_table,
    objects_table,
    paper_report,
    parse_header,
    results_report,
)
from geopeg.report.cli import main as report_main
from geopeg.report.entries import summary_entry
from geopeg.report.failures import MODES, count_modes
from geopeg.report.tables import PAPER_BEST, paper_best_table
from report_factory import EPISODES, make_eval


def _row(md: str, name: str) -> list[str]:
    for line in md.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] == name:
            return cells[1:]
    raise AssertionError(f"row {name!r} not in\n{md}")


def test_parse_header():
    assert parse_header("XT (100)") == ("XT", 100, False)
    assert parse_header("XZTYZR (10000) std") == ("XZTYZR", 10000, True)
    assert parse_header("YZTYZR (1000)") == ("XZTYZR", 1000, False)  # the paper's typo
    assert parse_header("20000") == ("20000", None, False)


def test_display_names_match_paper_rows():
    keys = ["resnet18", "resnet50", "imagenet-resnet50", "r3m-resnet50", "clip-resnet50",
            "imagenet-vit-b16", "clip-vit-b16", "mae-vit-b16"]  # fmt: skip
    assert [display_model(k) for k in keys] == list(PAPER_MODELS)
    assert display_model("resnet18-slim") != "Non-pretrained ResNet-18"
    assert display_model("my-model") == "my-model"


def test_table1_from_paper_csv():
    """Table I: wrist_view.csv at 100 demos, XT ZT YR ZR, rows in the paper's order."""
    t = models_table(load_paper("wrist_view"), ["XT", "ZT", "YR", "ZR"], 100)
    assert t.rows == list(PAPER_MODELS)
    assert t.columns == ["XT", "ZT", "YR", "ZR"]
    md = t.to_markdown()
    # Specific cells of the paper's Table I.
    r50 = ["**1.000**", "1.000", "**1.000**", "**0.825**"]  # ZT: all 1.000, none stands out
    assert _row(md, "Non-pretrained ResNet-50") == r50
    assert _row(md, "Non-pretrained ResNet-18")[3] == "0.775"  # not the ZR max
    assert _row(md, "R3M ResNet-50") == ["0.950", "1.000", "**1.000**", "0.275"]
    assert _row(md, "ImageNet ViT-B/16") == ["0.950", "1.000", "0.975", "0.450"]
    assert _row(md, "MAE ViT-B/16")[2:] == ["0.925", "0.350"]
    # Exactly one bold cell in ZR (0.825), all six 1.000s bold in XT.
    zr = [_row(md, m)[3] for m in PAPER_MODELS]
    assert sum(c.startswith("**") for c in zr) == 1
    xt = [_row(md, m)[0] for m in PAPER_MODELS]
    assert sum(c.startswith("**") for c in xt) == 6
    assert not any(_row(md, m)[1].startswith("**") for m in PAPER_MODELS)  # ZT: all 1.000


def test_table2_latex_bold_and_booktabs():
    t = models_table(load_paper("wrist_view"), ["XTZR", "ZTZR", "YRZR", "XZTYZR"], 1000)
    tex = t.to_latex()
    for word in (r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}{lllll}"):
        assert word in tex
    line = next(x for x in tex.splitlines() if x.startswith("Non-pretrained ResNet-18"))
    assert line.count(r"\textbf{") == 4 and r"\textbf{0.825}" in line and r"\textbf{0.275}" in line
    line = next(x for x in tex.splitlines() if x.startswith("CLIP ResNet-50"))
    assert r"\textbf" not in line and "0.500 & 0.575 & 0.250 & 0.150" in line


def test_paper_report_writes_every_format(tmp_path):
    path = paper_report("wrist_view", tmp_path)
    names = {p.name for p in tmp_path.iterdir()}
    for name in ("single_100", "combos_1000", "full"):
        assert {f"{name}.md", f"{name}.csv", f"{name}.tex"} <= names
    assert {"vs_demos.png", "by_variation_100.png"} <= names
    assert (tmp_path / "vs_demos.png").read_bytes()[:4] == b"\x89PNG"
    # The written CSV round-trips to the same numbers as the paper's.
    again = {
        (e.model, e.variation, e.num_demos): e.mean for e in load_wide_csv(tmp_path / "full.csv")
    }
    paper = {(e.model, e.variation, e.num_demos): e.mean for e in load_paper("wrist_view")}
    assert again == paper
    assert "0.825" in path.read_text()


def test_unknown_paper_table_lists_names():
    with pytest.raises(GeopegError, match="wrist_view"):
        load_paper("wrist")


def _summary(model, variation, n, rates, shapes=("circle", "key"), policy=None):
    """A summary whose seed runs have the given success rates (10 episodes each)."""
    res = []
    for s, rate in zip((0, 100, 200), rates, strict=False):
        for i in range(10):
            shape = shapes[i % len(shapes)]
            res.append(EpisodeResult(s, i, i, shape, 4 if shape == "circle" else 1, "left", {},
                                     i < round(rate * 10), 0.0, 0.0, 5))  # fmt: skip
    label = {"model": model, "variation": variation, "num_demos": n}
    return summarize(res, label | ({"policy": policy} if policy else {}))


def test_table1_layout_from_results_files(tmp_path):
    """Our summary.json files land in the paper's Table I layout, beside the paper's numbers."""
    rates = {("resnet18", "XT"): (1.0, 0.9, 1.0), ("resnet18", "ZR"): (0.7, 0.8, 0.6),
             ("clip-resnet50", "XT"): (0.5, 0.5, 0.5), ("clip-resnet50", "ZR"): (0.9, 0.9, 0.9)}  # fmt: skip
    for (enc, var), r in rates.items():
        d = tmp_path / "res" / f"{enc}-{var}"
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(_summary(enc, var, 100, r)))
    report = results_report([tmp_path / "res"], tmp_path / "out", compare_paper="wrist_view")
    md = (tmp_path / "out" / "single_100.md").read_text()
    assert md.splitlines()[0] == "| Model | XT | ZR |"
    # Ours carry their std over the seed runs (population std of the three rates).
    assert _row(md, "Non-pretrained ResNet-18") == ["**0.967 ± 0.047**", "0.700 ± 0.082"]
    assert _row(md, "CLIP ResNet-50") == ["0.500 ± 0.000", "**0.900 ± 0.000**"]
    cmp_md = (tmp_path / "out" / "single_100_vs_paper.md").read_text()
    expected = ["**0.967 ± 0.047**", "1.000", "0.700 ± 0.082", "**0.775**"]  # paper XT: 1.000
    assert _row(cmp_md, "Non-pretrained ResNet-18") == expected
    assert _row(cmp_md, "CLIP ResNet-50")[3] == "0.625"
    # Table III layout for one model: per shape mean ± std across seed runs.
    obj = (tmp_path / "out" / "objects_non-pretrained-resnet-18_100.md").read_text()
    assert _row(obj, "circle")[0] == "1.00 ± 0.00"
    assert "all" in obj and "report.md" == report.name
    entries, summaries = load_results([tmp_path / "out" / "full.csv"])
    assert {(e.model, e.variation): round(e.mean, 3) for e in entries}[
        ("CLIP ResNet-50", "ZR")
    ] == 0.9
    assert summaries == []


def test_objects_table_mean_std():
    s1 = _summary("resnet18", "XTZR", 1000, (1.0, 0.5, 0.0))
    t = objects_table([s1])
    assert t.rows[-1] == "all" and t.rows[:2] == ["circle", "key"]
    c = t.cells[("all", "XTZR")]
    assert math.isclose(c.mean, 0.5) and math.isclose(c.std, math.sqrt(1 / 6))
    assert re.fullmatch(r"0\.50 ± 0\.41", t.text("all", "XTZR"))


def test_cli_requires_one_source(tmp_path):
    with pytest.raises(GeopegError, match="--results"):
        report_main(["--out", str(tmp_path)])
    assert report_main(["--paper", "top_view", "--out", str(tmp_path), "--no-plots"]) == 0
    assert _row((tmp_path / "single_100.md").read_text(), "ImageNet ResNet-50") == [
        "0.625", "0.975", "0.300", "0.550"]  # fmt: skip


def test_slim_variant_is_compared_with_its_full_paper_model(tmp_path):
    d = tmp_path / "res" / "a"
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps(_summary("resnet18-slim", "ZR", 100, (0.5, 0.6))))
    results_report(
        [tmp_path / "res"], tmp_path / "out", compare_paper="wrist_view", with_plots=False
    )
    md = (tmp_path / "out" / "single_100_vs_paper.md").read_text()
    assert md.splitlines()[0] == "| Model | ZR | ZR paper |"
    assert _row(md, "Non-pretrained ResNet-18 (slim)") == ["0.550 ± 0.050", "0.775"]  # no bold
    csv_head = (tmp_path / "out" / "single_100.csv").read_text().splitlines()[0]
    assert csv_head == "Model,ZR (100),ZR (100) std"  # re-loadable paper-CSV header
    (again,) = load_wide_csv(tmp_path / "out" / "single_100.csv")
    assert (again.mean, again.std) == pytest.approx((0.55, 0.05))


def test_two_results_for_one_cell_are_refused(tmp_path):
    for name in ("a", "b"):
        d = tmp_path / name
        d.mkdir()
        (d / "summary.json").write_text(json.dumps(_summary("resnet18", "XT", 100, (1.0,))))
    with pytest.raises(GeopegError, match="both hold Non-pretrained ResNet-18 / XT / 100"):
        load_results([tmp_path])


def _write_summaries(root, specs):
    """One folder with a summary.json per (encoder, policy, variation, demos, rates)."""
    for k, (enc, policy, var, n, rates) in enumerate(specs):
        d = root / f"{k}-{enc}-{policy}-{var}-{n}"
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(_summary(enc, var, n, rates, policy=policy)))


def _paper_max(paper, var, n):
    return max(e.mean for e in paper if e.variation == var and e.num_demos == n)


def _paper_cell(paper, model, var, n):
    return next(e.mean for e in paper if (e.model, e.variation, e.num_demos) == (model, var, n))


def test_vs_paper_best_adds_the_paper_best_and_our_encoder_rows(tmp_path):
    slim = "Non-pretrained ResNet-18 (slim)"
    diff = f"{slim}, Diffusion Policy"
    _write_summaries(tmp_path / "res", [
        ("resnet18-slim", "bc-mlp", "XT", 100, (0.9, 1.0)),
        ("resnet18-slim", "bc-mlp", "ZR", 100, (0.5, 0.6)),
        ("resnet18-slim", "diffusion", "ZR", 100, (0.3, 0.3)),
        ("resnet18-slim", "diffusion", "XTZR", 1000, (0.2, 0.4)),
    ])  # fmt: skip
    out = tmp_path / "out"
    report = results_report([tmp_path / "res"], out, compare_paper="wrist_view", with_plots=False)
    paper = load_paper("wrist_view")
    md = (out / "single_100_vs_paper_best.md").read_text()
    rows = [line.split("|")[1].strip() for line in md.splitlines()[2:]]
    # Two of our rows map to the paper's ResNet-18: its row comes once, after the best row.
    assert rows == [slim, diff, PAPER_BEST, "paper, Non-pretrained ResNet-18"]
    best = [_paper_max(paper, v, 100) for v in ("XT", "ZR")]
    assert best == [1.0, 0.825]  # ZR: ResNet-50's 0.825, not ResNet-18's 0.775
    assert _row(md, PAPER_BEST) == [f"{x:.3f}" for x in best]
    r18 = [_paper_cell(paper, "Non-pretrained ResNet-18", v, 100) for v in ("XT", "ZR")]
    assert _row(md, "paper, Non-pretrained ResNet-18") == [f"{x:.3f}" for x in r18]
    assert r18[1] != best[1]
    assert _row(md, slim) == ["0.950 ± 0.050", "0.550 ± 0.050"]
    assert _row(md, diff) == ["–", "0.300 ± 0.000"]
    assert "**" not in md  # bold off for this table
    # The diffusion row has no paper number of its own beside it.
    vs_paper = (out / "single_100_vs_paper.md").read_text()
    assert _row(vs_paper, diff) == ["–", "–", "0.300 ± 0.000", "–"]
    combos = (out / "combos_1000_vs_paper_best.md").read_text()
    assert _row(combos, diff) == ["0.300 ± 0.100"]
    assert _row(combos, PAPER_BEST) == [f"{_paper_max(paper, 'XTZR', 1000):.3f}"]
    title = "Success rates, 100 demonstrations, beside the paper's best"
    assert f"## {title} (`single_100_vs_paper_best`)" in report.read_text()
    csv_entries = load_wide_csv(out / "single_100_vs_paper_best.csv")
    again = {(e.model, e.variation): e.mean for e in csv_entries}
    assert again[(PAPER_BEST, "ZR")] == 0.825 and again[(diff, "ZR")] == 0.3
    tex = (out / "combos_1000_vs_paper_best.tex").read_text()
    body = tex.split(r"\midrule")[1].split(r"\bottomrule")[0]
    assert r"paper, best encoder & 0.825 \\" in body and r"\textbf" not in body


def test_by_variation_plot_draws_the_papers_best_across_each_variation(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from geopeg.report import plots

    figs = {}
    monkeypatch.setattr(plots, "_save", lambda fig, path: figs.setdefault(Path(path).name, fig))
    _write_summaries(tmp_path / "res", [
        ("resnet18-slim", "bc-mlp", "ZR", 100, (0.5, 0.6)),
        ("resnet18-slim", "bc-mlp", "XTZR", 1000, (0.2, 0.4)),
        ("resnet18-slim", "bc-mlp", "YRZR", 1000, (0.1, 0.1)),
    ])  # fmt: skip
    paper = load_paper("wrist_view")
    for compare in ("wrist_view", None):
        figs.clear()
        where = [tmp_path / "res", tmp_path / f"out-{compare}"]
        if compare is None:  # paths as strings work too
            where = list(map(str, where))
        results_report([where[0]], where[1], compare_paper=compare)
        for name, variations in (("by_variation_100.png", ["ZR"]),
                                 ("by_variation_1000.png", ["XTZR", "YRZR"])):  # fmt: skip
            (ax,) = figs[name].axes
            lines = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
            if compare is None:
                assert lines == []
                continue
            n = int(name.split("_")[2].split(".")[0])
            # One dashed line a variation, centred on its group of bars, at the paper's best.
            assert [tuple(ln.get_ydata()) for ln in lines] == [
                (_paper_max(paper, v, n),) * 2 for v in variations
            ]
            assert [float(np.mean(ln.get_xdata())) for ln in lines] == list(range(len(variations)))
            assert PAPER_BEST in [t.get_text() for t in ax.get_legend().get_texts()]
    plt.close("all")


def test_paper_best_table_keeps_std_and_skips_encoders_the_paper_lacks():
    s = [_summary("my-encoder", "ZR", 100, (0.5, 0.7)), _summary("clip-resnet50", "ZR", 100, (1,))]
    ours = models_table([summary_entry(x) for x in s], ["ZR"], 100, with_std=True)
    t = paper_best_table(ours, load_paper("wrist_view"), 100)
    assert t.rows == ["CLIP ResNet-50", "my-encoder", PAPER_BEST, "paper, CLIP ResNet-50"]
    assert t.text("my-encoder", "ZR") == "0.600 ± 0.100"
    assert t.cells[(PAPER_BEST, "ZR")].mean == 0.825
    assert t.cells[("paper, CLIP ResNet-50", "ZR")].mean == 0.625
    assert paper_best_table(ours, load_paper("wrist_view"), 10000).rows == ours.rows


def test_failures_table_counts_each_mode_per_model_and_variation(tmp_path):
    res = tmp_path / "res"
    crafted = [
        ("key", 1, False, 0.09, 0.2, 0.0),  # wrong turn: 0.2 rad = 11.5 deg
        ("circle", 4, True, 0.002, math.radians(1.0), 0.019),  # success
        ("key", 1, False, 0.08, math.radians(2.0), 0.0),  # timeout: 8 cm off, never at the hole
    ]
    a = make_eval(res / "a" / "eval", variation="XT", videos=0, episodes=crafted)
    b = make_eval(res / "b" / "eval", variation="ZR", videos=0, policy="diffusion")
    cfg = json.loads((b.parent / "eval_config.json").read_text())
    cfg["env_config"]["physics"] = "kinematic"  # no contact: the stalled peg is a timeout
    (b.parent / "eval_config.json").write_text(json.dumps(cfg))
    (res / "c").mkdir()  # a summary without episodes.jsonl: no failures row, no error
    (res / "c" / "summary.json").write_text(json.dumps(_summary("clip-resnet50", "XT", 100, (1,))))
    report = results_report([res], tmp_path / "out", with_plots=False)
    out = tmp_path / "out"
    md = (out / "failures_100.md").read_text()
    assert md.splitlines()[0] == "| Model / variation | " + " | ".join(MODES) + " | episodes |"
    ra = "Non-pretrained ResNet-18 (slim) / XT"
    rb = "Non-pretrained ResNet-18 (slim), Diffusion Policy / ZR"
    expected = {"success": 1, "wrong turn": 1, "lateral miss": 0, "jam": 0, "timeout": 1}
    assert count_modes(read_jsonl(a.parent / "episodes.jsonl")) == expected
    assert _row(md, ra) == ["1", "1", "0", "0", "1", "3"]
    kin = count_modes(read_jsonl(b.parent / "episodes.jsonl"), "kinematic")
    assert kin["jam"] == 0 and count_modes(read_jsonl(b.parent / "episodes.jsonl"))["jam"] == 1
    assert _row(md, rb) == [str(kin[m]) for m in MODES] + [str(len(EPISODES))]
    rows = [line.split("|")[1].strip() for line in md.splitlines()[2:]]
    assert rows == [ra, rb]  # CLIP ResNet-50 (no episodes) skipped
    for row, summary in ((ra, a), (rb, b)):
        cells = [int(c) for c in _row(md, row)]
        assert sum(cells[:-1]) == cells[-1] == json.loads(summary.read_text())["episodes"]
    assert f"{ra},1,1,0,0,1,3" in (out / "failures_100.csv").read_text().splitlines()
    assert r"1 & 1 & 0 & 0 & 1 & 3 \\" in (out / "failures_100.tex").read_text()
    assert "(`failures_100`)" in report.read_text()


def test_turn_needed_matches_the_task_geometry_and_splits_successes(tmp_path):
    """The closed-form rule agrees with the task's insert targets for every shape and pair
    of quarter turns; load_turn_counts splits successes by it (None without any turn)."""
    import math

    from geopeg import geometry as g
    from geopeg.envs import task
    from geopeg.evaluate.results import EpisodeResult
    from geopeg.objects import SHAPES, ObjectSpec, make_shape
    from geopeg.report.failures import load_turn_counts, turn_needed
    from geopeg.sim.layout import R_INSERT

    spec = ObjectSpec()
    for name, peg_arm in itertools.product(SHAPES, ("left", "right")):
        shape = make_shape(name)
        hole_arm = "right" if peg_arm == "left" else "left"
        for zp, zh in itertools.product(range(4), repeat=2):
            grasp = {peg_arm: {"xt": 0.0, "zt": 0.0, "yr": 0.0, "zr": zp},
                     hole_arm: {"xt": 0.0, "zt": 0.0, "yr": 0.0, "zr": zh}}  # fmt: skip
            ep = task.Episode(shape, peg_arm, grasp)
            ee = task.insert_targets(ep, spec, 0.0, "relative")[peg_arm]
            # The turn the peg arm must make away from its nominal insert orientation.
            geometric = g.rotation_angle(R_INSERT[peg_arm].T @ ee[:3, :3]) > math.radians(5)
            r = EpisodeResult(0, 0, 0, name, shape.symmetry_order, peg_arm, grasp, True, 0, 0, 1)
            assert turn_needed(r) == geometric, (name, peg_arm, zp, zh)

    def ep(i, zr, success):
        grasp = {"left": {"zr": zr}, "right": {"zr": 0}}
        return EpisodeResult(0, i, i, "key", 1, "left", grasp, success, 0.0, 0.0, 5)

    eps = [ep(0, 0, True), ep(1, 0, False), ep(2, 1, False), ep(3, 2, True)]
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(e.to_dict()) + "\n" for e in eps))
    assert load_turn_counts(tmp_path) == {"no turn needed": (1, 2), "turn needed": (1, 2)}
    unturned = [ep(i, 0, True) for i in range(3)]
    (tmp_path / "episodes.jsonl").write_text(
        "".join(json.dumps(e.to_dict()) + "\n" for e in unturned)
    )
    assert load_turn_counts(tmp_path) is None


def test_training_seeds_table_puts_both_spreads_beside_the_mean(tmp_path):
    """Three trained models of one cell (label train_seed 0/1/2): the mean over them, the
    population and sample std over them, and the mean of their eval-seed-run stds."""
    rates = {0: (0.6, 0.7, 0.8), 1: (0.5, 0.5, 0.5), 2: (0.9, 0.8, 0.7)}
    for seed, r in rates.items():
        s = _summary("resnet18", "ZR", 100, r)
        s["label"]["train_seed"] = seed
        d = tmp_path / "res" / f"s{seed}"
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(s))
    other = _summary("resnet18", "XT", 100, (1.0, 1.0, 1.0))  # one model only: no row
    (tmp_path / "res" / "xt").mkdir()
    (tmp_path / "res" / "xt" / "summary.json").write_text(json.dumps(other | {"label": {
        **other["label"], "train_seed": 0}}))  # fmt: skip
    assert report_main(["--results", str(tmp_path / "res"), "--out", str(tmp_path / "out"),
                        "--training-seeds"]) == 0  # fmt: skip
    md = (tmp_path / "out" / "training_seeds.md").read_text()
    row = _row(md, "Non-pretrained ResNet-18 / ZR (100)")
    means = [0.7, 0.5, 0.8]
    import statistics

    assert row[:4] == [f"{statistics.fmean(means):.3f}", f"{statistics.pstdev(means):.3f}",
                       f"{statistics.stdev(means):.3f}",
                       f"{statistics.fmean([0.08164966, 0.0, 0.08164966]):.3f}"]  # fmt: skip
    assert row[4:] == ["0.700", "0.500", "0.800"]
    assert "XT (100)" not in md


def test_training_seeds_rows_follow_the_train_step_as_a_number(tmp_path):
    """Snapshots at 2000, 8000 and 16000 steps are rows in that order (not 16000 first)."""
    for step, seed in itertools.product((16000, 2000, 8000), (0, 1)):
        s = _summary("resnet18", "ZR", 100, (0.5, 0.5, 0.5))
        s["label"] |= {"train_seed": seed, "train_step": step}
        d = tmp_path / "res" / f"{step}-{seed}"
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(s))
    assert report_main(["--results", str(tmp_path / "res"), "--out", str(tmp_path / "out"),
                        "--training-seeds"]) == 0  # fmt: skip
    md = (tmp_path / "out" / "training_seeds.md").read_text()
    steps = [int(line.split("step ")[1].split(" ")[0]) for line in md.splitlines()
             if "step " in line]  # fmt: skip
    assert steps == [2000, 8000, 16000]


def test_training_seeds_report_needs_two_seeds_of_one_cell(tmp_path):
    from geopeg.report.results import training_seeds_report

    s = _summary("resnet18", "ZR", 100, (0.5, 0.5, 0.5))
    s["label"]["train_seed"] = 0
    (tmp_path / "summary.json").write_text(json.dumps(s))
    with pytest.raises(GeopegError, match="two training seeds"):
        training_seeds_report([tmp_path], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_training_seeds_of_older_labels_come_from_the_run_folder(tmp_path):
    """A label written before train_seed was recorded: the run's config.json names it."""
    from geopeg.report.seeds import seed_groups

    out = []
    for seed in (3, 4):
        run = tmp_path / f"run{seed}"
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"config": {"seed": seed}}))
        s = _summary("resnet18", "ZR", 100, (0.5, 0.5, 0.5))
        s["label"]["run"] = str(run)
        out.append(s)
    out.append(_summary("resnet18", "ZR", 100, (0.1, 0.1, 0.1)))  # says neither: left out
    (group,) = seed_groups(out).values()
    assert sorted(group) == [3, 4]
