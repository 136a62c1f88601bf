"""The demo-swap control: a copy of a demo dataset in which every environment's demonstrations are labelled
with the task of its reverse environment (same two bowls and scene, the other bowl as target, in the opposite
slot). A policy that reads its demos then aims at the wrong bowl and its success must drop; one that ignores
them is unaffected. Used by ``scan-fewshot-eval --swap-demos``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from gym_scan.bowls import ENVIRONMENTS, reverse_environment
from gym_scan.collect_plan import TASK_IDS
from gym_scan.tasks import get_task

TASK_OF_GYM_ID = {gym_id: task for task, gym_id in TASK_IDS.items()}


def swapped_tasks(gym_id: str, split: str) -> dict[str, str]:
    """Task string of every environment of ``split`` -> the task string of its reverse environment."""
    task = get_task(TASK_OF_GYM_ID[gym_id])
    return {task.describe(env): task.describe(reverse_environment(env)) for env in ENVIRONMENTS[split]}


def write_swapped_demos(src: Path, dst: Path, gym_id: str, split: str) -> Path:
    """Copy the LeRobotDataset at ``src`` to ``dst`` with its task strings exchanged between reverse
    environments (``meta/tasks.parquet`` and the episodes' ``tasks``); frames keep their task_index, which
    now names the reverse task. Written under ``dst.partial`` and renamed, so ``dst`` is always complete."""
    if dst.exists():
        return dst
    mapping = swapped_tasks(gym_id, split)
    partial = dst.with_name(dst.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    shutil.copytree(src, partial)
    tasks_path = partial / "meta" / "tasks.parquet"
    tasks = pd.read_parquet(tasks_path)
    unknown = sorted(set(tasks.index) - mapping.keys())
    if unknown:
        raise ValueError(f"{src} has tasks that are not {split} environments of {gym_id}: {unknown[:3]}")
    tasks.index = pd.Index([mapping[t] for t in tasks.index], name=tasks.index.name)
    tasks.to_parquet(tasks_path)
    for path in sorted((partial / "meta" / "episodes").rglob("*.parquet")):
        episodes = pd.read_parquet(path)
        episodes["tasks"] = [[mapping[t] for t in ts] for ts in episodes["tasks"]]
        episodes.to_parquet(path)
    partial.rename(dst)
    return dst
