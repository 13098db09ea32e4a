"""Which seed to attempt next in a collection job, and when the job is done.

Attempts use seeds ``start, start + 1, ...``; the dataset is the first ``num_demos``
successful seeds in that order. The plan knows the outcomes so far (from the files, on
``--resume``) and the seeds in flight on workers, and hands out the smallest seed not yet
attempted, stopping as soon as the first ``num_demos`` successes are known.
"""

from __future__ import annotations


class SeedPlan:
    """Which seeds to attempt next, and when the first ``num_demos`` successes are known."""

    def __init__(self, start: int, num_demos: int, successes: set[int], failures: set[int]):
        self.start, self.num_demos = start, num_demos
        self.successes, self.failures = set(successes), set(failures)
        self.in_flight: set[int] = set()
        self._next = start

    def done(self) -> bool:
        count, s = 0, self.start
        while s in self.successes or s in self.failures:
            count += s in self.successes
            if count >= self.num_demos:
                return True
            s += 1
        return False

    def next_seed(self) -> int | None:
        """The smallest seed not yet attempted, or None when no more are needed now."""
        if self.done() or (
            self.in_flight and len(self.in_flight) >= self.num_demos - len(self.successes)
        ):
            return None
        while (
            self._next in self.successes
            or self._next in self.failures
            or self._next in self.in_flight
        ):
            self._next += 1
        self.in_flight.add(self._next)
        return self._next

    def record(self, seed: int, success: bool) -> None:
        self.in_flight.discard(seed)
        (self.successes if success else self.failures).add(seed)
