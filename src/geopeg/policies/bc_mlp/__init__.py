"""BC-MLP: per-frame features -> MLP ``hidden`` (paper: [1024, 1024]) -> action.

Its presets are the generic ``paper`` and ``cpu`` of geopeg.train.config (the paper's policy)."""

from geopeg.policies.bc_mlp.config import BCMLPConfig
from geopeg.policies.bc_mlp.model import BCMLP
from geopeg.policies.registry import PolicyEntry

POLICY = PolicyEntry("bc-mlp", "BC-MLP", BCMLPConfig, BCMLP, (), order=10, paper=True)
