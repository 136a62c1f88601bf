"""K-shot demonstrations for demo-conditioned policies, read from a LeRobotDataset (paper Algorithms 1 and 2).

LeRobot's data path cannot hand a policy other episodes than the sample's own, so the policy reads them itself
through a :class:`DemoBank`: whole episodes grouped by task string (``meta.episodes["tasks"]``), each decoded
once in one read of its rows (``dataset_from_index`` .. ``dataset_to_index``), subsampled uniformly to
``max_frames`` (first and last frames kept) and cached in memory as uint8.

Demos are video-only (no actions, no robot state): only the RGB and optional depth frames are kept, as
(L, 3 [+ 1], H, W) uint8 with the depth channel 0 appended after RGB. In the state track a demo is its
``observation.environment_state`` frames instead, (L, E) float32 (robot-independent: any arm's demos
describe the same objects).
"""

from __future__ import annotations

import hashlib
import logging
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.video_utils import decode_video_frames
from torch import Tensor

logger = logging.getLogger(__name__)


def subsample_indices(length: int, max_frames: int, stride: int | None = None) -> np.ndarray:
    """Uniformly spaced frame indices of an episode of ``length`` frames, at most ``max_frames``, keeping the
    first and the last frame.

    With ``stride``, every ``stride``-th frame from the first instead (at most ``max_frames``): kept frame i
    is step ``i * stride`` of every demo, so demos stay aligned by absolute time (for TANet's per-timestamp
    attention), and a shorter demo keeps fewer frames."""
    if stride is not None:
        return np.arange(0, length, stride)[:max_frames]
    if length <= max_frames:
        return np.arange(length)
    return np.unique(np.linspace(0, length - 1, max_frames).round().astype(np.int64))


def stack_demos(demos: Sequence[Tensor]) -> tuple[Tensor, Tensor]:
    """Pad demos (L_i, ...) to (N, L_max, ...) with zeros and return them with their lengths (N,) long."""
    lengths = torch.tensor([d.shape[0] for d in demos], dtype=torch.long)
    out = demos[0].new_zeros((len(demos), int(lengths.max()), *demos[0].shape[1:]))
    for i, demo in enumerate(demos):
        out[i, : demo.shape[0]] = demo
    return out, lengths


def assign_demos(
    draws: dict[str, list[int]], tasks: Sequence[str], episodes: Sequence[int | None], k: int
) -> tuple[list[int], Tensor, Tensor]:
    """Give each sample up to ``k`` of its task's drawn demos, never its own episode.

    Args:
        draws: episodes drawn for each task of the batch (shared by its samples).
        tasks: (B) task of each sample.
        episodes: (B) own episode of each sample, or None when the demo dataset is another one.
    Returns: the distinct demo episodes to encode (N), and demo_index (B, k) long into them with demo_mask
        (B, k) bool (False on unused slots). A sample whose task has no other episode gets its own, with a
        warning.
    """
    chosen = []
    for task, own in zip(tasks, episodes, strict=True):
        others = [ep for ep in draws[task] if ep != own][:k]
        if not others:
            logger.warning(f"Task {task!r} has no demonstration besides episode {own}; using it as its demo.")
            others = [own]
        chosen.append(others)
    unique = list(dict.fromkeys(ep for eps in chosen for ep in eps))
    position = {ep: i for i, ep in enumerate(unique)}
    demo_index = torch.zeros(len(tasks), k, dtype=torch.long)
    demo_mask = torch.zeros(len(tasks), k, dtype=torch.bool)
    for row, eps in enumerate(chosen):
        demo_index[row, : len(eps)] = torch.tensor([position[ep] for ep in eps])
        demo_mask[row, : len(eps)] = True
    return unique, demo_index, demo_mask


