"""Named benchmark grids: policies x encoders x variations x demo counts, with the shared
settings.

A grid is a plain config instance in ``GRIDS``; ``make_grid(name)`` lists the valid
names on a typo. The paper's protocol: 3 views (top + both wrists) + proprioception,
BC-MLP, 50k steps, batch 16, 224 px, evaluation 3 seed runs x 40 episodes.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from geopeg.envs.config import COMBO_VARIATIONS, SINGLE_VARIATIONS
from geopeg.errors import GeopegError
from geopeg.policies.registry import policy_presets
from geopeg.sim.layout import VIEWS
from geopeg.train.config import RECIPE_MODEL
from geopeg.validate import COUNT, IMAGE_SIZE, SEED, Limits, check_fields

PAPER_ENCODERS = (
    "resnet18",
    "resnet50",
    "imagenet-resnet50",
    "r3m-resnet50",
    "clip-resnet50",
    "imagenet-vit-b16",
    "clip-vit-b16",
    "mae-vit-b16",
)
SINGLE, COMBOS = SINGLE_VARIATIONS, COMBO_VARIATIONS
# The train preset of each policy that declares its own for the grid's sizing (its folder's
# PRESETS); the others train from the grid's train_preset.
PAPER_POLICY_PRESETS = policy_presets("paper")
CPU_POLICY_PRESETS = policy_presets("cpu")


@dataclasses.dataclass(frozen=True)
class GridSpec:
    """One benchmark grid: every (policy, encoder, variation, demos) cell is
    collect -> train -> eval."""

    name: str
    encoders: tuple[str, ...]
    variations: tuple[str, ...]
    num_demos: tuple[int, ...]
    image_size: int = 224
    """Square image size for data and policy (the paper: 224)."""
    views: tuple[str, ...] = VIEWS
    physics: str = "kinematic"
    """kinematic = the paper's published code (success is purely geometric)."""
    align: str = "paper"
    """The expert's alignment rule (EnvConfig.align): paper = the paper's code (each arm
    undoes its own grasp); relative = geopeg's rule before env v2 (the peg arm alone turns)."""
    policies: tuple[str, ...] = ("bc-mlp",)
    """Policies (geopeg.policies.POLICIES): one cell per policy x encoder x variation x demos."""
    train_preset: str = "paper"
    """geopeg.train preset the cell's train config starts from (paper or cpu)."""
    policy_presets: dict[str, str] = dataclasses.field(
        default_factory=lambda: dict(PAPER_POLICY_PRESETS)
    )
    """Preset per policy where it differs from train_preset (e.g. diffusion: diffusion-cpu)."""
    train_steps: int | None = 50_000
    """Training steps of every cell (None: each policy's preset's own)."""
    batch_size: int | None = 16
    """Batch size of every cell (None: each policy's preset's own)."""
    eval_episodes: int = 40
    eval_seeds: tuple[int, ...] = (0, 100, 200)
    max_steps: int = 60
    checkpoint: str = "last"
    """Checkpoint evaluated: last (the paper reports the model after all its steps) or best."""
    curve_steps: tuple[int, ...] = ()
    """A learning curve: training steps (below the last) whose snapshots of the same run are
    evaluated too, into <out>/curves/<cell>/step_<N>/ (the last step is the cell's own eval)."""
    compare_paper: str | None = "wrist_view"
    """Paper CSV placed beside our numbers in the report (3 views = its wrist_view table)."""
    train_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Extra geopeg.train config fields by name (e.g. {"device": "cpu"})."""
    model_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Policy config fields by name (e.g. {"encoder_pool": "avg", "encoder_width": 32})."""
    variation_demos: dict[str, tuple[int, ...]] = dataclasses.field(default_factory=dict)
    """Demo counts of a variation where they differ from num_demos (the paper trains ZR on
    100 demos and the combinations on 1000: {"ZR": (100,)} with num_demos=(1000,))."""

    LIMITS: ClassVar[Limits] = {
        "num_demos": COUNT, "image_size": IMAGE_SIZE, "train_steps": COUNT.or_none(),
        "batch_size": COUNT.or_none(), "eval_episodes": COUNT, "eval_seeds": SEED,
        "max_steps": COUNT, "variation_demos": COUNT, "curve_steps": COUNT,
    }  # fmt: skip

    def __post_init__(self) -> None:
        check_fields(self)  # --train-steps, --eval-episodes and --image-size override these

    def demos_for(self, variation: str) -> tuple[int, ...]:
        return tuple(self.variation_demos.get(variation, self.num_demos))

    def datasets(self) -> list[tuple[str, int]]:
        """(variation, demos): one dataset shared by every encoder of that cell column,
        smallest demo count first."""
        counts = sorted({n for v in self.variations for n in self.demos_for(v)})
        return [(v, n) for n in counts for v in self.variations if n in self.demos_for(v)]

    def cells(self) -> list[tuple[str, str, str, int]]:
        """(policy, encoder, variation, demos) for every cell, datasets grouped together."""
        return [(p, e, v, n) for v, n in self.datasets() for e in self.encoders
                for p in self.policies]  # fmt: skip


