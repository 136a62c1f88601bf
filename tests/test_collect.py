"""End-to-end tests of `gym-scan-collect`: real rollouts and dataset, offline reload, resume after kill -9.

Kept small (2 envs x 2 demos at 32 px) so the file runs in a few minutes on 2 cores.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from gym_scan import collect, collect_plan, staging  # noqa: E402
from gym_scan.dataset import (  # noqa: E402
    CROP_KEY,
    DEPTH_KEY,
    FRONT_KEY,
    STAGE_KEY,
    STATE_KEY,
    read_collection_summary,
    read_episode_metadata,
)

pytestmark = pytest.mark.slow

SIZE = 32
ARGS = ["--task", "pp", "--split", "base", "--env-indices", "0,1", "--episodes-per-env", "2",
        "--image-size", str(SIZE), "--seed", "3"]  # fmt: skip


def _collect(root: Path, robot: str, *extra: str) -> int:
    return collect.main([*ARGS, "--robot", robot, "--root", str(root), "--workers", "1", *extra])


@pytest.fixture(scope="module")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("collect")
    roots = {robot: base / robot for robot in ("panda", "ur5e")}
    for robot, root in roots.items():
        assert _collect(root, robot) == 0
    return roots


def _load(root: Path, video_backend: str = "pyav"):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset("local/test", root=root, video_backend=video_backend)


def test_features_shapes_and_dtypes(datasets: dict[str, Path]) -> None:
    ds = _load(datasets["panda"])
    assert ds.meta.total_episodes == 4 and ds.fps == 10
    features = ds.meta.features
    for key in (FRONT_KEY, CROP_KEY, DEPTH_KEY):
        assert features[key]["dtype"] == "image" and tuple(features[key]["shape"]) == (SIZE, SIZE, 3)
    assert features[STATE_KEY]["dtype"] == "float32" and features["action"]["dtype"] == "float32"
    assert features[STAGE_KEY]["dtype"] == "int64"
    item = ds[0]
    assert item[FRONT_KEY].shape == (3, SIZE, SIZE) and item[STATE_KEY].shape == (4,)
    depth = item[DEPTH_KEY]
    assert np.allclose(depth[0], depth[1]) and np.allclose(depth[0], depth[2])  # grey, 3 equal channels
    assert item[STAGE_KEY].dtype.is_floating_point is False

    from lerobot.utils.feature_utils import dataset_to_policy_features

    assert STAGE_KEY not in dataset_to_policy_features(features)  # never a policy input


def test_tasks_metadata_and_stages(datasets: dict[str, Path]) -> None:
    root = datasets["panda"]
    ds = _load(root)
    records = read_episode_metadata(root)
    assert [r["episode_index"] for r in records] == [0, 1, 2, 3]
    assert [(r["env_index"], r["episode"]) for r in records] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    descriptions = {}
    for env_index in (0, 1):
        env = staging.make_env("pp", "base", "panda", env_index, SIZE)
        descriptions[env_index] = env.unwrapped.task_description
        env.close()
    episodes = ds.meta.episodes
    stages = np.asarray(ds.hf_dataset[STAGE_KEY]).reshape(-1)
    episode_index = np.asarray(ds.hf_dataset["episode_index"])
    for record in records:
        assert record["robot"] == "panda" and record["split"] == "base" and not record["suboptimal"]
        assert record["task"] == descriptions[record["env_index"]]
        assert episodes[record["episode_index"]]["tasks"] == [record["task"]]
        assert episodes[record["episode_index"]]["length"] == record["length"]
        stage = stages[episode_index == record["episode_index"]]
        assert stage[0] == 0 and np.all(np.diff(stage) >= 0)
        assert stage[-1] >= record["num_stages"] - 1  # the last stage is in progress (or done, settling)
    summary = read_collection_summary(root)
    assert summary["episodes"] == 4 and 0 < summary["expert_success_rate"] <= 1
    assert set(summary["per_env"]) == {"0", "1"} and summary["bytes_per_episode"] > 0


def test_panda_and_ur5e_share_task_strings(datasets: dict[str, Path]) -> None:
    panda, ur5e = (read_episode_metadata(datasets[r]) for r in ("panda", "ur5e"))
    assert [r["task"] for r in panda] == [r["task"] for r in ur5e]
    assert list(_load(datasets["panda"]).meta.tasks.index) == list(_load(datasets["ur5e"]).meta.tasks.index)


def test_different_args_on_existing_root_fail(
    datasets: dict[str, Path], capsys: pytest.CaptureFixture
) -> None:
    assert collect.main([*ARGS, "--robot", "panda", "--root", str(datasets["panda"]), "--seed", "4"]) == 2
    err = capsys.readouterr().err
    assert "seed" in err and "existing=3" in err
    assert _collect(datasets["panda"], "panda") == 0  # same arguments: already complete, nothing to do
    # The sub-optimal detour length is part of what a dataset holds; a bad value is named.
    assert collect.main([*ARGS, "--robot", "panda", "--root", str(datasets["panda"]), "--detours", "2"]) == 2
    assert "detours: existing=1 requested=2" in capsys.readouterr().err
    assert collect.main([*ARGS, "--root", str(datasets["panda"]), "--detours", "0"]) == 2
    assert "--detours must be >= 1" in capsys.readouterr().err


def test_random_cube_colours_change_the_look_not_the_playouts(
    datasets: dict[str, Path], tmp_path: Path
) -> None:
    """--cube-colours random paints each playout's cube a colour drawn from its seed; scenes, the expert's
    actions and the task strings are those of the same collection in the split's colour."""
    root = tmp_path / "colours"
    assert _collect(root, "panda", "--env-indices", "0", "--cube-colours", "random") == 0
    ours, plain = read_episode_metadata(root), read_episode_metadata(datasets["panda"])[:2]
    colours = [tuple(r["cube_rgba"]) for r in ours]
    assert colours == [staging.random_cube_rgba(r["seed"]) for r in ours] and colours[0] != colours[1]
    assert [r["task"] for r in ours] == [r["task"] for r in plain]
    assert all(r["cube_rgba"] is None for r in plain)
    painted, reference = _load(root), _load(datasets["panda"])
    assert np.array_equal(painted.hf_dataset["action"][:10], reference.hf_dataset["action"][:10])
    assert (painted[0][FRONT_KEY] - reference[0][FRONT_KEY]).abs().max() > 0.2  # the cube's pixels
    split_colour = [*ARGS, "--robot", "panda", "--root", str(root), "--env-indices", "0"]
    assert collect.main(split_colour) == 2  # a folder collected with other colours is refused


