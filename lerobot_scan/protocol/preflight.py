"""Pre-flight checks of the protocol commands: before any `lerobot-eval` starts, the checkpoint must be a
readable pretrained_model folder and the demo dataset must match it and hold >= K demonstrations of every
requested environment. A failed check raises ``ValueError`` with one line naming the problem and the fix,
which the commands print as ``<command>: error: ...`` and exit 2 (instead of two tracebacks from inside a
subprocess)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import pandas as pd

from gym_scan.bowls import get_environment
from gym_scan.tasks import get_task
from lerobot_scan import checksums
from lerobot_scan.protocol.swap import TASK_OF_GYM_ID

POLICY_TYPES = ("scan", "bc", "taskemb", "tanet", "metabc")  # ours, with the demo-conditioned interface
# LeRobot's own policies, demo-blind, trained on the same playouts: the peer a LeRobot user would pick
# (Diffusion Policy would need `diffusers`, which LeRobot leaves to its `[diffusion]` extra: not installed).
LEROBOT_TYPES = ("act",)
EVALUATED_TYPES = (*POLICY_TYPES, *LEROBOT_TYPES)  # what the meta-test commands take


def check_checkpoint(policy_path: Path, types: tuple[str, ...] = POLICY_TYPES) -> dict[str, Any]:
    """The checkpoint's config, after checking that it is a pretrained_model folder of one of ``types``
    (our policies unless a command takes LeRobot's own too) whose weights file is a readable safetensors
    file (its header is parsed, not the tensors) and, for an exported folder, whose tensor files match their
    SHA-256 sums."""
    from safetensors import safe_open

    policy_path = Path(policy_path)
    config_path, weights = policy_path / "config.json", policy_path / "model.safetensors"
    if not config_path.is_file() or not weights.is_file():
        raise ValueError(
            f"{policy_path} is not a pretrained_model folder (needs config.json and model.safetensors): "
            "give e.g. <train-dir>/checkpoints/<step>/pretrained_model or a shipped checkpoints/<name>."
        )
    try:
        config = json.loads(config_path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{config_path} is not valid JSON ({e}).") from None
    if config.get("type") not in types:
        raise ValueError(
            f"{config_path} is a {config.get('type')!r} policy; this command takes {', '.join(types)}."
        )
    try:
        with safe_open(str(weights), framework="numpy") as f:  # the header only; no torch import
            f.keys()
    except Exception as e:  # safetensors raises its own error types for a truncated or foreign file
        raise ValueError(f"{weights} is not a readable safetensors file ({e}): re-export it.") from None
    checksums.verify(policy_path)
    return config


def read_episodes(demo_root: Path, columns: list[str]) -> pd.DataFrame:
    """``columns`` of a LeRobotDataset's episode metadata, every episode."""
    files = sorted((Path(demo_root) / "meta" / "episodes").glob("*/*.parquet"))
    if not files:
        raise ValueError(f"{demo_root} is not a LeRobotDataset (no meta/episodes/).")
    return pd.concat(pd.read_parquet(f, columns=columns) for f in files)


def demo_counts(episodes: pd.DataFrame) -> Counter[str]:
    """Episodes per task string, from the ``tasks`` column of the episode metadata."""
    return Counter(task for episode_tasks in episodes["tasks"] for task in episode_tasks)


def file_sources(info: dict[str, Any], video_keys: list[str]) -> list[tuple[str, str, dict[str, str]]]:
    """(column prefix, path template, extra template fields) of the data files and of each video key's."""
    sources = [("data", info["data_path"], {})]
    return sources + [(f"videos/{key}", info["video_path"], {"video_key": key}) for key in video_keys]


def check_dataset_files(
    demo_root: Path, sources: list[tuple[str, str, dict[str, str]]], episodes: pd.DataFrame
) -> None:
    """Every data file the episodes point at exists with a readable parquet footer (a truncated copy has
    none), and every video file of ``sources`` exists and decodes at the last timestamp its episodes use."""
    import pyarrow.parquet as pq

    root = Path(demo_root)
    for prefix, template, extra in sources:
        keys = [f"{prefix}/chunk_index", f"{prefix}/file_index"]
        for (chunk, file), rows in episodes.groupby(keys):
            path = root / template.format(chunk_index=int(chunk), file_index=int(file), **extra)
            if not path.is_file():
                raise ValueError(f"The demo dataset {root} lacks {path.relative_to(root)}: recollect it.")
            if prefix == "data":
                try:
                    pq.read_metadata(path)
                except Exception as e:  # pyarrow's own error types for a truncated or foreign file
                    raise ValueError(f"{path} is not a readable parquet file ({e}): recollect it.") from None
            else:
                check_video(path, float(rows[f"{prefix}/to_timestamp"].max()))


def check_video(path: Path, end_s: float) -> None:
    """``path`` opens and yields a frame in its last second before ``end_s`` (the end of its last episode): a
    truncated MP4 loses its index or its last frames."""
    import av
    import av.logging

    level = av.logging.get_level()
    av.logging.set_level(av.logging.PANIC)  # FFmpeg's own lines about the damage: the error below says it
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            container.seek(int(max(0.0, end_s - 1.0) / stream.time_base), stream=stream)
            last = None
            for frame in container.decode(stream):
                last = frame.time
    except (av.FFmpegError, IndexError) as e:  # no index, no video stream, corrupt packets
        raise ValueError(f"{path} is not a readable video ({e}): recollect it.") from None
    finally:
        av.logging.set_level(level)
    if last is None or last < end_s - 1.0:
        raise ValueError(f"{path} ends before {end_s:.1f} s, where its last episode ends: recollect it.")


def demo_keys(config: dict[str, Any]) -> list[str]:
    """The features a policy with ``config`` (a config.json) reads from its demos: the environment state
    (state track), or the RGB image and the depth image if it uses one."""
    if config.get("obs_type") == "state":
        return [config.get("env_state_key", "observation.environment_state")]
    return [config.get("rgb_key", "observation.images.front")] + (
        [config["depth_key"]] if config.get("depth_key") else []
    )


def check_demos(
    config: dict[str, Any], demo_root: Path, gym_id: str, split: str, env_indices: list[int], shots: int
) -> None:
    """The demo dataset has what the policy reads (its cameras, or the environment state) and >= ``shots``
    demonstrations of every environment in ``env_indices``."""
    if config["type"] in ("bc", *LEROBOT_TYPES):  # they read no demonstrations
        return
    info_path = Path(demo_root) / "meta" / "info.json"
    if not info_path.is_file():
        raise ValueError(f"{demo_root} is not a LeRobotDataset (no meta/info.json).")
    info = json.loads(info_path.read_text())
    features = info["features"]
    keys = demo_keys(config)
    for key in keys:  # (any image size: the heads resize frames to the policy's)
        if key not in features:
            raise ValueError(
                f"The demo dataset {demo_root} has no {key!r}, which this {config.get('obs_type', 'images')} "
                f"policy reads from its demos (it has {sorted(features)})."
            )
    sources = file_sources(info, [k for k in keys if features[k].get("dtype") == "video"])
    columns = [f"{prefix}/{c}" for prefix, _, _ in sources for c in ("chunk_index", "file_index")]
    columns += [f"{prefix}/to_timestamp" for prefix, _, _ in sources if prefix != "data"]
    episodes = read_episodes(demo_root, ["tasks", *columns])  # one read for the files and the counts
    check_dataset_files(demo_root, sources, episodes)
    counts = demo_counts(episodes)
    task = get_task(TASK_OF_GYM_ID[gym_id])
    short = []
    for index in env_indices:
        env = get_environment(split, index)
        found = counts.get(task.describe(env), 0)
        if found < shots:
            short.append(f"{env.env_id} ({found})")
    if short:
        raise ValueError(
            f"The demo dataset {demo_root} holds fewer than K={shots} demonstrations of {len(short)} of the "
            f"{len(env_indices)} requested {split} environments: {', '.join(short[:6])}"
            f"{' ...' if len(short) > 6 else ''}; collect them with gym-scan-collect --task "
            f"{TASK_OF_GYM_ID[gym_id]} --split {split} --episodes-per-env {shots} --env-indices ..., or "
            "choose --env-indices it covers."
        )