GRIDS: dict[str, GridSpec] = {
    "paper-table1": GridSpec("paper-table1", PAPER_ENCODERS, SINGLE, (100,)),
    "paper-table2": GridSpec("paper-table2", PAPER_ENCODERS, COMBOS, (1000,)),
    "paper-full": GridSpec("paper-full", PAPER_ENCODERS, SINGLE + COMBOS, (100, 1000, 10_000)),
    "demos-sweep": GridSpec("demos-sweep", ("resnet18",), COMBOS, (100, 1000, 10_000)),
    # CPU-sized versions: same grid shape, 84 px, fewer steps (hours, not weeks, on CPU).
    "cpu-table1": GridSpec(
        "cpu-table1",
        ("resnet18-slim",),
        SINGLE,
        (100,),
        image_size=84,
        train_preset="cpu",
        train_steps=5000,
        batch_size=32,
        policy_presets=CPU_POLICY_PRESETS,
    ),  # fmt: skip
    # The learners side by side: each policy's CPU preset (its own steps and batch) on XT
    # and ZR, 200 demos, contact physics, 84 px.
    "cpu-policies": GridSpec(
        "cpu-policies",
        ("resnet18-slim",),
        ("XT", "ZR"),
        (200,),
        image_size=84,
        physics="contact",
        align="relative",  # published in results/cpu-policies/ under env v1's rule
        policies=("bc-mlp", "diffusion", "act"),
        train_preset="cpu",
        policy_presets=CPU_POLICY_PRESETS,
        train_steps=None,
        batch_size=None,
        compare_paper=None,
    ),  # fmt: skip
    # The variations with turns, where the paper leaves the most room (ZR 0.825, XTZR 0.95,
    # YRZR 0.80, XZTYZR 0.40 at best), with each policy's CPU preset: the paper's protocol
    # (3 views + proprio, kinematic physics, 100 demos for ZR and 1000 for the combinations,
    # 3 x 40 episodes) at 84 px; then the same cells in contact physics.
    "cpu-turns": GridSpec(
        "cpu-turns",
        ("resnet18-slim",),
        ("ZR", "XTZR", "YRZR", "XZTYZR"),
        (1000,),
        variation_demos={"ZR": (100,)},
        image_size=84,
        align="relative",  # published in results/cpu-turns/ (-contact/) under env v1's rule
        policies=("bc-mlp", "diffusion", "act"),
        train_preset="cpu",
        policy_presets=CPU_POLICY_PRESETS,
        train_steps=None,
        batch_size=None,
    ),  # fmt: skip
    # For tests: seconds per cell.
    "tiny": GridSpec(
        "tiny",
        ("resnet18-slim",),
        ("XT", "ZR"),
        (3,),
        image_size=32,
        views=("top",),
        train_preset="cpu",
        train_steps=4,
        batch_size=4,
        eval_episodes=2,
        eval_seeds=(0,),
        max_steps=8,
        compare_paper="top_view",
        policy_presets=CPU_POLICY_PRESETS,
    ),  # fmt: skip
}


