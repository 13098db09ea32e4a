"""Reports: the paper's tables from its CSVs and from our results files."""

import json
import math
import re

import pytest

from geopeg.errors import GeopegError
from geopeg.evaluate.results import EpisodeResult, summarize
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


def _summary(model, variation, n, rates, shapes=("circle", "key")):
    """A summary whose seed runs have the given success rates (10 episodes each)."""
    res = []
    for s, rate in zip((0, 100, 200), rates, strict=False):
        for i in range(10):
            shape = shapes[i % len(shapes)]
            res.append(EpisodeResult(s, i, i, shape, 4 if shape == "circle" else 1, "left", {},
                                     i < round(rate * 10), 0.0, 0.0, 5))  # fmt: skip
    return summarize(res, {"model": model, "variation": variation, "num_demos": n})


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
    assert _row(md, "Non-pretrained ResNet-18") == ["**0.967**", "0.700"]
    assert _row(md, "CLIP ResNet-50") == ["0.500", "**0.900**"]
    cmp_md = (tmp_path / "out" / "single_100_vs_paper.md").read_text()
    expected = ["**0.967**", "1.000", "0.700", "**0.775**"]  # paper XT: 1.000 in both rows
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
    assert _row(md, "Non-pretrained ResNet-18 (slim)") == ["0.550", "0.775"]  # one row: no bold
    csv_head = (tmp_path / "out" / "single_100.csv").read_text().splitlines()[0]
    assert csv_head == "Model,ZR (100)"  # re-loadable paper-CSV header


def test_two_results_for_one_cell_are_refused(tmp_path):
    for name in ("a", "b"):
        d = tmp_path / name
        d.mkdir()
        (d / "summary.json").write_text(json.dumps(_summary("resnet18", "XT", 100, (1.0,))))
    with pytest.raises(GeopegError, match="both hold Non-pretrained ResNet-18 / XT / 100"):
        load_results([tmp_path])
