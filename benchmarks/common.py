"""Timing helpers shared by the benchmarks: medians over repeats, with min and max."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field


@dataclass
class Measure:
    """One benchmark figure: a median over repeats with its spread."""

    name: str
    unit: str
    median: float
    min: float
    max: float
    repeats: int
    note: str = ""

    def row(self) -> str:
        return (
            f"{self.name:<68} {self.median:>11.4g} {self.unit:<12}"
            f" [{self.min:.4g} .. {self.max:.4g}] n={self.repeats} {self.note}"
        )


@dataclass
class Ratio:
    """A ratio of two figures measured in the same run, against its target."""

    name: str
    value: float
    target: str
    ok: bool | None = None

    def row(self) -> str:
        verdict = "" if self.ok is None else ("  REACHED" if self.ok else "  MISSED")
        return f"{self.name:<68} {self.value:>11.3f} x   (target {self.target}){verdict}"


@dataclass
class Report:
    """Every figure and ratio of a benchmark section."""

    section: str
    measures: list[Measure] = field(default_factory=list)
    ratios: list[Ratio] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    """What each figure includes and excludes (printed under the table)."""

    def to_dict(self) -> dict:
        return {
            "section": self.section,
            "meta": self.meta,
            "measures": [asdict(m) for m in self.measures],
            "ratios": [asdict(r) for r in self.ratios],
            "notes": self.notes,
        }

    def print(self) -> None:
        print(f"\n== {self.section} ==  {self.meta}")
        for m in self.measures:
            print("  " + m.row())
        for r in self.ratios:
            print("  " + r.row())
        for n in self.notes:
            print("  - " + n)


def ratio(name: str, value: float, target: float | None = None, at_most: bool = False) -> Ratio:
    """A :class:`Ratio`; with ``target``, ok = value >= target (or <= with ``at_most``)."""
    if target is None:
        return Ratio(name, value, "none (context)")
    ok = value <= target if at_most else value >= target
    return Ratio(name, value, f"{'<=' if at_most else '>='} {target:g}x", bool(ok))


def scaling_ratio(name: str, one: list[float], two: list[float], target: float = 1.7) -> Ratio:
    """Median over repeats of ``two[i] / one[i]``: rates of 2 and 1 workers from the same
    repeat, so each quotient compares runs made under the same load."""
    return ratio(name, statistics.median(b / a for a, b in zip(one, two, strict=True)), target)


def marginal_rates(
    small: list[tuple[int, float]], big: list[tuple[int, float]]
) -> tuple[list[float], list[float]]:
    """Steady-state items/s and fixed seconds per run from paired runs of two sizes.

    Each pair ``(n_small, t_small), (n_big, t_big)`` gives the rate of the extra items,
    ``(n_big - n_small) / (t_big - t_small)``, which excludes every one-off cost the two runs
    share (worker start-up, env construction, imports), and the fixed cost
    ``t_small - n_small / rate``."""
    rates, fixed = [], []
    for (n0, t0), (n1, t1) in zip(small, big, strict=True):
        rate = (n1 - n0) / max(t1 - t0, 1e-9)
        rates.append(rate)
        fixed.append(t0 - n0 / rate)
    return rates, fixed


def machine() -> dict:
    """Where and when the figures were taken: the CPU and its bf16-relevant flags (AMX or
    AVX512-BF16 change training figures 2-4x), torch, the GPU, and the load (it matters on
    a shared machine)."""
    import datetime
    import os
    import platform

    from geopeg.train.precision import machine_info

    return {
        "time_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "host": platform.node(),
        "cpus": len(os.sched_getaffinity(0)),
        "loadavg_1_5_15": [round(x, 2) for x in os.getloadavg()],
        "python": platform.python_version(),
        **machine_info(),
    }


def summarize(name: str, unit: str, values: list[float], note: str = "") -> Measure:
    """A :class:`Measure` from repeated values."""
    return Measure(
        name, unit, statistics.median(values), min(values), max(values), len(values), note
    )


def time_repeats(fn: Callable[[], object], repeats: int, warmup: int = 1) -> list[float]:
    """Wall seconds of ``fn()`` for each of ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


class MethodTimer:
    """Accumulates wall time of methods of a class while active (a context manager).

    Used to measure the render and physics time *inside* a real pipeline run, so a stage's
    total time can be set against the floor of the same frames in the same run.
    """

    def __init__(self, cls: type, names: tuple[str, ...]) -> None:
        self.cls, self.names = cls, names
        self.seconds = dict.fromkeys(names, 0.0)
        self.calls = dict.fromkeys(names, 0)
        self._orig: dict[str, Callable] = {}

    def __enter__(self) -> MethodTimer:
        for name in self.names:
            orig = getattr(self.cls, name)
            self._orig[name] = orig

            def wrapped(*args, _orig=orig, _name=name, **kwargs):
                t0 = time.perf_counter()
                try:
                    return _orig(*args, **kwargs)
                finally:
                    self.seconds[_name] += time.perf_counter() - t0
                    self.calls[_name] += 1

            setattr(self.cls, name, wrapped)
        return self

    def __exit__(self, *exc: object) -> None:
        for name, orig in self._orig.items():
            setattr(self.cls, name, orig)


class CallClock:
    """Records ``(wall, process CPU)`` clock readings at every call of ``cls.name`` while
    active (a context manager), e.g. at each ``tqdm.update`` of a training loop: the gaps
    between readings are whole loop iterations, timed from outside the loop.

    With ``between``, that function runs inside every call and is timed on its own; the
    gaps exclude it. A training loop's steps and another step (the bare network) then
    alternate one to one, so both see the same machine even where its speed drifts within
    seconds. The CPU-time gaps are robust to other processes' load on a shared machine; the
    wall gaps are what a user waits for."""

    def __init__(self, cls: type, name: str, between: Callable[[], object] | None = None):
        self.cls, self.name, self.between = cls, name, between
        self.wall: list[float] = []
        self.cpu: list[float] = []
        self._leave: list[tuple[float, float]] = []
        self.between_wall: list[float] = []
        self.between_cpu: list[float] = []

    def __enter__(self) -> CallClock:
        self._orig = orig = getattr(self.cls, self.name)

        def wrapped(*args, **kwargs):
            self.wall.append(time.perf_counter())
            self.cpu.append(time.process_time())
            if self.between is not None:
                self.between()
                w, c = time.perf_counter(), time.process_time()
                self.between_wall.append(w - self.wall[-1])
                self.between_cpu.append(c - self.cpu[-1])
                self._leave.append((w, c))
            else:
                self._leave.append((self.wall[-1], self.cpu[-1]))
            return orig(*args, **kwargs)

        setattr(self.cls, self.name, wrapped)
        return self

    def __exit__(self, *exc: object) -> None:
        setattr(self.cls, self.name, self._orig)

    def gaps(self, skip: int = 0) -> tuple[list[float], list[float]]:
        """Wall and CPU seconds between consecutive calls (without ``between``'s time),
        dropping the first ``skip`` gaps."""
        arrive = list(zip(self.wall, self.cpu, strict=True))
        wall = [b[0] - a[0] for a, b in zip(self._leave, arrive[1:], strict=False)][skip:]
        cpu = [b[1] - a[1] for a, b in zip(self._leave, arrive[1:], strict=False)][skip:]
        return wall, cpu
