"""Batches of one task (lerobot_scan.task_batches): LeRobot's order unless asked, whole groups of one task
when asked, a pure function of (seed, epoch), resumable from LeRobot's sampler state."""

from __future__ import annotations

import itertools

import pytest
from lerobot.datasets import EpisodeAwareSampler, compute_sampler_state

from lerobot_scan import task_batches
from lerobot_scan.task_batches import TaskBatchSampler

# Five episodes of three tasks, 7 to 12 frames each; episode 3 is not used.
LENGTHS = [7, 12, 9, 10, 11]
TASKS = ["a", "b", "a", "c", "b"]
FROM = list(itertools.accumulate([0, *LENGTHS[:-1]]))
TO = [f + n for f, n in zip(FROM, LENGTHS, strict=True)]
USED = [0, 1, 2, 4]


def frame_task(frame: int) -> str:
    return next(TASKS[e] for e in range(len(LENGTHS)) if FROM[e] <= frame < TO[e])


@pytest.fixture(autouse=True)
def no_request():
    task_batches.clear()
    yield
    task_batches.clear()


def test_without_a_request_it_is_lerobots_sampler() -> None:
    kwargs = dict(episode_indices_to_use=USED, shuffle=True, seed=3)
    ours, theirs = TaskBatchSampler(FROM, TO, **kwargs), EpisodeAwareSampler(FROM, TO, **kwargs)
    for _ in range(2):  # two epochs
        assert list(ours) == list(theirs)
    assert len(ours) == len(theirs) == sum(LENGTHS[e] for e in USED)


def test_groups_of_one_task_each_epoch_its_own_order() -> None:
    task_batches.request(4, TASKS)
    sampler = TaskBatchSampler(FROM, TO, episode_indices_to_use=USED, drop_n_last_frames=1, shuffle=True,
                               seed=3)  # fmt: skip
    assert task_batches._requested is None  # used up
    # Usable frames per task (one dropped per episode): a 6 + 8, b 11 + 10, cut into whole groups of 4.
    assert len(sampler) == 12 + 20
    epochs = [list(sampler) for _ in range(2)]
    for order in epochs:
        assert len(order) == len(set(order)) == len(sampler)
        assert all(FROM[3] > f or f >= TO[3] for f in order)  # episode 3 unused
        assert all(f + 1 not in TO for f in order)  # the last frame of each episode dropped
        groups = [order[i : i + 4] for i in range(0, len(order), 4)]
        assert all(len({frame_task(f) for f in g}) == 1 for g in groups), groups
    assert epochs[0] != epochs[1]
    task_batches.request(4, TASKS)
    again = TaskBatchSampler(FROM, TO, episode_indices_to_use=USED, drop_n_last_frames=1, shuffle=True,
                             seed=3)  # fmt: skip
    assert list(again) == epochs[0]  # a pure function of (seed, epoch)


def test_resumes_from_lerobots_sampler_state() -> None:
    task_batches.request(4, TASKS)
    whole = TaskBatchSampler(FROM, TO, shuffle=True, seed=0)
    epochs = [list(whole) for _ in range(2)]
    task_batches.request(4, TASKS)
    resumed = TaskBatchSampler(FROM, TO, shuffle=True, seed=0)
    steps = len(whole) // 4 + 2  # two batches into the second epoch
    resumed.load_state_dict(compute_sampler_state(steps, len(resumed), batch_size=4, num_processes=1))
    assert list(resumed) == epochs[1][8:]


def test_a_request_names_a_task_for_every_episode() -> None:
    task_batches.request(2, TASKS[:-1])
    with pytest.raises(ValueError, match="asked for 4 episodes"):
        TaskBatchSampler(FROM, TO)
    with pytest.raises(ValueError, match="must be >= 1"):
        task_batches.request(0, TASKS)
    task_batches.request(24, TASKS)  # the largest task has 23 frames
    with pytest.raises(ValueError, match="No task has 24 frames"):
        TaskBatchSampler(FROM, TO)
