"""ScanEnv contract tests (docs/design.md, "Environment contract")."""

from __future__ import annotations

import gc
import itertools

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_scan
from gym_scan.bowls import BOWLS, ENVIRONMENTS
from gym_scan.depth import DEPTH_FAR, DEPTH_NEAR, DEPTH_STEP, decode_depth, encode_depth
from gym_scan.env import ACTION_HIGH, ACTION_LOW, ScanEnv

IDS = [f"{ns}{name}" for ns, name in itertools.product(("", "gym_scan/"), gym_scan.ENV_IDS)]
ROBOTS = ("panda", "ur5e")


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id: str, robot: str) -> None:
    env = gym.make(env_id, robot=robot, image_size=32)
    assert env.spec.max_episode_steps == 100
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def _flatten(obs: dict) -> list[np.ndarray]:
    return [obs["pixels"]["front"], obs["pixels"]["crop"], obs["depth"], obs["agent_pos"]]


def test_seeded_reset_is_deterministic() -> None:
    a, b = (gym.make("ScanPickPlacePush-v0", robot="ur5e") for _ in range(2))
    obs_a, info_a = a.reset(seed=7)
    b.reset(seed=123)
    obs_b, info_b = b.reset(seed=7)
    assert info_a == info_b
    np.testing.assert_array_equal(a.unwrapped.data.qpos, b.unwrapped.data.qpos)
    for x, y in zip(_flatten(obs_a), _flatten(obs_b), strict=True):
        np.testing.assert_array_equal(x, y)
    action = np.array([0.45, -0.1, 0.2, 0.0], dtype=np.float32)
    for x, y in zip(_flatten(a.step(action)[0]), _flatten(b.step(action)[0]), strict=True):
        np.testing.assert_array_equal(x, y)


def test_reset_draws_environment_from_seed_or_options() -> None:
    env = gym.make("ScanPickPlace-v0", split="novel")
    ids = {env.reset(seed=s)[1]["env_id"] for s in range(8)}
    assert len(ids) > 1 and all(i.startswith("novel/") for i in ids)
    assert env.reset(seed=3)[1]["env_id"] == env.reset(seed=3)[1]["env_id"]
    _, info = env.reset(seed=0, options={"env_index": 5})
    assert info["env_id"] == "novel/05"
    assert info["task"] == env.unwrapped.task_description


def test_spaces_and_observation() -> None:
    env = gym.make("ScanPickPlace-v0", image_size=48)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["pixels"]["front"].shape == (48, 48, 3) and obs["pixels"]["front"].dtype == np.uint8
    assert obs["depth"].shape == (48, 48, 1) and obs["depth"].dtype == np.float32
    assert 0.3 < obs["depth"].min() and obs["depth"].max() <= DEPTH_FAR
    assert obs["agent_pos"].shape == (4,) and obs["agent_pos"][3] > 0.9  # gripper starts open
    np.testing.assert_array_equal(env.action_space.low, ACTION_LOW)
    np.testing.assert_array_equal(env.action_space.high, ACTION_HIGH)
    assert obs["pixels"]["front"].std() > 10 and obs["pixels"]["crop"].std() > 5
    assert set(info) == {"is_success", "stage", "stages_completed", "num_stages", "env_id", "task", "failed"}
    assert ScanEnv.metadata["render_fps"] == 10


@pytest.mark.parametrize(
    "action", [np.zeros(3), np.zeros((1, 4)), np.array([0.4, 0, np.nan, 1]), np.array([0.4, np.inf, 0.1, 1])]
)
def test_bad_actions_raise(action: np.ndarray) -> None:
    env = gym.make("ScanPickPlace-v0", render_obs=False).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


@pytest.mark.parametrize(
    ("kwargs", "listed"),
    [
        ({"split": "train"}, "base, novel"),
        ({"env_index": 110}, "0..109"),
        ({"split": "novel", "env_index": 56}, "0..55"),
        ({"robot": "kuka"}, "panda, ur5e"),
        ({"task": "stack"}, "pp, ppp"),
        ({"render_mode": "human"}, "rgb_array"),
        ({"cube_rgba": (1.0, 0.0, 0.0)}, "4 floats"),
        ({"cube_rgba": (2.0, 0.0, 0.0, 1.0)}, r"in \[0, 1\]"),
    ],
)
def test_bad_kwargs_list_valid_values(kwargs: dict, listed: str) -> None:
    with pytest.raises(ValueError, match=listed):
        ScanEnv(**kwargs)


