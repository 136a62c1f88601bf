"""Sharded collection merged by LeRobot's aggregate: two shards of disjoint environments become one dataset
whose SCAN per-episode metadata still matches its episodes, and which trains."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from gym_scan import collect, merge  # noqa: E402
from gym_scan.dataset import read_collection_summary, read_episode_metadata  # noqa: E402

ARGS = ["--task", "pp", "--split", "base", "--robot", "panda", "--obs-type", "state",
        "--episodes-per-env", "2", "--workers", "1", "--seed", "5"]  # fmt: skip


@pytest.fixture(scope="module")
def shards(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    base = tmp_path_factory.mktemp("shards")
    roots = []
    for envs in ("0,1", "2"):
        root = base / f"shard_{envs.replace(',', '_')}"
        assert (
            collect.main(
                [*ARGS, "--env-indices", envs, "--root", str(root), "--repo-id", f"local/{root.name}"]
            )
            == 0
        )
        roots.append(root)
    return roots


def test_merged_dataset_keeps_episode_metadata_and_trains(shards: list[Path], tmp_path: Path) -> None:
    from lerobot.datasets import LeRobotDataset

    from lerobot_scan.policies.scan.configuration_scan import ScanConfig
    from lerobot_scan.training import make_training_setup

    out = tmp_path / "merged"
    assert merge.main([*map(str, shards), "--root", str(out)]) == 0
    ds = LeRobotDataset("local/merged", root=out)
    records = read_episode_metadata(out)
    assert ds.meta.total_episodes == len(records) == 6
    assert [r["env_index"] for r in records] == [0, 0, 1, 1, 2, 2]
    for record in records:
        episode = ds.meta.episodes[record["episode_index"]]
        assert episode["tasks"] == [record["task"]] and episode["length"] == record["length"]
    # A shard's episode equals the whole collection's: seeds depend on (seed, env, episode) only.
    single = collect.main([*ARGS, "--env-indices", "2", "--root", str(tmp_path / "again")])
    assert single == 0 and read_episode_metadata(tmp_path / "again")[0]["seed"] == records[4]["seed"]
    summary = read_collection_summary(out)
    assert summary["args"]["env_indices"] == [0, 1, 2] and summary["episodes"] == 6
    assert summary["label_check"]["close"]["share"] >= 0.9
    setup = make_training_setup(
        ScanConfig(device="cpu", push_to_hub=False, obs_type="state", n_demos=1, train_window=4),
        "local/merged",
        out,
        batch_size=4,
    )
    loss, _ = setup.policy.forward(next(setup.batches()))
    assert torch.isfinite(loss)


def test_overlapping_or_mismatched_shards_are_refused(shards: list[Path], tmp_path: Path, capsys) -> None:
    assert merge.main([str(shards[0]), str(shards[0]), "--root", str(tmp_path / "x")]) == 2
    assert "both hold environment 0" in capsys.readouterr().err
    other = tmp_path / "other_seed"
    assert collect.main([*ARGS[:-2], "--seed", "6", "--env-indices", "3", "--root", str(other)]) == 0
    assert merge.main([str(shards[0]), str(other), "--root", str(tmp_path / "y")]) == 2
    assert "seed" in capsys.readouterr().err and not (tmp_path / "y").exists()
