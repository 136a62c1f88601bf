"""Batches of one task each for ``lerobot-train`` (paper Algorithm 1: sample a task, then its playouts).

A demo-conditioned policy draws and encodes K demos per task of a batch, once for all the batch's windows of
that task. LeRobot's sampler mixes tasks, so a batch of 8 windows from 110 tasks holds ~8 tasks and encodes
~8 x K demos; with every batch of one task it encodes K. ``--policy.windows_per_task=G`` (G = the
``--batch_size``) asks for that order.

LeRobot 0.6.1's ``lerobot-train`` builds its :class:`~lerobot.datasets.EpisodeAwareSampler` with no hook for
another one, so the plugin puts :class:`TaskBatchSampler` in its place (:func:`install`, from the plugin's
import): a subclass that is the same sampler unless a policy asked for task batches while it was built
(:func:`request`, from the policy's constructor, which ``lerobot-train`` runs before it makes the sampler).

The order is a pure function of (seed, epoch), as LeRobot's: each task's frames shuffled and cut into groups
of G (a task's last partial group waits for the next epoch's shuffle), the groups shuffled. ``len`` is the
number of frames an epoch yields, so LeRobot's ``compute_sampler_state`` resumes it sample-exactly.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from lerobot.datasets import EpisodeAwareSampler


@dataclass(frozen=True)
class TaskBatches:
    """What a policy asked for: groups of ``group`` consecutive frames of one task; ``episode_tasks[e]`` is
    the task of episode e of the training dataset."""

    group: int
    episode_tasks: tuple[str, ...]


_requested: TaskBatches | None = None


def request(group: int, episode_tasks: Sequence[str]) -> None:
    """Ask the next :class:`TaskBatchSampler` built for groups of ``group`` frames of one task."""
    global _requested
    if group < 1:
        raise ValueError(f"`windows_per_task` must be >= 1 to ask for task batches, got {group}.")
    _requested = TaskBatches(group, tuple(episode_tasks))


def clear() -> None:
    global _requested
    _requested = None


class TaskBatchSampler(EpisodeAwareSampler):
    """:class:`EpisodeAwareSampler`, in groups of one task when a policy asked for it (see the module); the
    request is used up by the first sampler built after it."""

    def __init__(
        self,
        dataset_from_indices: Sequence[int],
        dataset_to_indices: Sequence[int],
        episode_indices_to_use: Sequence[int] | None = None,
        drop_n_first_frames: int = 0,
        drop_n_last_frames: int = 0,
        **kwargs,
    ):
        super().__init__(
            dataset_from_indices, dataset_to_indices, episode_indices_to_use, drop_n_first_frames,
            drop_n_last_frames, **kwargs,
        )  # fmt: skip
        self.task_batches = _requested
        clear()
        if self.task_batches is None:
            return
        tasks = self.task_batches.episode_tasks
        if len(tasks) != len(dataset_from_indices):
            raise ValueError(
                f"Task batches were asked for {len(tasks)} episodes, but the sampler's dataset has "
                f"{len(dataset_from_indices)}."
            )
        # The episodes the parent kept, in its order (increasing index), and their positions by task.
        lengths = np.asarray(dataset_to_indices) - drop_n_last_frames - drop_n_first_frames
        lengths -= np.asarray(dataset_from_indices)
        used = np.zeros(len(tasks), dtype=bool)
        used[np.arange(len(tasks)) if episode_indices_to_use is None else list(episode_indices_to_use)] = True
        by_task: dict[str, list[np.ndarray]] = {}
        offset = 0
        for ep in np.flatnonzero(used & (lengths > 0)):
            by_task.setdefault(tasks[ep], []).append(offset + np.arange(lengths[ep]))
            offset += lengths[ep]
        assert offset == self._num_frames, (offset, self._num_frames)
        self._task_positions = [np.concatenate(p) for p in by_task.values()]
        g = self.task_batches.group
        self._grouped_frames = sum(len(p) // g * g for p in self._task_positions)
        if self._grouped_frames == 0:
            raise ValueError(f"No task has {g} frames: lower `windows_per_task` (and the batch size).")

    def _grouped_order(self, epoch: int) -> np.ndarray:
        rng = np.random.default_rng(self._epoch_generator(epoch).initial_seed())
        g = self.task_batches.group
        groups = []
        for positions in self._task_positions:
            shuffled = rng.permutation(positions)
            groups += np.split(shuffled[: len(shuffled) // g * g], len(shuffled) // g)
        return np.concatenate([groups[i] for i in rng.permutation(len(groups))])

    def _iter_epoch(self, epoch: int, start: int) -> Iterator[int]:
        if self.task_batches is None:
            yield from super()._iter_epoch(epoch, start)
            return
        order = self._grouped_order(epoch)
        for k in range(start, len(order)):
            yield self._frame_index(int(order[k]))

    def __len__(self) -> int:
        return super().__len__() if self.task_batches is None else self._grouped_frames


def install() -> None:
    """Let a running ``lerobot-train`` build :class:`TaskBatchSampler` (a no-op anywhere else)."""
    train_module = sys.modules.get("lerobot.scripts.lerobot_train")
    if train_module is not None and getattr(train_module, "EpisodeAwareSampler", None) is EpisodeAwareSampler:
        train_module.EpisodeAwareSampler = TaskBatchSampler


__all__ = ["TaskBatchSampler", "TaskBatches", "clear", "install", "request"]
