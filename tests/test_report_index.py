"""results/index.html: one page over every published grid (``geopeg report --index DIR``),
each grid's own report.html re-written beside it, and ``--publish`` refreshing both."""

import json
import re
from pathlib import Path
from urllib.parse import unquote

import pytest

from geopeg.errors import GeopegError
from geopeg.report.cli import main as report_main
from geopeg.report.html_index import grid_size, published_grids, write_index
from report_factory import EPISODES, make_eval, parse_html, table_rows

REPO = Path(__file__).resolve().parents[1]


def _published(root: Path, name: str, cells: dict[str, tuple[str, list]]) -> Path:
    """A folder in ``geopeg benchmark --publish``'s layout, its cells made by make_eval."""
    folder = root / name
    for cell, (variation, rows) in cells.items():
        make_eval(folder / "cells" / cell / "eval", variation=variation, episodes=rows, videos=0)
    cfg = {"name": name, "encoders": ["resnet18-slim"], "variations": ["XT", "ZR"],
           "num_demos": [100], "policies": ["bc-mlp"], "physics": "contact", "image_size": 32,
           "compare_paper": "top_view"}  # fmt: skip
    prov = {"git_commit": "0123456789abcdef", "created_utc": "2026-12-16T00:00:00+00:00"}
    (folder / "grid.json").write_text(json.dumps({"config": cfg, "provenance": prov}))
    (folder / "machine.json").write_text(json.dumps([{"model": "Test CPU", "cores": 2}]))
    (folder / "README.md").write_text(f"# {name}: a test grid\n\nText.\n")
    return folder


def _links_resolve(page: Path) -> list[str]:
    """Every href / src of the page that is not a data URI or an anchor: each must exist."""
    text = page.read_text()
    refs = re.findall(r'(?:href|src)="([^"#][^"]*)"', text)
    refs = [r for r in refs if not r.startswith("data:")]
    missing = [r for r in refs if not (page.parent / unquote(r)).is_file()]
    assert not missing, missing
    anchors = re.findall(r'href="#([^"]+)"', text)
    ids = set(re.findall(r'id="([^"]+)"', text))
    assert set(anchors) <= ids, set(anchors) - ids
    return refs


def test_index_lists_every_published_grid_with_its_heat_map(tmp_path):
    _published(tmp_path, "alpha", {"a__XT": ("XT", EPISODES), "a__ZR": ("ZR", EPISODES[1:5])})
    _published(tmp_path, "beta", {"b__XT": ("XT", EPISODES[:4])})
    (tmp_path / "not-a-grid").mkdir()  # no grid.json: left out
    (tmp_path / "empty" / "cells").mkdir(parents=True)
    (tmp_path / "empty" / "grid.json").write_text("{}")  # no cell summary: left out
    assert [p.name for p in published_grids(tmp_path)] == ["alpha", "beta"]
    page = write_index(tmp_path)
    doc = parse_html(page.read_text())
    overview = table_rows(doc.by_id("grids"))
    assert list(overview) == ["alpha", "beta"]
    assert overview["alpha"][:2] == ["alpha: a test grid", "2"]
    refs = _links_resolve(page)
    assert "alpha/report/report.html" in refs and "beta/README.md" in refs
    # Each heat-map cell: the number its summary.json holds, linking to that cell's page.
    for folder in ("alpha", "beta"):
        links = doc.by_id(f"heat-{folder}").find_all("a")
        got = {}
        for a in links:
            cell = parse_html((tmp_path / a.attrs["href"]).read_text())
            got[a.text().split(" paper")[0]] = cell.by_id("success-headline").text()
        summaries = sorted((tmp_path / folder / "cells").glob("*/eval/summary.json"))
        want = {f"{s['success']['mean']:.3f} ± {s['success']['std']:.3f}"
                for s in (json.loads(p.read_text()) for p in summaries)}  # fmt: skip
        assert set(got) == want and all(k == v for k, v in got.items())
    text = doc.by_id("alpha").text()
    assert "± is the population standard deviation (ddof = 0)" in text
    assert "over the 2 evaluation seed runs of one trained model" in text
    assert "rests on 4 to 7 episodes (2 seed runs x 2 to 4 episodes)" in text
    assert "Test CPU (2 cores" in text and "0123456789ab" in text and "2026-12-16" in text
    assert "2 published of 2" in text
    # Each grid's own pages were written, and all their links resolve too.
    for grid_page in (tmp_path / "alpha" / "report" / "report.html",
                      *(tmp_path / "alpha" / "report" / "cells").glob("*.html")):  # fmt: skip
        _links_resolve(grid_page)


def test_cli_index_and_its_errors(tmp_path, capsys):
    _published(tmp_path, "g", {"c__XT": ("XT", EPISODES[:3])})
    assert report_main(["--index", str(tmp_path)]) == 0
    assert f"wrote {tmp_path / 'index.html'}" in capsys.readouterr().out
    with pytest.raises(GeopegError, match="no published grid"):
        report_main(["--index", str(tmp_path / "g" / "cells")])
    with pytest.raises(GeopegError, match="takes no --results"):
        report_main(["--index", str(tmp_path), "--results", str(tmp_path)])
    with pytest.raises(GeopegError, match="Missing from geopeg report: --out"):
        report_main(["--results", str(tmp_path)])


def test_grid_size_counts_the_cells_of_a_grid_config():
    cfg = {"policies": ["a", "b"], "encoders": ["e"], "variations": ["ZR", "XTZR"],
           "num_demos": [1000], "variation_demos": {"ZR": [100]}}  # fmt: skip
    assert grid_size(cfg) == 4 and grid_size({}) is None


def test_publish_writes_the_grid_page_and_refreshes_the_index(tmp_path):
    from geopeg.pipeline.cells import cell_dir
    from geopeg.pipeline.grids import make_grid
    from geopeg.pipeline.publish import publish_grid
    from geopeg.provenance import save_config

    spec = make_grid("tiny")
    out = tmp_path / "runs"
    for policy, encoder, variation, demos in spec.cells():
        folder = cell_dir(out, policy, encoder, variation, demos)
        make_eval(folder / "eval", variation=variation, num_demos=demos, videos=0)
        done = {"success_mean": 0.5, "success_std": 0.0, "train_seconds": 1.0}
        (folder / "DONE.json").write_text(json.dumps(done))
    save_config(spec, out / "grid.json")
    other = _published(tmp_path / "results", "older", {"c__XT": ("XT", EPISODES[:3])})
    publish_grid(spec, out, tmp_path / "results" / "tiny")
    assert (tmp_path / "results" / "tiny" / "report" / "report.html").is_file()
    assert (other / "report" / "report.html").is_file()  # a grid published before this page
    refs = _links_resolve(tmp_path / "results" / "index.html")
    assert {"older/report/report.html", "tiny/report/report.html"} <= set(refs)


def test_the_committed_index_lists_every_published_folder():
    """results/index.html is refreshed whenever a grid is published there: it names every
    folder with the published layout, and every link of it resolves."""
    index = REPO / "results" / "index.html"
    if not index.is_file():
        pytest.fail("results/index.html is missing: run geopeg report --index results/")
    text = index.read_text()
    for folder in published_grids(REPO / "results"):
        rel = folder.relative_to(REPO / "results").as_posix()  # learning-curves/<grid> too
        assert f'href="{rel}/report/report.html"' in text, rel
    _links_resolve(index)
