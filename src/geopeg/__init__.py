"""geopeg: dual-arm geometric peg-in-hole benchmark and toolkit.

Stages, in the order data flows (nothing lower imports anything higher):
``objects`` -> ``sim`` -> ``envs`` -> ``expert`` -> ``data`` -> ``policies``
-> ``train`` -> ``evaluate`` -> ``report`` -> ``pipeline`` (grid, quickstart).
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
    # v1 only: v0 (actions outside action_space taken as given) is gone, and gymnasium.make
    # of it says "deprecated, use geopeg/PegInHole-v1". Must equal geopeg.envs.config.ENV_ID.
    if "geopeg/PegInHole-v1" not in gymnasium.registry:
        gymnasium.register(
            id="geopeg/PegInHole-v1",
            entry_point="geopeg.envs.peg_in_hole:PegInHoleEnv",
        )


_register_envs()