def test_cube_rgba_repaints_the_cube_and_keeps_the_task() -> None:
    """A diagnostic repaint: the novel cube painted the base red; the task (and so its demos) is unchanged.
    A reset option paints it for one episode."""
    red, blue = (0.85, 0.10, 0.10, 1.0), (0.1, 0.2, 0.9, 1.0)
    plain = ScanEnv(split="novel", env_index=3, render_obs=False)
    painted = ScanEnv(split="novel", env_index=3, render_obs=False, cube_rgba=red)
    (_, a), (_, b) = plain.reset(seed=0), painted.reset(seed=0)
    cube = mujoco.mj_name2id(painted.model, mujoco.mjtObj.mjOBJ_GEOM, "cube")
    np.testing.assert_allclose(painted.model.geom_rgba[cube], red)
    assert not np.allclose(plain.model.geom_rgba[cube], red)
    assert a["task"] == b["task"] and "yellow cube" in b["task"]
    painted.reset(seed=1, options={"env_index": 4})  # a new environment's scene keeps the colour
    np.testing.assert_allclose(painted.model.geom_rgba[cube], red)
    plain.reset(seed=1, options={"cube_rgba": blue})
    np.testing.assert_allclose(plain.model.geom_rgba[cube], blue)
    plain.reset(seed=2)  # for that episode only
    assert not np.allclose(plain.model.geom_rgba[cube], blue)
    with pytest.raises(ValueError, match="4 floats"):
        plain.reset(seed=3, options={"cube_rgba": (1.0, 0.0)})


def test_out_of_bounds_actions_are_clipped() -> None:
    a, b = (gym.make("ScanPickPlace-v0", render_obs=False) for _ in range(2))
    a.reset(seed=1)
    b.reset(seed=1)
    wild = np.array([5.0, -5.0, -1.0, 7.0])
    obs_a = a.step(wild)[0]
    obs_b = b.step(np.clip(wild, ACTION_LOW, ACTION_HIGH))[0]
    np.testing.assert_array_equal(obs_a["agent_pos"], obs_b["agent_pos"])


def test_random_steps_stay_finite() -> None:
    """4,000 random steps, 10 episodes of each arm and task (images off: the physics is what can blow up;
    test_fuzz.py steps extreme and malformed actions through the same physics)."""
    rng = np.random.default_rng(0)
    for env_id, robot in itertools.product(gym_scan.ENV_IDS, ROBOTS):
        env = gym.make(env_id, robot=robot, render_obs=False)
        env.reset(seed=0)
        for _ in range(1000):
            obs, _, terminated, truncated, _ = env.step(rng.uniform(ACTION_LOW, ACTION_HIGH))
            assert np.all(np.isfinite(obs["agent_pos"])) and np.all(np.isfinite(env.unwrapped.data.qpos))
            if terminated or truncated:
                env.reset()
        env.close()


