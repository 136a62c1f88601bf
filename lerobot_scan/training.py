"""Build a policy, its processors and a DataLoader the way ``lerobot-train`` does, for tests, benchmarks and
custom training loops (``lerobot.policies.factory.make_policy`` and ``make_pre_post_processors``,
``lerobot.datasets.factory.resolve_delta_timestamps``)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lerobot.configs import PreTrainedConfig
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_scan import column_queries
from lerobot_scan.task_batches import TaskBatchSampler

column_queries.install()  # as the plugin does inside lerobot-train


@dataclass
class TrainingSetup:
    """A policy built from a dataset, its pre/post-processors and a shuffling DataLoader over the dataset."""

    policy: PreTrainedPolicy
    preprocessor: Any
    postprocessor: Any
    dataset: LeRobotDataset
    loader: torch.utils.data.DataLoader

    def batches(self) -> Iterator[dict[str, Any]]:
        """Preprocessed training batches, cycling over the dataset forever."""
        while True:
            for batch in self.loader:
                yield self.preprocessor(batch)


def make_training_setup(
    cfg: PreTrainedConfig,
    repo_id: str,
    root: str | Path,
    batch_size: int = 8,
    seed: int = 0,
    num_workers: int = 0,
) -> TrainingSetup:
    """Open the dataset with the delta timestamps ``cfg`` asks for and build everything from it
    (``num_workers`` DataLoader processes, as ``lerobot-train --num_workers``)."""
    meta = LeRobotDataset(repo_id, root=root, video_backend="pyav").meta
    dataset = LeRobotDataset(
        repo_id, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta), video_backend="pyav"
    )
    policy = make_policy(cfg, ds_meta=dataset.meta)
    preprocessor, postprocessor = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
    order: dict[str, Any] = dict(shuffle=True, generator=torch.Generator().manual_seed(seed))
    if getattr(cfg, "windows_per_task", 0) > 0:  # the policy asked for one task per batch (lerobot-train)
        episodes = dataset.meta.episodes
        order = dict(sampler=TaskBatchSampler(episodes["dataset_from_index"], episodes["dataset_to_index"],
                                              shuffle=True, seed=seed))  # fmt: skip
    loader = torch.utils.data.DataLoader(
        dataset,
        batch_size=batch_size,
        num_workers=num_workers,
        persistent_workers=num_workers > 0,
        **order,
    )
    return TrainingSetup(policy, preprocessor, postprocessor, dataset, loader)
