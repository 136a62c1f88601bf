"""SCAN compound manipulation tasks (pick-place, pick-place-push) as Gymnasium + MuJoCo environments."""

from gymnasium.envs.registration import register

from gym_scan.env import ScanEnv
from gym_scan.expert import ScriptedExpert

MAX_EPISODE_STEPS = 100
ENV_IDS = {"ScanPickPlace-v0": "pp", "ScanPickPlacePush-v0": "ppp"}
# Goal-conditioned views (gymnasium_robotics.core.GoalEnv) for RL users: gym_scan.goal_env.
GOAL_ENV_IDS = {"ScanPickPlaceGoal-v0": "pp", "ScanPickPlacePushGoal-v0": "ppp"}

for _ids, _entry_point in (
    (ENV_IDS, "gym_scan.env:ScanEnv"),
    (GOAL_ENV_IDS, "gym_scan.goal_env:ScanGoalEnv"),
):
    for _name, _task in _ids.items():
        for _id in (_name, f"gym_scan/{_name}"):
            register(
                id=_id, entry_point=_entry_point, max_episode_steps=MAX_EPISODE_STEPS, kwargs={"task": _task}
            )

__all__ = ["ENV_IDS", "GOAL_ENV_IDS", "MAX_EPISODE_STEPS", "ScanEnv", "ScriptedExpert"]
