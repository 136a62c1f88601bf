"""Seeded fuzzing of what users feed the env and the policy: mixed valid, extreme and malformed actions
through real MuJoCo steps, and non-finite or wrongly shaped inputs to `select_action`. Nothing may crash
with anything but a clear ValueError/TypeError, and no observation or action may be non-finite."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import gym_scan  # noqa: F401  (registers the ids)

ROOT = Path(__file__).resolve().parent.parent


def mixed_action(rng: np.random.Generator):
    """One of: an in-range action, an extreme one, NaN/inf, a wrong shape, a list, a string, None."""
    kind = rng.integers(9)
    valid = rng.uniform([0.15, -0.35, 0.0, 0.0], [0.75, 0.35, 0.4, 1.0])
    return [
        valid,
        valid * 1e6,
        -valid,
        np.where(rng.random(4) < 0.5, np.nan, valid),
        np.where(rng.random(4) < 0.5, np.inf, -np.inf) * np.ones(4),
        rng.uniform(size=int(rng.integers(0, 8)) or 5),
        list(valid),
        "0.5 0 0.2 1",
        None,
    ][kind]


def finite(obs) -> bool:
    if isinstance(obs, dict):
        return all(finite(v) for v in obs.values())
    return bool(np.all(np.isfinite(obs)))


@pytest.mark.parametrize("obs_type", ["state", "pixels_agent_pos"])
@pytest.mark.parametrize("env_id", ["ScanPickPlace-v0", "ScanPickPlacePush-v0"])
def test_env_takes_1000_mixed_inputs(env_id: str, obs_type: str) -> None:
    rng = np.random.default_rng(0)
    env = gym.make(env_id, split="novel", env_index=5, obs_type=obs_type, image_size=32)
    obs, _ = env.reset(seed=0)
    stepped = refused = 0
    for _ in range(1000):
        action = mixed_action(rng)
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except (ValueError, TypeError) as e:
            refused += 1
            assert "action" in str(e) or "convert" in str(e), e  # names the problem
            continue
        stepped += 1
        assert finite(obs) and env.observation_space.contains(obs) and np.isfinite(reward)
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    assert stepped > 200 and refused > 400  # both kinds were exercised


def test_select_action_refuses_non_finite_or_misshaped_inputs() -> None:
    from lerobot_scan.policies.scan.modeling_scan import ScanPolicy

    policy = ScanPolicy.from_pretrained(ROOT / "checkpoints" / "scan_pp_state")
    cfg = policy.config
    env_dim = cfg.input_features[cfg.env_state_key].shape[0]
    task = "Pick up the yellow cube and place it in the black square bowl."
    policy.set_demonstrations(task, [{cfg.env_state_key: torch.zeros(10, env_dim)}] * cfg.n_demos)
    rng = np.random.default_rng(0)
    for _ in range(50):
        batch = {"observation.state": torch.randn(2, 4), cfg.env_state_key: torch.randn(2, env_dim),
                 "task": [task] * 2}  # fmt: skip
        kind = rng.integers(4)
        if kind == 0:
            action = policy.select_action(batch)
            assert action.shape == (2, 4) and torch.isfinite(action).all()
            continue
        if kind == 1:
            batch["observation.state"][0, rng.integers(4)] = float("nan")
        elif kind == 2:
            batch[cfg.env_state_key] = torch.randn(2, env_dim + 1)
        else:
            batch["observation.state"][1, 0] = float("inf")
        with pytest.raises(ValueError, match="non-finite|must be"):
            policy.select_action(batch)
        policy.reset()
    # Finite inputs whose sum overflows pass: a non-finite sum only triggers the element-wise check.
    huge = {"observation.state": torch.full((2, 4), 3e38), cfg.env_state_key: torch.zeros(2, env_dim)}
    policy.check_inputs(huge)
    huge["observation.state"][0, 0] = float("-inf")  # the element-wise check finds it
    with pytest.raises(ValueError, match="non-finite"):
        policy.check_inputs(huge)
