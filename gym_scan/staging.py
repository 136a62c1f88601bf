"""Phases 1 and 2 of `gym-scan-collect` (`gym_scan.collect` says why it stages): roll the planned episodes out
with the scripted expert and stage each as one `.npz` (in worker processes), and write the staged episodes,
in dataset order, as a LeRobotDataset (in the main process, overlapping the rollouts).
"""

from __future__ import annotations

import colorsys
import json
import logging
import multiprocessing as mp
import os
import shutil
import signal
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from gym_scan.collect_plan import TASK_IDS, CollectConfig, CollectError, EpisodeSpec, episode_seed
from gym_scan.dataset import (
    ACTION_KEY,
    CROP_KEY,
    DEPTH_KEY,
    ENV_STATE_KEY,
    FRONT_KEY,
    STAGE_KEY,
    STATE_KEY,
    make_features,
    write_episode_metadata,
)
from gym_scan.labels import label_check

logger = logging.getLogger("gym_scan.collect")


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
    detours: int = 1,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """One expert episode: per-frame (observation, expert action, stage in progress) and the final info.

    With ``action_noise`` (std in metres) or ``gripper_flip`` (probability per step) the env executes a
    perturbed action (seeded by ``seed``) and the expert continues from it (``ScriptedExpert.executed``);
    ``cube_rgba`` paints the cube for this episode (the expert does not look at colours); ``detours`` is the
    sub-optimal expert's detour length in waypoints."""
    from gym_scan import ScriptedExpert, depth
    from gym_scan.env import ACTION_HIGH, ACTION_LOW

    obs, info = env.reset(seed=seed, options={"cube_rgba": cube_rgba} if cube_rgba else None)
    expert = ScriptedExpert(env, suboptimal=suboptimal, seed=seed, detours=detours)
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
        frames, info = rollout(
            env, seed, spec.suboptimal, cfg.action_noise, cfg.gripper_flip, rgba, cfg.detours
        )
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
        "detours": cfg.detours if spec.suboptimal else 0,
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


def write_dataset(
    cfg: CollectConfig, specs: Iterable[EpisodeSpec], out: Path
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Write staged episodes, in `specs` order, as a finalized LeRobotDataset at `out` with the SCAN
    per-episode metadata; returns the episodes' metadata and the label check of their commands."""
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
    return metas, label_check(label_episodes, metas[0]["env_state_names"])
