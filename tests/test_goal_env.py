"""The goal-conditioned view (gymnasium_robotics GoalEnv): Gymnasium's checker, the GoalEnv contract
``reward == compute_reward(achieved, desired, info)``, vectorised rewards for hindsight relabelling, and
goals met at the end of an expert episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_scan


@pytest.mark.parametrize("env_id", list(gym_scan.GOAL_ENV_IDS))
def test_check_env_and_reward_contract(env_id: str) -> None:
    env = gym.make(env_id, robot="panda")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    expert = gym_scan.ScriptedExpert(env.unwrapped.scan)
    achieved, desired, rewards = [], [], []
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(expert.act(None))
        assert reward == env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(reward)
        done = terminated or truncated
    assert terminated and rewards[-1] == 0.0 and rewards[0] == -1.0  # the expert meets every goal
    # Vectorised over a batch, as HER relabelling calls it; relabelled with achieved goals, every goal is met.
    batch = env.unwrapped.compute_reward(np.stack(achieved), np.stack(desired), {})
    assert batch.shape == (len(rewards),) and batch.tolist() == rewards
    relabelled = env.unwrapped.compute_reward(np.stack(achieved), np.stack(achieved), {})
    assert (relabelled == 0).all()


def test_goal_env_refuses_an_obs_type() -> None:
    with pytest.raises(ValueError, match="obs_type"):
        gym.make("ScanPickPlaceGoal-v0", obs_type="all")
