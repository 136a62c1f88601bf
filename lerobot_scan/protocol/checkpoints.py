"""`scan-checkpoint-eval`: closed-loop success of every checkpoint of a `lerobot-train` run, to choose a
checkpoint (and a recipe) by what the policy does rather than by its loss.

Each checkpoint ``<train-dir>/checkpoints/<step>`` is evaluated K-shot (`FewShotRun`, i.e. the real
`lerobot-eval`) on named validation sets, e.g. held-out trial seeds of base (training) environments, which
measures fitting, and a subset of novel environments, which measures generalisation. Results go to
``<train-dir>/val/<step>/<set>/`` (resumable like `scan-fewshot-eval`), the curve (success and stage success
vs training states) to ``<train-dir>/val/curve.json`` and ``curve.png``, and the best checkpoint by the first
set's success (ties: its stage success, then the earliest step) to ``best.json`` with the steps it chose
from and the set that chose (``chosen_by``), written only when every finished checkpoint has been evaluated.
The other sets are reported and never choose: a novel validation subset shares its environments with the
meta-test, so letting it break ties would select on the environments the meta-test calls unseen.
``--watch`` keeps evaluating new checkpoints while the training runs, until the one of ``--until-step`` is
done; ``--last N`` evaluates and chooses among the newest N finished checkpoints only (the recipes choose
among the last 4: the EMA's early checkpoints are not candidates, and each costs a validation).
``--trained-weights`` evaluates an EMA run's trained weights instead of their average, into
``<train-dir>/val_trained/``, so one run gives both curves (it chooses nothing: the recipes read
``val/best.json``).

    scan-checkpoint-eval --train-dir outputs/train_scan --set novel=data/pp_novel_ur5e:3,7,18,22 \\
        --set base=data/pp_base_ur5e:0,13 --episodes-per-env 2 --seed 2000 --watch --until-step 30000
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from gym_scan.bowls import ENVIRONMENTS
from gym_scan.collect_plan import parse_env_indices
from gym_scan.scenes import SCENE_MODES
from lerobot_scan.protocol.cli import exit_without_teardown
from lerobot_scan.protocol.fewshot_eval import NUM_STAGES, FewShotRun
from lerobot_scan.protocol.preflight import EVALUATED_TYPES, check_checkpoint, check_demos
from lerobot_scan.protocol.report import summarize_eval_info, write_json_atomic


def parse_set(text: str) -> tuple[str, Path, str]:
    """ "name=demo_root:env_indices" -> (name, demo_root, env_indices)."""
    name, sep, rest = text.partition("=")
    root, sep2, envs = rest.rpartition(":")
    if not (sep and sep2 and name and root and envs):
        raise argparse.ArgumentTypeError(f"--set must look like name=DEMO_ROOT:ENV_INDICES, got {text!r}")
    return name, Path(root), envs


def set_split(demo_root: Path) -> str:
    """The split of a validation set, read from its demo dataset's name."""
    return "novel" if "novel" in demo_root.name else "base"


def finished_checkpoints(train_dir: Path) -> list[tuple[int, Path]]:
    """(step, pretrained_model) of checkpoints that lerobot-train has finished writing (their training
    state, saved after the model, exists)."""
    found = []
    for path in sorted((train_dir / "checkpoints").glob("[0-9]*")):
        if (path / "training_state" / "training_step.json").exists():
            found.append((int(path.name), path / "pretrained_model"))
    return found


def chosen_checkpoint(train_dir: Path) -> tuple[int, Path]:
    """(step, checkpoint folder) that ``best.json`` chose; raises if it did not choose among every finished
    checkpoint (a selection interrupted, or older than the last checkpoints)."""
    train_dir = Path(train_dir)
    path = train_dir / "val" / "best.json"
    if not path.exists():
        raise FileNotFoundError(f"No {path}: run scan-checkpoint-eval on {train_dir} first.")
    best = json.loads(path.read_text())
    done = [step for step, _ in finished_checkpoints(train_dir)]
    last = best.get("last")  # chosen among the newest `last` finished checkpoints (--last)
    required = done[-last:] if last else done
    if not set(required) <= set(best.get("steps", [])):
        which = f"the last {last} finished checkpoints" if last else "every finished checkpoint"
        raise ValueError(
            f"{path} chose among steps {best.get('steps', '(not recorded)')}, not {which} {required}: "
            "rerun scan-checkpoint-eval."
        )
    return int(best["step"]), train_dir / best["checkpoint"]


