"""report.html: page structure, the same numbers as summary.json (same rounding), failure
modes, accessibility basics (table headers, alt text, captions) and self-containment."""

import json
import math
import re
from pathlib import Path

import pytest

from geopeg.errors import GeopegError
from geopeg.evaluate.results import EpisodeResult
from geopeg.report import failures, html, html_gallery
from geopeg.report.cli import main as report_main
from geopeg.report.entries import load_paper
from report_factory import EPISODES, make_eval, parse_html, table_rows


def _result(success=False, trans=0.05, rot=0.0, depth=0.0) -> EpisodeResult:
    return EpisodeResult(0, 0, 1, "key", 1, "left", {}, success, trans, rot, 60,
                         insertion_depth=depth)  # fmt: skip


def test_failure_modes_follow_the_documented_rules():
    deg = math.radians
    assert failures.failure_mode(_result(success=True, trans=0.0)) == "success"
    assert failures.failure_mode(_result(rot=deg(5.5))) == "wrong turn"
    assert failures.failure_mode(_result(rot=deg(4.9), trans=0.08)) == "timeout"
    # In the pocket: 8 mm deep -> 12 mm axial gap; the rest of the error is lateral.
    assert failures.failure_mode(_result(trans=0.021, depth=0.008)) == "lateral miss"
    assert failures.failure_mode(_result(trans=0.0121, depth=0.008)) == "jam"
    assert failures.failure_mode(_result(trans=0.0121, depth=0.008), "kinematic") == "timeout"
    # Out of the pocket, stopped at the face (< 20 mm + 1 cm away): blocked by contact.
    assert failures.failure_mode(_result(trans=0.025)) == "jam"
    assert failures.failure_mode(_result(trans=0.025), "kinematic") == "timeout"
    assert failures.lateral_error(_result(trans=0.05, depth=0.0)) is None
    assert failures.lateral_error(_result(trans=0.005, depth=0.02)) == pytest.approx(0.005)
    counts = failures.count_modes([_result(rot=deg(9)), _result(success=True)])
    assert list(counts) == list(failures.MODES) and counts["wrong turn"] == 1


def test_failure_thresholds_are_the_tasks():
    from geopeg.envs import task
    from geopeg.objects import ObjectSpec

    assert failures.SUCCESS_TRANS == task.SUCCESS_TRANS
    assert failures.SUCCESS_ROT == task.SUCCESS_ROT
    assert failures.SUCCESS_DEPTH == task.SUCCESS_DEPTH
    assert failures.EXTRUSION == ObjectSpec().depth


@pytest.fixture(scope="module")
def one_eval(tmp_path_factory):
    root = tmp_path_factory.mktemp("html")
    summary_path = make_eval(root / "qs" / "eval")
    out = root / "qs" / "report"
    path = html.write_html_report([root / "qs" / "eval"], out, compare_paper="wrist_view")
    return summary_path, path, parse_html(path.read_text())


def test_page_structure_and_self_containment(one_eval):
    _, path, doc = one_eval
    text = path.read_text()
    assert text.startswith("<!doctype html>")
    assert doc.find_all("html")[0].attrs["lang"] == "en"
    h1 = doc.find_all("h1")
    assert len(h1) == 1 and h1[0].text().endswith("ResNet-18 (slim), BC-MLP on XT (100 demos)")
    sections = [s.attrs["id"] for s in doc.find_all("section")]
    assert sections == ["summary", "groups", "gallery", "training", "episodes", "provenance"]
    for a in doc.find_all("nav")[0].find_all("a"):
        assert a.attrs["href"].lstrip("#") in sections
    # Nothing to fetch from a network: no http(s) source anywhere, no external stylesheet.
    assert not re.search(r'(src|href)="(https?:)?//', text)
    assert not doc.find_all("link") and not doc.find_all("script")


def test_numbers_match_summary_json_with_the_same_rounding(one_eval):
    summary_path, _, doc = one_eval
    s = json.loads(summary_path.read_text())
    ok = s["success"]
    assert doc.by_id("success-headline").text() == f"{ok['mean']:.3f} ± {ok['std']:.3f}"
    per_seed = table_rows(doc.by_id("per-seed"))
    assert per_seed == {k: [str(ok["episodes_per_seed"][k]), f"{v:.3f}"]
                        for k, v in ok["per_seed"].items()}  # fmt: skip
    shapes = table_rows(doc.by_id("by-shape"))
    assert list(shapes) == [*s["by_shape"], "all"]  # the summary's order, overall last
    for name, st in s["by_shape"].items():
        assert shapes[name] == [f"{st['mean']:.2f} ± {st['std']:.2f}"]
    assert shapes["all"] == [f"{ok['mean']:.2f} ± {ok['std']:.2f}"]
    orders = table_rows(doc.by_id("by-order"))
    for o, st in s["by_symmetry_order"].items():
        assert orders[f"order {o}"] == [f"{st['mean']:.2f} ± {st['std']:.2f}"]
    outcomes = table_rows(doc.by_id("outcomes"))
    assert {k: int(v[0]) for k, v in outcomes.items()} == {
        "success": 3, "wrong turn": 1, "lateral miss": 1, "jam": 1, "timeout": 1}  # fmt: skip
    assert len(table_rows(doc.by_id("episodes"))) == len(EPISODES)
    # The paper's wrist_view numbers for the same model and variation (ResNet-18, XT, 100).
    paper = [e for e in load_paper("wrist_view") if e.model == "Non-pretrained ResNet-18"
             and e.variation == "XT" and e.num_demos == 100]  # fmt: skip
    expected = f"Paper (wrist_view) Non-pretrained ResNet-18: {paper[0].mean:.3f} (100 demos)"
    assert expected in doc.by_id("summary").text()


