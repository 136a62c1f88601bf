"""``environment_state``: the objects' state as a flat float32 vector with one name per dimension.

The layout never says which bowl is the target: bowls come in *slot order* (front slot, then rear slot),
each with its position and an appearance descriptor, so only a demonstration (or the task sentence) tells a
policy where to place. Novel bowls have descriptors no base bowl has (other colours and sizes), so base vs
novel stays a generalisation split in state space too. :func:`environment_state_names` lists the dimensions.
"""

from __future__ import annotations

import numpy as np

from gym_scan.bowls import Bowl

SLOTS = ("front", "rear")
CUBE_NAMES = ("cube_x", "cube_y", "cube_z", "cube_yaw")
BOWL_FIELDS = ("x", "y", "z", "r", "g", "b", "sides", "radius", "wall_height")
CUP_NAMES = ("cup_x", "cup_y", "cup_z")


def environment_state_names(with_cup: bool) -> list[str]:
    """Names of the dimensions: cube (position, yaw modulo 90 degrees), then per slot the bowl's position,
    colour (RGB in [0, 1]), number of walls, inner apothem and wall height (metres), then the cup (PPP)."""
    names = list(CUBE_NAMES)
    for slot in SLOTS:
        names += [f"{slot}_bowl_{field}" for field in BOWL_FIELDS]
    return names + (list(CUP_NAMES) if with_cup else [])


def cube_yaw(quat: np.ndarray) -> float:
    """Yaw (radians) of a (w, x, y, z) quaternion, folded to [-pi/4, pi/4): a cube looks the same every 90
    degrees, and the parallel gripper only cares about this residue."""
    w, x, y, z = quat
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return float((yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4)


def bowl_descriptor(bowl: Bowl) -> list[float]:
    """Appearance of a bowl as the state track sees it: colour, number of walls, inner size, wall height."""
    return [*bowl.rgba[:3], float(bowl.sides), bowl.radius, bowl.wall_height]


def environment_state(
    cube_pos: np.ndarray,
    cube_quat: np.ndarray,
    bowls_by_slot: list[tuple[np.ndarray, Bowl]],
    cup_pos: np.ndarray | None,
) -> np.ndarray:
    """Assemble the vector in the order of :func:`environment_state_names` (bowls given front, rear)."""
    values = [*cube_pos, cube_yaw(cube_quat)]
    for pos, bowl in bowls_by_slot:
        values += [*pos, *bowl_descriptor(bowl)]
    if cup_pos is not None:
        values += list(cup_pos)
    return np.asarray(values, dtype=np.float32)