def states_per_step(checkpoint: Path) -> int:
    """Playout states per training step: batch size x the policy's window."""
    cfg = json.loads((checkpoint / "train_config.json").read_text())
    return int(cfg["batch_size"]) * int(cfg["policy"].get("train_window", 1))


def evaluate(args: argparse.Namespace, step: int, checkpoint: Path) -> dict[str, Any]:
    """Every validation set on one checkpoint."""
    row: dict[str, Any] = {"step": step, "states": step * states_per_step(checkpoint), "sets": {}}
    for name, root, envs in args.set:
        split = set_split(root)
        run = FewShotRun(
            policy_path=checkpoint,
            task=args.task,
            demo_root=root,
            split=split,
            env_indices=list(parse_env_indices(envs, len(ENVIRONMENTS[split]))),
            episodes_per_env=args.episodes_per_env,
            batch_size=args.batch_size,
            workers=args.workers,
            seed=args.seed,
            max_episode_steps=args.max_episode_steps,
            trained_weights=args.trained_weights,
            scenes=args.scenes,
        )
        info = run.run(args.shots, val_dir(args) / f"{step:06d}" / name)
        summary = summarize_eval_info(info, NUM_STAGES[args.task])
        row["sets"][name] = {k: summary[k] for k in ("success_mean", "success_std", "stage_success_mean")}
        print(f"[scan-checkpoint-eval] step {step} {name}: success {100 * summary['success_mean']:.1f}%, "
              f"stages {[round(100 * s, 1) for s in summary['stage_success_mean']]}", flush=True)  # fmt: skip
    return row


def val_dir(args: argparse.Namespace) -> Path:
    return args.train_dir / ("val_trained" if args.trained_weights else "val")


def best_row(rows: list[dict[str, Any]], chooser: str) -> dict[str, Any]:
    """The row of the best success on the set ``chooser``, ties broken by its stage success, then by the
    earliest step (rows in step order; ``max`` keeps the first of equal keys)."""

    def key(row: dict[str, Any]) -> tuple[float, float]:
        chosen = row["sets"][chooser]
        return chosen["success_mean"], sum(chosen["stage_success_mean"])

    return max(sorted(rows, key=lambda row: row["step"]), key=key)


def candidate_steps(rows: dict[int, dict[str, Any]], candidates: list[tuple[int, Path]] | None) -> list[int]:
    """The steps a choice is made among: the candidates' (--last), else every evaluated one."""
    return [step for step, _ in candidates] if candidates else sorted(rows)


