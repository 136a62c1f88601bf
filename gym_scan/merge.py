"""`gym-scan-merge`: merge shards of one collection, made on several machines, into one dataset.

Shard a collection by environments: each machine runs the same `gym-scan-collect` command with its own
`--env-indices` (episode seeds depend on (seed, env_index, episode) only, so a shard holds exactly the
episodes the whole run would). This command then merges the shards with LeRobot's own
`lerobot.datasets.aggregate.aggregate_datasets` and carries the SCAN side-metadata over:
`meta/scan_episodes.jsonl` renumbered in the merged order and `meta/scan_collection.json` with the union of
the environments and the label check of the merged data. Like collection, the output appears only complete.

    gym-scan-merge --root data/pp_base_panda data/shards/pp_base_panda_0-54 data/shards/pp_base_panda_55-109
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from gym_scan.dataset import (
    SUMMARY_FILE,
    read_collection_summary,
    read_episode_metadata,
    write_episode_metadata,
)

# Arguments that may differ between shards of one collection.
SHARD_ARGS = ("env_indices", "repo_id")


def check_shards(shards: list[Path]) -> list[dict[str, Any]]:
    """The shards' summaries; ValueError if they are not disjoint shards of one collection."""
    summaries = []
    for shard in shards:
        if not (shard / SUMMARY_FILE).exists():
            raise ValueError(f"{shard} is not a finished gym-scan-collect dataset (no {SUMMARY_FILE})")
        summaries.append(read_collection_summary(shard))
    first = {k: v for k, v in summaries[0]["args"].items() if k not in SHARD_ARGS}
    for shard, summary in zip(shards[1:], summaries[1:], strict=True):
        args = {k: v for k, v in summary["args"].items() if k not in SHARD_ARGS}
        diff = sorted(k for k in first.keys() | args.keys() if first.get(k) != args.get(k))
        if diff:
            raise ValueError(f"{shard} was collected with other arguments than {shards[0]}: {diff}")
    owner: dict[int, Path] = {}
    for shard, summary in zip(shards, summaries, strict=True):
        for index in summary["args"]["env_indices"]:
            if index in owner:
                raise ValueError(f"{owner[index]} and {shard} both hold environment {index}: shard by env")
            owner[index] = shard
    return summaries


def merge(shards: list[Path], root: Path, repo_id: str) -> Path:
    from lerobot.datasets.aggregate import aggregate_datasets

    from gym_scan.labels import check_dataset

    if root.exists():
        raise ValueError(f"{root} exists; choose another --root or delete it")
    summaries = check_shards(shards)
    partial = root.with_name(root.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    aggregate_datasets(
        [s["args"]["repo_id"] for s in summaries], repo_id, roots=list(shards), aggr_root=partial
    )
    records, offset = [], 0
    for shard in shards:
        episodes = read_episode_metadata(shard)
        records += [{**r, "episode_index": r["episode_index"] + offset} for r in episodes]
        offset += len(episodes)
    write_episode_metadata(partial, records)
    summary = {
        "args": {**summaries[0]["args"], "repo_id": repo_id,
                 "env_indices": sorted(i for s in summaries for i in s["args"]["env_indices"])},
        "merged_from": [str(s) for s in shards],
        "episodes": len(records),
        "frames": sum(s["frames"] for s in summaries),
        "attempts": sum(s["attempts"] for s in summaries),
        "expert_success_rate": len(records) / sum(s["attempts"] for s in summaries),
        "label_check": check_dataset(str(partial)),
        "per_env": {k: v for s in summaries for k, v in s["per_env"].items()},
    }  # fmt: skip
    (partial / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")
    partial.rename(root)
    return root


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gym-scan-merge", description=__doc__.splitlines()[0])
    parser.add_argument("shards", nargs="+", type=Path, help="gym-scan-collect datasets of disjoint envs")
    parser.add_argument("--root", type=Path, required=True, help="output folder")
    parser.add_argument("--repo-id", default=None, help="default: local/<root name>")
    args = parser.parse_args(argv)
    try:
        root = merge(args.shards, args.root, args.repo_id or f"local/{args.root.name}")
    except ValueError as e:
        print(f"gym-scan-merge: error: {e}", file=sys.stderr)
        return 2
    print(f"dataset: {root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