def test_render_rgb_array() -> None:
    env = gym.make("ScanPickPlacePush-v0", render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8 and frame.std() > 10
    assert gym.make("ScanPickPlace-v0").unwrapped.render() is None


def test_render_at_the_image_size_is_the_front_observation_of_the_same_state() -> None:
    import mujoco

    env = gym.make("ScanPickPlace-v0", render_mode="rgb_array", render_size=48, image_size=48)
    scan = env.unwrapped
    obs, _ = env.reset(seed=2)
    expert = gym_scan.ScriptedExpert(env)
    for _ in range(5):
        obs, *_ = env.step(expert.act(obs))
    fresh, _ = scan.renderer.render(scan.data, scan._front_cam, 48)
    assert np.array_equal(env.render(), fresh) and np.array_equal(env.render(), obs["pixels"]["front"])
    scan.data.qpos[scan._arm_qadr[0]] += 0.3  # moved by hand: the frame shows the new state, not the cache
    mujoco.mj_forward(scan.model, scan.data)
    fresh, _ = scan.renderer.render(scan.data, scan._front_cam, 48)
    assert np.array_equal(env.render(), fresh) and not np.array_equal(fresh, obs["pixels"]["front"])


def test_state_track_render_reuses_its_frame_until_the_scene_changes() -> None:
    # A frozen sub-env is rendered at every step of its batch: the same state must not render again.
    env = gym.make("ScanPickPlace-v0", obs_type="state", render_mode="rgb_array", render_size=32)
    scan = env.unwrapped
    env.reset(seed=3)
    first = env.render()
    calls = []
    render = scan.renderer.render
    scan.renderer.render = lambda *a, **k: calls.append(1) or render(*a, **k)
    assert np.array_equal(env.render(), first) and not calls
    env.reset(seed=3, options={"cube_rgba": (0.1, 0.2, 0.9, 1.0)})  # same positions, a blue cube
    assert not np.array_equal(env.render(), first) and len(calls) == 1
    env.close()


def test_envs_with_the_same_scene_share_one_gl_context_and_render_as_alone() -> None:
    """Sub-envs of one environment draw from one MjrContext (made once, freed with the last of them); other
    bowls get their own, and a shared context's frames are those of an env rendered alone."""
    from gym_scan import rendering

    def front(env) -> tuple[np.ndarray, np.ndarray]:
        obs, _ = env.reset(seed=4)
        return obs["pixels"]["front"], obs["depth"]

    a, b, other = (gym.make("ScanPickPlace-v0", env_index=i, image_size=32) for i in (0, 0, 1))
    shared_a, shared_b, other_frame = front(a), front(b), front(other)
    (key, context), (other_key, _) = a.unwrapped.renderer._shared, other.unwrapped.renderer._shared
    assert b.unwrapped.renderer._shared[1] is context and other_key != key
    assert all(np.array_equal(x, y) for x, y in zip(shared_a, shared_b, strict=True))
    assert not np.array_equal(shared_a[0], other_frame[0])
    users = context.users  # 2, or more if an earlier test left an env of this scene open
    for env in (a, b, other):
        env.close()
    assert context.users == users - 2 and (key in rendering._shared) == (users > 2)
    dropped = gym.make("ScanPickPlace-v0", env_index=1, image_size=32)
    front(dropped)
    context = dropped.unwrapped.renderer._shared[1]
    users = context.users
    del dropped  # never closed: collected, it still gives its share back
    gc.collect()
    assert context.users == users - 1
    alone = gym.make("ScanPickPlace-v0", env_index=0, image_size=32)
    assert all(np.array_equal(x, y) for x, y in zip(front(alone), shared_a, strict=True))
    alone.close()


@pytest.mark.parametrize("context", ["forkserver", "spawn"])
def test_async_vector_env_renders_in_workers(context: str) -> None:
    envs = gym.vector.AsyncVectorEnv(
        [lambda i=i: gym.make("gym_scan:ScanPickPlace-v0", env_index=i, image_size=32) for i in range(2)],
        context=context,
    )
    try:
        obs, _ = envs.reset(seed=0)
        obs, *_ = envs.step(np.tile([0.4, 0.0, 0.2, 1.0], (2, 1)).astype(np.float32))
        assert obs["pixels"]["front"].shape == (2, 32, 32, 3)
        assert obs["pixels"]["front"].std() > 10 and obs["depth"].min() > 0
    finally:
        envs.close()


def test_task_descriptions_unique_and_robot_free() -> None:
    sentences = set()
    for task in ("pp", "ppp"):
        for envs in ENVIRONMENTS.values():
            for e in envs:
                sentence = gym_scan.tasks.get_task(task).describe(e)
                assert (
                    e.cube_colour in sentence and e.target.name in sentence and e.distractor.name in sentence
                )
                assert "panda" not in sentence.lower() and "ur5" not in sentence.lower()
                sentences.add(sentence)
    assert len(sentences) == 2 * (110 + 56)
    panda = gym.make("ScanPickPlacePush-v0", robot="panda", env_index=4).unwrapped
    ur5e = gym.make("ScanPickPlacePush-v0", robot="ur5e", env_index=4).unwrapped
    assert panda.task_description == ur5e.task_description and "cup" in panda.task_description


def test_environment_sets() -> None:
    assert len(ENVIRONMENTS["base"]) == 110 and len(ENVIRONMENTS["novel"]) == 56
    assert not {b.name for b in BOWLS["base"]} & {b.name for b in BOWLS["novel"]}
    for envs in ENVIRONMENTS.values():
        assert sum(e.target_slot == "front" for e in envs) == len(envs) // 2
        assert all(e.target.wall_height > gym_scan.scene.CUBE_SIZE for e in envs)
    assert ENVIRONMENTS["base"][0].cube_colour != ENVIRONMENTS["novel"][0].cube_colour


def test_depth_encoding_round_trip() -> None:
    depth = np.random.default_rng(0).uniform(DEPTH_NEAR, DEPTH_FAR, (16, 16, 1)).astype(np.float32)
    encoded = encode_depth(depth)
    assert encoded.shape == (16, 16, 3) and encoded.dtype == np.uint8
    assert (encoded[..., 0] == encoded[..., 2]).all()
    assert np.abs(decode_depth(encoded) - depth).max() <= DEPTH_STEP / 2 + 1e-6
    assert decode_depth(encode_depth(np.full((1, 1, 1), 50.0)))[0, 0, 0] == pytest.approx(DEPTH_FAR)


def test_docstring_documents_every_observation_key_and_argument() -> None:
    """Guards against docstring drift (Gymnasium's pusher_v5 documents a shape its code does not have)."""
    import inspect

    doc = ScanEnv.__doc__
    for key in ("pixels/front", "pixels/crop", "depth", "agent_pos", "environment_state"):
        assert f"``{key}``" in doc
    for name in inspect.signature(ScanEnv.__init__).parameters:
        if name != "self":
            assert f"| `{name}`" in doc, name


def _play(env: gym.Env, actions: list[np.ndarray], seed: int) -> tuple[int, dict, bool]:
    """Replay ``actions`` from ``reset(seed)`` until the episode ends: (steps, last info, terminated)."""
    env.reset(seed=seed)
    for step, action in enumerate(actions, start=1):
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return step, info, terminated
    return len(actions), info, False


@pytest.mark.parametrize("task", ["pp", "ppp"])
def test_end_on_failure_ends_a_trial_whose_cube_rests_in_the_distractor(task: str) -> None:
    """The expert of the reverse environment (same scene, other target) puts the cube in this environment's
    distractor: with ``end_on_failure`` the trial ends there, failed; played out to the time limit it never
    succeeds (the same outcome, fewer steps)."""
    from gym_scan.bowls import reverse_environment
    from gym_scan.expert import ScriptedExpert

    env_id = {"pp": "ScanPickPlace-v0", "ppp": "ScanPickPlacePush-v0"}[task]
    index, seed = 3, 11
    reverse = reverse_environment(ENVIRONMENTS["novel"][index]).index
    teacher = gym.make(env_id, split="novel", env_index=reverse, obs_type="state")
    teacher.reset(seed=seed)
    expert, actions = ScriptedExpert(teacher), []
    for _ in range(100):
        actions.append(expert.act())
        if teacher.step(actions[-1])[2]:
            break
    assert teacher.unwrapped.task.is_success(teacher.unwrapped._view, teacher.unwrapped._completed)
    actions += [actions[-1]] * (100 - len(actions))  # hold the last command to the time limit

    kwargs = dict(split="novel", env_index=index, obs_type="state")
    early = gym.make(env_id, end_on_failure=True, **kwargs)
    steps, info, terminated = _play(early, actions, seed)
    assert terminated and info["failed"] and not info["is_success"] and steps < 100
    assert info["stages_completed"] == 1  # picked, never placed in the target

    full = gym.make(env_id, **kwargs)  # the default: played to the time limit
    steps_full, info_full, terminated_full = _play(full, actions, seed)
    assert steps_full == 100 and not terminated_full
    assert info_full["failed"] and not info_full["is_success"]


def test_a_cube_below_the_table_top_has_failed() -> None:
    env = ScanEnv(task="pp", obs_type="state", end_on_failure=True)
    env.reset(seed=0)
    assert not env.task.has_failed(env._view)
    adr = env.model.jnt_qposadr[env.model.body_jntadr[env.handles.cube_body]]
    env.data.qpos[adr : adr + 3] = [0.5, 0.6, -0.2]  # beside the table, below its top
    mujoco.mj_forward(env.model, env.data)
    assert env.task.has_failed(env._view)
    _, _, terminated, _, info = env.step(np.array([0.36, 0.0, 0.3, 1.0], dtype=np.float32))
    assert terminated and info["failed"] and not info["is_success"]
