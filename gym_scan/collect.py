"""`gym-scan-collect`: scripted-expert demonstrations of one (task, split, robot) as a LeRobotDataset v3.

Why staging: a paper-size run takes hours, so it must survive Ctrl-C and ``kill -9``. Workers stage every
finished episode as one ``.npz`` written atomically (tmp file + ``os.replace``) under ``<root>.partial/``, and
a re-run with the same arguments skips what is staged. The main process writes the staged episodes in
``(env_index, episode)`` order into ``<root>.partial/dataset`` while later ones are still rolled out; only
when all are written is the dataset finalized and renamed to ``<root>``, so ``<root>`` only ever exists
complete (an interrupted write is redone from the staged episodes). Episode seeds depend on
``(seed, env_index, episode, retry)`` only, so an interrupted run gives the same dataset as an uninterrupted
one.

Example::

    gym-scan-collect --task pp --split base --robot panda --preset small --root data/pp_base_panda
"""

from __future__ import annotations

import argparse
import colorsys
import contextlib
import json
import logging
import multiprocessing as mp
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from gym_scan.dataset import (
    ACTION_KEY,
    CROP_KEY,
    DEPTH_KEY,
    ENV_STATE_KEY,
    FRONT_KEY,
    STAGE_KEY,
    STATE_KEY,
    SUMMARY_FILE,
    embed_only_where_needed,
    make_features,
    write_episode_metadata,
)
from gym_scan.labels import format_check, label_check

logger = logging.getLogger("gym_scan.collect")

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


# ----------------------------------------------------------------------------------------------------
# Phase 1: roll out and stage episodes (runs in worker processes).

_ENVS: dict[tuple[str, str, str, int, int, str], Any] = {}


def make_env(task: str, split: str, robot: str, env_index: int, image_size: int, **kwargs: Any) -> Any:
    """`gym.make` of one SCAN environment (imports gym_scan so the ids are registered)."""
    import gymnasium as gym

    import gym_scan  # noqa: F401  (registers the env ids)

    return gym.make(
        TASK_IDS[task], split=split, env_index=env_index, robot=robot, image_size=image_size, **kwargs
    )


def _cached_env(cfg: CollectConfig, env_index: int) -> Any:
    """One env per (task, split, robot, env, size) per process: model compile and GL context cost ~1 s."""
    key = (cfg.task, cfg.split, cfg.robot, env_index, cfg.image_size, cfg.obs_type)
    if key not in _ENVS:
        _ENVS[key] = make_env(
            cfg.task, cfg.split, cfg.robot, env_index, cfg.image_size, obs_type=cfg.obs_type
        )
    return _ENVS[key]


def random_cube_rgba(seed: int) -> tuple[float, float, float, float]:
    """A cube colour drawn from an episode's seed: any hue, saturation and value in [0.5, 1]."""
    rng = np.random.default_rng([seed, 7919])
    h, s, v = rng.uniform(0.0, 1.0), rng.uniform(0.5, 1.0), rng.uniform(0.5, 1.0)
    return (*(round(c, 4) for c in colorsys.hsv_to_rgb(h, s, v)), 1.0)