def test_tables_have_captions_and_scoped_headers(one_eval):
    _, _, doc = one_eval
    tables = doc.find_all("table")
    assert len(tables) == 5  # per seed, outcomes, by shape, by order, episodes
    for t in tables:
        assert t.find_all("caption") and t.find_all("caption")[0].text()
        heads = t.find_all("thead")[0].find_all("th")
        assert heads and all(h.attrs.get("scope") == "col" for h in heads)
        for tr in t.find_all("tbody")[0].find_all("tr"):
            assert tr.find_all("th")[0].attrs.get("scope") == "row"


def test_plots_are_inline_svg_with_alt_text_naming_values(one_eval):
    summary_path, _, doc = one_eval
    s = json.loads(summary_path.read_text())
    imgs = doc.find_all("img")
    assert len(imgs) == 2
    for img in imgs:
        assert img.attrs["src"].startswith("data:image/svg+xml;base64,")
        assert len(img.attrs["alt"]) > 40
    st = s["by_shape"]["circle"]
    assert f"circle {st['mean']:.2f} ± {st['std']:.2f}" in imgs[0].attrs["alt"]


def test_gallery_failures_first_with_captions_naming_the_episode(one_eval):
    _, _, doc = one_eval
    gallery = doc.by_id("gallery")
    videos = gallery.find_all("video")
    assert len(videos) == 3  # the three episodes recorded
    captions = [doc.by_id(v.attrs["aria-describedby"]).text() for v in videos]
    # make_eval records episodes 0..2: seed 0 ep 0 (success), seed 100 ep 0 (wrong turn),
    # seed 0 ep 1 (lateral miss); failures come first, then by seed run and index.
    assert [v.attrs["data-episode"] for v in videos] == ["0-1", "100-0", "0-0"]
    assert captions[0].startswith("lateral miss Seed run 0, episode 1")
    assert "plus (order 4), failure: lateral miss; final error 21.0 mm, 2.0 deg" in captions[0]
    assert "failure: wrong turn" in captions[1] and "success" in captions[2]
    for v in videos:
        assert v.attrs["src"].startswith("data:video/mp4;base64,")  # small: embedded
        track = v.find_all("track")[0]
        assert track.attrs["kind"] == "captions" and track.attrs["src"].startswith("data:text/vtt")


def test_gallery_states_the_cap_and_what_each_replay_showed(tmp_path):
    from geopeg.evaluate.results import read_jsonl, write_jsonl

    folder = tmp_path / "e" / "eval"
    make_eval(folder, videos=3)  # videos of: a success and two failures, of four failures
    cfg = json.loads((folder / "eval_config.json").read_text())
    cfg["config"].update(videos="failures", video_cap=2)
    (folder / "eval_config.json").write_text(json.dumps(cfg))
    eps = read_jsonl(folder / "episodes.jsonl")
    verdicts = {(0, 0): "same", (100, 0): "same", (0, 1): "differs: steps 60 -> 12"}
    for r in eps:
        r.video_replay = verdicts.get(r.key)
    write_jsonl(folder / "episodes.jsonl", eps)
    doc = parse_html(html.write_html_report([folder], tmp_path / "r").read_text())
    text = doc.by_id("gallery").text()
    assert text.startswith(
        "Rollout videos (failures first) Videos: the first 2 (by seed run and episode) of the 4 "
        "failures (of 7 episodes; at most 2, set by geopeg eval --video-cap ) and 1 successes."
    )
    assert "2 of 3 replays reproduce the logged final state and outcome" in text
    caps = [c.text() for c in doc.by_id("gallery").find_all("figcaption")]
    assert "WARNING: the replay is not this episode (differs: steps 60 -> 12)" in caps[0]
    assert caps[1].endswith("replayed after the evaluation: the same final state and outcome")


def test_large_videos_are_referenced_relative_to_the_page(tmp_path, monkeypatch):
    make_eval(tmp_path / "a" / "eval", videos=2)
    monkeypatch.setattr(html_gallery, "EMBED_VIDEO_BYTES", 0)
    path = html.write_html_report([tmp_path / "a" / "eval"], tmp_path / "elsewhere" / "rep")
    videos = parse_html(path.read_text()).find_all("video")
    assert len(videos) == 2
    for v in videos:
        src = v.attrs["src"]
        assert src.startswith("../../a/eval/videos/") and (path.parent / src).is_file()


