"""report.html in a real browser: headless Chromium (Debian's ``chromium`` and
``chromium-driver``) through selenium, the page loaded from disk with no server.

Run with ``make test-browser`` (installs what it needs). Outside it, a machine without the
browser skips these tests; with ``GEOPEG_REQUIRE_BROWSER=1`` (set by the make target) a
missing browser fails them instead. ``GEOPEG_CHROMIUM`` / ``GEOPEG_CHROMEDRIVER`` override
the binaries' paths; the driver path is always given explicitly, so selenium never tries to
download one. The screenshot goes to the test's tmp_path, or to ``GEOPEG_SCREENSHOT_DIR``.
"""

import json
import os
import re
import shutil
import time
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from geopeg.report import html, html_gallery
from report_factory import EPISODES, make_eval

pytestmark = pytest.mark.browser

CHROMIUM = os.environ.get("GEOPEG_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = os.environ.get("GEOPEG_CHROMEDRIVER") or shutil.which("chromedriver") or ""


@pytest.fixture(scope="module")
def browser():
    problems = [f"no {p}" for p in (CHROMIUM, DRIVER) if not p or not Path(p).is_file()]
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        problems.append("selenium is not installed")
    if problems:
        msg = "; ".join(problems) + ": run make test-browser (installs chromium, selenium)"
        if os.environ.get("GEOPEG_REQUIRE_BROWSER"):
            pytest.fail(msg)
        pytest.skip(msg)
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                "--window-size=1280,900", "--hide-scrollbars", "--mute-audio"):  # fmt: skip
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    yield driver
    driver.quit()


def _open(driver, page: Path, timeout: float = 60.0) -> list[dict]:
    """Load ``page`` from disk, wait until every video can play; returns the console errors."""
    driver.get_log("browser")  # drop what an earlier page logged
    driver.get(page.resolve().as_uri())
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        states = driver.execute_script(
            "return [document.readyState,"
            " Array.from(document.querySelectorAll('video')).map(v => v.readyState)]"
        )
        if states[0] == "complete" and all(s >= 3 for s in states[1]):
            break
        time.sleep(0.1)
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def _media_report(driver) -> dict:
    return driver.execute_script(
        """return {
          videos: Array.from(document.querySelectorAll('video')).map(v => ({
            ready: v.readyState, error: v.error && v.error.code, width: v.videoWidth,
            duration: v.duration, tracks: v.textTracks.length})),
          images: Array.from(document.querySelectorAll('img')).map(i => ({
            complete: i.complete, width: i.naturalWidth, alt: i.alt})),
          rows: Object.fromEntries(Array.from(document.querySelectorAll('table[id]')).map(
            t => [t.id, t.tBodies[0].rows.length]))};"""
    )


def _screenshot(driver, path: Path) -> Path:
    height = driver.execute_script("return document.documentElement.scrollHeight")
    driver.set_window_size(1280, min(int(height) + 40, 8000))
    driver.save_screenshot(str(path))
    driver.set_window_size(1280, 900)
    return path


@pytest.fixture(scope="module")
def quickstart_report(tmp_path_factory):
    """A real report.html: the quickstart end to end at toy size (collect, train, eval)."""
    from geopeg.pipeline.quickstart import QuickstartConfig, run_quickstart

    out = tmp_path_factory.mktemp("browser") / "qs"
    cfg = QuickstartConfig(out=out, num_demos=3, image_size=32, steps=4, episodes=2,
                           seeds=(0, 100), workers=1, progress=False)  # fmt: skip
    run_quickstart(cfg)  # its default --videos failures: every failure, replayed
    return out


def _links(driver) -> list[str]:
    """The page's links and media sources that do not resolve (file: paths that are not
    files, anchors without their element); data URIs count as resolved."""
    refs = driver.execute_script(
        """return Array.from(document.querySelectorAll('a[href], img[src], video[src]'))
          .map(e => [e.getAttribute('href') || e.getAttribute('src'), e.href || e.src]);"""
    )
    bad = []
    for raw, url in refs:
        if raw.startswith("data:"):
            continue
        if raw.startswith("#"):
            if not driver.execute_script("return !!document.getElementById(arguments[0])", raw[1:]):
                bad.append(raw)
            continue
        path = Path(unquote(urlparse(url).path))
        if urlparse(url).scheme != "file" or not path.is_file():
            bad.append(raw)
    return bad


