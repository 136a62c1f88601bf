"""LeRobot's delta-query fix (lerobot_scan.column_queries): the same samples as LeRobot 0.6.1's own queries,
on real LeRobotDataset files (images in parquet, an episode subset, videos), with only the queried columns
decoded."""

from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pytest
import torch
from datasets.features.image import Image
from lerobot.datasets import LeRobotDataset

from lerobot_scan import column_queries
from lerobot_scan.synthetic import make_synthetic_dataset

# Tests of how the backport is installed; a LeRobot with the fix itself needs none of it.
backport = pytest.mark.skipif(
    column_queries._NATIVE, reason="this LeRobot has the fix itself: the backport can go"
)

# A window policy's query: 4 frames of every camera and the state, 3 actions (fps 10).
FRAMES, ACTIONS = [0.0, 0.1, 0.2, 0.3], [0.0, 0.1, 0.2]


def delta_timestamps(camera_keys: list[str]) -> dict[str, list[float]]:
    return {**{key: FRAMES for key in camera_keys}, "observation.state": FRAMES, "action": ACTIONS}


@pytest.fixture(autouse=True)
def plugin_queries():
    yield
    column_queries.install()  # the plugin's state for the other tests of this process


def samples_both_ways(ds: LeRobotDataset, indices: list[int]) -> tuple[list[dict], list[dict]]:
    column_queries.install(False)
    theirs = [ds[i] for i in indices]
    column_queries.install()
    return theirs, [ds[i] for i in indices]


def assert_same(theirs: list[dict], ours: list[dict]) -> None:
    for a, b in zip(theirs, ours, strict=True):
        assert a.keys() == b.keys()
        for key, value in a.items():
            if torch.is_tensor(value):
                assert torch.equal(value, b[key]), key
            else:
                assert value == b[key], key


def test_image_samples_are_lerobots_and_decode_only_the_queried_frames(tmp_path, monkeypatch) -> None:
    make_synthetic_dataset(tmp_path / "ds", n_tasks=2, episodes_per_task=2, episode_length=6, image_size=16)
    cameras = ["observation.images.front", "observation.images.depth", "observation.images.crop"]
    kwargs = dict(root=tmp_path / "ds", delta_timestamps=delta_timestamps(cameras))
    full, subset = (
        LeRobotDataset("local/scan_synthetic", **kwargs),
        LeRobotDataset("local/scan_synthetic", episodes=[1, 3], **kwargs),
    )
    last = len(full) - 1  # the end of an episode: padded frames
    for ds, indices in ((full, [0, 5, last]), (subset, [0, len(subset) - 1])):
        assert_same(*samples_both_ways(ds, indices))

    decoded = []
    decode = Image.decode_example
    monkeypatch.setattr(
        Image, "decode_example", lambda self, *a, **k: decoded.append(1) or decode(self, *a, **k)
    )
    counts = {}
    for fixed in (False, True):
        column_queries.install(fixed)
        decoded.clear()
        full[2]
        counts[fixed] = len(decoded)
    # The sample's own row (3 cameras) and 4 frames of each camera; LeRobot's decodes all 3 cameras of the
    # queried rows once per delta key (4 keys of 4 frames, the actions' 3).
    assert counts == {True: 3 + 3 * 4, False: 3 + 3 * (4 * 4 + 3)}


def test_video_samples_are_lerobots(tmp_path) -> None:
    """Video keys take the timestamp query (decoded by PyAV from the MP4 files)."""
    features = {
        "observation.images.front": {"dtype": "video", "shape": (64, 64, 3), "names": ["h", "w", "c"]},
        "observation.state": {"dtype": "float32", "shape": (2,), "names": ["a", "b"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["a", "b"]},
    }
    ds = LeRobotDataset.create(
        "local/videos", fps=10, features=features, root=tmp_path / "v", use_videos=True
    )
    rng = np.random.default_rng(0)
    for _ in range(2):
        for _ in range(6):
            ds.add_frame({"observation.images.front": rng.integers(0, 256, (64, 64, 3), dtype=np.uint8),
                          "observation.state": rng.normal(size=2).astype(np.float32),
                          "action": rng.normal(size=2).astype(np.float32), "task": "t"})  # fmt: skip
        ds.save_episode()
    ds.finalize()
    ds = LeRobotDataset(
        "local/videos", root=tmp_path / "v", delta_timestamps=delta_timestamps(["observation.images.front"]),
        video_backend="pyav",
    )  # fmt: skip
    assert_same(*samples_both_ways(ds, [0, 4, 7, 11]))


@backport
def test_lerobots_plugin_discovery_installs_it() -> None:
    """What ``lerobot-train`` runs before it opens the dataset: its plugin discovery imports our shim."""
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "from lerobot.datasets.dataset_reader import DatasetReader\n"
        "assert not hasattr(DatasetReader, '_column_view')\n"
        "register_third_party_plugins()\n"
        "assert hasattr(DatasetReader, '_column_view')\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@backport
def test_a_spawned_loader_worker_gets_it_with_the_dataset(tmp_path) -> None:
    """``lerobot-train``'s DataLoader workers are spawned: fresh interpreters that never import the plugin.
    The pickled dataset carries the fix there (and the same samples)."""
    make_synthetic_dataset(tmp_path / "ds", n_tasks=1, episodes_per_task=2, episode_length=6, image_size=16)
    ds = LeRobotDataset("local/scan_synthetic", root=tmp_path / "ds", delta_timestamps=delta_timestamps([]))
    column_queries.install()
    (tmp_path / "ds.pkl").write_bytes(pickle.dumps(ds))
    child = (
        "import pickle, sys, torch\n"
        "from lerobot.datasets.dataset_reader import DatasetReader\n"
        "assert not hasattr(DatasetReader, '_column_view')\n"
        "ds = pickle.loads(open(sys.argv[1], 'rb').read())\n"
        "assert hasattr(DatasetReader, '_column_view'), 'unpickling did not install the fix'\n"
        "torch.save(ds[3], sys.argv[2])\n"
    )
    subprocess.run([sys.executable, "-c", child, str(tmp_path / "ds.pkl"), str(tmp_path / "item.pt")],
                   check=True, timeout=120)  # fmt: skip
    assert_same([ds[3]], [torch.load(tmp_path / "item.pt")])
