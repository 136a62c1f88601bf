"""LeRobot feature spec and SCAN side-metadata of the demo datasets (docs/design.md, "Dataset contract").

Collection (`gym_scan.collect`), the policy's demo sampler and the figures all read these names from here, so
the dataset layout is defined once.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

FRONT_KEY = "observation.images.front"
CROP_KEY = "observation.images.crop"
DEPTH_KEY = "observation.images.depth"
STATE_KEY = "observation.state"
ENV_STATE_KEY = "observation.environment_state"
ACTION_KEY = "action"
# Not under `observation.`/`action`: `dataset_to_policy_features` skips it, so it never is a policy input.
STAGE_KEY = "stage"
IMAGE_KEYS = (FRONT_KEY, CROP_KEY, DEPTH_KEY)

EPISODES_FILE = "meta/scan_episodes.jsonl"
SUMMARY_FILE = "meta/scan_collection.json"

_IMAGE_NAMES = ["height", "width", "channels"]
_VECTOR_NAMES = ["x", "y", "z", "gripper"]


def make_features(
    image_size: int, video: bool, env_state_names: list[str], images: bool = True
) -> dict[str, dict[str, Any]]:
    """Feature dict for `LeRobotDataset.create`; image `names` end in "channels" so policies see CHW.

    Every dataset has ``observation.environment_state`` (named per dimension, ``gym_scan.state``); a
    state-only collection (``images=False``) has no image features."""
    image_dtype = "video" if video else "image"
    image = {"dtype": image_dtype, "shape": (image_size, image_size, 3), "names": _IMAGE_NAMES}
    cameras = {key: dict(image) for key in IMAGE_KEYS} if images else {}
    return {
        **cameras,
        STATE_KEY: {"dtype": "float32", "shape": (4,), "names": list(_VECTOR_NAMES)},
        ENV_STATE_KEY: {"dtype": "float32", "shape": (len(env_state_names),), "names": list(env_state_names)},
        ACTION_KEY: {"dtype": "float32", "shape": (4,), "names": list(_VECTOR_NAMES)},
        STAGE_KEY: {"dtype": "int64", "shape": (1,), "names": ["stage"]},
    }


@contextmanager
def embed_only_where_needed() -> Iterator[None]:
    """LeRobot 0.6's writer passes every saved episode through `datasets`' `embed_table_storage`, row by row,
    which only rewrites features holding file bytes (PNG frames). State-only and video datasets have none, so
    it is the identity there, yet costs ~0.1 s per episode: 60 % of `save_episode` on the state track.
    Within this block that pass is skipped where no feature needs it (same files: `tests/test_collect.py`)."""
    import datasets
    from datasets.features.features import require_storage_embed
    from lerobot.datasets import dataset_writer

    lerobot_embed = dataset_writer.embed_images

    def embed_images(dataset: datasets.Dataset) -> datasets.Dataset:
        if any(require_storage_embed(feature) for feature in dataset.features.values()):
            return lerobot_embed(dataset)
        return dataset

    dataset_writer.embed_images = embed_images
    try:
        yield
    finally:
        dataset_writer.embed_images = lerobot_embed


def write_episode_metadata(root: str | Path, records: list[dict[str, Any]]) -> Path:
    """Write one JSON object per episode (ordered by `episode_index`) beside LeRobot's own metadata."""
    path = Path(root) / EPISODES_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as f:
        for record in sorted(records, key=lambda r: r["episode_index"]):
            f.write(json.dumps(record, sort_keys=True) + "\n")
    return path


def read_episode_metadata(root: str | Path) -> list[dict[str, Any]]:
    """Per-episode SCAN metadata (robot, split, env_id, env_index, seed, suboptimal, length, task)."""
    with (Path(root) / EPISODES_FILE).open() as f:
        return [json.loads(line) for line in f if line.strip()]


def mean_length(metas: list[dict[str, Any]], suboptimal: bool) -> float | None:
    """Mean length of the sub-optimal (or the optimal) episodes of `metas`; None if there are none."""
    lengths = [m["length"] for m in metas if m["suboptimal"] == suboptimal]
    return float(sum(lengths) / len(lengths)) if lengths else None


def read_collection_summary(root: str | Path) -> dict[str, Any]:
    """The summary `gym-scan-collect` writes: arguments, success rates, lengths, sizes, wall time."""
    return json.loads((Path(root) / SUMMARY_FILE).read_text())
