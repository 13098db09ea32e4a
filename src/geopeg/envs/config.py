"""``EnvConfig``: everything that defines one peg-in-hole environment (JSON round trip).

``VARIATIONS`` maps a task-variation name (paper: XT, ZT, YR, ZR and combinations) to the
ranges of the in-hand grasp perturbation; ``variation="custom"`` uses the ``custom_*`` fields.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

from geopeg.errors import GeopegError
from geopeg.sim.layout import VIEWS
from geopeg.validate import COUNT, IMAGE_SIZE, Limit, Limits, check_fields, spell

# The Gymnasium id (registered by ``import geopeg``) and its version, recorded in datasets.
# v1: actions outside ``action_space`` are clipped into it and flagged (v0 took them as given).
# v2: the ``align`` rule, default ``paper`` (each arm undoes its own grasp, as in the paper's
#     code); v1's behaviour is ``align="relative"``. Seeds keep their grasps; the expert's
#     targets and ``info["insert_ee"]`` change. ``geopeg/PegInHole-v1`` stays registered as
#     v2 with ``align="relative"``, so old datasets and runs replay as they were made.
ENV_ID = "geopeg/PegInHole-v2"
ENV_VERSION = 2
LEGACY_ENV_ID = "geopeg/PegInHole-v1"


@dataclass(frozen=True)
class Variation:
    """Ranges of the grasp perturbation, sampled independently for each arm."""

    xt: float = 0.0
    """Half-range (m) of the uniform translation along the gripper X axis."""
    zt: float = 0.0
    """Half-range (m) of the uniform translation along the approach (Z) axis."""
    yr: float = 0.0
    """Half-range (rad) of the uniform rotation about the gripper Y (jaw) axis."""
    zr: bool = False
    """Sample a quarter turn about the approach axis among the shape's distinct ``zr_turns``."""


_T, _R = 0.01, math.radians(11.25)
VARIATIONS: dict[str, Variation] = {
    "none": Variation(),
    "XT": Variation(xt=_T),
    "ZT": Variation(zt=_T),
    "YR": Variation(yr=_R),
    "ZR": Variation(zr=True),
    "XTZR": Variation(xt=_T, zr=True),
    "ZTZR": Variation(zt=_T, zr=True),
    "YRZR": Variation(yr=_R, zr=True),
    "XZTYZR": Variation(xt=_T, zt=_T, yr=_R, zr=True),
}
SINGLE_VARIATIONS = ("XT", "ZT", "YR", "ZR")  # the paper's single variations (Table I)
COMBO_VARIATIONS = ("XTZR", "ZTZR", "YRZR", "XZTYZR")  # its combinations (Table II)
PAPER_VARIATIONS = SINGLE_VARIATIONS + COMBO_VARIATIONS
PHYSICS = ("contact", "kinematic")
ACTION_MODES = ("absolute", "delta")
PEG_ARMS = ("random", "left", "right")
RENDERERS = ("tiny", "egl")
# paper: each object goes to one canonical world pose, so each arm compensates its own grasp
# (its XT/ZT/YR offsets and its ZR turn); relative: the hole keeps its in-hand turn and the
# peg arm alone makes the relative turn (geopeg's rule before env v2).
ALIGN_RULES = ("paper", "relative")


# The fields of variation="custom"; geopeg collect has them as flags under the same names.
CUSTOM_RANGES = ("custom_xt", "custom_zt", "custom_yr_deg", "custom_zr")


def check_custom_flags(cfg: Any) -> None:
    """The custom ranges as flags (geopeg collect): they go with --variation custom, which
    needs one of them. (EnvConfig itself refuses only custom with every range 0: a stored
    config evaluated under another variation keeps its custom ranges.)"""
    given = [spell(k) for k in CUSTOM_RANGES if getattr(cfg, k)]
    if given and cfg.variation != "custom":
        raise GeopegError(
            f"{', '.join(given)} set the ranges of --variation custom, not of "
            f"{cfg.variation!r}; add --variation custom or drop them"
        )
    if cfg.variation == "custom" and not given:
        raise GeopegError(
            "--variation custom draws its grasp offsets from the --custom-* ranges, all 0 "
            "here; set --custom-xt, --custom-zt, --custom-yr-deg or --custom-zr"
        )


