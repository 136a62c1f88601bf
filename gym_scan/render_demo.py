"""`gym-scan-render`: one seeded expert rollout per (task, arm) as MP4s, a PNG strip and a JSON summary.

Why: until a policy exists this is how one checks by eye that the envs, both arms and the experts do what the
paper describes (pick, place, and for PPP push the cup off the table), and it is the figure of the demo data.

Example::

    gym-scan-render --output-dir outputs/expert_rollouts --split base --env-index 0 --seed 0
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from gym_scan.collect_plan import ROBOTS, SPLITS, TASK_IDS
from gym_scan.staging import make_env


def rollout_frames(
    task: str, robot: str, split: str, env_index: int, seed: int, image_size: int, render_size: int
) -> tuple[list[np.ndarray], list[int], dict[str, Any]]:
    """Rendered frames (reset + one per step), the stage in progress at each frame, and a run summary."""
    from gym_scan import ScriptedExpert

    env = make_env(
        task, split, robot, env_index, image_size, render_mode="rgb_array", render_size=render_size
    )
    try:
        obs, info = env.reset(seed=seed)
        expert = ScriptedExpert(env, seed=seed)
        expert.reset()
        frames, stages = [env.render()], [int(info["stage"])]
        stage_done_at: list[int] = []  # step after which each stage was completed
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(expert.act(obs))
            done = terminated or truncated
            frames.append(env.render())
            stages.append(int(info["stage"]))
            if stages[-1] > stages[-2]:
                stage_done_at += [len(frames) - 1] * (stages[-1] - stages[-2])
        summary = {
            "task": task,
            "robot": robot,
            "split": split,
            "env_index": env_index,
            "env_id": info["env_id"],
            "seed": seed,
            "success": bool(info["is_success"]),
            "length": len(frames) - 1,
            "stages_completed": int(info["stages_completed"]),
            "num_stages": int(info["num_stages"]),
            "stage_done_at": stage_done_at,
            "task_description": env.unwrapped.task_description,
            "fps": int(env.metadata["render_fps"]),
        }
    finally:
        env.close()
    return frames, stages, summary


def write_mp4(path: Path, frames: list[np.ndarray], fps: int) -> None:
    """H.264 through imageio's PyAV plugin (libx264 ships in the av wheel, so no system ffmpeg is needed)."""
    import imageio.v3 as iio

    iio.imwrite(path, np.stack(frames), plugin="pyav", codec="libx264", fps=fps, out_pixel_format="yuv420p")


def write_strip(path: Path, rows: list[tuple[str, list[np.ndarray], list[int], int]], columns: int) -> None:
    """Grid PNG: one row per rollout, `columns` evenly spaced frames, titled with step and stages done."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), columns, figsize=(1.6 * columns, 1.75 * len(rows)), squeeze=False)
    for r, (label, frames, stages, num_stages) in enumerate(rows):
        picks = np.linspace(0, len(frames) - 1, columns).round().astype(int)
        for c, t in enumerate(picks):
            ax = axes[r, c]
            ax.imshow(frames[t])
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"t={t}, {stages[t]}/{num_stages} done", fontsize=7)
            if c == 0:
                ax.set_ylabel(label, fontsize=8)
    fig.tight_layout(pad=0.3)
    fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)


def render_rollouts(
    output_dir: Path,
    tasks: list[str],
    robots: list[str],
    split: str,
    env_index: int,
    seed: int,
    image_size: int,
    render_size: int,
    columns: int,
) -> dict[str, Any]:
    """Render every (task, robot) rollout and write `<task>_<robot>.mp4`, `strip.png` and `summary.json`."""
    output_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rows, runs = [], []
    for task in tasks:
        for robot in robots:
            frames, stages, run = rollout_frames(task, robot, split, env_index, seed, image_size, render_size)
            video = output_dir / f"{task}_{robot}.mp4"
            write_mp4(video, frames, run["fps"])
            run["video"] = video.name
            status = "success" if run["success"] else f"FAIL ({run['stages_completed']}/{run['num_stages']})"
            rows.append((f"{task.upper()} {robot}\n{status}", frames, stages, run["num_stages"]))
            runs.append(run)
            print(f"{task}/{robot}: {status}, {run['length']} steps, stages done at {run['stage_done_at']}")
    write_strip(output_dir / "strip.png", rows, columns)
    summary = {"rollouts": runs, "strip": "strip.png", "wall_time_s": round(time.perf_counter() - started, 2)}
    (output_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gym-scan-render", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--output-dir", "--output_dir", type=Path, default=Path("outputs/expert_rollouts"))
    parser.add_argument("--tasks", default="pp,ppp", help="comma-separated subset of pp,ppp")
    parser.add_argument("--robots", default="panda,ur5e", help="comma-separated subset of panda,ur5e")
    parser.add_argument("--split", choices=SPLITS, default="base")
    parser.add_argument("--env-index", "--env_index", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--image-size", "--image_size", type=int, default=64, help="observation size")
    parser.add_argument("--render-size", "--render_size", type=int, default=256, help="video frame size")
    parser.add_argument("--columns", type=int, default=8, help="frames per row of the PNG strip")
    return parser


def _choices(text: str, valid: tuple[str, ...] | list[str], flag: str) -> list[str]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    bad = [v for v in values if v not in valid]
    if bad or not values:
        raise SystemExit(f"gym-scan-render: error: {flag} {text!r}; valid: {', '.join(valid)}")
    return values


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    summary = render_rollouts(
        args.output_dir,
        _choices(args.tasks, sorted(TASK_IDS), "--tasks"),
        _choices(args.robots, ROBOTS, "--robots"),
        args.split,
        args.env_index,
        args.seed,
        args.image_size,
        args.render_size,
        args.columns,
    )
    print(f"wrote {args.output_dir}/ (strip.png, summary.json, {len(summary['rollouts'])} MP4s)")
    return 0 if all(r["success"] for r in summary["rollouts"]) else 1


if __name__ == "__main__":
    sys.exit(main())
