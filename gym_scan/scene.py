"""The tabletop scene, built with ``MjSpec``: table, robot, cube, two bowls, optional cup, two cameras.

Geometry (world frame, metres): the robot base is at the origin with the table top at z = 0; the table is
60 cm (x, away from the robot) by 75 cm (y), spanning x in [0.15, 0.75]. Every robot gets an identical scene
apart from the arm, so images differ between robots only where the arm is. The initial placement regions of
the objects (Fig. 5 of the SCAN supplementary) are the ``*_REGION`` constants; the env samples inside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from gym_scan.bowls import Bowl
from gym_scan.robots import Robot

TIMESTEP = 0.002
TABLE_X = (0.15, 0.75)
TABLE_Y = (-0.375, 0.375)
TABLE_THICKNESS = 0.04
FLOOR_Z = -0.75
CUBE_SIZE = 0.04  # edge length
CUBE_MASS = 0.05
BOWL_THICKNESS = 0.006
CUP_RADIUS = 0.03
CUP_HEIGHT = 0.08
CUP_MASS = 0.1
CUP_RGBA = (0.45, 0.75, 0.95, 1.0)  # sky blue
# Low sliding friction (priority 1 makes it win over the table's) so a push at 2-3 cm slides the cup rather
# than tipping it: tipping starts when the push height exceeds ~radius / friction.
CUP_FRICTION = 0.4
FRONT_CAMERA_POS = np.array([1.30, 0.0, 0.80])
FRONT_CAMERA_TARGET = np.array([0.42, 0.0, 0.0])
FRONT_FOVY = 45.0
CROP_FOVY = 14.0  # ~25 cm wide at the hand: the gripper and the object between its fingers


@dataclass(frozen=True)
class Region:
    """Axis-aligned (x, y) box from which an object's centre is sampled."""

    low: tuple[float, float]
    high: tuple[float, float]

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.low, self.high)


# "front" is the far half of the table (nearer the front camera), "rear" the half near the robot base; the two
# slots are on the +y side while the cube starts on the -y side, so placing moves diagonally away from or
# towards the robot depending on the environment's target slot.
CUBE_REGION = Region((0.38, -0.17), (0.48, -0.06))
BOWL_REGIONS = {"front": Region((0.60, 0.05), (0.65, 0.17)), "rear": Region((0.27, 0.10), (0.33, 0.20))}
# PPP only: the cup stands near the right (-y) table edge and has to be pushed off it along -y.
CUP_REGION = Region((0.50, -0.31), (0.58, -0.28))
CUBE_YAW_RANGE = 0.25  # radians either way; the parallel gripper squares the cube up when closing