def test_moved_eval_folder_still_finds_its_videos(tmp_path):
    make_eval(tmp_path / "a" / "eval", videos=1)
    (tmp_path / "a").rename(tmp_path / "b")  # episodes.jsonl still names the old path
    path = html.write_html_report([tmp_path / "b" / "eval"], tmp_path / "rep")
    assert len(parse_html(path.read_text()).find_all("video")) == 1


def test_grid_page_heat_map_links_to_cell_pages(tmp_path):
    cells = tmp_path / "grid" / "cells"
    for var, rows in (("XT", EPISODES), ("ZR", EPISODES[1:5])):
        make_eval(cells / f"r18__{var}__100" / "eval", variation=var, episodes=rows, videos=1)
    path = html.write_html_report([cells], tmp_path / "grid" / "report", compare_paper="top_view")
    doc = parse_html(path.read_text())
    heat = doc.by_id("heat-map")
    assert [th.text() for th in heat.find_all("thead")[0].find_all("th")] == [
        "Model", "XT (100)", "ZR (100)"]  # fmt: skip
    links = [a.attrs["href"] for a in heat.find_all("a")]
    assert len(links) == 2
    summaries = [json.loads((cells / f"r18__{v}__100/eval/summary.json").read_text())
                 for v in ("XT", "ZR")]  # fmt: skip
    row = table_rows(heat)["Non-pretrained ResNet-18 (slim)"]
    for cell, s, href in zip(row, summaries, links, strict=True):
        ok = s["success"]
        assert cell.startswith(f"{ok['mean']:.3f} ± {ok['std']:.3f}")
        assert "paper" in cell  # top_view has ResNet-18 at XT/ZR x 100
        page = parse_html((path.parent / href).read_text())
        assert page.by_id("success-headline").text() == f"{ok['mean']:.3f} ± {ok['std']:.3f}"
        back = [a for a in page.find_all("a") if a.attrs.get("href") == "../report.html"]
        assert back, "a cell page links back to the grid page"
        video = page.find_all("video")[0]
        assert video.attrs["src"].startswith("data:video/mp4")


def test_grid_rows_name_the_policy_and_compare_only_bc_mlp_with_the_paper(tmp_path):
    cells = tmp_path / "cells"
    for policy in ("bc-mlp", "diffusion"):
        make_eval(cells / policy / "eval", policy=policy, episodes=EPISODES[:3], videos=0)
    path = html.write_html_report([cells], tmp_path / "report", compare_paper="wrist_view")
    rows = table_rows(parse_html(path.read_text()).by_id("heat-map"))
    assert set(rows) == {"Non-pretrained ResNet-18 (slim)",
                         "Non-pretrained ResNet-18 (slim), Diffusion Policy"}  # fmt: skip
    assert "paper" in rows["Non-pretrained ResNet-18 (slim)"][0]
    assert "paper" not in rows["Non-pretrained ResNet-18 (slim), Diffusion Policy"][0]
    pages = sorted(p.name for p in (tmp_path / "report" / "cells").glob("*.html"))
    assert pages == ["resnet18-slim-bc-mlp-xt-100.html", "resnet18-slim-diffusion-xt-100.html"]


def test_labels_are_escaped(tmp_path):
    make_eval(tmp_path / "e" / "eval", model="<b>x&y</b>", videos=0)
    text = html.write_html_report([tmp_path / "e" / "eval"], tmp_path / "r").read_text()
    assert "<b>x&y</b>" not in text and "&lt;b&gt;x&amp;y&lt;/b&gt;" in text
    assert "No rollout videos here" in text


def test_cli_html_flag(tmp_path, capsys):
    make_eval(tmp_path / "e" / "eval", videos=0)
    assert report_main(["--results", str(tmp_path / "e"), "--out", str(tmp_path / "r"),
                        "--html", "--no-plots"]) == 0  # fmt: skip
    assert (tmp_path / "r" / "report.html").is_file()
    assert "report.html" in capsys.readouterr().out
    with pytest.raises(GeopegError, match="--html needs --results"):
        report_main(["--paper", "wrist_view", "--out", str(tmp_path / "p"), "--html"])
    with pytest.raises(GeopegError, match="no summary.json"):
        html.write_html_report([tmp_path / "r" / "report.md"], tmp_path / "x")


def test_csv_results_without_summaries_get_no_page(tmp_path):
    csv = tmp_path / "ours.csv"
    csv.write_text("Model,XT (100)\nmine,0.5\n")
    with pytest.raises(GeopegError, match="needs eval folders"):
        html.write_html_report([csv], tmp_path / "r")
    assert Path(tmp_path / "r").exists() is False