def test_quickstart_page_plays_in_chromium(browser, quickstart_report, tmp_path):
    page = quickstart_report / "report" / "report.html"
    errors = _open(browser, page)
    assert errors == [], errors
    media = _media_report(browser)
    summary = json.loads((quickstart_report / "eval" / "summary.json").read_text())
    episodes = (quickstart_report / "eval" / "episodes.jsonl").read_text().splitlines()
    assert media["rows"]["episodes"] == len(episodes) == 4
    assert media["rows"]["per-seed"] == len(summary["seeds"])
    assert media["rows"]["by-shape"] == len(summary["by_shape"]) + 1  # + "all"
    assert media["rows"]["by-order"] == len(summary["by_symmetry_order"]) + 1
    assert media["rows"]["outcomes"] == 5
    # Every failure has its video (replayed), and up to two successes do.
    failed = sum(not json.loads(e)["success"] for e in episodes)
    assert failed and len(media["videos"]) == failed + min(2, len(episodes) - failed)
    for v in media["videos"]:
        assert v["ready"] >= 3 and v["error"] is None, v  # HAVE_FUTURE_DATA: can play
        assert v["width"] > 0 and v["duration"] > 0 and v["tracks"] == 1
    captions = [e.text for e in browser.find_elements("css selector", "#gallery figcaption")]
    assert all("the same final state and outcome" in c for c in captions), captions
    assert f"Videos: all {failed} of the {failed} failures (of 4 episodes; at most 24" in (
        browser.find_element("id", "gallery").text
    )
    # Two bar plots (by object, by order) and the three training plots of metrics.jsonl.
    assert len(media["images"]) == 5
    assert all(i["complete"] and i["width"] > 0 and i["alt"] for i in media["images"])
    alts = [i["alt"] for i in media["images"]]
    assert sum(a.startswith("Line chart, Loss against step") for a in alts) == 1
    assert _links(browser) == []
    # They really play: time advances; then each rests mid-episode for the screenshot.
    played = browser.execute_async_script(
        """const done = arguments[arguments.length - 1];
        const vs = Array.from(document.querySelectorAll('video'));
        Promise.all(vs.map(v => v.play())).then(() => setTimeout(() => {
          const t = vs.map(v => v.currentTime);
          vs.forEach(v => { v.pause(); v.currentTime = v.duration / 2; });
          setTimeout(() => done(t), 500);
        }, 700), err => done(String(err)));"""
    )
    assert isinstance(played, list) and all(t > 0 for t in played), played
    keep = os.environ.get("GEOPEG_SCREENSHOT_DIR")  # e.g. to keep it as a CI artefact
    shot = _screenshot(browser, (Path(keep) if keep else tmp_path) / "quickstart_report.png")
    assert shot.stat().st_size > 20_000
    print(f"screenshot: {shot}")
    # Keyboard: the first Tab lands on the skip link.
    from selenium.webdriver.common.keys import Keys

    browser.find_element("tag name", "body").send_keys(Keys.TAB)
    assert browser.execute_script("return document.activeElement.textContent") == (
        "Skip to content"
    )


def test_quickstart_page_text_matches_summary_json(browser, quickstart_report):
    page = quickstart_report / "report" / "report.html"
    assert _open(browser, page) == []
    s = json.loads((quickstart_report / "eval" / "summary.json").read_text())
    find = browser.find_element
    ok = s["success"]
    assert find("id", "success-headline").text == f"{ok['mean']:.3f} ± {ok['std']:.3f}"
    rows = browser.execute_script(
        """const out = {};
        for (const id of ['by-shape', 'by-order', 'per-seed']) {
          out[id] = Array.from(document.getElementById(id).tBodies[0].rows).map(
            r => Array.from(r.cells).map(c => c.innerText.trim()));
        }
        return out;"""
    )
    shapes = {r[0]: r[1] for r in rows["by-shape"]}
    assert shapes == {
        **{k: f"{v['mean']:.2f} ± {v['std']:.2f}" for k, v in s["by_shape"].items()},
        "all": f"{ok['mean']:.2f} ± {ok['std']:.2f}",
    }
    orders = {r[0]: r[1] for r in rows["by-order"]}
    for k, v in s["by_symmetry_order"].items():
        assert orders[f"order {k}"] == f"{v['mean']:.2f} ± {v['std']:.2f}"
    assert {r[0]: r[2] for r in rows["per-seed"]} == {
        k: f"{v:.3f}" for k, v in ok["per_seed"].items()
    }
    body = find("tag name", "main").text
    assert f"{s['mean_trans_err'] * 1000:.1f} mm" in body
    assert f"{s['episodes']} episodes, {ok['successes']} successes" in body


