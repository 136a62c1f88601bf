"""The `scan` env config builds per-environment vector envs, async ones included (lerobot-eval's default)."""

from pathlib import Path

import numpy as np
import pytest

from lerobot_scan.envs import ScanEnvConfig


def test_async_vector_envs_import_gym_scan_in_their_workers():
    envs = ScanEnvConfig(env_indices=[3], image_size=32).create_envs(n_envs=2, use_async_envs=True)
    vec = envs["ScanPickPlace-v0"][3]
    try:
        obs, _ = vec.reset(seed=[0, 1])
        obs, reward, *_ = vec.step(np.tile([0.5, 0.0, 0.2, 1.0], (2, 1)).astype(np.float32))
        assert type(vec).__name__ == "AsyncVectorEnv"
        assert obs["pixels"]["front"].shape == (2, 32, 32, 3) and reward.shape == (2,)
        assert vec.call("task_description")[0] == vec.call("task_description")[1]
    finally:
        vec.close()


def test_env_indices_out_of_range_is_an_error():
    with pytest.raises(ValueError, match="out of range"):
        ScanEnvConfig(split="novel", env_indices=[56]).create_envs(n_envs=1)


def test_an_ended_trial_is_frozen_until_the_next_rollout():
    """LeRobot's FreezeAfterEpisodeEnd: after a trial ends, the vector env replays its last step (no physics,
    no render) through the autoreset, and a reset carrying NEW_ROLLOUT_OPTION starts the next trial."""
    from lerobot.envs.utils import NEW_ROLLOUT_OPTION

    vec = ScanEnvConfig(env_indices=[3], image_size=32, max_episode_steps=2).create_envs(n_envs=1)[
        "ScanPickPlace-v0"
    ][3]
    try:
        vec.reset(seed=[0], options={NEW_ROLLOUT_OPTION: True})
        action = np.array([[0.5, 0.0, 0.2, 1.0]], dtype=np.float32)
        vec.step(action)
        last, _, _, truncated, _ = vec.step(action)
        assert truncated[0]
        steps = vec.envs[0].unwrapped.episode_steps
        replay, reward, _, truncated, _ = vec.step(action)
        assert truncated[0] and reward[0] == 0 and vec.envs[0].unwrapped.episode_steps == steps
        assert np.array_equal(replay["agent_pos"], last["agent_pos"])
        vec.reset(seed=[1], options={NEW_ROLLOUT_OPTION: True})
        assert vec.envs[0].unwrapped.episode_steps == 0
    finally:
        vec.close()


def test_cube_rgba_reaches_the_envs_from_the_command_line():
    """`scan-fewshot-eval --cube-rgba` -> `--env.cube_rgba=[...]` (parsed by LeRobot's draccus) -> every
    sub-env paints its cube that colour; without it the split's colour and no kwarg."""
    import draccus

    from lerobot_scan.protocol.fewshot_eval import FewShotRun

    shipped = Path(__file__).resolve().parent.parent / "checkpoints" / "scan_pp_image"
    red = [0.85, 0.1, 0.1, 1.0]
    run = FewShotRun(policy_path=shipped, task="ScanPickPlace-v0", demo_root="d", cube_rgba=red)
    flag = next(a for a in run.command(5, "out") if a.startswith("--env.cube_rgba="))
    assert flag == "--env.cube_rgba=[0.85,0.1,0.1,1.0]"
    cfg = draccus.parse(ScanEnvConfig, args=["--env_indices=[3]", flag.replace("--env.", "--")])
    assert cfg.cube_rgba == [0.85, 0.1, 0.1, 1.0] and cfg.gym_kwargs["cube_rgba"] == cfg.cube_rgba
    env = cfg.create_envs(1)["ScanPickPlace-v0"][3]
    env.reset(seed=0)
    sub = env.envs[0].unwrapped
    np.testing.assert_allclose(sub.model.geom_rgba[sub.model.geom("cube").id], cfg.cube_rgba)
    env.close()
    assert "cube_rgba" not in ScanEnvConfig().gym_kwargs
