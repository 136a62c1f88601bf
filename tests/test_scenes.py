"""Meta-test scenes keyed on the bowl pair: reverse environments share each trial's scene, other pairs do
not, and the "shared" mode keeps the scene of trial i the same in every environment."""

import numpy as np
import pytest

from gym_scan.bowls import ENVIRONMENTS, reverse_environment
from gym_scan.scenes import pair_scene_seed, scene_seed
from lerobot_scan.envs import ScanEnvConfig


def test_pair_seeds_are_shared_by_reverse_environments_only():
    novel = ENVIRONMENTS["novel"]
    seeds = {env.index: pair_scene_seed(env, 1000) for env in novel}
    for env in novel:
        assert seeds[env.index] == seeds[reverse_environment(env).index]
    assert len(set(seeds.values())) == len(novel) // 2  # one scene per unordered pair
    base_seeds = {pair_scene_seed(env, 1000) for env in ENVIRONMENTS["base"]}
    assert len(base_seeds) == len(ENVIRONMENTS["base"]) // 2 and not base_seeds & set(seeds.values())
    trials = {pair_scene_seed(novel[0], 1000 + i) for i in range(20)}
    assert len(trials) == 20 and pair_scene_seed(novel[0], 1000) == pair_scene_seed(novel[0], 1000)
    assert scene_seed(novel[0], 1003, "shared") == 1003
    with pytest.raises(ValueError, match="`scenes` must be one of"):
        scene_seed(novel[0], 1000, "per_env")


def cube_and_bowls(scenes: str, indices: list[int], seed: int) -> dict[int, np.ndarray]:
    envs = ScanEnvConfig(obs_type="state", env_indices=indices, scenes=scenes).create_envs(n_envs=2)
    out = {}
    for index, vec in envs["ScanPickPlace-v0"].items():
        obs, _ = vec.reset(seed=[seed, seed + 1])
        out[index] = obs["environment_state"]
        vec.close()
    return out


def test_lerobot_eval_envs_meet_pair_scenes():
    env0 = ENVIRONMENTS["novel"][0]
    rev, other = reverse_environment(env0).index, 1  # env 1 pairs bowl 0 with another bowl
    pair = cube_and_bowls("pair", [0, rev, other], 1000)
    np.testing.assert_array_equal(pair[0], pair[rev])  # the same scene per trial, so swaps stay exact
    assert not np.allclose(pair[0][:, :2], pair[other][:, :2])  # another pair: other cube starts
    assert not np.allclose(pair[0][0, :2], pair[0][1, :2])  # trial 1 is another scene than trial 0
    shared = cube_and_bowls("shared", [0, other], 1000)
    np.testing.assert_array_equal(shared[0][:, :3], shared[other][:, :3])  # the cube (bowls differ)
    with pytest.raises(ValueError, match="`scenes` must be one of"):
        ScanEnvConfig(scenes="per_env")
