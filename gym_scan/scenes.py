"""Scenes per bowl pair: the meta-test's trial seeds keyed on the environment's pair of bowls.

``ScanEnv.reset(seed=s)`` places the cube and the bowls from ``s`` alone, and ``lerobot-eval`` resets trial
i of every environment with ``seed + i``, so 56 environments x 20 trials would start from only 20 scenes.
:func:`pair_scene_seed` mixes the trial seed with the environment's unordered bowl pair: different pairs
get different scenes, while an environment and its reverse (same bowls, other target) keep the same scene
per trial, which the demo-swap control and the no-leak check rely on. Every method evaluated with the same
seed still meets the same scenes (common random numbers).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from gym_scan.bowls import BOWLS, SPLITS, Environment, get_environment

SCENE_MODES = ("pair", "shared")  # "shared": trial i starts from one scene in every environment (the old)


def pair_scene_seed(environment: Environment, seed: int) -> int:
    """The reset seed of trial seed ``seed`` in ``environment``: a hash of (seed, split, bowl pair) that is
    the same for an environment and its reverse."""
    bowls = BOWLS[environment.split]
    pair = sorted((bowls.index(environment.target), bowls.index(environment.distractor)))
    entropy = [int(seed), SPLITS.index(environment.split), *pair]
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint32)[0])


def check_scene_mode(scenes: str) -> None:
    if scenes not in SCENE_MODES:
        raise ValueError(f"`scenes` must be one of {list(SCENE_MODES)}. Got {scenes!r}.")


def scene_seed(environment: Environment, seed: int, scenes: str = "pair") -> int:
    """The seed ``ScanEnv.reset`` gets for trial seed ``seed`` under the ``scenes`` mode."""
    check_scene_mode(scenes)
    return pair_scene_seed(environment, seed) if scenes == "pair" else int(seed)


class PairSceneSeeds(gym.Wrapper):
    """Resets a fixed-environment :class:`~gym_scan.env.ScanEnv` with :func:`pair_scene_seed` of the seed it
    is given; ``reset()`` without a seed continues the env's random stream as usual."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        scan = env.unwrapped
        if getattr(scan, "env_index", None) is None:
            raise ValueError("PairSceneSeeds needs an env with a fixed `env_index` (its bowl pair).")
        self._environment = get_environment(scan.split, scan.env_index)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            seed = pair_scene_seed(self._environment, seed)
        return self.env.reset(seed=seed, options=options)
