"""The policy registry: one :class:`PolicyEntry` per policy folder, found by :func:`discover`.

A policy folder ``policies/<name>/`` declares ``POLICY = PolicyEntry(...)`` in its
``__init__.py``: the registered name, the display name the report gives its rows, its config
and model classes and its train presets. Everything else that names policies derives from
``POLICY_ENTRIES``: ``POLICIES`` / ``POLICY_CONFIGS``, the train presets
(``geopeg.train.config``), the grids' per-policy presets, the report's labels and the CLI
help. A train preset is declared here as *data* (field values): policies sit below train,
so ``geopeg.train.config`` builds the ``TrainConfig`` from it.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from geopeg.errors import GeopegError
from geopeg.policies.config import POLICY_CONFIGS, PolicyConfig

if TYPE_CHECKING:
    from geopeg.policies.core import PolicyModule

# The generic presets of geopeg.train.config ("paper", "cpu") name the two sizings; a
# policy's preset of one sizing is what a grid of that train_preset trains the policy with.
SIZINGS = ("paper", "cpu")


@dataclass(frozen=True)
class TrainPreset:
    """A train preset of one policy (``geopeg train --preset NAME``), as field values."""

    name: str
    sizing: str
    """paper (the published recipe) or cpu (sized for minutes on two cores)."""
    model: Mapping[str, Any]
    """Fields of the policy's config (the rest at the config's defaults)."""
    train: Mapping[str, Any]
    """Fields of geopeg.train.TrainConfig (the rest at its defaults)."""

    def __post_init__(self) -> None:
        if self.sizing not in SIZINGS:
            raise GeopegError(
                f"preset {self.name!r}: unknown sizing {self.sizing!r}; valid: {', '.join(SIZINGS)}"
            )
        # Read-only views: a preset is a fact, not a default to be edited in place.
        object.__setattr__(self, "model", MappingProxyType(dict(self.model)))
        object.__setattr__(self, "train", MappingProxyType(dict(self.train)))


# The encoders the chunked policies' presets share (their papers' ResNet-18 with spatial
# softmax at 84 px; the slim width-16 one for CPUs), and the CPU presets' logging cadence.
PAPER_ENCODER: Mapping[str, Any] = MappingProxyType(
    {"encoder": "resnet18", "encoder_pool": "spatial-softmax", "image_size": 84}
)
CPU_ENCODER: Mapping[str, Any] = MappingProxyType(
    {"encoder": "resnet18-slim", "encoder_width": 16, "image_size": 84}
)
CPU_CADENCE: Mapping[str, Any] = MappingProxyType({"eval_every": 500, "checkpoint_every": 500})


@dataclass(frozen=True)
class PolicyEntry:
    """Everything geopeg needs to know of one policy."""

    name: str
    """Registered name (``--policy``); the config's ``policy`` default must be it."""
    display: str
    """Name in the report's rows and titles (e.g. ``Diffusion Policy``)."""
    config: type[PolicyConfig]
    model: type[PolicyModule]
    presets: tuple[TrainPreset, ...] = ()
    order: int = 100
    """Place in listings (help text, error messages): lower first, then by name."""
    paper: bool = False
    """The paper's own policy (BC-MLP): its report rows are the plain encoder name, and only
    its numbers stand beside the paper's in the same row."""

    def preset(self, sizing: str) -> TrainPreset | None:
        """This policy's preset of ``sizing`` (None: it trains from the generic one)."""
        return next((p for p in self.presets if p.sizing == sizing), None)


POLICY_ENTRIES: dict[str, PolicyEntry] = {}
POLICIES: dict[str, type[PolicyModule]] = {}


def register_policy(entry: PolicyEntry) -> None:
    """Add ``entry`` to ``POLICY_ENTRIES`` (and its classes to ``POLICIES`` / ``POLICY_CONFIGS``),
    keeping the listing order; a one-line error for a clash."""
    default = entry.config().policy
    if default != entry.name:
        raise GeopegError(
            f"{entry.config.__name__}.policy defaults to {default!r}, not {entry.name!r}"
        )
    if entry.name in POLICY_ENTRIES and POLICY_ENTRIES[entry.name] != entry:
        raise GeopegError(f"policy {entry.name!r} is registered twice; rename one of them")
    taken = {p.name: s.name for s in POLICY_ENTRIES.values() for p in s.presets if s != entry}
    clash = [p.name for p in entry.presets if p.name in taken or p.name in SIZINGS]
    if clash:
        raise GeopegError(f"policy {entry.name!r}: preset names {clash} are taken; rename them")
    entries = sorted(
        {**POLICY_ENTRIES, entry.name: entry}.values(), key=lambda e: (e.order, e.name)
    )
    for table in (POLICY_ENTRIES, POLICIES, POLICY_CONFIGS):
        table.clear()
    for e in entries:
        POLICY_ENTRIES[e.name], POLICIES[e.name], POLICY_CONFIGS[e.name] = e, e.model, e.config


def unregister_policy(name: str) -> None:
    """Drop a policy registered by :func:`register_policy` (tests' throwaway policies)."""
    for table in (POLICY_ENTRIES, POLICIES, POLICY_CONFIGS):
        table.pop(name, None)


def discover(path: Iterable[str], package: str) -> None:
    """Register the ``POLICY`` of every subpackage of ``package`` (its policy folders)."""
    for info in pkgutil.iter_modules(path):
        if info.ispkg:
            module = importlib.import_module(f"{package}.{info.name}")
            if isinstance(getattr(module, "POLICY", None), PolicyEntry):
                register_policy(module.POLICY)


def make_policy_entry(name: str) -> PolicyEntry:
    """The registered policy ``name`` (a one-line error lists the valid names)."""
    if name not in POLICY_ENTRIES:
        raise GeopegError(f"unknown policy {name!r}; valid policies: {', '.join(POLICY_ENTRIES)}")
    return POLICY_ENTRIES[name]


def policy_display(name: str | None) -> str:
    """A policy's display name (a name that is not registered, e.g. an adapter's, as is)."""
    entry = POLICY_ENTRIES.get(name or "")
    return entry.display if entry else str(name)


def is_paper_policy(name: str | None) -> bool:
    """True for the paper's policy, and for no policy recorded (the paper's CSVs, old rows)."""
    return name is None or (name in POLICY_ENTRIES and POLICY_ENTRIES[name].paper)


def policy_presets(sizing: str) -> dict[str, str]:
    """policy -> the name of its preset of ``sizing``, for the policies that declare one."""
    return {e.name: p.name for e in POLICY_ENTRIES.values() if (p := e.preset(sizing))}
