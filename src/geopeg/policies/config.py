"""Policy configs: the fields every policy shares (encoder stack, views, normalisation,
action representation), the window each policy asks the sampler for, and the config registry.

Each policy folder (``policies/<name>/config.py``) defines a dataclass subclass of
:class:`PolicyConfig`; its ``PolicyEntry`` (``policies/registry.py``) registers it, and
``POLICY_CONFIGS`` maps the policy name to that class. A config round-trips through JSON (``to_dict`` /
:func:`policy_config_from_dict`), which is how checkpoints and run folders store it.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any, ClassVar

from geopeg.errors import GeopegError
from geopeg.policies.encoders import check_encoder_name
from geopeg.sim.layout import VIEWS
from geopeg.validate import IMAGE_SIZE, NON_NEGATIVE_INT, Limit, Limits, check_fields

ACTIONS = ("absolute", "delta")
# Fields of the single flat config that every policy shared before the per-policy folders
# (format geopeg-policy/1). A flat dict carries all of them whatever its policy, so the ones
# that do not belong to the policy it names are dropped when such a dict is read.
LEGACY_FLAT_FIELDS = ("rotation", "rot_loss", "rot_weight", "hidden", "rnn_hidden", "rnn_layers",
                      "seq_len")  # fmt: skip


@dataclass(frozen=True)
class Window:
    """What the sampler serves for one training sample around its current frame ``t``.

    Observations: frames ``t - obs_steps + 1 .. t`` (the demo's first frame repeated before
    it starts). Actions: ``action_steps`` targets from ``t + action_start`` on (the first /
    last action repeated outside the demo, flagged in ``action_is_pad``)."""

    obs_steps: int = 1
    action_start: int = 0
    action_steps: int = 1


@dataclass
class PolicyConfig:
    """Fields shared by every policy (saved in its config.json)."""

    policy: str = "bc-mlp"
    """Policy kind (one of geopeg.policies.POLICIES, e.g. bc-mlp or diffusion)."""
    encoder: str = "resnet18"
    """Image encoder (see geopeg.policies.ENCODERS)."""
    frozen: bool | None = None
    """Freeze the encoder; None = frozen iff pretrained (the paper's setting)."""
    encoder_weights: str | None = None
    """Explicit pretrained weight file (else looked up in $GEOPEG_WEIGHTS and library caches)."""
    encoder_pool: str = "default"
    """From-scratch ResNets: avg or spatial-softmax; default = avg (spatial-softmax for -slim)."""
    encoder_width: int = 0
    """resnet18-slim base width (0 = 32)."""
    share_encoder: bool = True
    """One encoder for all views (batched in one pass) instead of one per view."""
    views: tuple[str, ...] = VIEWS
    """Camera views fed to the policy (subset of top, left_wrist, right_wrist)."""
    use_proprio: bool = True
    """Feed the 18-D end-effector poses to the head."""
    image_size: int = 84
    """Images are resized to image_size x image_size before the encoder."""
    vit_size: int = 224
    """Input size of ViT encoders (multiple of 16; position embeddings interpolated)."""
    shift_pad: int = 4
    """Random-shift augmentation in pixels at image_size (0 = off); never in eval mode."""
    action: str = "absolute"
    """Action representation: absolute ee targets or delta relative to the current proprio."""

    # Each policy's config adds the rules of its own fields (geopeg.validate).
    LIMITS: ClassVar[Limits] = {
        "encoder_width": NON_NEGATIVE_INT, "image_size": IMAGE_SIZE, "shift_pad": NON_NEGATIVE_INT,
        "vit_size": Limit(integer=True, ge=16, multiple_of=16, unit="e.g. 224"),
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)

    def window(self) -> Window:
        """Observation history and action targets this policy trains on (one frame, one
        action by default)."""
        return Window()

    def validate(self) -> None:
        """One-line GeopegError for a bad policy-specific setting (subclasses extend)."""

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


# Filled by geopeg.policies.registry.register_policy (one entry per policy folder).
POLICY_CONFIGS: dict[str, type[PolicyConfig]] = {}


def _check_policy(name: str) -> type[PolicyConfig]:
    if name not in POLICY_CONFIGS:
        raise GeopegError(f"unknown policy {name!r}; valid policies: {', '.join(POLICY_CONFIGS)}")
    return POLICY_CONFIGS[name]


def _tuples(cls: type[PolicyConfig], d: dict[str, Any]) -> dict[str, Any]:
    """JSON lists back to tuples for the tuple-typed fields of ``cls``."""
    out = dict(d)
    for f in dataclasses.fields(cls):
        if f.name in out and isinstance(out[f.name], list) and "tuple" in str(f.type):
            out[f.name] = tuple(out[f.name])
    return out


def make_policy_config(policy: str = "bc-mlp", **fields: Any) -> PolicyConfig:
    """The config of ``policy`` with ``fields`` set (a one-line error names unknown fields)."""
    cls = _check_policy(policy)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(fields) - names)
    if unknown:
        raise GeopegError(
            f"unknown {policy} config keys {unknown}; valid: {', '.join(sorted(names))}"
        )
    return cls(**_tuples(cls, {**fields, "policy": policy}))


