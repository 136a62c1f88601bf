"""Open-loop check of a checkpoint: feed recorded episodes' frames through ``select_action`` (as
``lerobot-eval`` would, with the policy's own preprocessing and step counter) and compare its actions with the
recorded ones. Small errors here with a low closed-loop success point at compounding error (covariate shift),
large ones at under-fitting.

    .venv/bin/python tools/replay_episode.py --root data/pp_base_panda_dart --episodes 0 500 1000 \\
        --policy-path outputs/recipe_pp/train/checkpoints/003000/pretrained_model

On noise-injected playouts the recorded label carries the unobserved noise of the previous step (~1 cm per
axis at --action-noise 0.01), so errors there have that floor.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

import lerobot_scan


def main() -> None:
    lerobot_scan.register()  # every policy type, for LeRobot's factories
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy-path", type=Path, required=True)
    p.add_argument("--root", type=Path, required=True, help="dataset whose episodes are replayed")
    p.add_argument("--repo-id", default="local/replay")
    p.add_argument("--episodes", type=int, nargs="+", default=[0])
    p.add_argument("--demo-root", type=Path, default=None, help="demo dataset (default: the checkpoint's)")
    args = p.parse_args()
    torch.set_num_threads(1)

    config = json.loads((args.policy_path / "config.json").read_text())
    policy_cls = get_policy_class(config["type"])
    policy = policy_cls.from_pretrained(args.policy_path)
    if args.demo_root is not None:
        policy.config.demo_root, policy.config.demo_repo_id = str(args.demo_root), "local/demos"
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(args.policy_path))
    dataset = LeRobotDataset(args.repo_id, root=args.root, video_backend="pyav")
    keys = [k for k in dataset.meta.features if k.startswith("observation.")]
    rows = []
    for episode in args.episodes:
        start = int(dataset.meta.episodes[episode]["dataset_from_index"])
        end = int(dataset.meta.episodes[episode]["dataset_to_index"])
        policy.reset()
        errors, gripper_ok = [], []
        for i in range(start, end):
            frame = dataset[i]
            batch = {k: frame[k][None] for k in keys} | {"task": [frame["task"]]}
            with torch.inference_mode():
                action = post(policy.select_action(pre(batch)))[0].numpy()
            target = frame["action"].numpy()
            errors.append(np.linalg.norm(action[:3] - target[:3]))
            gripper_ok.append((action[3] >= 0.5) == (target[3] >= 0.5))
        rows.append((episode, end - start, 100 * float(np.mean(errors)), 100 * float(np.max(errors)),
                     100 * float(np.mean(gripper_ok))))  # fmt: skip
    print(f"{'episode':>8} {'frames':>7} {'mean err cm':>12} {'max err cm':>11} {'gripper ok %':>13}")
    for row in rows:
        print(f"{row[0]:>8} {row[1]:>7} {row[2]:>12.2f} {row[3]:>11.2f} {row[4]:>13.1f}")


if __name__ == "__main__":
    main()
