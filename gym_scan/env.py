"""``ScanEnv``: the SCAN pick-and-place (PP) and pick-place-push (PPP) tabletop tasks in MuJoCo."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from gym_scan.bowls import ENVIRONMENTS, SPLITS, Environment, get_environment
from gym_scan.depth import DEPTH_FAR
from gym_scan.ik import DLSSolver
from gym_scan.rendering import OffscreenRenderer
from gym_scan.robots import HOME_TCP, TCP_QUAT_DOWN, Robot, make_robot
from gym_scan.scene import (
    BOWL_REGIONS,
    CUBE_REGION,
    CUBE_SIZE,
    CUBE_YAW_RANGE,
    CUP_HEIGHT,
    CUP_REGION,
    SceneHandles,
    aim_camera,
    build_scene,
)
from gym_scan.state import environment_state, environment_state_names
from gym_scan.tasks import SceneView, Task, get_task

CONTROL_HZ = 10
N_SUBSTEPS = 50  # x 2 ms physics steps = 0.1 s per env step
# Reachable box for the TCP target (x, y, z in metres, world frame) and the gripper command.
ACTION_LOW = np.array([0.10, -0.50, 0.005, 0.0], dtype=np.float32)
ACTION_HIGH = np.array([0.80, 0.50, 0.45, 1.0], dtype=np.float32)
GRIPPER_OPEN_THRESHOLD = 0.5
# Bounds of agent_pos: anywhere both arms can put the TCP (reach < 1.1 m), plus the opening in [0, 1].
AGENT_POS_LOW = np.array([-1.5, -1.5, -1.0, 0.0], dtype=np.float32)
AGENT_POS_HIGH = np.array([1.5, 1.5, 1.5, 1.0], dtype=np.float32)
SETTLE_SUBSTEPS = 50  # physics steps run at reset so the objects rest before the first observation
_HOME_QPOS: dict[str, np.ndarray] = {}  # robot name -> arm joints putting the TCP at HOME_TCP
# What the observation holds (gym-pusht / gym-aloha style): cameras + agent_pos (the default), the objects'
# low-dimensional state + agent_pos (renders nothing), or both.
OBS_TYPES = ("pixels_agent_pos", "state", "all")


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _check_rgba(rgba: Sequence[float] | None) -> tuple[float, ...] | None:
    if rgba is None:
        return None
    rgba = tuple(float(c) for c in rgba)
    if len(rgba) != 4 or not all(0.0 <= c <= 1.0 for c in rgba):
        raise ValueError(f"`cube_rgba` must be 4 floats in [0, 1] (R, G, B, A), got {rgba!r}")
    return rgba


class ScanEnv(gym.Env):
    r"""
    ## Description

    The compound tasks of SCAN (Yeh et al., AAAI 2022, supplementary "Environment Details") on a 60 x 75 cm
    table: **PP** picks a cube and places it in the target bowl of two bowls; **PPP** then also pushes a
    sky-blue cup off the table edge. Each *environment* is an ordered (target, distractor) pair of procedural
    bowls: 110 in the ``base`` split (11 bowls) and 56 in the ``novel`` split (8 other bowls), with a
    per-split cube colour. Which bowl slot (``front``, the far half of the table, or ``rear``, near the robot)
    holds the target is fixed per environment. The same scene is available with a Franka Panda or a UR5e +
    Robotiq 2F-85. ``task_description`` is a sentence naming the cube colour and both bowls (and the cup
    push), identical for both robots.

    ## Action Space

    ``Box(4,)`` float32, clipped to ``ACTION_LOW``/``ACTION_HIGH``; a wrong shape, NaN or inf raises
    ``ValueError``. Each step solves IK for the target (fixed downward TCP orientation) and runs 50 physics
    steps of 2 ms (10 Hz control).

    | Num | Action                                   | Min   | Max  | Unit |
    |-----|------------------------------------------|-------|------|------|
    | 0   | target TCP x (world frame, robot base = 0) | 0.10 | 0.80 | m    |
    | 1   | target TCP y                              | -0.50 | 0.50 | m    |
    | 2   | target TCP z (table top = 0)              | 0.005 | 0.45 | m    |
    | 3   | gripper command (>= 0.5 opens, else closes) | 0   | 1    | -    |

    ## Observation Space

    ``Dict`` with S = ``image_size`` and E = 22 (PP) or 25 (PPP); ``obs_type`` picks the keys:

    | Key                   | Shape     | Dtype   | obs_type   | Meaning |
    |-----------------------|-----------|---------|------------|---------|
    | ``pixels/front``      | (S, S, 3) | uint8   | pixels, all | front camera RGB |
    | ``pixels/crop``       | (S, S, 3) | uint8   | pixels, all | zoomed front view aimed at the TCP |
    | ``depth``             | (S, S, 1) | float32 | pixels, all | front depth (m), clipped to ``DEPTH_FAR`` |
    | ``agent_pos``         | (4,)      | float32 | every type  | TCP x, y, z (m), opening (1 = open) |
    | ``environment_state`` | (E,)      | float32 | state, all  | objects (``environment_state_names``) |

    ("pixels" = ``pixels_agent_pos``, the default.)

    ``environment_state`` (``gym_scan.state``): the cube's position and yaw (modulo 90 degrees); for the
    bowl in the front slot, then the one in the rear slot, its position, colour RGB, number of walls, inner
    apothem and wall height; for PPP the cup's position. Bowls are in slot order, never target first, so
    the vector does not say which bowl is the target. ``obs_type="state"`` renders nothing (fast). With
    ``render_obs=False`` the image entries are all zeros (fast scripted rollouts); the physics is the same.

    ## Rewards

    Stage progress: 1.0 on the step a stage is completed for the first time (pick, place, push), else 0.0.
    An episode's return is the number of stages it reached, which is how `lerobot-eval`'s per-episode
    `sum_reward` yields per-stage success.

    ## Starting State

    The arm starts at a fixed home pose (TCP at (0.36, 0, 0.30), gripper open). The cube (random yaw within
    ±0.25 rad), the bowls of the front and the rear slot, in that order (random yaw), and the cup are placed
    uniformly in their regions (``gym_scan.scene.*_REGION``) from ``self.np_random`` only, so a seed fixes the
    state and observations. Placement is by slot, not by role: an environment and its reverse (same bowls,
    other target) give the same scene for the same seed.
    Without ``env_index`` the environment of the split is drawn from the seed at every reset; ``options`` may
    select one with ``{"env_index": i}``.

    ## Episode End

    - Termination: ``info["is_success"]`` (all stages completed and the goals hold: the cube rests in the
      target bowl, and for PPP the cup is below the table top).
    - Truncation: 100 steps (``max_episode_steps`` of the registered ids).
    - With ``end_on_failure=True``, also termination (unsuccessful) once the cube rests in the distractor
      bowl or has fallen off the table (``info["failed"]``, ``Task.has_failed``): the meta-test's setting,
      which saves a failing trial's remaining steps. A policy could still take the cube back out of the
      distractor, so it is off by default; `scan-fewshot-eval --full-episodes` plays every trial out.

    ``info``: ``is_success`` (bool), ``stage`` (= ``stages_completed``: index of the stage in progress),
    ``stages_completed``, ``num_stages``, ``env_id`` (e.g. ``"novel/03"``), ``task`` (= ``task_description``),
    ``failed`` (bool: a failure state of the task holds, whether or not it ends the episode).

    ## Arguments

    | Parameter     | Type        | Default     | Description |
    |---------------|-------------|-------------|-------------|
    | `task`        | str         | `"pp"`      | `"pp"` or `"ppp"` (set by the registered id) |
    | `split`       | str         | `"base"`    | `"base"` (110 environments) or `"novel"` (56) |
    | `env_index`   | int or None | `None`      | fixed environment; `None`: drawn per reset from the seed |
    | `robot`       | str         | `"panda"`   | `"panda"` or `"ur5e"` |
    | `image_size`  | int         | `64`        | side S of the observation images |
    | `render_mode` | str or None | `None`      | `"rgb_array"`: `render()` = front view at `render_size` |
    | `render_size` | int         | `256`       | side of the `render()` frame |
    | `render_obs`  | bool        | `True`      | `False` skips the image observations (zeros) |
    | `obs_type`    | str         | `"pixels_agent_pos"` | `"pixels_agent_pos"`, `"state"` or `"all"` |
    | `cube_rgba`   | 4 floats    | `None`      | cube colour override; `None`: the split's (see below) |
    | `end_on_failure` | bool     | `False`     | terminate once the task has failed (see Episode End) |

    The cube is red in base environments and yellow in novel ones (the paper recolours it). ``cube_rgba``
    paints it another colour, to measure how much a policy rests on the cube's look; the task description
    keeps the split's colour name, so the split's demonstrations still match. ``reset(options={"cube_rgba":
    ...})`` paints it for one episode (``gym-scan-collect --cube-colours random`` randomises it per playout).

    ## Version History

    - v0: initial version; revised before any release: bowls placed by slot (the reverse environment is
      the same scene), ``obs_type`` and ``environment_state`` added.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(
        self,
        task: str = "pp",
        split: str = "base",
        env_index: int | None = None,
        robot: str = "panda",
        image_size: int = 64,
        render_mode: str | None = None,
        render_size: int = 256,
        render_obs: bool = True,
        obs_type: str = "pixels_agent_pos",
        cube_rgba: Sequence[float] | None = None,
        end_on_failure: bool = False,
    ) -> None:
        self.task: Task = get_task(task)
        if split not in SPLITS:
            raise ValueError(f"Unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
        if env_index is not None:
            get_environment(split, env_index)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"Unknown render_mode {render_mode!r}; valid: None, {self.metadata['render_modes']}"
            )
        for name, size in (("image_size", image_size), ("render_size", render_size)):
            if isinstance(size, bool) or not isinstance(size, int) or not 8 <= size <= 1024:
                raise ValueError(f"`{name}` must be an int in [8, 1024], got {size!r}")
        if obs_type not in OBS_TYPES:
            raise ValueError(f"Unknown obs_type {obs_type!r}; valid: {', '.join(OBS_TYPES)}")
        self.cube_rgba = _check_rgba(cube_rgba)
        self.obs_type = obs_type
        self.robot: Robot = make_robot(robot)
        self.split = split
        self.env_index = env_index
        self.image_size = image_size
        self.render_mode = render_mode
        self.render_size = render_size
        self.render_obs = render_obs
        self.end_on_failure = end_on_failure

        self.action_space = spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
        s = image_size
        obs: dict[str, spaces.Space] = {}
        if obs_type != "state":
            pixels = {name: spaces.Box(0, 255, (s, s, 3), dtype=np.uint8) for name in ("front", "crop")}
            obs["pixels"] = spaces.Dict(pixels)
            obs["depth"] = spaces.Box(0.0, DEPTH_FAR, (s, s, 1), dtype=np.float32)
        obs["agent_pos"] = spaces.Box(AGENT_POS_LOW, AGENT_POS_HIGH, dtype=np.float32)
        self.environment_state_names = environment_state_names(self.task.with_cup)
        if obs_type != "pixels_agent_pos":
            obs["environment_state"] = spaces.Box(
                -np.inf, np.inf, (len(self.environment_state_names),), dtype=np.float32
            )
        self.observation_space = spaces.Dict(obs)
        self.environment: Environment = get_environment(split, env_index or 0)
        self._renderer: OffscreenRenderer | None = None
        # (time, qpos, front RGB) of the last frame rendered (observation or render()): render() reuses it.
        self._last_front: tuple[float, np.ndarray, np.ndarray] | None = None
        self._load(self.environment)
        self._completed = 0
        self.episode_steps = 0  # steps since the last reset

    # ------------------------------------------------------------------ model

    def _load(self, environment: Environment) -> None:
        """Compile the scene of ``environment`` (bowl shapes differ between environments; ~15 ms)."""
        self.environment = environment
        self.model = build_scene(
            self.robot,
            environment.target,
            environment.distractor,
            environment.cube_rgba,  # painted at every reset (cube_rgba, or the episode's option)
            with_cup=self.task.with_cup,
            max_image_size=max(self.image_size, self.render_size),
            target_first=environment.target_slot == "front",
        )
        self.data = mujoco.MjData(self.model)
        self.handles = SceneHandles.from_model(self.model, self.robot)
        self._view = SceneView(self.model, self.data, self.handles, environment)
        m = self.model
        joints = [m.joint(j).id for j in self.robot.arm_joints]
        self._arm_qadr = m.jnt_qposadr[joints].astype(int)
        self._arm_dadr = m.jnt_dofadr[joints].astype(int)
        self._arm_act = np.array([m.actuator(a).id for a in self.robot.arm_actuators])
        self._grip_act = m.actuator(self.robot.gripper_actuator).id
        self._tcp = m.site(self.robot.tcp_site).id
        self._front_cam = m.camera("front").id
        self._crop_cam = m.camera("crop").id
        self._cube_geom = m.geom("cube").id
        self._ik = DLSSolver(m, self._tcp, self._arm_qadr, self._arm_dadr, TCP_QUAT_DOWN)
        if self.robot.name not in _HOME_QPOS:
            home = DLSSolver(m, self._tcp, self._arm_qadr, self._arm_dadr, TCP_QUAT_DOWN, max_iters=500)
            _HOME_QPOS[self.robot.name] = home.solve(HOME_TCP, np.array(self.robot.seed_qpos))
        self._home = _HOME_QPOS[self.robot.name]
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def renderer(self) -> OffscreenRenderer:
        """Created on first use, in the process that renders (GL contexts cannot cross a fork)."""
        if self._renderer is None:
            self._renderer = OffscreenRenderer(self.model)
        return self._renderer

    @property
    def task_description(self) -> str:
        return self.task.describe(self.environment)

    # ------------------------------------------------------------------ gym API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        self._last_front = None  # a new cube colour can come with the same positions
        index = (options or {}).get("env_index", self.env_index)
        if index is None:
            index = int(self.np_random.integers(len(ENVIRONMENTS[self.split])))
        environment = get_environment(self.split, index)
        if environment != self.environment:
            self._load(environment)
        rgba = _check_rgba((options or {}).get("cube_rgba")) or self.cube_rgba or environment.cube_rgba
        self.model.geom_rgba[self._cube_geom] = rgba

        m, d, h = self.model, self.data, self.handles
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_qadr] = self._home
        for joint, value in self.robot.open_qpos:
            d.qpos[m.jnt_qposadr[m.joint(joint).id]] = value
        d.ctrl[self._arm_act] = self._home
        d.ctrl[self._grip_act] = self.robot.gripper_ctrl(True)
        self._q_cmd = self._home.copy()

        rng = self.np_random
        cube_xy = CUBE_REGION.sample(rng)
        d.qpos[h.cube_qadr : h.cube_qadr + 7] = [
            *cube_xy,
            CUBE_SIZE / 2,
            *_yaw_quat(rng.uniform(-CUBE_YAW_RANGE, CUBE_YAW_RANGE)),
        ]
        for qadr, slot in zip(self._bowl_qadr_by_slot(), ("front", "rear"), strict=True):
            d.qpos[qadr : qadr + 7] = [
                *BOWL_REGIONS[slot].sample(rng),
                0.0,
                *_yaw_quat(rng.uniform(0, 2 * np.pi)),
            ]
        if h.cup_qadr is not None:
            d.qpos[h.cup_qadr : h.cup_qadr + 7] = [
                *CUP_REGION.sample(rng),
                CUP_HEIGHT / 2,
                1.0,
                0.0,
                0.0,
                0.0,
            ]
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, nstep=SETTLE_SUBSTEPS)

        self._completed = 0
        self.episode_steps = 0
        return self._observation(), self._info(False)

    def step(self, action: np.ndarray) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action}")
        action = np.clip(action, ACTION_LOW, ACTION_HIGH)

        # Warm-start from the last command, not the measured pose, so a blocked arm does not drift the target.
        self._q_cmd = self._ik.solve(action[:3], self._q_cmd)
        self.data.ctrl[self._arm_act] = self._q_cmd
        self.data.ctrl[self._grip_act] = self.robot.gripper_ctrl(bool(action[3] >= GRIPPER_OPEN_THRESHOLD))
        mujoco.mj_step(self.model, self.data, nstep=N_SUBSTEPS)
        self.episode_steps += 1

        # Stage progress is monotone, so the reward (stages newly completed) sums to the stages reached.
        completed_before = self._completed
        self._completed = self.task.advance(self._view, self._completed)
        success = self.task.is_success(self._view, self._completed)
        reward = float(self._completed - completed_before)
        info = self._info(success)
        terminated = success or (self.end_on_failure and info["failed"])
        return self._observation(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._last_front is not None:
            time, qpos, front = self._last_front  # the same camera on the same state: the same frame
            if time == self.data.time and np.array_equal(qpos, self.data.qpos):
                return front.copy()
        rgb, _ = self.renderer.render(self.data, self._front_cam, self.render_size)
        # A sub-env frozen after its episode ended (LeRobot's FreezeAfterEpisodeEnd) is rendered again at
        # every step of its batch; the state track has no observation frame to reuse, so keep this one.
        self._last_front = (self.data.time, self.data.qpos.copy(), rgb.copy())
        return rgb

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ helpers

    @property
    def tcp_pos(self) -> np.ndarray:
        return self.data.site_xpos[self._tcp].copy()

    @property
    def gripper_opening(self) -> float:
        return self.robot.opening(self.model, self.data)

    @property
    def stages_completed(self) -> int:
        return self._completed

    def object_positions(self) -> dict[str, np.ndarray]:
        """Privileged world positions (copies) of the objects, for scripted experts and analysis."""
        h = self.handles
        positions = {
            "cube": self.data.xpos[h.cube_body].copy(),
            "target_bowl": self.data.xpos[h.target_body].copy(),
            "distractor_bowl": self.data.xpos[h.distractor_body].copy(),
        }
        if h.cup_body is not None:
            positions["cup"] = self.data.xpos[h.cup_body].copy()
        return positions

    def _bowl_qadr_by_slot(self) -> tuple[int, int]:
        target, distractor = self.handles.bowl_qadr
        return (target, distractor) if self.environment.target_slot == "front" else (distractor, target)

    def environment_state(self) -> np.ndarray:
        """The objects' state, float32 (E,), named by ``self.environment_state_names`` (module
        ``gym_scan.state``): bowls in slot order, so it never says which one is the target."""
        h, env = self.handles, self.environment
        target = (self.data.xpos[h.target_body], env.target)
        distractor = (self.data.xpos[h.distractor_body], env.distractor)
        bowls = [target, distractor] if env.target_slot == "front" else [distractor, target]
        return environment_state(
            self.data.xpos[h.cube_body],
            self.data.xquat[h.cube_body],
            bowls,
            self.data.xpos[h.cup_body] if h.cup_body is not None else None,
        )

    def _observation(self) -> dict[str, Any]:
        s = self.image_size
        obs: dict[str, Any] = {}
        if self.obs_type != "state":
            if self.render_obs:
                front, depth = self.renderer.render(self.data, self._front_cam, s, depth=True)
                if self.render_mode == "rgb_array" and self.render_size == s:  # render() reuses it
                    self._last_front = (self.data.time, self.data.qpos.copy(), front.copy())
                aim_camera(self.data, self._crop_cam, self.data.site_xpos[self._tcp])
                crop, _ = self.renderer.render(self.data, self._crop_cam, s)
            else:
                front, crop = np.zeros((s, s, 3), dtype=np.uint8), np.zeros((s, s, 3), dtype=np.uint8)
                depth = np.zeros((s, s, 1), dtype=np.float32)
            obs["pixels"] = {"front": front, "crop": crop}
            obs["depth"] = np.minimum(depth, DEPTH_FAR)
        obs["agent_pos"] = np.array([*self.tcp_pos, self.gripper_opening], dtype=np.float32)
        if self.obs_type != "pixels_agent_pos":
            obs["environment_state"] = self.environment_state()
        return obs

    def _info(self, success: bool) -> dict[str, Any]:
        return {
            "is_success": success,
            "stage": self._completed,
            "stages_completed": self._completed,
            "num_stages": self.task.num_stages,
            "env_id": self.environment.env_id,
            "task": self.task_description,
            "failed": not success and self.task.has_failed(self._view),
        }
