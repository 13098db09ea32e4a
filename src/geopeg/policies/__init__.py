"""Visuomotor policies: the paper's image encoders, BC-MLP and BC-RNN.

``make_policy(cfg)`` builds one, ``policy.save_pretrained(dir)`` writes it as
``model.safetensors`` + ``config.json`` and ``load_policy(dir)`` restores it.
"""

from __future__ import annotations

import json
from pathlib import Path

from geopeg.errors import GeopegError
from geopeg.policies.bc import BCMLP, BCRNN
from geopeg.policies.core import Policy, PolicyConfig, compute_stats, validate_config
from geopeg.policies.encoders import ENCODERS, Encoder, make_encoder

POLICIES: dict[str, type[Policy]] = {"bc-mlp": BCMLP, "bc-rnn": BCRNN}

__all__ = [
    "ENCODERS",
    "POLICIES",
    "Encoder",
    "Policy",
    "PolicyConfig",
    "compute_stats",
    "load_policy",
    "make_encoder",
    "make_policy",
    "validate_config",
]


def make_policy(cfg: PolicyConfig | None = None, load_weights: bool = True, **overrides) -> Policy:
    """Build a policy from ``cfg`` (fields overridable by keyword). ``load_weights=False``
    skips reading pretrained encoder files (a saved policy's weights replace them)."""
    cfg = PolicyConfig.from_dict({**(cfg or PolicyConfig()).to_dict(), **overrides})
    validate_config(cfg, tuple(POLICIES))
    return POLICIES[cfg.policy](cfg, load_weights=load_weights)


def load_policy(directory: str | Path) -> Policy:
    """Restore a policy written by ``save_pretrained`` (strict: any missing key fails)."""
    from safetensors.torch import load_file

    directory = Path(directory)
    cfg_path, weights = directory / "config.json", directory / "model.safetensors"
    if not cfg_path.is_file() or not weights.is_file():
        raise GeopegError(
            f"{directory} is not a saved policy (needs config.json and model.safetensors)"
        )
    meta = json.loads(cfg_path.read_text())
    if "policy_config" not in meta:
        raise GeopegError(f"{cfg_path} has no 'policy_config'; was it written by save_pretrained?")
    policy = make_policy(PolicyConfig.from_dict(meta["policy_config"]), load_weights=False)
    state = load_file(str(weights))
    missing, unexpected = policy.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise GeopegError(
            f"{weights} does not match its config: missing {missing[:3]}, unexpected {unexpected[:3]}"
        )
    policy.eval()
    return policy