GRIDS["cpu-turns-contact"] = dataclasses.replace(
    GRIDS["cpu-turns"], name="cpu-turns-contact", physics="contact"
)
# cpu-turns' ZR x 100 cells under the paper's alignment rule (env v2's default), everything
# else as there: what the rule alone changes.
GRIDS["cpu-turns-zr-paper"] = dataclasses.replace(
    GRIDS["cpu-turns"], name="cpu-turns-zr-paper", variations=("ZR",), align="paper"
)
# The same cells under the relative rule: the control for cpu-turns-zr-paper on one machine.
GRIDS["cpu-turns-zr-relative"] = dataclasses.replace(
    GRIDS["cpu-turns-zr-paper"], name="cpu-turns-zr-relative", align="relative"
)

# Learning curves (results/learning-curves/): one long run per learner and dataset (the
# paper's demo counts, kinematic, 3 views + proprio, 84 px), its snapshots evaluated like
# the paper's own YRZR curve. The lr stays constant after the preset's warm-up (the paper's
# schedule), so each snapshot is the model after N steps of one recipe rather than a point
# halfway down a cosine. BC-MLP runs to the paper's 800k samples (25k x 32), the first point
# at the cpu preset's 64k; Diffusion Policy to 8x its preset's 38.4k.
_CURVES = dict(encoders=("resnet18-slim",), variations=("ZR", "YRZR"), num_demos=(1000,),
               variation_demos={"ZR": (100,)}, image_size=84, policy_presets=CPU_POLICY_PRESETS,
               batch_size=32, train_overrides={"lr_schedule": "constant"})  # fmt: skip
GRIDS["curves-bc-mlp"] = GridSpec(
    "curves-bc-mlp", **_CURVES, train_preset="cpu", train_steps=25_000,
    curve_steps=(2000, 4000, 8000, 12_500),
)  # fmt: skip
GRIDS["curves-diffusion"] = GridSpec(
    "curves-diffusion", **_CURVES, policies=("diffusion",), train_preset="cpu",
    train_steps=9600, curve_steps=(1200, 2400, 4800, 7200),
)  # fmt: skip

# What closes the gap on ZR (results/learning-curves/, attribution): the cpu-turns-zr-paper
# BC-MLP cell (its baseline) with one change each, at the same budget (2000 x 32 samples).
ATTRIBUTION: dict[str, dict[str, Any]] = {
    "px128": {"image_size": 128},
    "px224": {"image_size": 224},
    "avgpool": {"model_overrides": {"encoder_pool": "avg"}},
    "width32": {"model_overrides": {"encoder_width": 32}},
    "width64": {"model_overrides": {"encoder_width": 64}},
    "resnet18": {"encoders": ("resnet18",), "model_overrides": {"encoder_pool": "spatial-softmax"}},
    "top": {"views": ("top",)},
    "wrists": {"views": ("left_wrist", "right_wrist")},
    # no random-shift augmentation: the probes (results/probes/) saw the 4 px shift stop a
    # trained encoder from learning the in-hand turn
    "noshift": {"model_overrides": {"shift_pad": 0}},
    # learner side, aimed at the turn: make the encoder name each arm's in-hand turn
    "turnaux": {"model_overrides": {"turn_aux_weight": 0.1}},
    # ... and one action head per quarter turn, picked by that turn head (BCConfig.turn_mixture)
    "turnmix": {"model_overrides": {"turn_aux_weight": 0.1, "turn_mixture": True}},
}
# What combines best (the recipe search): changes of ATTRIBUTION together, or at another
# budget (still cosine lr, batch 32; train_steps x 32 samples).
COMBINATIONS: dict[str, dict[str, Any]] = {
    "noshift-turnaux": {"model_overrides": {"shift_pad": 0, "turn_aux_weight": 0.1}},
    "turnaux-256k": {"train_steps": 8000, "model_overrides": {"turn_aux_weight": 0.1}},
    "noshift-turnaux-256k": {
        "train_steps": 8000,
        "model_overrides": {"shift_pad": 0, "turn_aux_weight": 0.1},
    },
    "noshift-256k": {"train_steps": 8000, "model_overrides": {"shift_pad": 0}},
    "noshift-turnmix-256k": {
        "train_steps": 8000,
        "model_overrides": {"shift_pad": 0, "turn_aux_weight": 0.1, "turn_mixture": True},
    },
    "noshift-turnmix": {
        "model_overrides": {"shift_pad": 0, "turn_aux_weight": 0.1, "turn_mixture": True}
    },
}
for _name, _change in {**ATTRIBUTION, **COMBINATIONS}.items():
    GRIDS[f"zr-{_name}"] = dataclasses.replace(
        GRIDS["cpu-turns-zr-paper"], name=f"zr-{_name}", policies=("bc-mlp",), **_change
    )


