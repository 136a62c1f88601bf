"""The 19 procedural bowls and the 110 base / 56 novel environments built from them (SCAN suppl., Fig. 4).

The paper pairs downloaded bowl meshes; here each bowl is data (a regular polygon of box walls on a flat
bottom, see :func:`gym_scan.scene.add_bowl`), so it needs no mesh files and is convex-decomposed by
construction. An environment is an ordered (target, distractor) pair of distinct bowls of one split: 11 x 10 =
110 base and 8 x 7 = 56 novel environments, with disjoint bowl sets. Which of the two bowl slots holds the
target is fixed per environment (``target_slot``) so that the direction of the place motion differs between
environments (Fig. 5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Split = Literal["base", "novel"]
Slot = Literal["front", "rear"]
SPLITS: tuple[Split, ...] = ("base", "novel")

# Readable shape name -> number of walls. "round" is a 16-gon: close enough to a circle for the gripper and
# the camera, and still made of convex boxes.
SHAPE_SIDES = {"round": 16, "square": 4, "pentagonal": 5, "hexagonal": 6, "octagonal": 8}


@dataclass(frozen=True)
class Bowl:
    """One bowl. ``radius`` is the inner apothem (centre to wall), so the footprint test is exact."""

    colour: str
    shape: str
    radius: float
    wall_height: float
    rgba: tuple[float, float, float, float]

    @property
    def name(self) -> str:
        return f"{self.colour} {self.shape} bowl"

    @property
    def sides(self) -> int:
        return SHAPE_SIDES[self.shape]


def _bowl(colour: str, shape: str, radius: float, wall: float, rgb: tuple[float, float, float]) -> Bowl:
    return Bowl(colour, shape, radius, wall, (*rgb, 1.0))


# Walls are at least 5 cm, above the 4 cm cube (gym_scan.scene.CUBE_SIZE), so a dropped cube cannot tip out.
# No base bowl is red (the base cube), no novel bowl is yellow (the novel cube), none is sky blue (the cup).
BASE_BOWLS: tuple[Bowl, ...] = (
    _bowl("blue", "round", 0.075, 0.050, (0.15, 0.30, 0.85)),
    _bowl("green", "square", 0.070, 0.055, (0.15, 0.65, 0.20)),
    _bowl("orange", "hexagonal", 0.075, 0.050, (0.95, 0.55, 0.10)),
    _bowl("purple", "octagonal", 0.072, 0.060, (0.55, 0.20, 0.70)),
    _bowl("white", "pentagonal", 0.078, 0.050, (0.92, 0.92, 0.92)),
    _bowl("grey", "round", 0.068, 0.060, (0.50, 0.50, 0.50)),
    _bowl("brown", "square", 0.075, 0.050, (0.50, 0.30, 0.15)),
    _bowl("pink", "hexagonal", 0.070, 0.060, (0.95, 0.50, 0.70)),
    _bowl("navy", "octagonal", 0.078, 0.055, (0.05, 0.10, 0.40)),
    _bowl("olive", "pentagonal", 0.072, 0.055, (0.50, 0.50, 0.10)),
    _bowl("teal", "round", 0.080, 0.055, (0.05, 0.50, 0.50)),
)
NOVEL_BOWLS: tuple[Bowl, ...] = (
    _bowl("black", "square", 0.072, 0.055, (0.08, 0.08, 0.08)),
    _bowl("lime", "round", 0.070, 0.050, (0.60, 0.90, 0.20)),
    _bowl("maroon", "pentagonal", 0.075, 0.060, (0.45, 0.05, 0.10)),
    _bowl("silver", "hexagonal", 0.078, 0.055, (0.75, 0.75, 0.80)),
    _bowl("lavender", "octagonal", 0.070, 0.050, (0.70, 0.60, 0.90)),
    _bowl("coral", "square", 0.068, 0.060, (1.00, 0.45, 0.35)),
    _bowl("dark green", "round", 0.078, 0.060, (0.05, 0.30, 0.10)),
    _bowl("beige", "hexagonal", 0.072, 0.050, (0.85, 0.78, 0.60)),
)
BOWLS: dict[Split, tuple[Bowl, ...]] = {"base": BASE_BOWLS, "novel": NOVEL_BOWLS}

# The cube colour is a property of the split (the paper recolours the cube between training and testing).
CUBE_COLOURS: dict[Split, tuple[str, tuple[float, float, float, float]]] = {
    "base": ("red", (0.85, 0.10, 0.10, 1.0)),
    "novel": ("yellow", (0.95, 0.85, 0.10, 1.0)),
}


@dataclass(frozen=True)
class Environment:
    """One (split, index) environment: which bowls, which slot holds the target, which cube colour."""

    split: Split
    index: int
    target: Bowl
    distractor: Bowl
    target_slot: Slot

    @property
    def env_id(self) -> str:
        return f"{self.split}/{self.index:02d}"

    @property
    def cube_colour(self) -> str:
        return CUBE_COLOURS[self.split][0]

    @property
    def cube_rgba(self) -> tuple[float, float, float, float]:
        return CUBE_COLOURS[self.split][1]


def _build(split: Split) -> tuple[Environment, ...]:
    """Ordered pairs in lexicographic (target, distractor) order.

    The target takes the front slot when its bowl number is lower than the distractor's, so the pairs (a, b)
    and (b, a) put the target in opposite slots and each split has exactly half of each.
    """
    bowls = BOWLS[split]
    envs = []
    for t, target in enumerate(bowls):
        for d, distractor in enumerate(bowls):
            if t != d:
                slot: Slot = "front" if t < d else "rear"
                envs.append(Environment(split, len(envs), target, distractor, slot))
    return tuple(envs)


ENVIRONMENTS: dict[Split, tuple[Environment, ...]] = {split: _build(split) for split in SPLITS}


def get_environment(split: str, env_index: int) -> Environment:
    """Look up an environment, raising a ``ValueError`` that lists the valid values."""
    if split not in ENVIRONMENTS:
        raise ValueError(f"Unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
    envs = ENVIRONMENTS[split]
    if isinstance(env_index, bool) or not isinstance(env_index, int) or not 0 <= env_index < len(envs):
        raise ValueError(f"Unknown env_index {env_index!r} for split {split!r}; valid: 0..{len(envs) - 1}")
    return envs[env_index]


def reverse_environment(env: Environment) -> Environment:
    """The environment with the same two bowls (the same scene) and the other one as the target: the target
    sits in the opposite slot, so only demonstrations can tell the two apart."""
    for other in ENVIRONMENTS[env.split]:
        if other.target == env.distractor and other.distractor == env.target:
            return other
    raise ValueError(f"{env.env_id} has no reverse environment")