def eval_rng(task: str, seed: int) -> np.random.Generator:
    """RNG keyed on (task, seed), independent of call order and of Python's hash randomisation."""
    digest = hashlib.sha256(f"{seed}:{task}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


class DemoBank:
    """Demonstrations of a LeRobotDataset, grouped by task.

    Args:
        repo_id: dataset repo id (``local/...`` for local datasets).
        root: dataset folder, or None for ``$HF_LEROBOT_HOME/<repo_id>``.
        rgb_key: RGB image feature of the demos, or a vector feature (the state track's environment state).
        depth_key: depth image feature (8-bit grey, channel 0 used), or None.
        max_frames: each demo is subsampled to at most this many frames.
        video_backend: decoder for video features ("pyav" works without system FFmpeg).
        stride: keep every ``stride``-th frame instead of uniform subsampling (see :func:`subsample_indices`).
    Raises:
        ValueError: if the dataset lacks ``rgb_key`` or ``depth_key`` (naming what it has).
    """

    def __init__(
        self,
        repo_id: str,
        root: str | Path | None,
        rgb_key: str,
        depth_key: str | None,
        max_frames: int,
        video_backend: str = "pyav",
        stride: int | None = None,
    ):
        self.dataset = LeRobotDataset(repo_id, root=root, video_backend=video_backend)
        meta = self.dataset.meta
        self.keys = [rgb_key] + ([depth_key] if depth_key is not None else [])
        self.vector = rgb_key not in meta.camera_keys and rgb_key in meta.features
        available = list(meta.features) if self.vector else meta.camera_keys
        missing = [key for key in self.keys if key not in available]
        if missing:
            raise ValueError(
                f"Demo dataset {repo_id!r} at {meta.root} lacks the feature(s) {missing} the policy "
                f"needs; it has {available}. Set `rgb_key`/`depth_key` (depth_key=None for RGB-only "
                "data), collect the demos with `gym-scan-collect` (every dataset records the environment "
                "state), or point `demo_root` at a dataset with these features."
            )
        self.root = Path(meta.root)
        self.max_frames = max_frames
        self.stride = stride
        self.video_backend = video_backend
        episodes = meta.episodes.select_columns(
            ["episode_index", "tasks", "dataset_from_index", "dataset_to_index"]
        ).to_dict()
        self.episodes_by_task: dict[str, list[int]] = defaultdict(list)
        self._rows: dict[int, tuple[int, int]] = {}
        for ep, tasks, start, end in zip(*episodes.values(), strict=True):
            for task in tasks:
                self.episodes_by_task[task].append(ep)
            self._rows[ep] = (start, end)
        self._frames: dict[int, Tensor] = {}
        self._eval_choice: dict[tuple[str, int, int], list[int]] = {}

    @property
    def tasks(self) -> list[str]:
        return list(self.episodes_by_task)

    def episodes_of(self, task: str) -> list[int]:
        """Episode indices of ``task``; ValueError listing some available tasks if there is none."""
        if task not in self.episodes_by_task:
            some = ", ".join(repr(t) for t in self.tasks[:5])
            raise ValueError(
                f"Task {task!r} has no demonstrations in the demo dataset at {self.root} "
                f"({len(self.tasks)} tasks, e.g. {some}). Point `demo_root`/`demo_repo_id` at a dataset "
                "recorded in the same environments, or give demos with `set_demonstrations`."
            )
        return self.episodes_by_task[task]

    def frames(self, episode: int) -> Tensor:
        """(L, 3 [+ 1], H, W) uint8 frames (state track: (L, E) float32) of ``episode``, decoded on first use
        and then cached."""
        if episode not in self._frames:
            self._frames[episode] = self._decode(episode)
        return self._frames[episode]

    def preload(self) -> int:
        """Decode every episode now rather than on first use; returns their number. A training run draws
        each of them within its first few hundred steps and keeps them, so a benchmark of a run's steady
        pace warms the bank first."""
        for ep in self._rows:
            self.frames(ep)
        return len(self._rows)

    def sample(self, task: str, k: int, rng: np.random.Generator, exclude: Sequence[int] = ()) -> list[int]:
        """Draw up to ``k`` distinct episodes of ``task`` other than ``exclude``.

        Rule when fewer than ``k`` remain: all remaining ones are returned (the caller averages over fewer
        demos); if none remains, the excluded episodes are used instead, with a warning.
        """
        pool = [ep for ep in self.episodes_of(task) if ep not in set(exclude)]
        if not pool:
            logger.warning(
                f"Task {task!r} has no demonstration besides {list(exclude)}; using it as its demo."
            )
            pool = list(self.episodes_of(task))
        return [int(ep) for ep in rng.permutation(pool)[:k]]

    def eval_demos(self, task: str, k: int, seed: int) -> list[int]:
        """The ``k`` demos of ``task`` used in every evaluation trial (Algorithm 2, lines 2-7): drawn once
        with an RNG keyed on (task, seed), then kept."""
        key = (task, k, seed)
        if key not in self._eval_choice:
            self._eval_choice[key] = self.sample(task, k, eval_rng(task, seed))
        return self._eval_choice[key]

    def _decode(self, episode: int) -> Tensor:
        start, end = self._rows[episode]
        rel = subsample_indices(end - start, self.max_frames, self.stride)
        meta = self.dataset.meta
        if self.vector:
            rows = self.dataset.hf_dataset.select_columns(self.keys)[(start + rel).tolist()]
            return torch.stack(rows[self.keys[0]]).float()
        channels = []
        for key in self.keys:
            if key in meta.video_keys:
                from_ts = self.dataset.meta.episodes[episode][f"videos/{key}/from_timestamp"]
                timestamps = [from_ts + float(i) / meta.fps for i in rel]
                video_path = self.root / meta.get_video_file_path(episode, key)
                frames = decode_video_frames(video_path, timestamps, 1 / (2 * meta.fps), self.video_backend)
            else:
                rows = self.dataset.hf_dataset.select_columns([key])[(start + rel).tolist()]
                frames = torch.stack(rows[key])
            frames = (frames * 255).round().to(torch.uint8)  # (L, 3, H, W)
            channels.append(frames if key == self.keys[0] else frames[:, :1])
        return torch.cat(channels, dim=1)
