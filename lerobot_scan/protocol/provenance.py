"""What a result was measured on, as top-level fields of every results.json: which policy (type, observation
type, checkpoint step, EMA or trained weights, training data and the robot of its training demos, fine-tuned
or not) conditioned on which robot's demos. `scan-table` and any reader tell cells apart by these fields, not
by parsing paths.

A `lerobot-train` checkpoint (``.../checkpoints/<step>/pretrained_model``) gives its step by its folder and
its training data by ``train_config.json``; a `scan-export` folder has neither, so `scan-export` writes them
to :data:`PROVENANCE_FILE` beside the weights.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

PROVENANCE_FILE = "provenance.json"
FIELDS = (
    "policy_type",
    "obs_type",
    "demo_robot",
    "train_demo_robot",
    "checkpoint_step",
    "ema",
    "train_dataset",
    "fine_tuned",
)
# Components of the paper's model a config can leave out (supplementary Table 5; the PE_1D ablation).
ABLATION_SWITCHES = ("inverse_model", "visual_self_attention", "positional_encoding")
_ROBOT = re.compile(r"(ur5e|panda)")
_STEP = re.compile(r"checkpoints/(\d+)/pretrained_model/?$")


def policy_obs_type(config: dict[str, Any]) -> str:
    """ "state" or "images" from a config.json: ours name it (``obs_type``); LeRobot's own policies read
    camera images if any of their inputs is one."""
    if "obs_type" in config:
        return config["obs_type"]
    visual = any(f.get("type") == "VISUAL" for f in (config.get("input_features") or {}).values())
    return "images" if visual else "state"


def checkpoint_provenance(policy_path: Path) -> dict[str, Any]:
    """Policy type, observation type, step, whether its weights evaluate as an EMA (``ema``), training
    dataset, robot of the demos it was trained on, the paper's components it was built without
    (``ablations``, empty for the full model), the policy its training started from (``init_from``,
    None for a fresh or resumed run), its training seed (``train_seed``, `lerobot-train`'s ``--seed``) and
    whether it was fine-tuned in the paper's sense (started from another
    policy and trained on the *novel* environments' data), of a pretrained_model folder (None where the
    folder does not say). A run continued from another on base data (e.g. with new augmentation) has
    ``init_from`` and is not fine-tuned."""
    policy_path = Path(policy_path)
    exported = policy_path / PROVENANCE_FILE
    if exported.is_file():
        return json.loads(exported.read_text())
    config = json.loads((policy_path / "config.json").read_text())
    step = _STEP.search(policy_path.resolve().as_posix())  # resolve: checkpoints/last links to the step
    train_dataset, fine_tuned, init_from, train_seed = None, None, None, None
    train_config_path = policy_path / "train_config.json"
    if train_config_path.is_file():
        train_config = json.loads(train_config_path.read_text())
        dataset = train_config.get("dataset") or {}
        train_dataset = dataset.get("repo_id")  # not root: a path of the training machine
        train_seed = train_config.get("seed")
        # A resumed run points pretrained_path at its own checkpoint; a continuation at another run's.
        start = (train_config.get("policy") or {}).get("pretrained_path")
        output_dir = train_config.get("output_dir")
        if start and not (output_dir and Path(start).as_posix().startswith(output_dir)):
            init_from = Path(start).as_posix()
        fine_tuned = init_from is not None and _split(dataset.get("root")) == "novel"
    return {
        "policy_type": config.get("type"),
        "obs_type": policy_obs_type(config),
        "train_demo_robot": demo_robot(Path(config["demo_root"])) if config.get("demo_root") else None,
        "checkpoint_step": int(step.group(1)) if step else None,
        "ema": float(config.get("ema_decay") or 0) > 0,
        "train_dataset": train_dataset,
        "fine_tuned": fine_tuned,
        "ablations": [name for name in ABLATION_SWITCHES if config.get(name) is False],
        "init_from": init_from,
        "train_seed": train_seed,
    }


def portable_init_from(init_from: str | None) -> str | None:
    """``init_from`` as a shipped folder may record it: a folder of this repo's ``checkpoints/`` as it is,
    any other (a training machine's) by its run's name only, e.g. ``outputs/x/train/checkpoints/000250/
    pretrained_model`` -> ``x``."""
    if init_from is None or init_from.startswith("checkpoints/"):
        return init_from
    skip = {"pretrained_model", "checkpoints", "last", "train", ""}
    parts = [p for p in reversed(Path(init_from).parts) if p not in skip and not p.isdigit()]
    return parts[0] if parts else None


def _split(dataset_root: str | None) -> str | None:
    """The split a `gym-scan-collect` dataset was collected on (None if the folder is not here)."""
    summary = Path(dataset_root or "") / "meta" / "scan_collection.json"
    return json.loads(summary.read_text())["args"].get("split") if summary.is_file() else None


def demo_robot(demo_root: Path) -> str | None:
    """The robot of a demo dataset: ``robot_type`` of its info.json (written by `gym-scan-collect`), else
    "ur5e" or "panda" in its folder's name (a training machine's folder that is not here), else None."""
    info = Path(demo_root) / "meta" / "info.json"
    if info.is_file():
        return json.loads(info.read_text()).get("robot_type")
    named = _ROBOT.search(Path(demo_root).name)
    return named.group(1) if named else None


def result_provenance(policy_path: Path, demo_root: Path, trained_weights: bool) -> dict[str, Any]:
    """The :data:`FIELDS` of a result of ``policy_path`` conditioned on demos from ``demo_root``; ``ema`` is
    True when the weights' average is what was evaluated (an exported EMA policy has it baked in)."""
    ckpt = checkpoint_provenance(policy_path)
    # --trained-weights drops a training checkpoint's average; an exported folder's is baked into its weights.
    exported = (Path(policy_path) / PROVENANCE_FILE).is_file()
    return {
        **{key: ckpt.get(key) for key in (*FIELDS, "init_from", "train_seed")},
        "ablations": ckpt.get("ablations") or [],  # exports from before the field: the full model
        "demo_robot": demo_robot(demo_root),
        "ema": ckpt["ema"] and (exported or not trained_weights),
    }
