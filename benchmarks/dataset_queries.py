"""Training samples per second of a LeRobotDataset with a window policy's delta timestamps: LeRobot 0.6.1's
own multi-frame queries against upstream's fix (:mod:`lerobot_scan.column_queries`), same samples, same run.

A sample is what ``lerobot-train``'s DataLoader asks of the dataset for one window: ``--window`` + 1 frames
of every camera and of the state, ``--window`` actions (SCAN's recipe: W = 8, 3 cameras). Both ways read the
same random samples in alternating rounds; medians over the rounds. The default dataset is synthetic (37
tasks x 6 episodes, 3 cameras at 64 px, PNG in parquet, as the image recipe's playouts); ``--root`` times a
real one:

    .venv/bin/python benchmarks/dataset_queries.py
    .venv/bin/python benchmarks/dataset_queries.py --root data/images/pp_base_panda_dart_random_cubes \\
        --repo-id local/scan_pp_base_panda_dart_random_cubes
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset

from lerobot_scan import column_queries
from lerobot_scan.synthetic import make_synthetic_dataset


def window_deltas(meta, window: int) -> dict[str, list[float]]:
    """SCAN's delta timestamps: W + 1 frames of the cameras and the observations, W actions."""
    frames = [i / meta.fps for i in range(window + 1)]
    keys = [k for k in meta.features if k.startswith("observation.")]
    return {**{k: frames for k in keys}, "action": frames[:-1]}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--root", type=Path, default=None, help="dataset folder (default: synthetic)")
    parser.add_argument("--repo-id", default="local/scan_synthetic")
    parser.add_argument("--window", type=int, default=8)
    parser.add_argument("--samples", type=int, default=40, help="samples per round")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        root = args.root
        if root is None:
            root = Path(tmp) / "synthetic"
            make_synthetic_dataset(root, n_tasks=37, episodes_per_task=6, episode_length=38, image_size=64)
        meta = LeRobotDataset(args.repo_id, root=root).meta
        ds = LeRobotDataset(args.repo_id, root=root, delta_timestamps=window_deltas(meta, args.window))
        rng = np.random.default_rng(0)
        ways = {"lerobot": False, "column views": True}
        seconds = {name: [] for name in ways}
        for _ in range(args.rounds):
            indices = rng.integers(0, len(ds), size=args.samples).tolist()
            for name, fixed in ways.items():
                column_queries.install(fixed)
                ds[indices[0]]  # warm: the views are built on first use
                start = time.perf_counter()
                for i in indices:
                    ds[i]
                seconds[name].append((time.perf_counter() - start) / len(indices))
        column_queries.install()
    per_sample = {name: statistics.median(s) for name, s in seconds.items()}
    print(f"dataset {args.repo_id} ({root if args.root else 'synthetic: 37 tasks x 6 episodes, 64 px'}), "
          f"{len(meta.camera_keys)} cameras, W = {args.window}; median of {args.rounds} rounds of "
          f"{args.samples} samples")  # fmt: skip
    for name, s in per_sample.items():
        print(f"  {name:<13} {s * 1e3:7.1f} ms per sample, {1 / s:6.1f} samples/s")
    print(
        f"column views / LeRobot's queries: x{per_sample['lerobot'] / per_sample['column views']:.1f} "
        "samples per second"
    )


if __name__ == "__main__":
    main()
