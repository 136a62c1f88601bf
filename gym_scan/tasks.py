"""The two compound tasks of SCAN as data: ordered stages with physical completion predicates.

A stage is completed when its predicate holds *and* all earlier stages are completed, so ``stage`` (= number
of completed stages) only moves forward; it is the stage label of a frame. Success is judged on the physical
state at the current step: every stage completed and the goal predicates still true (the cube rests in the
target bowl, and for PPP the cup is below the table top). A task's failures are the states from which its
policies never reach success: the cube at rest in the distractor bowl, or fallen off the table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from gym_scan.bowls import Bowl, Environment
from gym_scan.scene import CUBE_SIZE, SceneHandles

LIFT_HEIGHT = 0.03  # cube bottom this far above the table counts as picked
REST_SPEED = 0.05  # m/s; a cube slower than this (and released) is resting
CUP_OFF_Z = -0.03  # cup centre below this (the table top is z = 0) means it fell off
CUBE_OFF_Z = -0.03  # likewise for the cube's centre


@dataclass(frozen=True)
class SceneView:
    """What a predicate may look at: the simulation state and the environment's bowls."""

    model: mujoco.MjModel
    data: mujoco.MjData
    handles: SceneHandles
    environment: Environment

    @property
    def cube_pos(self) -> np.ndarray:
        return self.data.xpos[self.handles.cube_body]

    def in_bowl(self, body: int, bowl: Bowl) -> bool:
        """The cube rests inside ``bowl``'s footprint, below its rim, released and (nearly) still."""
        rel = self.data.xmat[body].reshape(3, 3).T @ (self.cube_pos - self.data.xpos[body])
        angles = 2 * np.pi * np.arange(bowl.sides) / bowl.sides
        apothem_dist = np.max(rel[0] * np.cos(angles) + rel[1] * np.sin(angles))
        speed = np.linalg.norm(self.data.qvel[self.handles.cube_dadr : self.handles.cube_dadr + 3])
        return bool(
            apothem_dist < bowl.radius
            and 0.0 < rel[2] < bowl.wall_height
            and speed < REST_SPEED
            and not self.handles.cube_touches_robot(self.model, self.data)
        )


def cube_picked(view: SceneView) -> bool:
    """The robot holds the cube clearly above the table."""
    lifted = view.cube_pos[2] - CUBE_SIZE / 2 > LIFT_HEIGHT
    return bool(lifted and view.handles.cube_touches_robot(view.model, view.data))


def cube_in_target(view: SceneView) -> bool:
    """The cube rests in the target bowl (and therefore not in the distractor: the bowls never overlap)."""
    return view.in_bowl(view.handles.target_body, view.environment.target)


def cube_in_distractor(view: SceneView) -> bool:
    """The cube rests in the distractor bowl: the task's wrong choice, made."""
    return view.in_bowl(view.handles.distractor_body, view.environment.distractor)


def cube_off_table(view: SceneView) -> bool:
    """The cube's centre is below the table top: it fell off, out of the arm's reach."""
    return bool(view.cube_pos[2] < CUBE_OFF_Z)


def cup_off_table(view: SceneView) -> bool:
    """The cup's centre is below the table top: it has been pushed off."""
    return bool(view.data.xpos[view.handles.cup_body][2] < CUP_OFF_Z)


@dataclass(frozen=True)
class Stage:
    name: str
    done: Callable[[SceneView], bool]


@dataclass(frozen=True)
class Task:
    """A compound task.

    Attributes:
        name: short name (``"pp"``, ``"ppp"``).
        stages: ordered stages.
        goals: predicates that must all hold at the current step for success.
        failures: predicates of which any one means success is out of reach (see :meth:`has_failed`).
        with_cup: whether the scene has the cup.
        describe: environment -> the task sentence (``env.task_description``).
    """

    name: str
    stages: tuple[Stage, ...]
    goals: tuple[Callable[[SceneView], bool], ...]
    with_cup: bool
    describe: Callable[[Environment], str]
    failures: tuple[Callable[[SceneView], bool], ...] = ()

    @property
    def num_stages(self) -> int:
        return len(self.stages)

    def advance(self, view: SceneView, completed: int) -> int:
        """Number of completed stages after this step, given ``completed`` before it."""
        while completed < self.num_stages and self.stages[completed].done(view):
            completed += 1
        return completed

    def is_success(self, view: SceneView, completed: int) -> bool:
        return completed == self.num_stages and all(goal(view) for goal in self.goals)

    def has_failed(self, view: SceneView) -> bool:
        """Success is out of reach, practically: the cube could still be taken back out of the distractor
        bowl (the scripted expert would re-grasp it), so a meta-test that ends trials here
        (``ScanEnv(end_on_failure=True)``) is checked against full-length trials."""
        return any(failure(view) for failure in self.failures)


def _describe_pp(env: Environment) -> str:
    return (
        f"Pick up the {env.cube_colour} cube and place it in the {env.target.name}, "
        f"not the {env.distractor.name}."
    )


def _describe_ppp(env: Environment) -> str:
    return (
        f"Pick up the {env.cube_colour} cube, place it in the {env.target.name}, "
        f"not the {env.distractor.name}, "
        "then push the sky-blue cup off the table."
    )


PICK = Stage("pick", cube_picked)
PLACE = Stage("place", cube_in_target)
PUSH = Stage("push", cup_off_table)

FAILURES = (cube_off_table, cube_in_distractor)  # the cheap test first
TASKS: dict[str, Task] = {
    "pp": Task("pp", (PICK, PLACE), (cube_in_target,), False, _describe_pp, FAILURES),
    "ppp": Task("ppp", (PICK, PLACE, PUSH), (cube_in_target, cup_off_table), True, _describe_ppp, FAILURES),
}


def get_task(name: str) -> Task:
    if name not in TASKS:
        raise ValueError(f"Unknown task {name!r}; valid tasks: {', '.join(TASKS)}")
    return TASKS[name]
