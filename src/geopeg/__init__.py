"""geopeg: dual-arm geometric peg-in-hole benchmark and toolkit.

Stages, in the order data flows (nothing lower imports anything higher):
``objects`` -> ``sim`` -> ``envs`` -> ``expert`` -> ``data`` -> ``policies``
-> ``train`` -> ``evaluate`` -> ``probe`` -> ``report`` -> ``pipeline`` (grid, quickstart).
"""

from __future__ import annotations

__version__ = "0.1.0"


def _register_envs() -> None:
    # Importing geopeg registers the Gymnasium environment; the env module
    # itself (PyBullet) is only imported by gymnasium.make.
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a core dependency
        return
    # v2 (geopeg.envs.config.ENV_ID; the paper's alignment rule by default) and v1, which is
    # v2 with align="relative" (v1's behaviour), so old datasets and runs replay as made.
    # v0 (actions outside action_space taken as given) is gone: gymnasium.make of it says
    # "deprecated". The ids are literal so that importing geopeg stays cheap.
    entry = "geopeg.envs.peg_in_hole:PegInHoleEnv"
    if "geopeg/PegInHole-v2" not in gymnasium.registry:
        gymnasium.register(id="geopeg/PegInHole-v2", entry_point=entry)
    if "geopeg/PegInHole-v1" not in gymnasium.registry:
        gymnasium.register(
            id="geopeg/PegInHole-v1", entry_point=entry, kwargs={"align": "relative"}
        )


_register_envs()