# The recipe (results/recipe/): the best combination found on ZR x 100, on ZR x 100 and
# XTZR x 1000 (kinematic, 84 px, 64k samples), one grid per training seed (TrainConfig.seed:
# weight init and batch order) so that each trained model is its own cell.
RECIPE = dict(RECIPE_MODEL)  # the cpu-recipe preset's model fields (geopeg.train.config)
# The same at 4x the samples (8000 x 32 = 256k, cosine; about 41 min at the 104 samples/s
# of a non-AMX Xeon) on ZR x 100.
for _seed in (0, 1, 2):
    GRIDS[f"recipe-s{_seed}"] = dataclasses.replace(
        GRIDS["cpu-turns-zr-paper"], name=f"recipe-s{_seed}", policies=("bc-mlp",),
        variations=("ZR", "XTZR"), model_overrides=dict(RECIPE), train_overrides={"seed": _seed},
    )  # fmt: skip
    GRIDS[f"recipe-256k-s{_seed}"] = dataclasses.replace(
        GRIDS[f"recipe-s{_seed}"], name=f"recipe-256k-s{_seed}", variations=("ZR",),
        train_steps=8000,
    )  # fmt: skip
    GRIDS[f"recipe-256k-xtzr-s{_seed}"] = dataclasses.replace(
        GRIDS[f"recipe-256k-s{_seed}"], name=f"recipe-256k-xtzr-s{_seed}", variations=("XTZR",)
    )  # fmt: skip
# One more budget of the recipe: 16000 x 32 = 512k (cosine), past the 60-minute non-AMX
# budget (about 82 min at 104 samples/s); three training seeds, as at 64k and 256k.
for _seed in (0, 1, 2):
    GRIDS[f"recipe-512k-s{_seed}"] = dataclasses.replace(
        GRIDS[f"recipe-256k-s{_seed}"], name=f"recipe-512k-s{_seed}", train_steps=16_000
    )
    GRIDS[f"recipe-512k-xtzr-s{_seed}"] = dataclasses.replace(
        GRIDS[f"recipe-512k-s{_seed}"], name=f"recipe-512k-xtzr-s{_seed}", variations=("XTZR",)
    )

# Is ZR x 100 short of data rather than of samples? The recipe at 256k on ZR x 1000 (the
# paper's objects table has ZR at 1000 demos too), three training seeds.
for _seed in (0, 1, 2):
    GRIDS[f"recipe-256k-zr1000-s{_seed}"] = dataclasses.replace(
        GRIDS[f"recipe-256k-s{_seed}"], name=f"recipe-256k-zr1000-s{_seed}", variation_demos={}
    )

# The cpu-turns grid again with the recipe (BC-MLP only, the paper's alignment rule, 64k
# samples, training seed 0): kinematic, then contact. Kept beside cpu-turns(-contact), which
# stay as published. Its kinematic ZR and XTZR cells are recipe-s0's (the same cell config).
GRIDS["cpu-turns-recipe"] = dataclasses.replace(
    GRIDS["cpu-turns"], name="cpu-turns-recipe", align="paper", policies=("bc-mlp",),
    model_overrides=dict(RECIPE), train_overrides={"seed": 0},
)  # fmt: skip
GRIDS["cpu-turns-recipe-contact"] = dataclasses.replace(
    GRIDS["cpu-turns-recipe"], name="cpu-turns-recipe-contact", physics="contact"
)


def make_grid(name: str, **overrides: Any) -> GridSpec:
    """A named grid, optionally with fields replaced (``make_grid("tiny", train_steps=2)``)."""
    if name not in GRIDS:
        raise GeopegError(f"unknown grid {name!r}; valid grids: {', '.join(GRIDS)}")
    fields = {f.name for f in dataclasses.fields(GridSpec)}
    bad = sorted(set(overrides) - fields)
    if bad:
        raise GeopegError(f"unknown grid field(s) {bad}; valid: {', '.join(sorted(fields))}")
    return dataclasses.replace(GRIDS[name], **{k: v for k, v in overrides.items() if v is not None})
