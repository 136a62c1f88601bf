"""Collection throughput and size: demos/min and bytes/demo, image (PNG in parquet) vs video (AV1) storage.

Targets (2 cores, default 64 px): >= 20 demos/min end to end and <= 1 MB per demo. Each row is one full
`collect()` (rollouts in worker processes overlapping the dataset writer, finalize, summary) into a fresh
root, timed without the interpreter start-up and imports.

    .venv/bin/python benchmarks/collect.py --robot panda --envs 2 --episodes 5 --workers 2
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from gym_scan import collect, collect_plan
from gym_scan.dataset import SUMMARY_FILE


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", choices=sorted(collect_plan.TASK_IDS), default="pp")
    parser.add_argument("--split", choices=collect_plan.SPLITS, default="base")
    parser.add_argument("--robot", choices=collect_plan.ROBOTS, default="panda")
    parser.add_argument("--envs", type=int, default=2, help="env indices 0..envs-1")
    parser.add_argument("--episodes", type=int, default=5, help="demos per env")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    import lerobot.datasets.lerobot_dataset  # noqa: F401  (import time is not collection time)

    n = args.envs * args.episodes
    print(f"{args.task}/{args.split}/{args.robot}, {n} demos at {args.image_size} px, {args.workers} workers")
    print(f"{'storage':<8} {'wall s':>8} {'demos/min':>10} {'bytes/demo':>12} {'frames/demo':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for video in (False, True):
            name = "video" if video else "images"
            cfg = collect_plan.CollectConfig(
                task=args.task, split=args.split, robot=args.robot, env_indices=tuple(range(args.envs)),
                episodes_per_env=args.episodes, root=Path(tmp) / name, repo_id="local/bench",
                image_size=args.image_size, workers=args.workers, video=video,
            )  # fmt: skip
            start = time.perf_counter()
            collect.collect(cfg)
            wall = time.perf_counter() - start
            summary = json.loads((cfg.root / SUMMARY_FILE).read_text())
            print(
                f"{name:<8} {wall:>8.1f} {60 * n / wall:>10.1f} {summary['bytes_per_episode']:>12,.0f} "
                f"{summary['frames'] / n:>12.1f}"
            )


if __name__ == "__main__":
    main()
