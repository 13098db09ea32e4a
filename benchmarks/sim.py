"""Simulation: physics time per policy step and render time per step (three views),
at 84 and 224 px, in each physics mode, measured along scripted-expert episodes."""

from __future__ import annotations

from benchmarks.common import MethodTimer, Report, summarize


def _expert_episode(env, seed: int) -> None:
    from geopeg.data.collect import record_episode
    from geopeg.expert import ScriptedExpert

    record_episode(env, ScriptedExpert(), seed)


def run(sizes: tuple[int, ...] = (84, 224), episodes: int = 3) -> Report:
    from geopeg.envs.config import EnvConfig
    from geopeg.envs.peg_in_hole import PegInHoleEnv
    from geopeg.sim.scene import Scene

    rep = Report("simulation", meta={"episodes": episodes, "views": 3, "variation": "XZTYZR"})
    for physics in ("contact", "kinematic"):
        for size in sizes:
            env = PegInHoleEnv(
                config=EnvConfig(variation="XZTYZR", physics=physics, image_size=size)
            )
            _expert_episode(env, 10_000)  # warm-up: loads the object pairs, caches shaders
            per_step, per_render, per_env_step, per_ik = [], [], [], []
            for k in range(episodes):
                with (
                    MethodTimer(Scene, ("step", "render")) as t,
                    MethodTimer(PegInHoleEnv, ("step", "_ik")) as e,
                ):
                    _expert_episode(env, k)
                per_step.append(t.seconds["step"] / max(t.calls["step"], 1))
                per_render.append(t.seconds["render"] / max(t.calls["render"], 1))
                per_env_step.append(e.seconds["step"] / max(e.calls["step"], 1))
                per_ik.append(e.seconds["_ik"] / max(e.calls["step"], 1))
            env.close()
            if size == sizes[0]:
                rep.measures.append(
                    summarize(f"physics per policy step ({physics}, 24 x 240 Hz)", "ms",
                              [1e3 * s for s in per_step])
                )  # fmt: skip
                rep.measures.append(
                    summarize(f"  IK both arms per policy step ({physics})", "ms",
                              [1e3 * s for s in per_ik], note="inside env.step")
                )  # fmt: skip
            rep.measures += [
                summarize(f"render 3 views at {size} px ({physics})", "ms",
                          [1e3 * s for s in per_render]),
                summarize(f"  full env.step, {size} px ({physics})", "ms",
                          [1e3 * s for s in per_env_step], note="physics + IK + render + info"),
            ]  # fmt: skip
    rep.notes += [
        "per call of Scene.step / Scene.render / PegInHoleEnv.step (and its _ik) (MethodTimer) along "
        f"{episodes} scripted-expert episode(s) per setting, after one warm-up episode; "
        "the median is over episodes",
        "physics is the same at every image size, so it is timed along the first size's episodes",
    ]
    return rep
