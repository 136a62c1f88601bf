"""Is the scripted expert imitable? A label check on recorded datasets.

A policy picks the likelier command in a state, so a command change the policy should copy must be what the
expert says *wherever* its condition holds, not after some hidden number of steps there. For each command
change of the experts, this module takes every recorded state within ``radius`` of the point where the
change's condition is met, with the gripper still in its old state, and counts the share already labelled
with the new command. The points come from what the policy observes (``observation.environment_state`` and
``observation.state``):

- ``close``: the grasp point, the cube's (x, y) at the grasp height, gripper open;
- ``release``: above either bowl at its release height, gripper closed on the cube, the cube held (within
  4 cm of the TCP: PPP closes the empty gripper again at the same point once the cube is released);
- ``push_start``: the push start beside the cup's initial position, gripper closed; the new command moves
  the hand along -y.

The old expert (open held 3 steps at the grasp point) scored about 11 % on ``close``; an imitable one scores
>= 90 % (``gym-scan-collect`` prints the check and writes it into ``meta/scan_collection.json``).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from gym_scan.expert import (
    GRASP_Z,
    GRASPED_OPENING,
    HELD_DISTANCE,
    PUSH_STANDOFF,
    PUSH_Z,
    RELEASE_CLEARANCE,
    RELEASE_EXTRA,
)
from gym_scan.state import SLOTS

OPEN_OPENING = 0.9  # observed opening above this: the gripper is open
DEFAULT_RADIUS = 0.01  # = the experts' arrival tolerance
PUSH_DIRECTION_MIN = 0.01  # commanded y this far below the TCP's: the command pushes along -y


def change_points(env_state: np.ndarray, names: list[str]) -> dict[str, np.ndarray]:
    """Condition points (T, P, 3) of each change for the frames of one episode (P candidate points)."""
    col = {n: i for i, n in enumerate(names)}
    cube = env_state[:, [col["cube_x"], col["cube_y"]]]
    points = {"close": np.concatenate([cube, np.full((len(cube), 1), GRASP_Z)], axis=1)[:, None]}
    bowls = []
    for slot in SLOTS:
        xy = env_state[:, [col[f"{slot}_bowl_x"], col[f"{slot}_bowl_y"]]]
        z = env_state[:, col[f"{slot}_bowl_wall_height"]] + RELEASE_CLEARANCE + RELEASE_EXTRA
        bowls.append(np.concatenate([xy, z[:, None]], axis=1))
    points["release"] = np.stack(bowls, axis=1)
    if "cup_x" in col:
        start = env_state[0, [col["cup_x"], col["cup_y"]]] + [0.0, PUSH_STANDOFF]  # from the initial cup
        points["push_start"] = np.broadcast_to([*start, PUSH_Z], (len(env_state), 1, 3))
    return points


def episode_counts(
    state: np.ndarray, env_state: np.ndarray, action: np.ndarray, names: list[str], radius: float
) -> dict[str, tuple[int, int]]:
    """(states near the change point with the old gripper state, of which labelled with the new command)."""
    tcp, opening = state[:, :3], state[:, 3]
    cube = env_state[:, [names.index(n) for n in ("cube_x", "cube_y", "cube_z")]]
    held = np.linalg.norm(cube - tcp, axis=1) < HELD_DISTANCE
    is_open_cmd = action[:, -1] >= 0.5
    old_state = {
        "close": opening > OPEN_OPENING,
        "release": (opening < GRASPED_OPENING) & held,
        "push_start": opening < GRASPED_OPENING,
    }
    new_command = {
        "close": ~is_open_cmd,
        "release": is_open_cmd,
        "push_start": action[:, 1] < tcp[:, 1] - PUSH_DIRECTION_MIN,
    }
    counts = {}
    for change, points in change_points(env_state, names).items():
        near = (np.linalg.norm(tcp[:, None] - points, axis=-1) < radius).any(axis=1) & old_state[change]
        counts[change] = (int(near.sum()), int((near & new_command[change]).sum()))
    return counts


def label_check(
    episodes: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]],
    names: list[str],
    radius: float = DEFAULT_RADIUS,
) -> dict[str, dict[str, float]]:
    """The check over episodes given as (observation.state, observation.environment_state, action) arrays.

    Returns per change: ``states`` (near the change point, old gripper state), ``new_command`` (of which
    labelled with the new command) and ``share`` (their ratio; NaN if no state came near)."""
    totals: dict[str, list[int]] = {}
    for state, env_state, action in episodes:
        for change, (n, k) in episode_counts(state, env_state, action, names, radius).items():
            total = totals.setdefault(change, [0, 0])
            total[0] += n
            total[1] += k
    return {
        change: {"states": n, "new_command": k, "share": k / n if n else float("nan")}
        for change, (n, k) in totals.items()
    }


def format_check(check: dict[str, dict[str, float]]) -> str:
    return ", ".join(
        f"{change} {c['share']:.1%} ({c['new_command']}/{c['states']})" for change, c in check.items()
    )


def dataset_arrays(root: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """observation.state, observation.environment_state, action and episode_index of every frame of a
    recorded LeRobotDataset (any collection of this project: all record the env state), and the env
    state's names."""
    from lerobot.datasets import LeRobotDataset

    from gym_scan.dataset import ACTION_KEY, ENV_STATE_KEY, STATE_KEY

    ds = LeRobotDataset("local/label_check", root=root)
    table = ds.hf_dataset.with_format("numpy")
    state, env_state, action, episode = (
        np.asarray(table[k]) for k in (STATE_KEY, ENV_STATE_KEY, ACTION_KEY, "episode_index")
    )
    return state, env_state, action, episode, ds.meta.features[ENV_STATE_KEY]["names"]


def check_dataset(root: str, radius: float = DEFAULT_RADIUS) -> dict[str, dict[str, float]]:
    """The check on a recorded LeRobotDataset (any collection of this project: all record the env state)."""
    state, env_state, action, episode, names = dataset_arrays(root)
    episodes = [
        (state[episode == e], env_state[episode == e], action[episode == e]) for e in np.unique(episode)
    ]
    return label_check(episodes, names, radius)


def main(argv: list[str] | None = None) -> int:
    """``python -m gym_scan.labels ROOT [ROOT ...]``: print the label check of recorded datasets."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m gym_scan.labels", description=main.__doc__)
    parser.add_argument("roots", nargs="+")
    parser.add_argument("--radius", type=float, default=DEFAULT_RADIUS)
    args = parser.parse_args(argv)
    for root in args.roots:
        print(f"{root}: {format_check(check_dataset(root, args.radius))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
