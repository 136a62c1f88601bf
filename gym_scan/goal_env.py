"""A goal-conditioned view of the SCAN tasks for RL users: ``gymnasium_robotics.core.GoalEnv``.

``observation`` is ``agent_pos`` + ``environment_state`` (the state track's inputs), ``achieved_goal`` the
cube's position (PPP: and the cup's height), ``desired_goal`` the rest position of a cube in the target bowl
(PPP: and the height below which the cup is off the table). :meth:`ScanGoalEnv.compute_reward` is vectorised
over batches of goals, so hindsight relabelling (HER) can recompute rewards of stored transitions. The
reward is sparse, as in gymnasium-robotics' Fetch tasks: 0 when every goal is met, else -1.

    env = gym.make("ScanPickPlaceGoal-v0")
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

try:
    from gymnasium_robotics.core import GoalEnv
except ModuleNotFoundError as e:  # an optional extra: the plain envs do not need it
    raise ModuleNotFoundError(
        "The goal-conditioned SCAN envs need gymnasium-robotics: pip install 'lerobot_policy_scan[goal]' "
        "(or pip install gymnasium-robotics)"
    ) from e

from gym_scan.env import ScanEnv
from gym_scan.scene import BOWL_THICKNESS, CUBE_SIZE
from gym_scan.tasks import CUP_OFF_Z

DISTANCE_THRESHOLD = (
    0.05  # cube centre this close to the target's rest point: placed (inner apothem >= 6.8 cm)
)


class ScanGoalEnv(GoalEnv):
    """Goal view of :class:`gym_scan.env.ScanEnv` (same arguments, except ``obs_type``, always "state").

    ``info`` is the wrapped env's, so ``info["is_success"]`` (the task's own judgement: released, at rest)
    stays available next to the goal reward; ``terminated`` is ``compute_terminated``: every goal met.
    """

    metadata = ScanEnv.metadata

    def __init__(self, distance_threshold: float = DISTANCE_THRESHOLD, **kwargs: Any) -> None:
        if "obs_type" in kwargs:
            raise ValueError("ScanGoalEnv always observes the state; do not pass `obs_type`")
        self.scan = ScanEnv(obs_type="state", **kwargs)
        self.distance_threshold = distance_threshold
        self.with_cup = self.scan.task.with_cup
        self.action_space = self.scan.action_space
        self.render_mode = self.scan.render_mode
        inner = self.scan.observation_space
        obs_dim = inner["agent_pos"].shape[0] + inner["environment_state"].shape[0]
        goal_dim = 4 if self.with_cup else 3
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, (obs_dim,), dtype=np.float32),
                "achieved_goal": spaces.Box(-np.inf, np.inf, (goal_dim,), dtype=np.float32),
                "desired_goal": spaces.Box(-np.inf, np.inf, (goal_dim,), dtype=np.float32),
            }
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.scan.reset(seed=seed, options=options)
        return self._goal_obs(obs), info

    def step(self, action: np.ndarray):
        obs, _, _, truncated, info = self.scan.step(action)
        goal_obs = self._goal_obs(obs)
        reward = float(self.compute_reward(goal_obs["achieved_goal"], goal_obs["desired_goal"], info))
        terminated = bool(self.compute_terminated(goal_obs["achieved_goal"], goal_obs["desired_goal"], info))
        return goal_obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return self.scan.render()

    def close(self) -> None:
        self.scan.close()

    def goals_met(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """(...,) bool: the cube within ``distance_threshold`` of its rest point (PPP: and the cup off)."""
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        met = np.linalg.norm(achieved[..., :3] - desired[..., :3], axis=-1) < self.distance_threshold
        if self.with_cup:
            met &= achieved[..., 3] <= desired[..., 3]
        return met

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Sparse reward of (batches of) goals: 0 where every goal is met, else -1 (float32)."""
        return self.goals_met(achieved_goal, desired_goal).astype(np.float32) - 1.0

    def compute_terminated(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray:
        return self.goals_met(achieved_goal, desired_goal)

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)  # the TimeLimit wrapper truncates

    def _goal_obs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        positions = self.scan.object_positions()
        bowl = positions["target_bowl"]
        rest = [bowl[0], bowl[1], bowl[2] + BOWL_THICKNESS + CUBE_SIZE / 2]
        achieved, desired = list(positions["cube"]), rest
        if self.with_cup:
            achieved.append(positions["cup"][2])
            desired.append(CUP_OFF_Z)
        return {
            "observation": np.concatenate([obs["agent_pos"], obs["environment_state"]]).astype(np.float32),
            "achieved_goal": np.asarray(achieved, dtype=np.float32),
            "desired_goal": np.asarray(desired, dtype=np.float32),
        }
