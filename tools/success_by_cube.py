"""Success of a `scan-fewshot-eval` run split by where the cube started: each trial's initial cube position
(replayed from its reset seed in state mode, nothing rendered) against its success, as a JSON of bins and a
scatter PNG. It tells a perception or coverage gap (failures clustered in one part of the cube's region)
from a demo-reading one (failures spread evenly).

    python tools/success_by_cube.py outputs/images/scan_pp/test_ur5e --shots 5 \
        --out results/perception/rung_c/success_by_cube
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gym_scan  # noqa: E402, F401  (registers the envs)
from gym_scan.bowls import get_environment  # noqa: E402
from gym_scan.scene import CUBE_REGION  # noqa: E402
from gym_scan.scenes import scene_seed  # noqa: E402


def trials(eval_dir: Path, shots: int) -> tuple[dict, list[tuple[int, int, bool]]]:
    """The run's results.json and (env index, trial, success) of every episode, from k<K>/eval_info.json.
    lerobot-eval seeds trial i of every environment with ``seed + i`` (keyed on the bowl pair by
    ``--scenes pair``, :func:`gym_scan.scenes.scene_seed`)."""
    results = json.loads((eval_dir / "results.json").read_text())
    info = json.loads((eval_dir / f"k{shots}" / "eval_info.json").read_text())
    rows = [
        (task["task_id"], i, bool(ok))
        for task in info["per_task"]
        for i, ok in enumerate(task["metrics"]["successes"])
    ]
    return results, rows


def cube_starts(
    task: str, split: str, seed: int, rows: list[tuple[int, int, bool]], scenes: str
) -> np.ndarray:
    """Initial cube (x, y) of each row's episode."""
    envs: dict[int, gym.Env] = {}
    xy = []
    for env_index, trial, _ in rows:
        if env_index not in envs:
            envs[env_index] = gym.make(task, obs_type="state", split=split, env_index=env_index)
        environment = get_environment(split, env_index)
        obs, _ = envs[env_index].reset(seed=scene_seed(environment, seed + trial, scenes))
        xy.append(obs["environment_state"][:2])
    for env in envs.values():
        env.close()
    return np.asarray(xy)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("eval_dir", type=Path, help="a scan-fewshot-eval --output-dir")
    p.add_argument("--shots", type=int, default=5)
    p.add_argument("--bins", type=int, default=4, help="bins along each axis of the cube's region")
    p.add_argument("--out", type=Path, required=True, help="path prefix of the .json and .png written")
    args = p.parse_args()
    results, rows = trials(args.eval_dir, args.shots)
    scenes = results.get("scenes", "shared")  # runs before the pair keying recorded none
    xy = cube_starts(results["task"], results["split"], results["seed"], rows, scenes)
    success = np.array([ok for *_, ok in rows], dtype=float)
    lo, hi = np.asarray(CUBE_REGION.low), np.asarray(CUBE_REGION.high)
    by_axis = {}
    for axis, name in enumerate("xy"):
        edges = np.linspace(lo[axis], hi[axis], args.bins + 1)
        which = np.clip(np.digitize(xy[:, axis], edges) - 1, 0, args.bins - 1)
        masks = [which == b for b in range(args.bins)]
        by_axis[name] = [
            {"from_m": round(float(edges[b]), 3), "to_m": round(float(edges[b + 1]), 3),
             "episodes": int(m.sum()), "success": round(float(success[m].mean()), 4) if m.any() else None}
            for b, m in enumerate(masks)
        ]  # fmt: skip
    summary = {"eval_dir": str(args.eval_dir), "shots": args.shots, "episodes": len(rows), "scenes": scenes,
               "distinct_starts": len(np.unique(xy.round(4), axis=0)), "by_axis": by_axis}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    # Trials may share a start (reverse environments; every environment with --scenes shared): one dot per
    # distinct start, coloured by its success rate, sized by its episodes.
    starts, inverse = np.unique(xy.round(4), axis=0, return_inverse=True)
    rate = np.bincount(inverse, success) / np.bincount(inverse)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    dots = ax.scatter(starts[:, 1], starts[:, 0], s=20 + 2 * np.bincount(inverse), c=rate, cmap="RdYlGn",
                      vmin=0, vmax=1, edgecolors="k")  # fmt: skip
    fig.colorbar(dots, label="success rate")
    ax.set_xlabel("cube start y (m)")
    ax.set_ylabel("cube start x (m)")
    ax.set_title(f"{results['task']}, {results['split']}, K = {args.shots}: "
                 f"{success.mean():.1%} of {len(rows)} episodes")  # fmt: skip
    fig.tight_layout()
    fig.savefig(args.out.with_suffix(".png"), dpi=120)
    print(json.dumps(by_axis))


if __name__ == "__main__":
    main()
