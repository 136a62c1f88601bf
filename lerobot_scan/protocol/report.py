"""Turn `lerobot-eval`'s `eval_info.json` into the paper's numbers.

The paper (Table 1) reports, for each method and setting, the success rate of 20 trials per novel environment,
averaged over environments, ± its standard deviation over environments. `gym_scan` rewards +1 for each newly
reached stage, so an episode's `sum_reward` is the number of stages it reached and per-stage success needs no
extra logging (docs/design.md).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (better than the normal one near 0 and 1)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize_eval_info(eval_info: dict[str, Any], num_stages: int) -> dict[str, Any]:
    """Per-environment and aggregate success of one `lerobot-eval` run over several environments.

    Args:
        eval_info: the parsed `eval_info.json` (its `per_task` list: one entry per environment).
        num_stages: stages of the task (2 for PP, 3 for PPP).

    Returns:
        A dict with `per_env` (success rate, stage rates and each trial's success and stage reached, per
        environment), `success_mean` / `success_std` over environments (the paper's "mean ± std"),
        `stage_success_mean` (fraction of episodes that reached at least stage k, k = 1..num_stages,
        averaged over environments), the pooled episode count and a Wilson interval of the pooled success
        rate.
    """
    per_task = eval_info.get("per_task")
    if not per_task:
        raise ValueError(
            "eval_info has no `per_task` entries: was it written by lerobot-eval over scan envs?"
        )
    per_env: dict[str, dict[str, Any]] = {}
    for entry in per_task:
        metrics = entry["metrics"]
        successes = np.asarray(metrics["successes"], dtype=float)
        stages = np.asarray(metrics["sum_rewards"], dtype=float)
        per_env[str(entry["task_id"])] = {
            "n_episodes": int(successes.size),
            "success_rate": float(successes.mean()),
            "stage_success": [float((stages >= k).mean()) for k in range(1, num_stages + 1)],
            # Trial by trial (trial i of every run with the same seed starts from the same scene), so two
            # checkpoints can be compared on the very same trials (tools/paired_trials.py).
            "successes": [bool(x) for x in successes],
            "stages": [int(x) for x in stages],
        }
    rates = np.array([env["success_rate"] for env in per_env.values()])
    stage_rates = np.array([env["stage_success"] for env in per_env.values()])
    pooled_n = sum(env["n_episodes"] for env in per_env.values())
    pooled_successes = round(sum(env["success_rate"] * env["n_episodes"] for env in per_env.values()))
    return {
        "n_envs": len(per_env),
        "n_episodes": pooled_n,
        "success_mean": float(rates.mean()),
        "success_std": float(rates.std()),
        "stage_success_mean": stage_rates.mean(axis=0).tolist(),
        "success_wilson95": list(wilson_interval(pooled_successes, pooled_n)),
        "per_env": per_env,
    }


def format_mean_std(summary: dict[str, Any]) -> str:
    """`"65.27% ± 13.74%"`, the paper's way of writing a result."""
    return f"{100 * summary['success_mean']:05.2f}% ± {100 * summary['success_std']:05.2f}%"


def write_json_atomic(path: Path, payload: dict[str, Any]) -> None:
    """Write JSON so that a reader never sees a half-written file (write a temp file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, path)
