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
import contextlib
import json
import logging
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from gym_scan.collect_plan import (
    ARGS_FILE,
    CUBE_COLOURS,
    DATASET_ARGS,
    DEFAULT_PRESET,
    EPISODE_ARGS,
    OBS_TYPES,
    PRESETS,
    ROBOTS,
    SPLITS,
    TASK_IDS,
    CollectConfig,
    CollectError,
    parse_env_indices,
    plan_episodes,
)
from gym_scan.dataset import SUMMARY_FILE, embed_only_where_needed, mean_length
from gym_scan.labels import format_check
from gym_scan.staging import iter_staged, write_dataset

logger = logging.getLogger("gym_scan.collect")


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
        # The length bias of sub-optimal demos (Experiment 2): their mean length beside the optimal ones'.
        "length_mean_optimal": mean_length(metas, suboptimal=False),
        "length_mean_suboptimal": mean_length(metas, suboptimal=True),
        "bytes": total_bytes,
        "bytes_per_episode": total_bytes / len(metas),
        # Rollout time summed over workers (all runs if resumed); wall time of the run that wrote the dataset.
        "rollout_s_total": round(sum(m["rollout_s"] for m in metas), 2),
        "wall_time_s": round(wall_s, 2),
        "label_check": labels,
        "per_env": per_env,
    }


# Arguments added later, with the value that datasets written before them were collected with.
LATER_ARGS = {
    "action_noise": 0.0,
    "gripper_flip": 0.0,
    "obs_type": "pixels_agent_pos",
    "cube_colours": "split",
    "detours": 1,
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
        metas, labels = write_dataset(cfg, staged, out)
    logger.info("label check (share of states at a change point carrying the new command): %s",
                format_check(labels))  # fmt: skip
    summary = _summary(cfg, metas, _dir_bytes(out), time.perf_counter() - started, metas[0]["fps"], labels)
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")  # marks the dataset complete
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
        "detours",
        type=int,
        default=1,
        help="waypoints in a sub-optimal demo's detour (1: a PP demo ~8 %% longer; more: longer demos)",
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
    if args.detours < 1:
        raise CollectError(f"--detours must be >= 1, got {args.detours}")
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
        detours=args.detours,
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