def plot_curve(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    states = [r["states"] / 1000 for r in rows]
    for i, name in enumerate(rows[0]["sets"]):
        colour = f"C{i}"
        ax.plot(states, [100 * r["sets"][name]["success_mean"] for r in rows], "o-", color=colour,
                label=f"{name}: success")  # fmt: skip
        ax.plot(states, [100 * r["sets"][name]["stage_success_mean"][0] for r in rows], "x--", color=colour,
                alpha=0.6, label=f"{name}: first stage")  # fmt: skip
    ax.set_xlabel("training states (thousands)")
    ax.set_ylabel("%")
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="scan-checkpoint-eval", description=__doc__.splitlines()[0])
    p.add_argument("--train-dir", required=True, type=Path, help="lerobot-train --output_dir")
    p.add_argument("--task", default="ScanPickPlace-v0", choices=sorted(NUM_STAGES))
    p.add_argument("--set", action="append", type=parse_set,
                   help="name=DEMO_ROOT:ENV_INDICES; the first set alone chooses the checkpoint")  # fmt: skip
    p.add_argument("--chosen", action="store_true",
                   help="print a finished selection's 'STEP CHECKPOINT' (no evaluation)")  # fmt: skip
    p.add_argument("--shots", type=int, default=5)
    p.add_argument("--episodes-per-env", type=int, default=2)
    p.add_argument("--seed", type=int, default=2000, help="trial seeds (keep them apart from the test's)")
    p.add_argument("--batch-size", type=int, default=1, help="trials of an env stepped together")
    p.add_argument("--workers", type=int, default=1, help="parallel lerobot-eval processes")
    p.add_argument("--max-episode-steps", type=int, default=100, help="trial length limit (paper: 100)")
    p.add_argument("--trained-weights", action="store_true",
                   help="an EMA run's trained weights, not their average (to val_trained/)")  # fmt: skip
    p.add_argument("--scenes", default="pair", choices=list(SCENE_MODES), help="as in scan-fewshot-eval")
    p.add_argument("--last", type=int, default=None,
                   help="evaluate and choose among the newest N finished checkpoints only")  # fmt: skip
    p.add_argument("--watch", action="store_true", help="keep evaluating new checkpoints")
    p.add_argument("--until-step", type=int, default=None, help="with --watch: stop after this step")
    p.add_argument("--poll-s", type=float, default=60.0)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.chosen:  # for the recipes' test steps
        try:
            step, checkpoint = chosen_checkpoint(args.train_dir)
        except (OSError, ValueError) as e:
            print(f"scan-checkpoint-eval: error: {e}", file=sys.stderr)
            return 2
        print(step, checkpoint)
        return 0
    if not args.set:
        parser.error("--set is required (unless --chosen)")
    if args.last is not None and (args.last < 1 or args.watch):
        parser.error("--last takes N >= 1 and does not go with --watch (every new checkpoint is the newest)")
    names = [name for name, _, _ in args.set]
    finished = finished_checkpoints(args.train_dir)
    try:  # the sets' demos against the newest checkpoint, before any lerobot-eval starts
        config = check_checkpoint(finished[-1][1], EVALUATED_TYPES) if finished else None
        for _, root, envs in args.set if config else []:
            split = set_split(root)
            indices = list(parse_env_indices(envs, len(ENVIRONMENTS[split])))
            check_demos(config, root, args.task, split, indices, args.shots)
    except ValueError as e:
        print(f"scan-checkpoint-eval: error: {e}", file=sys.stderr)
        return 2
    val = val_dir(args)
    curve_path = val / "curve.json"
    curve = json.loads(curve_path.read_text()) if curve_path.exists() else {"rows": [], "scenes": args.scenes}
    if curve.get("scenes", "shared") != args.scenes:
        print(f"scan-checkpoint-eval: error: {curve_path} was played with --scenes "
              f"{curve.get('scenes', 'shared')}, not {args.scenes}.", file=sys.stderr)  # fmt: skip
        return 2
    rows = {r["step"]: r for r in curve["rows"]}
    candidates = finished[-args.last :] if args.last else None
    while True:
        for step, checkpoint in candidates or finished_checkpoints(args.train_dir):
            if step in rows:
                continue
            rows[step] = evaluate(args, step, checkpoint)
            ordered = [rows[s] for s in sorted(rows)]
            best = best_row([rows[s] for s in candidate_steps(rows, candidates) if s in rows], names[0])
            payload = {"task": args.task, "shots": args.shots, "episodes_per_env": args.episodes_per_env,
                       "seed": args.seed, "scenes": args.scenes, "trained_weights": args.trained_weights,
                       "sets": {n: {"demo_root": str(r), "env_indices": e}
                                                   for n, r, e in args.set},
                       "rows": ordered, "best_step": best["step"]}  # fmt: skip
            write_json_atomic(curve_path, payload)
            plot_curve(
                ordered,
                val / "curve.png",
                f"{args.train_dir.name}: K={args.shots}, {args.episodes_per_env} trials/env",
            )
        done = args.until_step is not None and args.until_step in rows
        if not args.watch or done:
            break
        time.sleep(args.poll_s)
    if not rows:
        print(
            f"[scan-checkpoint-eval] no finished checkpoint under {args.train_dir / 'checkpoints'}",
            file=sys.stderr,
        )
        return 1
    steps = candidate_steps(rows, candidates)
    best = best_row([rows[s] for s in steps], names[0])
    # Written once every candidate is evaluated, naming them: an interrupted selection leaves none.
    choice = {"step": best["step"], "checkpoint": f"checkpoints/{best['step']:06d}", "steps": steps,
              "chosen_by": names[0]}  # fmt: skip
    write_json_atomic(val / "best.json", choice | ({"last": args.last} if candidates else {}))
    print(f"[scan-checkpoint-eval] best step {best['step']}; curve: {curve_path}")
    return 0


cli = exit_without_teardown(main)  # the console script (see lerobot_scan.protocol.cli)


if __name__ == "__main__":
    cli()
