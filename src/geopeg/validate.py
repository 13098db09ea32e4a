"""Numeric settings checked where a config is built: one rule per field, one line per bad value.

A config dataclass declares what each of its numeric fields may hold in a ``LIMITS`` class
variable and calls :func:`check_fields` from its ``__post_init__``::

    @dataclass
    class TrainConfig:
        lr: float = 1e-3
        LIMITS: ClassVar[Limits] = {"lr": Limit(gt=0)}

        def __post_init__(self) -> None:
            check_fields(self)

A subclass's ``LIMITS`` adds to its bases' (policy configs share ``PolicyConfig``'s). A bad
value (``nan``, ``inf``, a negative rate, a float where a count belongs) is a one-line
:class:`GeopegError` naming the flag as the command line spells it and the valid range, so
it stops the command before anything is written, instead of a traceback from torch or NumPy
minutes later. Rules between fields (``warmup_steps < steps``) stay with the config's own
checks. NumPy only in spirit: this module imports nothing but the standard library.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

from geopeg.errors import GeopegError


def _num(x: float) -> str:
    return repr(x) if isinstance(x, int) else f"{x:g}"


@dataclasses.dataclass(frozen=True)
class Limit:
    """What one numeric setting may hold: an integer or any finite number, within bounds.

    ``ge``/``gt``/``le``/``lt``: inclusive and exclusive bounds; ``multiple_of``: an integer
    step; ``optional``: None is allowed (the field's "use the default" value); ``also``: words
    allowed instead of a number (``--videos failures``); ``unit``: appended to the message.
    A tuple value is checked element by element."""

    integer: bool = False
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    multiple_of: int | None = None
    optional: bool = False
    also: tuple[str, ...] = ()
    unit: str = ""

    def or_none(self) -> Limit:
        """The same rule for an ``X | None`` field."""
        return dataclasses.replace(self, optional=True)

    def describe(self) -> str:
        """``an integer >= 1``, ``a finite number in [0, 1)`` ..."""
        text = "an integer" if self.integer else "a finite number"
        lo = f"[{_num(self.ge)}" if self.ge is not None else None
        lo = f"({_num(self.gt)}" if self.gt is not None else lo
        hi = f"{_num(self.le)}]" if self.le is not None else None
        hi = f"{_num(self.lt)})" if self.lt is not None else hi
        if lo and hi:
            text += f" in {lo}, {hi}"
        elif lo:
            text += f" {'>=' if lo[0] == '[' else '>'} {lo[1:]}"
        elif hi:
            text += f" {'<=' if hi[-1] == ']' else '<'} {hi[:-1]}"
        if self.multiple_of:
            text += f", a multiple of {self.multiple_of}"
        if self.also:
            text += f", or one of {', '.join(self.also)}"
        return text + (f" ({self.unit})" if self.unit else "")

    def problem(self, value: Any) -> str | None:
        """Why ``value`` breaks the rule (``"is not a finite number"``), or None if it holds."""
        if value is None:
            return None if self.optional else "is not a number"
        if isinstance(value, str) and value in self.also:
            return None
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"is a {type(value).__name__}, not a number"
        if self.integer and not isinstance(value, numbers.Integral):
            return "is not an integer"
        if not math.isfinite(value):
            return "is not a finite number"
        ge, gt, le, lt = self.ge, self.gt, self.le, self.lt
        low = (ge is not None and value < ge) or (gt is not None and value <= gt)
        high = (le is not None and value > le) or (lt is not None and value >= lt)
        if low or high:
            return "is out of range"
        if self.multiple_of and int(value) % self.multiple_of:
            return f"is not a multiple of {self.multiple_of}"
        return None


Limits = dict[str, Limit]

# The rules most fields share.
COUNT = Limit(integer=True, ge=1)
"""How many of something (steps, episodes, workers, layers): an integer >= 1."""
NON_NEGATIVE_INT = Limit(integer=True, ge=0)
"""An integer where 0 means none or off (warm-up steps, videos, padding)."""
SEED = Limit(integer=True, ge=0, le=2**32 - 1)
"""A seed: the range NumPy's and torch's generators all take."""
POSITIVE = Limit(gt=0)
NON_NEGATIVE = Limit(ge=0)
FRACTION = Limit(ge=0, lt=1)
"""A share of something, 0 included and 1 excluded (valid fraction, dropout, Adam's betas)."""
IMAGE_SIZE = Limit(integer=True, ge=8, le=1024, unit="pixels, e.g. 84 or 224")


def spell(name: str, prefix: str = "--") -> str:
    """A field as the user typed it: ``--batch-size`` (tyro's flag), ``--expert.jitter``
    (a nested config's), or ``clearance`` for a config built only from Python (prefix "")."""
    return prefix + name.replace("_", "-") if prefix.startswith("--") else prefix + name


def limits_of(cls: type) -> Limits:
    """``LIMITS`` of ``cls`` merged with its bases' (a subclass's rule wins)."""
    merged: Limits = {}
    for klass in reversed(cls.__mro__):
        merged.update(vars(klass).get("LIMITS", {}))
    return merged


def _leaves(value: Any) -> list[Any]:
    """The numbers of a value: itself, a tuple's elements, a dict's values (recursively)."""
    if isinstance(value, dict):
        value = list(value.values())
    if isinstance(value, tuple | list):
        return [leaf for item in value for leaf in _leaves(item)]
    return [value]


def check_value(value: Any, limit: Limit, flag: str) -> None:
    """One-line GeopegError if ``value`` (or an element of a tuple or dict) breaks ``limit``."""
    for item in _leaves(value):
        why = limit.problem(item)
        if why is None:
            continue
        if isinstance(value, tuple | list | dict):
            shown = f"{flag} {value!r}: {item!r}"
        else:
            shown = f"{flag} {item!r}" if flag.startswith("--") else f"{flag}={item!r}"
        raise GeopegError(f"{shown} {why}; give {limit.describe()}")


def check_fields(cfg: Any, prefix: str = "--") -> None:
    """Check every field of dataclass ``cfg`` that its class's ``LIMITS`` (or a base's) names;
    ``prefix`` spells the flags (see :func:`spell`)."""
    for name, limit in limits_of(type(cfg)).items():
        check_value(getattr(cfg, name), limit, spell(name, prefix))


def numeric_fields(cls: type) -> list[str]:
    """Names of the fields of dataclass ``cls`` whose type holds an int or a float (alone, in a
    tuple, or optional): what a ``LIMITS`` must cover (the tests check that it does)."""
    out = []
    for f in dataclasses.fields(cls):
        words = str(f.type).replace("[", " ").replace("]", " ").replace(",", " ").split()
        if "int" in words or "float" in words:
            out.append(f.name)
    return out
