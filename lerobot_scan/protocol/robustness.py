"""`scan-robustness`: the paper's Experiment 2 ("Robustness to Sub-optimal Demonstrations", Figures 8-9).

Policies trained on optimal demonstrations are given, in one novel environment, K demonstrations of which n
are sub-optimal (the expert adds detours and pauses and still completes the task), for n = 0..K. For each n
the command collects that demo set with `gym-scan-collect` (same seeds for every n, so only the number of
sub-optimal demos changes) and evaluates every policy on it with `lerobot-eval`. Results: success per policy
and n in `<output-dir>/results.json` and the curve in `results.png`. Finished pieces are reused on a rerun.

    scan-robustness --policy scan=ckpt/scan --policy tanet=ckpt/tanet --policy taskemb=ckpt/taskemb \\
        --env-index 0 --episodes 20
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path
from typing import Any

from gym_scan.bowls import get_environment
from lerobot_scan.protocol.fewshot_eval import NUM_STAGES, FewShotRun, console_script
from lerobot_scan.protocol.preflight import check_checkpoint
from lerobot_scan.protocol.report import summarize_eval_info, write_json_atomic

TASK_FLAGS = {"ScanPickPlace-v0": "pp", "ScanPickPlacePush-v0": "ppp"}


def collect_demo_set(args: argparse.Namespace, n_suboptimal: int) -> tuple[Path, str]:
    """K demos of the environment, `n_suboptimal` of them sub-optimal (reused if already collected)."""
    task = TASK_FLAGS[args.task]
    repo_id = f"local/robustness_{task}_{args.split}{args.env_index}_{args.robot}_sub{n_suboptimal}"
    root = args.output_dir / "demos" / f"sub{n_suboptimal}"
    if not (root / "meta" / "info.json").exists():
        cmd = [
            console_script("gym-scan-collect"),
            f"--task={task}",
            f"--split={args.split}",
            f"--robot={args.robot}",
            f"--env-indices={args.env_index}",
            f"--episodes-per-env={args.k}",
            f"--suboptimal-fraction={n_suboptimal / args.k}",
            f"--seed={args.seed}",
            f"--root={root}",
            f"--repo-id={repo_id}",
            "--workers=1",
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
        ax.plot([int(n) for n in ns], [100 * curve[n] for n in ns], marker="o", label=name)
    ax.set_xlabel(f"sub-optimal demonstrations among K={results['k']}")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(f"{results['task']} · {results['split']} env {results['env_index']} · "
                 f"{results['robot']} demos", fontsize=8)  # fmt: skip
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
    p.add_argument("--env-index", type=int, default=0)
    p.add_argument("--robot", default="ur5e", choices=["panda", "ur5e"], help="the demonstrating expert")
    p.add_argument("--k", type=int, default=5, help="demonstrations per set (paper: 5)")
    p.add_argument("--episodes", type=int, default=20, help="trials per (policy, n) (paper: 20)")
    p.add_argument("--seed", type=int, default=2000)
    p.add_argument("--max-episode-steps", type=int, default=100)
    p.add_argument("--output-dir", type=Path, default=Path("outputs/robustness"))
    args = p.parse_args(argv)
    try:  # before any demo is collected or process started: one line naming the problem, exit 2
        get_environment(args.split, args.env_index)
        for _, path in args.policy:
            check_checkpoint(path)
    except ValueError as e:
        print(f"scan-robustness: error: {e}", file=sys.stderr)
        return 2

    results: dict[str, Any] = {
        "task": args.task, "split": args.split, "env_index": args.env_index, "robot": args.robot,
        "k": args.k, "episodes": args.episodes, "seed": args.seed, "success": {}, "stage_success": {},
    }  # fmt: skip
    for n in range(args.k + 1):
        demo_root, repo_id = collect_demo_set(args, n)
        for name, path in args.policy:
            run = FewShotRun(
                policy_path=path,
                task=args.task,
                demo_root=demo_root,
                demo_repo_id=repo_id,
                split=args.split,
                env_indices=[args.env_index],
                episodes_per_env=args.episodes,
                seed=args.seed,
                max_episode_steps=args.max_episode_steps,
            )
            summary = summarize_eval_info(
                run.run(args.k, args.output_dir / name / f"sub{n}"), NUM_STAGES[args.task]
            )
            results["success"].setdefault(name, {})[str(n)] = summary["success_mean"]
            results["stage_success"].setdefault(name, {})[str(n)] = summary["stage_success_mean"]
            print(f"[scan-robustness] {name}, {n}/{args.k} sub-optimal: {100 * summary['success_mean']:.1f}%")
    write_json_atomic(args.output_dir / "results.json", results)
    plot(results, args.output_dir / "results.png")
    print(f"[scan-robustness] wrote {args.output_dir / 'results.json'} and results.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