def _wait_for_staged(staging: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if list(staging.glob("*.npz")):
            return
        assert proc.poll() is None, "collection ended before it was killed"
        time.sleep(0.2)
    raise AssertionError("no episode staged in time")


def test_resume_after_kill_matches_uninterrupted_run(datasets: dict[str, Path], tmp_path: Path) -> None:
    root = tmp_path / "resumed"
    staging = root.with_name(root.name + collect_plan.STAGING_SUFFIX)
    cmd = [sys.executable, "-m", "gym_scan.collect", *ARGS, "--robot", "panda", "--root", str(root),
           "--workers", "2"]  # fmt: skip
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for_staged(staging, proc)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the whole job, pool workers included, like `kill -9`
        proc.wait()
    assert not root.exists() and staging.exists()
    staged = {p.name for p in staging.glob("*.npz")}
    assert 1 <= len(staged) < 4

    # A staging folder made with other arguments is refused too.
    assert collect.main([*ARGS, "--robot", "panda", "--root", str(root), "--episodes-per-env", "3"]) == 2

    assert _collect(root, "panda") == 0
    assert not staging.exists()
    reference = datasets["panda"]
    data = "data/chunk-000/file-000.parquet"
    assert pq.read_table(root / data).equals(pq.read_table(reference / data))
    assert read_episode_metadata(root) == read_episode_metadata(reference)
    assert json.loads((root / "meta/info.json").read_text()) == json.loads(
        (reference / "meta/info.json").read_text()
    )


def test_parse_env_indices() -> None:
    assert collect_plan.parse_env_indices("0-3,7", 10) == (0, 1, 2, 3, 7)
    assert collect_plan.parse_env_indices("all", 3) == (0, 1, 2)
    with pytest.raises(collect_plan.CollectError, match="outside"):
        collect_plan.parse_env_indices("5", 3)


def test_suboptimal_episodes_are_deterministic() -> None:
    picks = collect_plan.suboptimal_episodes(0, 4, 40, 0.25)
    assert len(picks) == 10 and picks == collect_plan.suboptimal_episodes(0, 4, 40, 0.25)


def test_video_storage_decodes_with_both_backends_and_matches_images(
    datasets: dict[str, Path], tmp_path: Path
) -> None:
    """AV1 videos decode with PyAV and with torchcodec (LeRobot's default, once .ci/run installs FFmpeg)."""
    root = tmp_path / "video"
    one = ["--env-indices", "0", "--episodes-per-env", "1", "--video"]
    assert _collect(root, "panda", *one) == 0
    images = _load(datasets["panda"])
    pyav, torchcodec = _load(root, "pyav"), _load(root, "torchcodec")
    assert sorted(pyav.meta.video_keys) == sorted([FRONT_KEY, CROP_KEY, DEPTH_KEY])
    last = pyav.meta.episodes[0]["length"] - 1
    for t in (0, last):
        reference = images[t]  # the same seed, so the same episode as images' first
        for decoded in (pyav[t], torchcodec[t]):
            assert decoded[FRONT_KEY].shape == (3, SIZE, SIZE)
            assert np.array_equal(decoded["action"], reference["action"])
            for key in (FRONT_KEY, CROP_KEY, DEPTH_KEY):
                assert (decoded[key] - reference[key]).abs().mean() < 0.05  # lossy AV1, same frame


def test_lerobot_defaults_to_torchcodec_without_a_traceback() -> None:
    """torchcodec needs system FFmpeg 4-8 libraries; without them every LeRobot import logs a traceback."""
    code = "from lerobot.utils.import_utils import get_safe_default_video_backend as g; print(g())"
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert run.stdout.split()[-1] == "torchcodec", (
        "torchcodec cannot load its FFmpeg libraries: `bash .ci/run` installs them (libavutil57, ...):\n"
        + run.stderr[-2000:]
    )
    assert "Traceback" not in run.stderr and "torchcodec" not in run.stderr


def test_swapped_demos_carry_the_reverse_environments_tasks(
    datasets: dict[str, Path], tmp_path: Path
) -> None:
    """The swap control's dataset: env (a, b)'s episodes are labelled with (b, a)'s task, frames unchanged."""
    from gym_scan.bowls import get_environment, reverse_environment
    from gym_scan.tasks import get_task
    from lerobot_scan.policies.common.demos import DemoBank
    from lerobot_scan.protocol.swap import write_swapped_demos

    swapped = write_swapped_demos(datasets["ur5e"], tmp_path / "swapped", "ScanPickPlace-v0", "base")
    keys = ("local/test", "observation.images.front", None, 4)
    original, bank = DemoBank(keys[0], datasets["ur5e"], *keys[1:]), DemoBank(keys[0], swapped, *keys[1:])
    describe = get_task("pp").describe
    for index in (0, 1):
        env = get_environment("base", index)
        reverse = reverse_environment(env)
        assert reverse.target == env.distractor and reverse.target_slot != env.target_slot
        episodes = original.episodes_of(describe(env))
        assert bank.episodes_of(describe(reverse)) == episodes
        assert torch.equal(bank.frames(episodes[0]), original.frames(episodes[0]))
    assert describe(get_environment("base", 0)) not in bank.tasks
    assert not (tmp_path / "swapped.partial").exists()


@pytest.mark.parametrize("images", [False, True])
def test_skipping_the_identity_embedding_writes_the_same_files(tmp_path: Path, images: bool) -> None:
    """`embed_only_where_needed` skips LeRobot's per-episode embedding pass only where it changes nothing:
    a state-only dataset is the same table with the same features (only `datasets`' fingerprint of the pass
    is absent from the schema's metadata); PNG frames are still embedded."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from gym_scan.dataset import ENV_STATE_KEY, embed_only_where_needed, make_features

    rng = np.random.default_rng(0)
    episodes = [rng.normal(size=(n, 4)).astype(np.float32) for n in (5, 7)]

    def write(root: Path) -> pq.Table:
        features = make_features(SIZE, False, ["cube_x", "cube_y"], images)
        ds = LeRobotDataset.create("local/t", fps=10, features=features, root=root, image_writer_threads=0)
        for vectors in episodes:
            for v in vectors:
                frame = {STATE_KEY: v, ENV_STATE_KEY: v[:2], "action": v, STAGE_KEY: np.zeros(1, np.int64)}
                if images:
                    frame |= {k: np.full((SIZE, SIZE, 3), int(255 * abs(v[0])) % 255, np.uint8)
                              for k in (FRONT_KEY, CROP_KEY, DEPTH_KEY)}  # fmt: skip
                ds.add_frame(frame | {"task": "t"})
            ds.save_episode()
        ds.finalize()
        return pq.read_table(root / "data/chunk-000/file-000.parquet")

    reference = write(tmp_path / "lerobot")
    with embed_only_where_needed():
        table = write(tmp_path / "skipped")
    assert table.equals(reference)
    info = [json.loads(t.schema.metadata[b"huggingface"])["info"] for t in (table, reference)]
    assert info[0] == info[1]
    if images:
        first = table.column(FRONT_KEY)[0].as_py()
        assert first["bytes"].startswith(b"\x89PNG")
