"""Scripted waypoint expert for both tasks and both arms, using privileged state from ``env.unwrapped``.

The expert moves the commanded TCP towards the current waypoint by at most ``max_step`` metres per control
step and advances when the *measured* TCP is within ``tolerance`` of it (and, for the grasp and the release,
when the measured gripper opening says the fingers have closed or opened), so episode lengths follow the
initial object positions and the arm's tracking lag.

An expert a policy can imitate: every change of command (close on arrival at the grasp point, lift once the
fingers hold the cube, open on arrival above the bowl, leave once open, start of the push) happens on a
condition of what the policy observes (the TCP, the gripper opening and the objects), never after a hidden
count of steps; tolerances are about 1 cm, which a learned policy can reach. ``gym_scan.labels`` measures it
on datasets. Waypoints are recomputed from the live object positions (the cube
or cup may have been nudged). ``suboptimal=True`` inserts trivial moves that still finish the task: a detour
of ``detours`` random waypoints in the air before one of the transfers, each held for 0-2 steps (SCAN's
Experiment 2 uses such demonstrations; one waypoint makes a PP demo ~8 % longer, three ~2x that and more).

Labelling perturbed states (noise-injected collection, DART: Laskey et al. 2017): the expert's command
integrates its own last command, so a collector that executes a perturbed action calls :meth:`executed` with
it; the next command then starts from what the arm was actually told, i.e. the label is the expert's
correction from the perturbed state. If the cube is lost during a transfer (a perturbed grasp or a dropped
cube), the plan goes back to the approach above the cube and grasps again.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from gym_scan.env import ACTION_HIGH, ACTION_LOW, ScanEnv
from gym_scan.scene import CUP_RADIUS

OPEN, CLOSED = 1.0, 0.0
CARRY_Z = 0.16  # travel height with the cube: its bottom clears the 6 cm bowl walls
GRASP_Z = 0.02  # TCP height when closing on the cube (cube centre)
# Release height of the TCP above a bowl's rim: clearance + extra (the extra keeps the cube's bottom clear).
RELEASE_CLEARANCE = 0.05
RELEASE_EXTRA = 0.02
PUSH_Z = 0.025  # below cup radius / friction, so the cup slides instead of tipping
PUSH_STANDOFF = CUP_RADIUS + 0.045  # start of the push, from the cup centre along +y
PUSH_END_Y = -0.49  # the table edge is at y = -0.375; the cup falls once its centre passes it
ARRIVAL_TOLERANCE = 0.01  # TCP this close to the grasp point: close (no hold, so the label is observable)
# Measured gripper opening (agent_pos[3]) below which the fingers hold the cube (4 cm of an 8-8.5 cm
# stroke: ~0.45-0.5 when closed on it), and above which a released cube is free.
GRASPED_OPENING = 0.55
RELEASED_OPENING = 0.9
HELD_DISTANCE = 0.04  # cube centre farther than this from the TCP during a transfer: it is not held


@dataclass
class Waypoint:
    """Go to ``target(env)`` with the gripper at ``gripper`` until the TCP is within ``tolerance`` and
    ``until(env)`` holds; then hold for ``hold`` steps (sub-optimal detours only)."""

    target: Callable[[ScanEnv], np.ndarray]
    gripper: float
    hold: int = 0
    tolerance: float = ARRIVAL_TOLERANCE
    needs_cube: bool = False  # a transfer: if the cube is not held, go back and grasp it again
    until: Callable[[ScanEnv], bool] | None = None


class ScriptedExpert:
    """Rule-based demonstrator.

    Args:
        env: a ``ScanEnv`` (wrappers are looked through with ``env.unwrapped``).
        suboptimal: insert detours and pauses (valid but longer demonstrations).
        detours: waypoints of a sub-optimal episode's detour (its length bias; ignored when optimal).
        seed: seed of the expert's own RNG (detours and pauses only; the optimal expert is deterministic).
        max_step: cap on the commanded TCP displacement per step (m); 3 cm at 10 Hz = 0.3 m/s.

    Call :meth:`reset` after ``env.reset`` (optional: a new episode is also detected automatically when the
    env's step counter restarts) and :meth:`act` with each observation.
    """

    def __init__(
        self,
        env: gym.Env,
        suboptimal: bool = False,
        seed: int | None = None,
        max_step: float = 0.03,
        detours: int = 1,
    ):
        if detours < 1:
            raise ValueError(f"detours must be >= 1 (waypoints of a sub-optimal detour), got {detours}")
        self.env = env
        self.suboptimal = suboptimal
        self.detours = detours
        self.max_step = max_step
        self._rng = np.random.default_rng(seed)
        self._plan: list[Waypoint] = []
        self._last_step = -1
        self._detour_slot = -1

    @property
    def _scan(self) -> ScanEnv:
        return self.env.unwrapped  # type: ignore[return-value]

    def reset(self) -> None:
        """Plan a new episode from the env's current state."""
        env = self._scan
        self._plan = self._build_plan(env)
        self._index = 0
        self._held = 0
        self._command = env.tcp_pos
        self._last_step = -1

    def act(self, observation: dict | None = None) -> np.ndarray:
        """Next action (float32 (4,)). ``observation`` is accepted for API symmetry; state is privileged."""
        env = self._scan
        # The env's step counter restarts at reset: a count we have already acted on means a new episode.
        if not self._plan or env.episode_steps <= self._last_step:
            self.reset()
        self._last_step = env.episode_steps
        wp = self._plan[min(self._index, len(self._plan) - 1)]
        if wp.needs_cube and np.linalg.norm(env.object_positions()["cube"] - env.tcp_pos) > HELD_DISTANCE:
            self._index, self._held = 0, 0  # lost it: approach above the cube again
        while True:
            wp = self._plan[min(self._index, len(self._plan) - 1)]
            goal = wp.target(env)
            reached = np.linalg.norm(env.tcp_pos - goal) < wp.tolerance
            if wp.until is not None:
                reached = reached and wp.until(env)
            if self._index >= len(self._plan) - 1 or not reached:
                break
            if self._held < wp.hold:
                self._held += 1
                break
            self._index += 1
            self._held = 0
        delta = goal - self._command
        dist = np.linalg.norm(delta)
        if dist > self.max_step:
            delta *= self.max_step / dist
        self._command = np.clip(self._command + delta, ACTION_LOW[:3], ACTION_HIGH[:3])
        return np.array([*self._command, wp.gripper], dtype=np.float32)

    def executed(self, action: np.ndarray) -> None:
        """Tell the expert which action the env actually executed (e.g. its label plus noise): its next
        command then continues from there, so it labels the perturbed state with a correction."""
        self._command = np.clip(np.asarray(action[:3], dtype=np.float64), ACTION_LOW[:3], ACTION_HIGH[:3])

    # ------------------------------------------------------------------ planning

    def _build_plan(self, env: ScanEnv) -> list[Waypoint]:
        target = env.environment.target
        # Sub-optimal episodes get exactly one detour, before one of the transfers (PP has one, PPP two), so
        # even the slowest arm finishes PPP well inside the 100-step limit.
        self._detour_slot = int(self._rng.integers(2 if env.task.with_cup else 1)) if self.suboptimal else -1
        release_z = target.wall_height + RELEASE_CLEARANCE + RELEASE_EXTRA

        def cube(z: float) -> Callable[[ScanEnv], np.ndarray]:
            return lambda e: np.array([*e.object_positions()["cube"][:2], z])

        def bowl(z: float) -> Callable[[ScanEnv], np.ndarray]:
            return lambda e: np.array([*e.object_positions()["target_bowl"][:2], z])

        def grasped(e: ScanEnv) -> bool:
            return e.gripper_opening < GRASPED_OPENING

        def released(e: ScanEnv) -> bool:
            return e.gripper_opening > RELEASED_OPENING

        plan = [
            Waypoint(cube(0.10), OPEN),
            Waypoint(cube(GRASP_Z), OPEN),  # arrival: the next command is "close"
            Waypoint(cube(GRASP_Z), CLOSED, tolerance=0.02, until=grasped),
            Waypoint(cube(CARRY_Z), CLOSED, tolerance=0.03, needs_cube=True),
            *self._detour(0, CLOSED),
            Waypoint(bowl(CARRY_Z), CLOSED, tolerance=0.02, needs_cube=True),
            Waypoint(bowl(release_z), CLOSED, tolerance=0.015, needs_cube=True),
            Waypoint(bowl(release_z), OPEN, tolerance=0.03, until=released),
        ]
        if env.task.with_cup:
            # Fixed push line from the cup's initial position; retreat up first so the hand clears the bowl.
            cup = env.object_positions()["cup"]
            start = cup[:2] + [0.0, PUSH_STANDOFF]
            plan += [
                Waypoint(bowl(CARRY_Z), CLOSED, tolerance=0.03),
                *self._detour(1, CLOSED),
                Waypoint(lambda e: np.array([*start, CARRY_Z - 0.06]), CLOSED, tolerance=0.02),
                Waypoint(lambda e: np.array([*start, PUSH_Z]), CLOSED, tolerance=0.01),
                Waypoint(lambda e: np.array([start[0], PUSH_END_Y, PUSH_Z]), CLOSED, tolerance=0.03),
                Waypoint(lambda e: np.array([start[0], PUSH_END_Y + 0.05, CARRY_Z]), CLOSED),
            ]
        else:
            plan.append(Waypoint(bowl(CARRY_Z + 0.04), OPEN))
        return plan

    def _detour(self, slot: int, gripper: float) -> list[Waypoint]:
        """Sub-optimal only: ``detours`` random waypoints in the air, each held for 0-2 steps, before
        transfer ``slot``."""
        if slot != self._detour_slot:
            return []
        return [self._detour_point(gripper, needs_cube=slot == 0) for _ in range(self.detours)]

    def _detour_point(self, gripper: float, needs_cube: bool) -> Waypoint:
        point = np.array(
            [self._rng.uniform(0.32, 0.55), self._rng.uniform(-0.15, 0.15), self._rng.uniform(0.18, 0.26)]
        )
        pause = int(self._rng.integers(0, 3))
        return Waypoint(lambda e: point, gripper, hold=pause, tolerance=0.04, needs_cube=needs_cube)