def _one_of(name: str, value: Any, valid: tuple | list) -> None:
    if value not in valid:
        raise GeopegError(f"unknown {name} {value!r}; valid: {', '.join(map(str, valid))}")


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of ``geopeg/PegInHole-v2``."""

    objects: tuple[str, ...] = ("all",)
    """Object set: shape names (e.g. arrow plus), symmetry orders (1, 2, 4 or order1 ...), or all."""
    turned45: bool = False
    """Use the harder set with every shape turned 45 degrees (paper supplement)."""
    variation: str = "XZTYZR"
    """Task variation: none, XT, ZT, YR, ZR, XTZR, ZTZR, YRZR, XZTYZR, or custom."""
    custom_xt: float = 0.0
    """variation=custom: half-range (m) of the X translation."""
    custom_zt: float = 0.0
    """variation=custom: half-range (m) of the approach-axis translation."""
    custom_yr_deg: float = 0.0
    """variation=custom: half-range (degrees) of the rotation about the jaw axis."""
    custom_zr: bool = False
    """variation=custom: sample quarter turns about the approach axis."""
    views: tuple[str, ...] = VIEWS
    """Camera views in the observation: a subset of top, left_wrist, right_wrist."""
    image_size: int = 224
    """Side (px) of the square images, rendered directly at this size (84 for CPU work)."""
    physics: str = "contact"
    """contact: blocks collide and really insert (or jam); kinematic: the paper's protocol."""
    clearance: float = 0.004
    """Radial peg/pocket clearance (m); the paper uses 0.004 (default) and 0.002."""
    max_steps: int = 60
    """Episode length limit in policy steps (10 Hz); truncates after this many."""
    action_mode: str = "absolute"
    """absolute: actions are world ee targets; delta: relative to the current ee poses."""
    peg_arm: str = "random"
    """Which arm holds the peg: random (drawn per episode), left or right."""
    renderer: str = "tiny"
    """tiny: PyBullet TinyRenderer (CPU); egl: the EGL plugin (needs an EGL driver)."""
    align: str = "paper"
    """Alignment rule of the expert's targets: paper (each arm turns its own object to a
    canonical pose, as in the paper's code) or relative (only the peg arm turns, by the
    smallest turn that makes the pair fit). Success does not depend on it."""

    LIMITS: ClassVar[Limits] = {
        "custom_xt": Limit(ge=0, le=0.03, unit="m, the custom variation's X half-range"),
        "custom_zt": Limit(ge=0, le=0.03, unit="m, the custom variation's Z half-range"),
        "custom_yr_deg": Limit(ge=0, le=45, unit="degrees, the custom variation's YR half-range"),
        "image_size": IMAGE_SIZE, "clearance": Limit(ge=0, unit="m, e.g. 0.004"), "max_steps": COUNT,
    }  # fmt: skip

    def __post_init__(self) -> None:
        # tyro/JSON may hand lists; keep tuples so the config stays hashable and frozen.
        object.__setattr__(self, "objects", tuple(str(o) for o in self.objects))
        object.__setattr__(self, "views", tuple(self.views))
        _one_of("variation", self.variation, [*VARIATIONS, "custom"])
        _one_of("physics", self.physics, PHYSICS)
        _one_of("action_mode", self.action_mode, ACTION_MODES)
        _one_of("peg_arm", self.peg_arm, PEG_ARMS)
        _one_of("renderer", self.renderer, RENDERERS)
        _one_of("align", self.align, ALIGN_RULES)
        if not self.views:
            raise GeopegError("views is empty; give at least one of " + ", ".join(VIEWS))
        for v in self.views:
            _one_of("view", v, VIEWS)
        if len(set(self.views)) != len(self.views):
            raise GeopegError(f"views {self.views} repeat a view; list each view once")
        check_fields(self, prefix="")  # numbers: image_size, max_steps, clearance, custom_*
        if not self.objects:
            raise GeopegError("objects is empty; give shape names, symmetry orders or 'all'")
        self.shape_names()  # validates the names
        if self.variation == "custom" and self.grasp_variation() == Variation():
            raise GeopegError(
                "variation 'custom' with every custom range at 0 perturbs no grasp; set "
                "custom_xt, custom_zt, custom_yr_deg or custom_zr (geopeg collect --custom-xt "
                "0.01 ...), or use variation 'none'"
            )

    def grasp_variation(self) -> Variation:
        """The ``Variation`` ranges this config samples grasps from."""
        if self.variation == "custom":
            return Variation(
                self.custom_xt, self.custom_zt, math.radians(self.custom_yr_deg), self.custom_zr
            )
        return VARIATIONS[self.variation]

    def shape_names(self) -> tuple[str, ...]:
        """The resolved object set: shape names in registry order, without repeats."""
        from geopeg.objects import SHAPES, make_shape

        orders = {name: make_shape(name).symmetry_order for name in SHAPES}
        chosen: list[str] = []
        for item in self.objects:
            key = item.lower().removeprefix("order")
            if key == "all":
                picked = list(SHAPES)
            elif key in ("1", "2", "4"):
                picked = [n for n in SHAPES if orders[n] == int(key)]
            elif item.lower() in SHAPES:
                picked = [item.lower()]
            else:
                raise GeopegError(
                    f"unknown object {item!r}; use shape names ({', '.join(SHAPES)}), "
                    "symmetry orders (1, 2, 4) or 'all'"
                )
            chosen += [n for n in picked if n not in chosen]
        return tuple(n for n in SHAPES if n in chosen)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EnvConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise GeopegError(f"unknown EnvConfig field(s) {unknown}; valid: {', '.join(names)}")
        return cls(**d)

    @classmethod
    def from_record(cls, env_args: dict[str, Any]) -> EnvConfig:
        """The config of a stored ``env_args`` record (dataset, run, eval) that draws the
        record's episodes again; see :func:`record_kwargs`."""
        config = cls.from_dict(record_kwargs(env_args))
        if env_args.get("shapes") is not None and list(config.shape_names()) != list(
            env_args["shapes"]
        ):  # the registry lost or reordered a recorded shape: no list draws those episodes
            raise GeopegError(
                f"the record's episodes were drawn from shapes {list(env_args['shapes'])}, but "
                f"this geopeg resolves them to {list(config.shape_names())}; use the geopeg "
                "version that made the record"
            )
        return config


