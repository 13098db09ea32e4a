"""BC-MLP's config: one frame in, one action out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from geopeg.policies.bc import BCConfig
from geopeg.validate import COUNT, Limits


@dataclass
class BCMLPConfig(BCConfig):
    """Behaviour cloning with an MLP head (the paper's policy)."""

    policy: str = "bc-mlp"
    """Policy kind (see geopeg.policies.POLICIES)."""
    hidden: tuple[int, ...] = (1024, 1024)
    """Hidden layer sizes of the MLP head."""

    LIMITS: ClassVar[Limits] = {"hidden": COUNT}
