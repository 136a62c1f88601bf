"""What `gym-scan-collect` collects: its arguments (`CollectConfig`), the episodes they plan and their seeds.

Shared by the command and its orchestration (`gym_scan.collect`) and by the processes that roll the episodes
out and write them (`gym_scan.staging`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

TASK_IDS = {"pp": "ScanPickPlace-v0", "ppp": "ScanPickPlacePush-v0"}
SPLITS = ("base", "novel")
ROBOTS = ("panda", "ur5e")
PRESETS: dict[str, dict[str, Any]] = {
    "small": {"env_indices": "0-9", "episodes_per_env": 8},
    "paper": {"env_indices": "all", "episodes_per_env": 40},  # "40 demonstrations" per arm and environment
}
DEFAULT_PRESET = "small"
STAGING_SUFFIX = ".partial"
ARGS_FILE = "collect_args.json"
# Arguments that change what a staged episode contains; the rest only change how the dataset is written.
# `workers` and `max_retries` change neither (raising --max-retries to get past a failing env must resume).
EPISODE_ARGS = (
    "task",
    "split",
    "robot",
    "env_indices",
    "episodes_per_env",
    "suboptimal_fraction",
    "detours",
    "image_size",
    "seed",
    "action_noise",
    "gripper_flip",
    "obs_type",
    "cube_colours",
)
# What a dataset records: "all" = cameras + agent_pos + environment_state; "state" = no cameras (fast).
OBS_TYPES = ("all", "state")
# The cube's colour per episode: the split's (red on base, yellow on novel), or one drawn per playout.
CUBE_COLOURS = ("split", "random")
DATASET_ARGS = (*EPISODE_ARGS, "video", "repo_id")


class CollectError(RuntimeError):
    """Raised for arguments that would mix or corrupt datasets, and for an expert that keeps failing."""


@dataclass(frozen=True)
class CollectConfig:
    """What to collect and where; `EPISODE_ARGS`/`DATASET_ARGS` fix which fields must match on resume."""

    task: str
    split: str
    robot: str
    env_indices: tuple[int, ...]
    episodes_per_env: int
    root: Path
    repo_id: str
    suboptimal_fraction: float = 0.0
    detours: int = 1  # waypoints of a sub-optimal demo's detour (its length bias)
    image_size: int = 64
    seed: int = 0
    action_noise: float = 0.0
    gripper_flip: float = 0.0
    obs_type: str = "all"
    cube_colours: str = "split"
    video: bool = False
    workers: int = 1
    max_retries: int = 20

    def fingerprint(self, keys: tuple[str, ...]) -> dict[str, Any]:
        """JSON-comparable values of `keys` (tuples become lists, as after a JSON round trip)."""
        values = asdict(self)
        return {k: list(values[k]) if isinstance(values[k], tuple) else values[k] for k in keys}

    @property
    def staging(self) -> Path:
        return self.root.with_name(self.root.name + STAGING_SUFFIX)


@dataclass(frozen=True, order=True)
class EpisodeSpec:
    """One demonstration to collect; ordering = dataset order (env index, then episode number)."""

    env_index: int
    episode: int
    suboptimal: bool = field(compare=False)

    @property
    def name(self) -> str:
        return f"env{self.env_index:03d}_ep{self.episode:03d}"


def episode_seed(seed: int, env_index: int, episode: int, retry: int) -> int:
    """Reset seed of one attempt; a pure function of its arguments so resumed runs replay the same scenes."""
    return int(np.random.SeedSequence([seed, env_index, episode, retry]).generate_state(1)[0])


def suboptimal_episodes(seed: int, env_index: int, episodes_per_env: int, fraction: float) -> set[int]:
    """Episode numbers of an env that use the sub-optimal expert: round(fraction * n), by a seeded draw."""
    count = round(fraction * episodes_per_env)
    rng = np.random.default_rng([seed, env_index, 7919])
    return {int(i) for i in rng.choice(episodes_per_env, size=count, replace=False)}


def plan_episodes(cfg: CollectConfig) -> list[EpisodeSpec]:
    """Every episode of the dataset, in dataset order."""
    specs = []
    for env_index in cfg.env_indices:
        sub = suboptimal_episodes(cfg.seed, env_index, cfg.episodes_per_env, cfg.suboptimal_fraction)
        specs += [EpisodeSpec(env_index, ep, ep in sub) for ep in range(cfg.episodes_per_env)]
    return sorted(specs)


def parse_env_indices(text: str, num_envs: int) -> tuple[int, ...]:
    """ "all", "0,1,5", "0-9" or a mix like "0-3,7" -> sorted unique indices, checked against the split."""
    if text.strip().lower() == "all":
        return tuple(range(num_envs))
    indices: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            first, last = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise CollectError(
                f"--env-indices: cannot parse {part!r} (use 'all', '0,1,5' or '0-9')"
            ) from None
        if first > last:
            raise CollectError(f"--env-indices: empty range {part!r}")
        indices.update(range(first, last + 1))
    if not indices:
        raise CollectError(f"--env-indices: no index in {text!r}")
    bad = sorted(i for i in indices if not 0 <= i < num_envs)
    if bad:
        raise CollectError(f"--env-indices: {bad} outside the split's range 0-{num_envs - 1}")
    return tuple(sorted(indices))