def record_kwargs(env_args: dict[str, Any]) -> dict[str, Any]:
    """The ``env_kwargs`` of a stored ``env_args`` record, read as the env that made it.

    - Records of env version 1 predate ``align`` and were made under the relative rule, so
      they read back as ``align="relative"``, never as today's default.
    - A record keeps the shape list its episodes were drawn from (``shapes``: the object set
      resolved against the registry of the day, in draw order). An episode's shape is
      ``shapes[rng.integers(len(shapes))]``, so if the registry resolves the set to another
      list today (a shape added), every seed would draw another episode: the object set is
      then pinned to the recorded list, which draws the recorded episodes again
      (:func:`shape_drift` says so).
    """
    kwargs = legacy_kwargs(env_args)
    if shape_drift(env_args) is not None:
        kwargs["objects"] = list(env_args["shapes"])
    return kwargs


def legacy_kwargs(env_args: dict[str, Any]) -> dict[str, Any]:
    """The record's ``env_kwargs`` with ``align="relative"`` filled in for env version 1."""
    kwargs = dict(env_args.get("env_kwargs") or {})
    if int(env_args.get("env_version", ENV_VERSION)) < 2:
        kwargs.setdefault("align", "relative")
    return kwargs


def shape_drift(env_args: dict[str, Any]) -> str | None:
    """None when the record's object set resolves today to the shape list it was drawn from
    (or the record predates ``shapes``); else one line saying what changed."""
    recorded = env_args.get("shapes")
    if recorded is None:
        return None
    kwargs = dict(env_args.get("env_kwargs") or {})
    kwargs.pop("align", None)
    today = list(EnvConfig.from_dict(kwargs).shape_names())
    if today == list(recorded):
        return None
    return (f"objects {kwargs.get('objects')} resolve to {today} today, but the record's "
            f"episodes were drawn from {list(recorded)}")  # fmt: skip
