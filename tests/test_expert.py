"""Scripted expert: success and stage progression on seeded episodes of both splits, both arms, both tasks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gym_scan

EPISODES = ((0, "base", 0), (1, "base", 57), (2, "base", 109), (3, "novel", 10), (4, "novel", 55))


def rollout(
    env: gym.Env, expert: gym_scan.ScriptedExpert, seed: int, split_index: int
) -> tuple[dict, list[int]]:
    obs, info = env.reset(seed=seed, options={"env_index": split_index})
    stages = [info["stage"]]
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(expert.act(obs))
        # The reward is stage progress: exactly the stages newly completed at this step.
        assert reward == info["stage"] - stages[-1]
        stages.append(info["stage"])
        done = terminated or truncated
    return info, stages


@pytest.mark.parametrize("robot", ["panda", "ur5e"])
@pytest.mark.parametrize("env_id", list(gym_scan.ENV_IDS))
def test_expert_succeeds_with_stage_progression(env_id: str, robot: str) -> None:
    envs = {
        split: gym.make(env_id, split=split, robot=robot, render_obs=False) for split in ("base", "novel")
    }
    # One expert per env and no expert.reset(): it must notice each new episode itself.
    experts = {split: gym_scan.ScriptedExpert(env) for split, env in envs.items()}
    for seed, split, index in EPISODES:
        info, stages = rollout(envs[split], experts[split], seed, index)
        assert info["is_success"], (env_id, robot, seed, info)
        assert len(stages) - 1 < 90
        assert np.all(np.diff(stages) >= 0)
        assert set(stages) == set(range(info["num_stages"] + 1))


@pytest.mark.parametrize("task", ["ScanPickPlace-v0", "ScanPickPlacePush-v0"])
def test_suboptimal_expert_succeeds_and_takes_longer(task: str) -> None:
    """Sub-optimal demos still finish the task, and longer detours (Experiment 2's length bias) make them
    longer still, within the 100-step limit."""
    env = gym.make(task, render_obs=False)
    lengths = {}
    for detours in (0, 1, 4):  # 0: the optimal expert
        expert = gym_scan.ScriptedExpert(env, suboptimal=detours > 0, seed=1, detours=max(detours, 1))
        total = 0
        for seed in range(3):
            info, stages = rollout(env, expert, seed, seed)
            assert info["is_success"]
            total += len(stages) - 1
        lengths[detours] = total
    assert lengths[0] < lengths[1] < lengths[4]
    with pytest.raises(ValueError, match="detours must be >= 1"):
        gym_scan.ScriptedExpert(env, suboptimal=True, detours=0)


def test_noise_injected_rollout_succeeds_and_is_seeded() -> None:
    """DART collection: perturbed execution, the expert's own action recorded, deterministic per seed."""
    from gym_scan.staging import rollout as collect_rollout

    env = gym.make("ScanPickPlace-v0", render_obs=False)
    clean, clean_info = collect_rollout(env, 3, False)
    noisy, info = collect_rollout(env, 3, False, action_noise=0.01, gripper_flip=0.01)
    again, _ = collect_rollout(env, 3, False, action_noise=0.01, gripper_flip=0.01)
    assert clean_info["is_success"] and info["is_success"]
    assert noisy["state"].shape != clean["state"].shape or not np.allclose(noisy["state"], clean["state"])
    np.testing.assert_array_equal(noisy["action"], again["action"])
    # Recorded labels are the expert's: positions step at most max_step (3 cm) from the executed command,
    # which is itself within a few noise std of the previous label, and gripper labels are 0 or 1.
    assert set(np.unique(noisy["action"][:, 3])) <= {0.0, 1.0}
    assert np.abs(np.diff(noisy["action"][:, :3], axis=0)).max() < 0.03 + 5 * 0.01


def test_expert_grasps_again_after_a_drop() -> None:
    """If the cube leaves the gripper during the transfer, the plan goes back to it and still succeeds.

    Over 20 cube positions, not one: after some drops (2 of 30 seeds on one CPU, other seeds on another:
    the trajectory's floating point differs) the Panda's joints 1 and 3, nearly coaxial near the shoulder
    singularity, saturate against each other and chatter, so the arm stalls 2 cm short of the waypoint above
    the cube (docs/design.md, "Known limitations"). The plan still goes back in every trial."""
    env = gym.make("ScanPickPlace-v0", render_obs=False, env_index=5)
    steps_of: dict[int, int] = {}  # the successful trials' lengths
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        expert = gym_scan.ScriptedExpert(env)
        dropped, steps, done, back = 0, 0, False, False
        while not done:
            action = expert.act(obs)
            if info["stage"] >= 1 and dropped < 3:  # picked: open the gripper for 3 steps, dropping it
                action = np.array([*action[:3], 1.0], dtype=np.float32)
                expert.executed(action)
                dropped += 1
            elif dropped == 3:  # the plan goes back: its command is above the dropped cube
                cube = env.unwrapped.object_positions()["cube"]
                back |= bool(np.linalg.norm(action[:2] - cube[:2]) < 0.005 and action[3] >= 0.5)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            done = terminated or truncated
        assert dropped == 3 and back, (seed, info)
        if info["is_success"]:
            steps_of[seed] = steps
    assert len(steps_of) >= 17, sorted(set(range(20)) - set(steps_of))
    seed = min(steps_of)
    clean_info, stages = rollout(env, gym_scan.ScriptedExpert(env), seed, 5)
    assert clean_info["is_success"] and steps_of[seed] > len(stages) - 1  # the re-grasp took its steps
