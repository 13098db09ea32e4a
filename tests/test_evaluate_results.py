"""Episode results: seeds, JSON lines (resume, torn lines), paper-style aggregation."""

import math

import numpy as np
import pytest

from geopeg.errors import GeopegError
from geopeg.evaluate.results import (
    EVAL_SEED_BASE,
    EpisodeResult,
    append_jsonl,
    episode_seed,
    read_jsonl,
    summarize,
)


def _r(seed_run, index, shape, order, success, trans=0.0):
    return EpisodeResult(seed_run, index, episode_seed(seed_run, index), shape, order, "left",
                         {"left": {"xt": 0.0, "zt": 0.0, "yr": 0.0, "zr": 1}}, success, trans,
                         0.1, 7)  # fmt: skip


def test_episode_seeds_distinct_and_documented():
    seeds = {episode_seed(s, i) for s in (0, 100, 200) for i in range(40)}
    assert len(seeds) == 120 and min(seeds) == EVAL_SEED_BASE
    assert episode_seed(100, 3) == EVAL_SEED_BASE + 100_003
    with pytest.raises(GeopegError):
        episode_seed(0, 1000)


def test_per_shape_aggregation_matches_hand_computation():
    # seed 0: circle 2/2, key 1/2 ; seed 100: circle 1/2, key 0/1, minus 1/1
    res = [
        _r(0, 0, "circle", 4, True), _r(0, 1, "circle", 4, True),
        _r(0, 2, "key", 1, True), _r(0, 3, "key", 1, False),
        _r(100, 0, "circle", 4, True), _r(100, 1, "circle", 4, False),
        _r(100, 2, "key", 1, False), _r(100, 3, "minus", 2, True),
    ]  # fmt: skip
    s = summarize(res)
    assert s["success"]["per_seed"] == {"0": 0.75, "100": 0.5}
    assert math.isclose(s["success"]["mean"], 0.625) and math.isclose(s["success"]["std"], 0.125)
    circle = s["by_shape"]["circle"]
    assert circle["per_seed"] == {"0": 1.0, "100": 0.5}
    assert math.isclose(circle["mean"], 0.75) and math.isclose(circle["std"], 0.25)
    key = s["by_shape"]["key"]
    assert key["per_seed"] == {"0": 0.5, "100": 0.0} and math.isclose(key["mean"], 0.25)
    # minus appears only in seed run 100: its mean is over that run alone
    assert s["by_shape"]["minus"]["per_seed"] == {"100": 1.0}
    assert s["by_shape"]["minus"]["std"] == 0.0
    assert list(s["by_shape"]) == ["circle", "minus", "key"]  # the paper's row order
    assert list(s["by_symmetry_order"]) == ["4", "2", "1"]
    assert (
        s["by_symmetry_order"]["4"]["successes"] == 3
        and s["by_symmetry_order"]["4"]["episodes"] == 4
    )
    assert s["episodes"] == 8 and s["seeds"] == [0, 100]


def test_summary_std_is_across_seed_runs():
    res = [_r(s, i, "plus", 4, i < k) for s, k in ((0, 4), (100, 2), (200, 3)) for i in range(4)]
    s = summarize(res)
    assert np.allclose([s["success"]["mean"], s["success"]["std"]], [0.75, np.std([1, 0.5, 0.75])])


def test_jsonl_round_trip_and_torn_last_line(tmp_path):
    path = tmp_path / "ep.jsonl"
    a, b = _r(0, 0, "u", 1, True, 0.001), _r(0, 1, "arrow", 1, False, 0.02)
    append_jsonl(path, a)
    append_jsonl(path, b)
    assert read_jsonl(path) == [a, b]
    with path.open("a") as f:
        f.write('{"seed_run": 0, "ind')  # killed mid-write
    assert read_jsonl(path) == [a, b]
    path.write_text("not json\n" + path.read_text())
    with pytest.raises(GeopegError, match="ep.jsonl:1"):
        read_jsonl(path)


def test_summarize_empty_is_an_error():
    with pytest.raises(GeopegError, match="no episode results"):
        summarize([])
