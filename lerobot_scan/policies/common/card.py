"""Model-card sections every demo-conditioned policy shares: how to run it on K demonstrations, what it was
trained on, and its meta-test result. Used by ``push_to_hub`` (LeRobot's card plus these sections, written
by ``lerobot-train --policy.push_to_hub=true``) and by ``scan-export`` (the hub-style folder's README)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lerobot.utils.constants import OBS_ENV_STATE

from gym_scan import ENV_IDS
from gym_scan.dataset import SUMMARY_FILE, read_collection_summary

DEFAULT_TASK = "ScanPickPlace-v0"


def collection_task(root: Path) -> str | None:
    """The env id a ``gym-scan-collect`` dataset was collected in (None for other datasets)."""
    if not (root / SUMMARY_FILE).is_file():
        return None
    task = read_collection_summary(root).get("args", {}).get("task")
    return next((env_id for env_id, name in ENV_IDS.items() if name == task), None)


def usage(config: dict[str, Any], task: str | None, env_flags: str | None = None) -> str:
    """The lerobot-eval command that conditions the policy on K demos of the target environments (BC, which
    reads none, gets no demo flags); ``env_flags`` picks the environments (None: the novel split)."""
    state = "--env.obs_type=state " if config.get("obs_type") == "state" else ""
    k = config.get("n_demos", 5)
    envs = env_flags or "--env.split=novel"
    demos = (
        ""
        if config.get("type") == "bc"
        else f" --policy.demo_root=<demos of the target environments> --policy.n_demos={k}"
    )
    return "\n".join([
        "```bash",
        f"lerobot-eval --policy.path=<this folder or repo id> --policy.device=cpu{demos} \\",
        f"  --env.type=scan --env.task={task or DEFAULT_TASK} {envs} {state}--eval.batch_size=1 "
        "--eval.use_async_envs=false",
        "```",
    ])  # fmt: skip


def training_data(config: dict[str, Any], dataset_repo_id: str | None, episodes: int | None) -> str:
    """The playout dataset, the demo dataset and the observation track the policy was trained with."""
    if config.get("obs_type") == "state":
        inputs = f"`{OBS_ENV_STATE}` + `observation.state` (state track)"
    else:
        inputs = "camera images + `observation.state` (image track)"
    demos = config.get("demo_repo_id") or config.get("demo_root")
    if demos:
        demo_line = f"`{demos}` (a separate demo dataset: different expert)"
    else:
        demo_line = "other episodes of the training dataset (same expert)"
    count = f", {episodes} episodes" if episodes else ""
    return "\n".join([
        f"- Playouts: `{dataset_repo_id or 'unknown'}`{count}",
        f"- Demonstrations (K = {config.get('n_demos', '?')} per training window): {demo_line}",
        f"- Inputs: {inputs}",
    ])  # fmt: skip


def meta_test(results: dict[str, Any] | None) -> str:
    """One line per K of a ``scan-fewshot-eval`` results.json, or how to measure it when there is none."""
    if not results:
        return (
            "Not measured when this card was written. Measure it with `scan-fewshot-eval --policy-path "
            "<this folder> --demo-root <novel-environment demos> --shots 5 1 --episodes-per-env 20`, "
            "and publish the result with `scan-export <folder> <out> --results <results.json>`."
        )
    swapped = " swapped with the reverse environment's" if results.get("swapped_demos") else ""
    lines = [
        f"`{results.get('task')}`, {results.get('split', 'novel')} environments, "
        f"demos of `{Path(str(results.get('demo_root'))).name}`{swapped}:"
    ]
    for shots, s in sorted(results.get("shots", {}).items(), key=lambda kv: int(kv[0])):
        trials = s["n_episodes"] // max(1, s["n_envs"])
        line = (
            f"- K = {shots}: success {100 * s['success_mean']:.2f} % ± {100 * s['success_std']:.2f} % "
            f"(mean ± std over {s['n_envs']} environments x {trials} trials)"
        )
        slots = s.get("success_by_slot") or {}
        if slots:
            line += "; by target slot: " + ", ".join(f"{k} {100 * v:.1f} %" for k, v in slots.items())
        lines.append(line)
    return "\n".join(lines)


def sections(
    config: dict[str, Any],
    task: str | None,
    dataset_repo_id: str | None,
    episodes: int | None,
    results: dict[str, Any] | None,
) -> str:
    """The few-shot sections as Markdown, appended to a model card."""
    return "\n\n".join([
        "## Few-shot use\n\n" + usage(config, task),
        "## Training data\n\n" + training_data(config, dataset_repo_id, episodes),
        "## Meta-test\n\n" + meta_test(results),
    ]) + "\n"  # fmt: skip
