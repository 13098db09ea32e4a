"""geopeg.expert: the paper's scripted show -> align -> insert expert."""

from geopeg.expert.scripted import (
    ExpertConfig,
    ScriptedExpert,
    expert_episode,
    jitter_targets,
    plan_waypoints,
)

__all__ = ["ExpertConfig", "ScriptedExpert", "expert_episode", "jitter_targets", "plan_waypoints"]
