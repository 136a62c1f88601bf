"""`scan-robustness`: the paper's Experiment 2 ("Robustness to Sub-optimal Demonstrations", Figures 8-9).

Policies trained on optimal demonstrations are given, in each of some novel environments, K demonstrations
of which n are sub-optimal (the expert adds detours and pauses and still completes the task), for n = 0..K.
For each n the command collects that demo set of every environment with `gym-scan-collect` (same seeds for
every n, so only the number of sub-optimal demos changes) and evaluates every policy on it with
`lerobot-eval` (`--workers` processes over the environments). Results: success per policy and n (mean and
std over environments, and per environment) in `<output-dir>/results.json` and the curves in `results.png`.
Finished pieces are reused on a rerun. ``policies`` in results.json holds each policy's provenance
(`lerobot_scan.protocol.provenance`: type, observation type, step, EMA, training data, demos' robot).

    scan-robustness --policy scan=ckpt/scan --policy tanet=ckpt/tanet --policy taskemb=ckpt/taskemb \\
        --env-indices 3,7,18,22 --episodes 20
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path
from typing import Any

from gym_scan.bowls import ENVIRONMENTS
from gym_scan.collect_plan import CollectError, parse_env_indices
from gym_scan.dataset import mean_length, read_episode_metadata
from lerobot_scan.protocol.cli import exit_without_teardown
from lerobot_scan.protocol.fewshot_eval import NUM_STAGES, FewShotRun, console_script, env_obs_type
from lerobot_scan.protocol.preflight import check_checkpoint
from lerobot_scan.protocol.provenance import result_provenance
from lerobot_scan.protocol.report import summarize_eval_info, write_json_atomic

TASK_FLAGS = {"ScanPickPlace-v0": "pp", "ScanPickPlacePush-v0": "ppp"}


def collect_demo_set(args: argparse.Namespace, n_suboptimal: int) -> tuple[Path, str]:
    """K demos of each environment, `n_suboptimal` of them sub-optimal. A finished set is reused, and one
    collected with other arguments (say other environments) refused, by `gym-scan-collect` itself."""
    task = TASK_FLAGS[args.task]
    repo_id = f"local/robustness_{task}_{args.split}_{args.robot}_sub{n_suboptimal}"
    root = args.output_dir / "demos" / f"sub{n_suboptimal}"
    # Environment states only when every policy reads states (no frames to render), else the cameras too.
    state_only = all(env_obs_type(path) == "state" for _, path in args.policy)
    cmd = [
        console_script("gym-scan-collect"),
        f"--task={task}",
        f"--split={args.split}",
        f"--robot={args.robot}",
        f"--env-indices={','.join(map(str, args.env_indices))}",
        f"--episodes-per-env={args.k}",
        f"--suboptimal-fraction={n_suboptimal / args.k}",
        f"--detours={args.detours}",
        f"--seed={args.seed}",
        f"--root={root}",
        f"--repo-id={repo_id}",
        f"--workers={args.workers}",
        f"--obs-type={'state' if state_only else 'all'}",
    ]
    print("[scan-robustness] " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    return root, repo_id


def plot(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for name, curve in results["success"].items():
        ns = sorted(curve, key=int)
        std = [100 * results["success_std"][name][n] for n in ns]
        ax.errorbar([int(n) for n in ns], [100 * curve[n] for n in ns], yerr=std, marker="o", capsize=3,
                    label=name)  # fmt: skip
    ax.set_xticks(range(results["k"] + 1))
    ax.set_xlabel(f"sub-optimal demonstrations among K={results['k']}")
    ax.set_ylabel("success (%, mean ± std over envs)")
    ax.set_ylim(-2, 102)
    envs = results["env_indices"]
    ax.set_title(f"{results['task']} · {results['split']} envs {','.join(map(str, envs))} · "
                 f"{results['robot']} demos · {results['episodes']} trials each", fontsize=8)  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def parse_policy(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--policy takes NAME=CHECKPOINT_FOLDER, got {text!r}")
    return name, Path(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="scan-robustness", description=__doc__.splitlines()[0])
    p.add_argument("--policy", type=parse_policy, action="append", required=True, help="NAME=CHECKPOINT")
    p.add_argument("--task", default="ScanPickPlace-v0", choices=sorted(NUM_STAGES))
    p.add_argument("--split", default="novel", choices=["base", "novel"])
    p.add_argument("--env-indices", default="0", help="environments of the split, e.g. 3,7,18,22 or 0-3")
    p.add_argument("--robot", default="ur5e", choices=["panda", "ur5e"], help="the demonstrating expert")
    p.add_argument("--k", type=int, default=5, help="demonstrations per set (paper: 5)")
    p.add_argument("--episodes", type=int, default=20, help="trials per (policy, n) (paper: 20)")
    p.add_argument(
        "--detours",
        type=int,
        default=1,
        help="waypoints of a sub-optimal demo's detour (its length bias; 1: PP demos ~8 %% longer)",
    )
    p.add_argument("--seed", type=int, default=2000)
    p.add_argument("--max-episode-steps", type=int, default=100)
    p.add_argument("--batch-size", type=int, default=10, help="trials of an env stepped together")
    p.add_argument("--workers", type=int, default=2, help="parallel collection and lerobot-eval processes")
    p.add_argument("--output-dir", type=Path, default=Path("outputs/robustness"))
    args = p.parse_args(argv)
    try:  # before any demo is collected or process started: one line naming the problem, exit 2
        args.env_indices = list(parse_env_indices(args.env_indices, len(ENVIRONMENTS[args.split])))
        if args.batch_size < 1 or args.workers < 1:
            raise ValueError(
                f"--batch-size and --workers must be >= 1, not {args.batch_size}, {args.workers}"
            )
        for _, path in args.policy:
            check_checkpoint(path)
    except (ValueError, CollectError) as e:
        print(f"scan-robustness: error: {e}", file=sys.stderr)
        return 2

    results: dict[str, Any] = {
        "task": args.task, "split": args.split, "env_indices": args.env_indices, "robot": args.robot,
        "k": args.k, "episodes": args.episodes, "seed": args.seed, "detours": args.detours, "demo_length": {},
        "success": {}, "success_std": {}, "stage_success": {}, "per_env": {}, "policies": {},
    }  # fmt: skip
    for n in range(args.k + 1):
        try:
            demo_root, repo_id = collect_demo_set(args, n)
        except subprocess.CalledProcessError as e:  # gym-scan-collect has named the problem above
            print(f"scan-robustness: error: gym-scan-collect exited with {e.returncode}", file=sys.stderr)
            return 2
        metas = read_episode_metadata(demo_root)
        results["demo_length"][str(n)] = {
            "optimal": mean_length(metas, suboptimal=False),
            "suboptimal": mean_length(metas, suboptimal=True),
        }
        for name, path in args.policy:
            if name not in results["policies"]:  # the checkpoint's, read once (the demos' robot is fixed)
                results["policies"][name] = result_provenance(path, demo_root, trained_weights=False)
            run = FewShotRun(
                policy_path=path,
                task=args.task,
                demo_root=demo_root,
                demo_repo_id=repo_id,
                split=args.split,
                env_indices=args.env_indices,
                episodes_per_env=args.episodes,
                batch_size=min(args.batch_size, args.episodes),
                seed=args.seed,
                max_episode_steps=args.max_episode_steps,
                workers=args.workers,
            )
            summary = summarize_eval_info(
                run.run(args.k, args.output_dir / name / f"sub{n}"), NUM_STAGES[args.task]
            )
            for key, value in (
                ("success", summary["success_mean"]),
                ("success_std", summary["success_std"]),
                ("stage_success", summary["stage_success_mean"]),
                ("per_env", {e: v["success_rate"] for e, v in summary["per_env"].items()}),
            ):
                results[key].setdefault(name, {})[str(n)] = value
            mean, std = 100 * summary["success_mean"], 100 * summary["success_std"]
            print(f"[scan-robustness] {name}, {n}/{args.k} sub-optimal: {mean:.1f}% ± {std:.1f} over "
                  f"{summary['n_envs']} envs", flush=True)  # fmt: skip
    write_json_atomic(args.output_dir / "results.json", results)
    plot(results, args.output_dir / "results.png")
    print(f"[scan-robustness] wrote {args.output_dir / 'results.json'} and results.png")
    return 0


cli = exit_without_teardown(main)  # the console script (see lerobot_scan.protocol.cli)


if __name__ == "__main__":
    cli()
