"""The state contract (docs/design.md, "Environment state"): names, shapes, slot order, no target leak, the
obs_type modes, and the scripted experts' labels as a policy would see them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_scan
from gym_scan.bowls import ENVIRONMENTS, reverse_environment
from gym_scan.env import OBS_TYPES, ScanEnv
from gym_scan.labels import label_check
from gym_scan.staging import make_env, rollout
from gym_scan.state import environment_state_names


@pytest.mark.parametrize("obs_type", OBS_TYPES)
@pytest.mark.parametrize("env_id", list(gym_scan.ENV_IDS))
def test_check_env_every_obs_type(env_id: str, obs_type: str) -> None:
    env = gym.make(env_id, image_size=32, obs_type=obs_type)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert ("pixels" in obs) == (obs_type != "state")
    assert ("environment_state" in obs) == (obs_type != "pixels_agent_pos")
    env.close()


@pytest.mark.parametrize(("env_id", "dim"), [("ScanPickPlace-v0", 22), ("ScanPickPlacePush-v0", 25)])
def test_names_shape_and_values(env_id: str, dim: int) -> None:
    env = gym.make(env_id, split="novel", env_index=3, obs_type="state")
    obs, _ = env.reset(seed=5)
    names = env.unwrapped.environment_state_names
    assert len(names) == dim == obs["environment_state"].shape[0] and len(set(names)) == dim
    state = dict(zip(names, obs["environment_state"], strict=True))
    u: ScanEnv = env.unwrapped
    cube = [state["cube_x"], state["cube_y"], state["cube_z"]]
    np.testing.assert_allclose(cube, u.object_positions()["cube"], atol=1e-6)
    environment = u.environment
    front = environment.target if environment.target_slot == "front" else environment.distractor
    assert state["front_bowl_sides"] == front.sides
    np.testing.assert_allclose(state["front_bowl_radius"], front.radius, atol=1e-6)
    assert state["front_bowl_x"] > state["rear_bowl_x"]  # the front slot is the far half of the table
    assert abs(state["cube_yaw"]) <= np.pi / 4


def test_reverse_pair_is_the_same_scene_with_identical_state() -> None:
    """Slot order and slot-wise layout: (a, b) and (b, a) with one seed are one scene; nothing names the
    target, so the two environment states are identical."""
    for env_index in (0, 17, 63):
        environment = ENVIRONMENTS["base"][env_index]
        states = []
        for index in (env_index, reverse_environment(environment).index):
            env = gym.make("ScanPickPlacePush-v0", split="base", env_index=index, obs_type="state")
            obs, _ = env.reset(seed=11)
            for _ in range(3):  # identical physics too, not only the same initial layout
                obs = env.step(np.array([0.45, -0.1, 0.2, 1.0], dtype=np.float32))[0]
            states.append(obs["environment_state"])
        np.testing.assert_array_equal(states[0], states[1])


def test_state_mode_renders_nothing_and_matches_the_image_mode() -> None:
    fast = gym.make("ScanPickPlace-v0", obs_type="state")
    full = gym.make("ScanPickPlace-v0", obs_type="all", image_size=32)
    a, _ = fast.reset(seed=2)
    b, _ = full.reset(seed=2)
    assert fast.unwrapped._renderer is None
    np.testing.assert_array_equal(a["environment_state"], b["environment_state"])
    np.testing.assert_array_equal(a["agent_pos"], b["agent_pos"])


def test_novel_bowls_have_descriptors_no_base_bowl_has() -> None:
    names = environment_state_names(with_cup=False)
    descriptor = [i for i, n in enumerate(names) if n.startswith("front_bowl_") and n[-1] not in "xyz"]

    def descriptors(split: str) -> set[tuple[float, ...]]:
        out = set()
        for environment in ENVIRONMENTS[split][:20]:
            env = ScanEnv(split=split, env_index=environment.index, obs_type="state")
            env.reset(seed=0)
            out.add(tuple(np.round(env.environment_state()[descriptor], 4)))
        return out

    assert not descriptors("base") & descriptors("novel")


@pytest.mark.parametrize("robot", ["panda", "ur5e"])
@pytest.mark.parametrize("task", ["pp", "ppp"])
def test_expert_commands_are_functions_of_the_observation(task: str, robot: str) -> None:
    """The label check (gym_scan.labels) on real rollouts, clean and noise-injected: at every change point
    >= 90 % of the nearby states with the old gripper state already carry the new command."""
    env = make_env(task, "base", robot, None, 32, obs_type="state")
    episodes = []
    for seed in range(6):
        frames, info = rollout(env, seed, False, 0.01 * (seed % 2), 0.01 * (seed % 2))
        episodes.append((frames["state"], frames["env_state"], frames["action"]))
    check = label_check(episodes, env.unwrapped.environment_state_names)
    assert set(check) == ({"close", "release", "push_start"} if task == "ppp" else {"close", "release"})
    for change, c in check.items():
        assert c["states"] >= 2 and c["share"] >= 0.9, (change, c)