def look_at(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera rotation matrix (columns = camera x, y, z axes) looking from ``pos`` to ``target``, z up."""
    forward = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.stack([right, up, -forward], axis=1)


def add_bowl(body: mujoco.MjsBody, bowl: Bowl) -> None:
    """A regular polygon of box walls on a flat bottom, all convex pieces in one body.

    The bottom is a box (square) or a cylinder under the whole wall ring; walls stand on the bottom (not on
    the table: only the bottom touches the table, which keeps the contact count and the solver cost low), with
    their inner face at ``bowl.radius`` from the centre, overlapping at the corners so nothing falls through.
    """
    n, r, h, t = bowl.sides, bowl.radius, bowl.wall_height, BOWL_THICKNESS
    outer = (r + t) / math.cos(math.pi / n)
    if n == 4:
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, size=[r + t, r + t, t / 2], pos=[0, 0, t / 2], rgba=bowl.rgba
        )
    else:
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[outer, t / 2, 0], pos=[0, 0, t / 2], rgba=bowl.rgba
        )
    half_len = (r + t) * math.tan(math.pi / n)
    for i in range(n):
        a = 2 * math.pi * i / n
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[t / 2, half_len, (h - t) / 2],
            pos=[(r + t / 2) * math.cos(a), (r + t / 2) * math.sin(a), (h + t) / 2],
            quat=[math.cos(a / 2), 0, 0, math.sin(a / 2)],
            rgba=bowl.rgba,
        )


def _free_body(spec: mujoco.MjSpec, name: str) -> mujoco.MjsBody:
    body = spec.worldbody.add_body(name=name)
    body.add_freejoint(name=name)
    return body


def build_scene(
    robot: Robot,
    target: Bowl,
    distractor: Bowl,
    cube_rgba: tuple[float, float, float, float],
    with_cup: bool,
    max_image_size: int,
    target_first: bool = True,
) -> mujoco.MjModel:
    """Compile the scene for one robot and one environment's bowls; object poses are set by the env.

    ``target_first=False`` adds the distractor's body before the target's. The env adds the bowls in slot
    order (front, rear), so an environment and its reverse (same bowls, other target) compile to the same
    model up to body names and simulate identically from the same seed."""
    s = mujoco.MjSpec()
    s.modelname = "scan_scene"
    s.option.timestep = TIMESTEP
    s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Set on the scene: an attached child's <option> (the 2F-85 asks for these) is ignored.
    s.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    s.option.impratio = 10
    # Shadows and multisampling cost 10-40x per frame on llvmpipe (mujoco-on-cpu.md section 1).
    s.visual.quality.shadowsize = 0
    s.visual.quality.offsamples = 0
    s.visual.global_.offwidth = max_image_size
    s.visual.global_.offheight = max_image_size
    s.visual.headlight.ambient = [0.35, 0.35, 0.35]
    s.visual.headlight.diffuse = [0.4, 0.4, 0.4]
    s.stat.extent = 1.5
    s.stat.center = [0.4, 0.0, 0.2]

    world = s.worldbody
    world.add_light(
        pos=[0.4, 0, 2.0],
        dir=[0, 0, -1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.6, 0.6, 0.6],
    )
    world.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[2, 2, 0.1],
        pos=[0.4, 0, FLOOR_Z],
        rgba=[0.35, 0.37, 0.40, 1],
    )
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[(TABLE_X[1] - TABLE_X[0]) / 2, (TABLE_Y[1] - TABLE_Y[0]) / 2, TABLE_THICKNESS / 2],
        pos=[sum(TABLE_X) / 2, sum(TABLE_Y) / 2, -TABLE_THICKNESS / 2],
        rgba=[0.72, 0.58, 0.42, 1],
    )
    world.add_geom(
        name="pedestal",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.12, 0.12, -FLOOR_Z / 2],
        pos=[-0.04, 0, FLOOR_Z / 2],
        rgba=[0.25, 0.25, 0.28, 1],
        contype=0,
        conaffinity=0,
    )

    cube = _free_body(s, "cube")
    cube.add_geom(
        name="cube", type=mujoco.mjtGeom.mjGEOM_BOX, size=[CUBE_SIZE / 2] * 3, mass=CUBE_MASS, rgba=cube_rgba
    )
    bowls = [("target_bowl", target), ("distractor_bowl", distractor)]
    for name, bowl in bowls if target_first else bowls[::-1]:
        add_bowl(_free_body(s, name), bowl)
    if with_cup:
        cup = _free_body(s, "cup")
        cup.add_geom(
            name="cup",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[CUP_RADIUS, CUP_HEIGHT / 2, 0],
            mass=CUP_MASS,
            rgba=CUP_RGBA,
            friction=[CUP_FRICTION, 0.005, 0.0001],
            priority=1,
        )

    front = look_at(FRONT_CAMERA_POS, FRONT_CAMERA_TARGET)
    for name, fovy in (("front", FRONT_FOVY), ("crop", CROP_FOVY)):
        world.add_camera(name=name, pos=FRONT_CAMERA_POS, fovy=fovy, xyaxes=[*front[:, 0], *front[:, 1]])

    robot.attach(s)
    model = s.compile()
    robot.tune(model)
    return model


def aim_camera(data: mujoco.MjData, camera_id: int, target: np.ndarray) -> None:
    """Point a fixed-position camera at ``target`` (the crop camera follows the TCP this way).

    Overwrites the orientation computed by the last kinematics pass; rendering reads ``cam_xmat``.
    """
    data.cam_xmat[camera_id] = look_at(data.cam_xpos[camera_id], target).ravel()


@dataclass(frozen=True)
class SceneHandles:
    """Ids and addresses of the scene's objects in one compiled model, resolved once per model."""

    cube_body: int
    cube_qadr: int
    cube_dadr: int
    target_body: int
    distractor_body: int
    bowl_qadr: tuple[int, int]  # target, distractor
    cup_body: int | None
    cup_qadr: int | None
    cube_geom: int
    robot_body_mask: np.ndarray  # (nbody,) bool, True for the robot's bodies

    @classmethod
    def from_model(cls, model: mujoco.MjModel, robot: Robot) -> SceneHandles:
        def qadr(name: str) -> int:
            return int(model.jnt_qposadr[model.joint(name).id])

        has_cup = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cup") >= 0
        mask = np.array([model.body(i).name.startswith(robot.prefix) for i in range(model.nbody)])
        return cls(
            cube_body=model.body("cube").id,
            cube_qadr=qadr("cube"),
            cube_dadr=int(model.jnt_dofadr[model.joint("cube").id]),
            target_body=model.body("target_bowl").id,
            distractor_body=model.body("distractor_bowl").id,
            bowl_qadr=(qadr("target_bowl"), qadr("distractor_bowl")),
            cup_body=model.body("cup").id if has_cup else None,
            cup_qadr=qadr("cup") if has_cup else None,
            cube_geom=model.geom("cube").id,
            robot_body_mask=mask,
        )

    def cube_touches_robot(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Whether any active contact pairs the cube with a robot geom (i.e. the cube is held or pushed)."""
        geoms = data.contact.geom[: data.ncon]
        if len(geoms) == 0:
            return False
        with_cube = (geoms == self.cube_geom).any(axis=1)
        other = np.where(geoms[:, 0] == self.cube_geom, geoms[:, 1], geoms[:, 0])[with_cube]
        return bool(self.robot_body_mask[model.geom_bodyid[other]].any())