def test_grid_page_cells_open_their_pages(browser, tmp_path, monkeypatch):
    cells = tmp_path / "grid" / "cells"
    for var, rows in (("XT", EPISODES), ("ZR", EPISODES[1:5])):
        make_eval(cells / f"r18__{var}__100" / "eval", variation=var, episodes=rows, videos=2)
    monkeypatch.setattr(html_gallery, "EMBED_VIDEO_BYTES", 0)  # videos referenced by relative path
    page = html.write_html_report([cells], tmp_path / "grid" / "report", compare_paper="top_view")
    assert _open(browser, page) == []
    links = browser.find_elements("css selector", "#heat-map a")
    assert len(links) == 2
    links[1].click()  # ZR
    assert browser.current_url.endswith(".html") and "/cells/" in browser.current_url
    errors = _open(browser, Path(browser.current_url.removeprefix("file://")))
    assert errors == []
    media = _media_report(browser)
    assert media["rows"]["episodes"] == 4 and len(media["videos"]) == 2
    assert all(v["ready"] >= 3 and v["error"] is None for v in media["videos"])
    src = browser.execute_script("return document.querySelector('video').getAttribute('src')")
    assert src.startswith("../../cells/")  # played from disk next to the page, not embedded
    assert "ZR" in browser.find_element("tag name", "h1").text
    browser.find_element("link text", "Back to the grid report").click()
    assert browser.current_url == page.resolve().as_uri()


REPO = Path(__file__).resolve().parents[1]
RATE = re.compile(r"\d\.\d{3} ± \d\.\d{3}")


def _summary_of(cell_page: Path) -> dict:
    """The summary.json a cell page was written from (its provenance names it)."""
    from report_factory import parse_html

    doc = parse_html(cell_page.read_text())
    dl = doc.by_id("provenance").find_all("dl")[0]
    terms = [n.text() for n in dl.find_all("dt")]
    path = Path(dl.find_all("dd")[terms.index("summary")].text())
    return json.loads(path.read_text())


def test_results_index_in_chromium(browser, tmp_path):
    """The index over the published grids (a copy of results/, the pages written anew):
    no console errors, every link resolves, each heat-map number is its summary.json's,
    and a grid page and a cell page (training plot, no videos: the note says where) too."""
    from geopeg.report.html_index import published_grids, write_index

    root = tmp_path / "results"
    shutil.copytree(REPO / "results", root)
    index = write_index(root)
    assert _open(browser, index) == []
    assert _links(browser) == []
    cells = browser.execute_script(
        """return Array.from(document.querySelectorAll('table.heat a')).map(
          a => [a.getAttribute('href'), a.innerText]);"""
    )
    assert len(cells) == sum(len(list((g / "cells").glob("*/eval/summary.json")))
                             for g in published_grids(root))  # fmt: skip
    for href, text in cells:
        ok = _summary_of(root / href)["success"]
        assert RATE.findall(text)[0] == f"{ok['mean']:.3f} ± {ok['std']:.3f}", href
    body = browser.find_element("tag name", "main").text
    assert "± is the population standard deviation" in body and "rests on 120 episodes" in body
    browser.find_element("link text", "Open its page").click()  # the first grid's page
    assert _open(browser, Path(unquote(urlparse(browser.current_url).path))) == []
    assert _links(browser) == []
    browser.find_elements("css selector", "#heat-map a")[0].click()
    cell = Path(unquote(urlparse(browser.current_url).path))
    assert _open(browser, cell) == [] and _links(browser) == []
    ok = _summary_of(cell)["success"]
    headline = browser.find_element("id", "success-headline").text
    assert headline == f"{ok['mean']:.3f} ± {ok['std']:.3f}"
    assert "Videos are not published" in browser.find_element("id", "gallery").text
    media = _media_report(browser)
    assert any(i["alt"].startswith("Line chart, Loss against step") and i["complete"]
               and i["width"] > 0 for i in media["images"])  # fmt: skip
