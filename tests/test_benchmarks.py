"""The benchmark suite: its helpers, and a smoke run of every section at tiny size.

The figures of a tiny run are meaningless; the smoke test checks that every section runs
through the real pipeline and reports well-formed figures, ratios and notes.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root holds benchmarks/

from benchmarks.__main__ import BenchConfig, main, run  # noqa: E402
from benchmarks.common import CallClock, MethodTimer, marginal_rates, ratio, summarize  # noqa: E402

from geopeg.errors import GeopegError  # noqa: E402


class _Slow:
    def work(self, seconds: float) -> float:
        time.sleep(seconds)
        return seconds


def test_method_timer_accumulates_and_restores() -> None:
    original = _Slow.work
    obj = _Slow()
    with MethodTimer(_Slow, ("work",)) as t:
        assert obj.work(0.02) == 0.02
        obj.work(0.01)
    assert t.calls["work"] == 2
    assert 0.03 <= t.seconds["work"] < 0.5
    assert _Slow.work is original
    obj.work(0.0)
    assert t.calls["work"] == 2  # no longer counted


def test_marginal_rates_remove_fixed_cost() -> None:
    # 2 s of start-up plus 0.5 s per item, in both runs of each pair.
    rates, fixed = marginal_rates([(4, 2 + 4 * 0.5)], [(20, 2 + 20 * 0.5)])
    assert rates == pytest.approx([2.0])
    assert fixed == pytest.approx([2.0])


def test_summarize_and_ratio_verdicts() -> None:
    m = summarize("x", "ms", [3.0, 1.0, 2.0])
    assert (m.median, m.min, m.max, m.repeats) == (2.0, 1.0, 3.0, 3)
    assert ratio("a", 1.2, 1.3, at_most=True).ok is True
    assert ratio("a", 1.4, 1.3, at_most=True).ok is False
    assert ratio("b", 1.8, 1.7).ok is True
    assert ratio("b", 1.6, 1.7).ok is False
    assert ratio("c", 5.0).ok is None


def test_unknown_section_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(GeopegError, match="valid: sim, collect, train, eval"):
        run(BenchConfig(only="sim,colect", json=tmp_path / "b.json"))


def _check(result: dict, sections: list[str]) -> None:
    assert [s["section"] for s in result["sections"]] == sections
    for sec in result["sections"]:
        assert sec["measures"], sec["section"]
        for m in sec["measures"]:
            assert m["repeats"] >= 1
            assert m["min"] <= m["median"] <= m["max"], m
        for r in sec["ratios"]:
            assert r["target"]
        assert sec["notes"]


@pytest.mark.slow  # 14 s: every section for real; the unit tests above keep the parts fast
def test_quick_suite_runs_every_section(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench.json"
    main(["--quick", "--no-ray", "--json", str(out)])
    result = json.loads(out.read_text())
    names = ["simulation", "collection", "training", "evaluation"]
    _check(result, names)
    by = {s["section"]: s for s in result["sections"]}
    ratios = {r["name"] for s in result["sections"] for r in s["ratios"]}
    assert "collection time / render+physics floor (84 px, 1 worker)" in ratios
    assert "train loop / bare step (84 px, fp32)" in ratios
    assert any(r.startswith("train loop / bare step (84 px, amp auto -> ") for r in ratios)
    train_names = [m["name"] for m in by["training"]["measures"]]
    assert "sampler only, batch assembly (84 px, 3 views)" in train_names
    machine = result["machine_start"]
    assert {"model", "cores", "amx", "avx512_bf16", "avx2", "torch", "gpu"} <= set(machine)
    assert not any("Ray workers" in r for r in ratios)  # --no-ray skips scaling
    assert any("latency" in m["name"] for m in by["evaluation"]["measures"])
    sim_names = [m["name"] for m in by["simulation"]["measures"]]
    assert any("contact" in n for n in sim_names) and any("kinematic" in n for n in sim_names)
    printed = capsys.readouterr().out
    assert "== training ==" in printed and str(out) in printed
    assert f"machine: CPU {machine['model']} x{machine['cores']} (AMX " in printed


@pytest.mark.slow
def test_quick_suite_with_ray_scaling(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    result = run(BenchConfig(quick=True, only="collect,eval", json=out))
    _check(result, ["collection", "evaluation"])
    ratios = {r["name"] for s in result["sections"] for r in s["ratios"]}
    assert "collect 2 Ray workers / 1 worker (steady state)" in ratios
    assert "eval 2 Ray workers / 1 Ray worker (steady state)" in ratios
    assert result["ray_init_s_excluded"] > 0


def test_call_clock_runs_between_outside_the_timed_gaps(monkeypatch) -> None:
    """A 'loop' whose steps take 10 s of a fake clock, with a 30 s step run at every update:
    the gaps are the loop's 10 s alone, the between-times the 30 s, one per update."""
    import benchmarks.common as common

    now = [0.0]

    class Clock:
        perf_counter = process_time = staticmethod(lambda: now[0])

    def tick(seconds: float) -> None:
        now[0] += seconds

    class Bar:
        def update(self) -> None:
            pass

    monkeypatch.setattr(common, "time", Clock)
    bar = Bar()
    with CallClock(Bar, "update", between=lambda: tick(30.0)) as clock:
        for _ in range(4):
            tick(10.0)
            bar.update()
    assert clock.gaps() == ([10.0] * 3, [10.0] * 3)
    assert clock.between_wall == [30.0] * 4 and clock.between_cpu == [30.0] * 4
    with CallClock(Bar, "update") as plain:  # without between: the whole gap
        for _ in range(3):
            tick(10.0)
            bar.update()
    assert plain.gaps(skip=1) == ([10.0], [10.0])


def test_train_ratio_pairs_neighbouring_loop_and_bare_steps(monkeypatch) -> None:
    """The machine gets 2x slower at every step; the loop step and the bare step that runs
    beside it are equally fast. Each pair's quotient is 1.0, so the ratio is 1.0 although
    the pooled medians of two separately timed runs would differ."""
    from benchmarks import train as bt

    def loop(m, d, o, b, a, windows, per, between=None):
        n = windows * per
        wall = [0.1 * 2**i for i in range(n)]
        return wall, [0.1] * n, list(wall), [0.1] * n, 1.0

    monkeypatch.setattr(bt, "make_dataset", lambda out, n, size: out)
    monkeypatch.setattr(bt, "sampler_sps", lambda *a, **k: [1.0])
    monkeypatch.setattr(bt, "bare_step", lambda *a: None)
    monkeypatch.setattr(bt, "loop_sps", loop)
    monkeypatch.setattr(bt, "policy_step_sps", lambda m, d, b, a, n, warmup: ([0.5] * n, [0.5] * n))
    monkeypatch.setattr("geopeg.train.precision.choose_amp", lambda *a: ("none", "test"))
    rep = bt.run(sizes=(84,), windows=2, per=2, rounds=2)
    ratios = {r.name: r for r in rep.ratios}
    assert ratios["train loop / bare step (84 px, fp32)"].value == 1.0
    assert ratios["train loop / bare step (84 px, fp32)"].ok
    assert rep.meta["rounds"] == 2
    loop_rows = [m for m in rep.measures if m.name == "train loop (84 px, fp32)"]
    assert loop_rows[0].repeats == 8  # 2 rounds x 2 windows x 2 steps