def policy_config_from_dict(d: dict[str, Any]) -> PolicyConfig:
    """Inverse of ``to_dict``. Also reads the pre-folder flat layout (every field of every
    policy in one dict): its fields that the named policy does not have are dropped."""
    d = dict(d)
    cls = _check_policy(d.get("policy", "bc-mlp"))
    names = {f.name for f in dataclasses.fields(cls)}
    if all(k in d for k in LEGACY_FLAT_FIELDS):
        d = {k: v for k, v in d.items() if k in names or k not in LEGACY_FLAT_FIELDS}
    return make_policy_config(**d)


def with_policy(cfg: PolicyConfig, policy: str) -> PolicyConfig:
    """``cfg`` as the config of another policy: the fields of the two configs' nearest common
    base carried over (PolicyConfig's always; BCConfig's too between BC-MLP and BC-RNN, so
    a preset's turn head survives ``--policy bc-rnn``), the policy's own fields at their
    defaults (``cfg`` itself if it is that policy's config already)."""
    cls = _check_policy(policy)
    if type(cfg) is cls:
        return cfg
    base = next(b for b in type(cfg).__mro__ if issubclass(cls, b))  # PolicyConfig at most
    shared = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(base)}
    return cls(**{**shared, "policy": policy})


def validate_config(cfg: PolicyConfig, policies: tuple[str, ...] | None = None) -> None:
    """One-line GeopegError for any bad or incompatible setting (before anything is built);
    ``policies`` narrows the valid names (default: every registered policy)."""
    if policies is not None and cfg.policy not in policies:
        raise GeopegError(f"unknown policy {cfg.policy!r}; valid policies: {', '.join(policies)}")
    cls = _check_policy(cfg.policy)
    if type(cfg) is not cls:
        raise GeopegError(
            f"policy {cfg.policy!r} needs a {cls.__name__}, got a {type(cfg).__name__}; "
            "build it with geopeg.policies.make_policy_config"
        )
    check_encoder_name(cfg.encoder)
    if cfg.action not in ACTIONS:
        raise GeopegError(f"unknown action {cfg.action!r}; valid: {', '.join(ACTIONS)}")
    bad = [v for v in cfg.views if v not in VIEWS]
    if bad or len(set(cfg.views)) != len(cfg.views):
        raise GeopegError(
            f"bad views {list(cfg.views)}; choose distinct ones of {', '.join(VIEWS)}"
        )
    if not cfg.views and not cfg.use_proprio:
        raise GeopegError("policy sees nothing: give at least one view or use_proprio=True")
    if cfg.action == "delta" and not cfg.use_proprio:
        raise GeopegError(
            "action='delta' is relative to the current ee poses, which the policy must see: "
            "set use_proprio=True or action='absolute'"
        )
    if not 0 <= cfg.shift_pad < cfg.image_size // 4:
        raise GeopegError(f"shift_pad={cfg.shift_pad} must be in [0, image_size/4)")
    cfg.validate()
