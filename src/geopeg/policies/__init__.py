"""Visuomotor policies over the paper's image encoders: BC-MLP, BC-RNN, Diffusion Policy, ACT.

One folder per policy: ``policies/<name>/config.py`` (a :class:`PolicyConfig` subclass
declaring the sampler :class:`Window` it trains on, and its train presets),
``policies/<name>/model.py`` (the ``nn.Module``) and ``policies/<name>/__init__.py``
declaring its :class:`PolicyEntry` (``POLICY``), found when this package is imported: a new
policy is its folder. ``make_policy(cfg)`` builds one,
``policy.save_pretrained(dir)`` writes it as ``model.safetensors`` + ``config.json`` and
``load_policy(dir)`` restores it (also checkpoints of the earlier flat-config layout).
Every policy subclasses :class:`PolicyModule` (the trainable ``nn.Module`` base), and so
meets ``geopeg.envs.Policy``, the one act/reset contract every rollout drives.
``geopeg.policies.Policy``, this base's name before, still imports (with a
DeprecationWarning).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

from geopeg.errors import GeopegError
from geopeg.paths import read_error
from geopeg.policies import registry
from geopeg.policies.act.config import ACTConfig
from geopeg.policies.bc_mlp.config import BCMLPConfig
from geopeg.policies.bc_rnn.config import BCRNNConfig
from geopeg.policies.config import (
    POLICY_CONFIGS,
    PolicyConfig,
    Window,
    make_policy_config,
    policy_config_from_dict,
    validate_config,
    with_policy,
)
from geopeg.policies.core import PolicyModule, compute_stats
from geopeg.policies.diffusion.config import DiffusionConfig
from geopeg.policies.encoders import ENCODERS, Encoder, encoder_display, make_encoder
from geopeg.policies.registry import (
    POLICIES,
    POLICY_ENTRIES,
    PolicyEntry,
    TrainPreset,
    is_paper_policy,
    make_policy_entry,
    policy_display,
    policy_presets,
    register_policy,
    unregister_policy,
)

# The policy folders register themselves here, once, so that every name in POLICY_ENTRIES is
# known before any config is read (a folder's import only defines; this call registers).
registry.discover(__path__, __name__)

__all__ = [
    "ENCODERS",
    "POLICIES",
    "POLICY_CONFIGS",
    "POLICY_ENTRIES",
    "ACTConfig",
    "BCMLPConfig",
    "BCRNNConfig",
    "DiffusionConfig",
    "Encoder",
    "PolicyConfig",
    "PolicyEntry",
    "TrainPreset",
    "PolicyModule",
    "Window",
    "compute_stats",
    "encoder_display",
    "is_paper_policy",
    "load_policy",
    "make_encoder",
    "make_policy",
    "make_policy_config",
    "make_policy_entry",
    "policy_config_from_dict",
    "policy_display",
    "policy_presets",
    "register_policy",
    "unregister_policy",
    "validate_config",
    "with_policy",
]


def __getattr__(name: str) -> Any:
    # The base's old name: "Policy" alone is geopeg.envs.Policy, the act/reset contract.
    if name == "Policy":
        warnings.warn(
            "geopeg.policies.Policy is now geopeg.policies.PolicyModule (geopeg.envs.Policy "
            "is the act/reset contract of a rollout)",
            DeprecationWarning,
            stacklevel=2,
        )
        return PolicyModule
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_policy(
    cfg: PolicyConfig | None = None, load_weights: bool = True, **overrides
) -> PolicyModule:
    """Build a policy from ``cfg`` (fields overridable by keyword, ``policy=`` included: the
    shared fields then carry over to that policy's config). ``load_weights=False`` skips
    reading pretrained encoder files (a saved policy's weights replace them)."""
    cfg = cfg or make_policy_config(overrides.get("policy", "bc-mlp"))
    name = overrides.get("policy", cfg.policy)
    base = with_policy(cfg, name).to_dict()
    cfg = make_policy_config(**{**base, **overrides, "policy": name})
    validate_config(cfg)
    return POLICIES[cfg.policy](cfg, load_weights=load_weights)


def load_policy(directory: str | Path) -> PolicyModule:
    """Restore a policy written by ``save_pretrained`` (strict: any missing key fails)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    directory = Path(directory)
    cfg_path, weights = directory / "config.json", directory / "model.safetensors"
    if not cfg_path.is_file() or not weights.is_file():
        raise GeopegError(
            f"{directory} is not a saved policy (needs config.json and model.safetensors)"
        )
    fix = "re-save it (geopeg train --resume, or train again) or use another checkpoint"
    try:
        meta = json.loads(cfg_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise read_error(cfg_path, err, "policy config", fix) from None
    if not isinstance(meta, dict) or "policy_config" not in meta:
        raise GeopegError(f"{cfg_path} has no 'policy_config'; was it written by save_pretrained?")
    policy = make_policy(policy_config_from_dict(meta["policy_config"]), load_weights=False)
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError) as err:  # truncated, or not a safetensors file
        raise read_error(weights, err, "safetensors weights file", fix) from None
    missing, unexpected = policy.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise GeopegError(
            f"{weights} does not match its config: missing {missing[:3]}, unexpected {unexpected[:3]}"
        )
    policy.eval()
    return policy