def rollout(
    env: Any,
    seed: int,
    suboptimal: bool,
    action_noise: float = 0.0,
    gripper_flip: float = 0.0,
    cube_rgba: tuple[float, ...] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """One expert episode: per-frame (observation, expert action, stage in progress) and the final info.

    With ``action_noise`` (std in metres) or ``gripper_flip`` (probability per step) the env executes a
    perturbed action (seeded by ``seed``) and the expert continues from it (``ScriptedExpert.executed``);
    ``cube_rgba`` paints the cube for this episode (the expert does not look at colours)."""
    from gym_scan import ScriptedExpert, depth
    from gym_scan.env import ACTION_HIGH, ACTION_LOW

    obs, info = env.reset(seed=seed, options={"cube_rgba": cube_rgba} if cube_rgba else None)
    expert = ScriptedExpert(env, suboptimal=suboptimal, seed=seed)
    expert.reset()
    noise_rng = np.random.default_rng([seed, 104729])
    noisy = action_noise > 0 or gripper_flip > 0
    images = "pixels" in obs
    keys = ("front", "crop", "depth") * images + ("state", "env_state", "action", "stage")
    frames: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    done = False
    while not done:
        action = np.asarray(expert.act(obs), dtype=np.float32)
        if images:
            frames["front"].append(obs["pixels"]["front"])
            frames["crop"].append(obs["pixels"]["crop"])
            frames["depth"].append(depth.encode_depth(obs["depth"])[..., 0])  # 3 equal channels: keep one
        frames["state"].append(np.asarray(obs["agent_pos"], dtype=np.float32))
        frames["env_state"].append(env.unwrapped.environment_state())
        frames["action"].append(action)
        frames["stage"].append(np.int64(info["stage"]))
        if noisy:
            executed = action.copy()
            executed[:3] += noise_rng.normal(0.0, action_noise, 3) if action_noise > 0 else 0.0
            if noise_rng.random() < gripper_flip:
                executed[3] = 1.0 - executed[3]
            action = np.clip(executed, ACTION_LOW, ACTION_HIGH).astype(np.float32)
            expert.executed(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return {k: np.stack(v) for k, v in frames.items()}, info


def _atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write a compressed npz so that `path` either does not exist or is complete (survives kill -9)."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with tmp.open("wb") as f:
        np.savez_compressed(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def stage_episode(cfg: CollectConfig, spec: EpisodeSpec) -> dict[str, Any]:
    """Roll out until the expert succeeds (each failure retries with the next seed) and stage the episode."""
    env = _cached_env(cfg, spec.env_index)
    start = time.perf_counter()
    for retry in range(cfg.max_retries + 1):
        seed = episode_seed(cfg.seed, spec.env_index, spec.episode, retry)
        rgba = random_cube_rgba(seed) if cfg.cube_colours == "random" else None
        frames, info = rollout(env, seed, spec.suboptimal, cfg.action_noise, cfg.gripper_flip, rgba)
        if info["is_success"]:
            break
    else:
        raise CollectError(
            f"expert failed {cfg.max_retries + 1} times in a row on {cfg.task}/{cfg.split}/{spec.env_index} "
            f"({cfg.robot}, episode {spec.episode}); raise --max-retries or fix the expert"
        )
    meta = {
        "task_name": cfg.task,
        "robot": cfg.robot,
        "split": cfg.split,
        "env_id": info["env_id"],
        "env_index": spec.env_index,
        "episode": spec.episode,
        "seed": seed,
        "retries": retry,
        "suboptimal": spec.suboptimal,
        "action_noise": cfg.action_noise,
        "gripper_flip": cfg.gripper_flip,
        "cube_rgba": rgba,  # None: the split's colour
        "length": int(len(frames["action"])),
        "task": env.unwrapped.task_description,
        "env_state_names": env.unwrapped.environment_state_names,
        "num_stages": int(info["num_stages"]),
        "fps": int(env.metadata["render_fps"]),
        "rollout_s": round(time.perf_counter() - start, 3),
    }
    _atomic_savez(cfg.staging / f"{spec.name}.npz", {**frames, "meta": np.array(json.dumps(meta))})
    return meta


def _worker_init(parent_pid: int) -> None:
    # Ctrl-C reaches the whole process group; only the parent handles it (stops the pool, says how to resume).
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    # A pool worker whose parent got kill -9 would otherwise wait for tasks forever, holding its memory.
    def exit_when_orphaned() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=exit_when_orphaned, daemon=True).start()


def _stage_job(job: tuple[CollectConfig, EpisodeSpec]) -> dict[str, Any]:
    return stage_episode(*job)


def iter_staged(cfg: CollectConfig, specs: list[EpisodeSpec]) -> Iterator[EpisodeSpec]:
    """Yield `specs` in order, each once its episode is staged, rolling out the missing ones meanwhile.

    With several workers the pool runs ahead of the consumer (`imap` keeps the order), so the dataset writer
    in this process overlaps with the rollouts. Closing the generator (an error or Ctrl-C in the consumer)
    terminates the pool; finished episodes stay staged.
    """
    pending = [s for s in specs if not (cfg.staging / f"{s.name}.npz").exists()]
    if len(pending) < len(specs):
        logger.info("resuming: %d of %d episodes already staged", len(specs) - len(pending), len(specs))
    todo = set(pending)
    if cfg.workers <= 1 or len(pending) <= 1:
        for spec in specs:
            if spec in todo:
                stage_episode(cfg, spec)
            yield spec
        return
    # spawn: MuJoCo GL contexts must not cross a fork (fork hangs at reset() under EGL).
    with mp.get_context("spawn").Pool(
        min(cfg.workers, len(pending)), initializer=_worker_init, initargs=(os.getpid(),)
    ) as pool:
        results = pool.imap(_stage_job, [(cfg, s) for s in pending])
        for spec in specs:
            if spec in todo:
                next(results)
            yield spec


# ----------------------------------------------------------------------------------------------------
# Phase 2: write the LeRobotDataset from the staged episodes (in this process, overlapping phase 1).


def _load_staged(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"]))
    return arrays, meta


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _summary(
    cfg: CollectConfig,
    metas: list[dict[str, Any]],
    total_bytes: int,
    wall_s: float,
    fps: int,
    labels: dict[str, Any],
) -> dict[str, Any]:
    per_env: dict[str, dict[str, Any]] = {}
    for env_index in cfg.env_indices:
        ms = [m for m in metas if m["env_index"] == env_index]
        lengths = [m["length"] for m in ms]
        attempts = sum(m["retries"] + 1 for m in ms)
        per_env[str(env_index)] = {
            "env_id": ms[0]["env_id"],
            "task": ms[0]["task"],
            "episodes": len(ms),
            "attempts": attempts,
            "expert_success_rate": len(ms) / attempts,
            "suboptimal_episodes": sum(m["suboptimal"] for m in ms),
            "length_min": min(lengths),
            "length_mean": float(np.mean(lengths)),
            "length_max": max(lengths),
        }
    attempts = sum(e["attempts"] for e in per_env.values())
    lengths = [m["length"] for m in metas]
    return {
        "args": cfg.fingerprint(DATASET_ARGS),
        "fps": fps,
        "episodes": len(metas),
        "frames": int(sum(lengths)),
        "attempts": attempts,
        "expert_success_rate": len(metas) / attempts,
        "length_min": min(lengths),
        "length_mean": float(np.mean(lengths)),
        "length_max": max(lengths),
        "bytes": total_bytes,
        "bytes_per_episode": total_bytes / len(metas),
        # Rollout time summed over workers (all runs if resumed); wall time of the run that wrote the dataset.
        "rollout_s_total": round(sum(m["rollout_s"] for m in metas), 2),
        "wall_time_s": round(wall_s, 2),
        "label_check": labels,
        "per_env": per_env,
    }


def write_dataset(cfg: CollectConfig, specs: Iterable[EpisodeSpec], out: Path, started: float) -> None:
    """Write staged episodes, in `specs` order, as a finalized LeRobotDataset at `out` + SCAN metadata."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if out.exists():
        shutil.rmtree(out)  # left by an interrupted write; staging is the source of truth
    ds = None
    metas = []
    label_episodes = []
    total = len(cfg.env_indices) * cfg.episodes_per_env
    bar = tqdm(specs, total=total, desc=f"collect {cfg.task}/{cfg.split}/{cfg.robot}", unit="demo")
    for episode_index, spec in enumerate(bar):
        arrays, meta = _load_staged(cfg.staging / f"{spec.name}.npz")
        if ds is None:
            images = cfg.obs_type != "state"
            ds = LeRobotDataset.create(
                cfg.repo_id,
                fps=meta["fps"],
                features=make_features(cfg.image_size, cfg.video, meta["env_state_names"], images),
                root=out,
                robot_type=cfg.robot,
                use_videos=cfg.video,
                image_writer_threads=0 if cfg.video else 2,
            )
        if images:
            depth_rgb = np.repeat(arrays["depth"][..., None], 3, axis=-1)
        for t in range(meta["length"]):
            frame = {
                STATE_KEY: arrays["state"][t],
                ENV_STATE_KEY: arrays["env_state"][t],
                ACTION_KEY: arrays["action"][t],
                STAGE_KEY: arrays["stage"][t : t + 1],
                "task": meta["task"],
            }
            if images:
                frame |= {FRONT_KEY: arrays["front"][t], CROP_KEY: arrays["crop"][t], DEPTH_KEY: depth_rgb[t]}
            ds.add_frame(frame)
        ds.save_episode(parallel_encoding=False)
        metas.append({**meta, "episode_index": episode_index})
        label_episodes.append((arrays["state"], arrays["env_state"], arrays["action"]))
    ds.finalize()
    dropped = ("rollout_s", "fps", "env_state_names")
    write_episode_metadata(out, [{k: v for k, v in m.items() if k not in dropped} for m in metas])
    labels = label_check(label_episodes, metas[0]["env_state_names"])
    logger.info("label check (share of states at a change point carrying the new command): %s",
                format_check(labels))  # fmt: skip
    summary = _summary(cfg, metas, _dir_bytes(out), time.perf_counter() - started, metas[0]["fps"], labels)
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")


# ----------------------------------------------------------------------------------------------------
# Orchestration.


# Arguments added later, with the value that datasets written before them were collected with.
LATER_ARGS = {
    "action_noise": 0.0,
    "gripper_flip": 0.0,
    "obs_type": "pixels_agent_pos",
    "cube_colours": "split",
}


def _check_args(found: dict[str, Any], wanted: dict[str, Any], where: Path) -> None:
    found = {**LATER_ARGS, **found}
    diff = {k: (found.get(k), v) for k, v in wanted.items() if found.get(k) != v}
    if diff:
        lines = ", ".join(f"{k}: existing={a!r} requested={b!r}" for k, (a, b) in diff.items())
        raise CollectError(
            f"{where} was created with different arguments ({lines}). Re-run with the same arguments to "
            f"resume, choose another --root, or delete {where} to start over."
        )


def collect(cfg: CollectConfig) -> Path:
    """Collect (or resume, or confirm) the dataset of `cfg`; returns the finished root."""
    started = time.perf_counter()
    staging = cfg.staging
    if cfg.root.exists():
        check_collected(cfg)
        if staging.exists():
            shutil.rmtree(staging)  # killed between the final rename and the cleanup
        logger.info("%s is already complete", cfg.root)
        return cfg.root

    staging.mkdir(parents=True, exist_ok=True)
    args_path = staging / ARGS_FILE
    wanted = cfg.fingerprint(EPISODE_ARGS)
    if args_path.exists():
        _check_args(json.loads(args_path.read_text()), wanted, staging)
    else:
        args_path.write_text(json.dumps(wanted, indent=2) + "\n")
    for tmp in staging.glob(".*.tmp*"):
        tmp.unlink()  # half-written by a killed worker

    out = staging / "dataset"
    with contextlib.closing(iter_staged(cfg, plan_episodes(cfg))) as staged, embed_only_where_needed():
        write_dataset(cfg, staged, out, started)
    os.replace(out, cfg.root)
    shutil.rmtree(staging)
    return cfg.root


def check_collected(cfg: CollectConfig) -> Path:
    """`--check`: the finished root of `cfg` if it was collected with the same arguments (what the recipes'
    train and test steps ask before they read a dataset); CollectError otherwise, collecting nothing."""
    summary_path = cfg.root / SUMMARY_FILE
    if not summary_path.exists():
        if cfg.root.exists():
            raise CollectError(f"{cfg.root} exists but is not a gym-scan-collect dataset (no {SUMMARY_FILE})")
        staged = f" (partly staged in {cfg.staging})" if cfg.staging.exists() else ""
        raise CollectError(f"{cfg.root} is not collected yet{staged}: run the same command without --check")
    _check_args(json.loads(summary_path.read_text())["args"], cfg.fingerprint(DATASET_ARGS), cfg.root)
    return cfg.root


def num_envs(split: str) -> int:
    """Number of environments of a split (110 base, 56 novel as in the paper; the same for PP and PPP)."""
    from gym_scan.bowls import ENVIRONMENTS

    return len(ENVIRONMENTS[split])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gym-scan-collect", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )

    def add(name: str, **kwargs: Any) -> None:
        # LeRobot's CLIs use snake_case flags (--repo_id); accept both spellings.
        flags = {f"--{name.replace('_', '-')}", f"--{name}"}
        parser.add_argument(*sorted(flags), dest=name, **kwargs)

    add("task", choices=sorted(TASK_IDS), default="pp", help="pp (2 stages) or ppp (3 stages)")
    add("split", choices=SPLITS, default="base")
    add("robot", choices=ROBOTS, default="panda")
    add(
        "preset",
        choices=sorted(PRESETS),
        default=DEFAULT_PRESET,
        help="small: envs 0-9 x 8 demos (minutes); paper: all envs x 40 demos. Explicit flags override it.",
    )
    add("env_indices", default=None, help="'all', '0,1,5', '0-9' (default: from the preset)")
    add(
        "episodes_per_env", type=int, default=None, help="successful demos per env (default: from the preset)"
    )
    add(
        "suboptimal_fraction",
        type=float,
        default=0.0,
        help="fraction of demos per env from the sub-optimal (length-variant) expert",
    )
    add(
        "action_noise",
        type=float,
        default=0.0,
        help="std (m) of Gaussian noise on the executed position; the expert's action is recorded (DART)",
    )
    add(
        "gripper_flip",
        type=float,
        default=0.0,
        help="probability per step of executing the other gripper command",
    )
    add(
        "obs_type",
        choices=OBS_TYPES,
        default="all",
        help="all: cameras + agent_pos + environment_state; state: no cameras (renders nothing, fast)",
    )
    add(
        "cube_colours",
        choices=CUBE_COLOURS,
        default="split",
        help="split: the split's cube colour (red base, yellow novel); random: one per playout (any hue)",
    )
    add("image_size", type=int, default=64)
    add("seed", type=int, default=0)
    add("root", type=Path, default=None, help="output folder (default: data/<repo_id name>)")
    add("repo_id", default=None, help="default: local/scan_<task>_<split>_<robot>")
    add("video", action="store_true", help="store cameras as AV1 MP4 instead of PNG in parquet")
    add("workers", type=int, default=min(2, os.cpu_count() or 1), help="rollout processes")
    add("max_retries", type=int, default=20, help="failed expert attempts allowed per demo before giving up")
    add(
        "check",
        action="store_true",
        help="collect nothing: exit 0 if --root is complete and was collected with these arguments, else 2",
    )
    return parser


def config_from_args(args: argparse.Namespace) -> CollectConfig:
    """Apply the preset to the parsed CLI, validate, and fill the default root/repo_id."""
    preset = PRESETS[args.preset]
    env_text = args.env_indices if args.env_indices is not None else preset["env_indices"]
    episodes = args.episodes_per_env if args.episodes_per_env is not None else preset["episodes_per_env"]
    if episodes < 1:
        raise CollectError(f"--episodes-per-env must be >= 1, got {episodes}")
    if not 0.0 <= args.suboptimal_fraction <= 1.0:
        raise CollectError(f"--suboptimal-fraction must be in [0, 1], got {args.suboptimal_fraction}")
    if args.action_noise < 0:
        raise CollectError(f"--action-noise must be >= 0 (metres), got {args.action_noise}")
    if not 0.0 <= args.gripper_flip <= 1.0:
        raise CollectError(f"--gripper-flip must be in [0, 1], got {args.gripper_flip}")
    if args.seed < 0:
        raise CollectError(f"--seed must be >= 0, got {args.seed}")
    repo_id = args.repo_id or f"local/scan_{args.task}_{args.split}_{args.robot}"
    root = args.root or Path("data") / repo_id.split("/")[-1]
    return CollectConfig(
        task=args.task,
        split=args.split,
        robot=args.robot,
        env_indices=parse_env_indices(env_text, num_envs(args.split)),
        episodes_per_env=episodes,
        root=Path(root).absolute(),
        repo_id=repo_id,
        suboptimal_fraction=args.suboptimal_fraction,
        image_size=args.image_size,
        seed=args.seed,
        action_noise=args.action_noise,
        gripper_flip=args.gripper_flip,
        obs_type=args.obs_type,
        cube_colours=args.cube_colours,
        video=args.video,
        workers=max(1, args.workers),
        max_retries=args.max_retries,
    )


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    # Without system FFmpeg, importing LeRobot logs a long torchcodec traceback before falling back to PyAV;
    # collection never decodes video, so it would only bury the progress bar.
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    import datasets

    datasets.disable_progress_bars()  # one "Map" bar per saved episode would drown the collection bar
    try:
        args = build_parser().parse_args(argv)
        cfg = config_from_args(args)
        root = check_collected(cfg) if args.check else collect(cfg)
    except CollectError as e:
        print(f"gym-scan-collect: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ngym-scan-collect: interrupted; re-run the same command to resume", file=sys.stderr)
        return 130
    print(f"dataset: {root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
