"""geopeg.expert: the paper's scripted show -> align -> insert expert."""

from geopeg.expert.scripted import (
    ExpertConfig,
    ScriptedExpert,
    jitter_targets,
    plan_waypoints,
    run_episode,
)

__all__ = ["ExpertConfig", "ScriptedExpert", "jitter_targets", "plan_waypoints", "run_episode"]
