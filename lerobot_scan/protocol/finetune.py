"""`scan-finetune-eval`: the meta-test with fine-tuning, the paper's "Fine-tune" rows of Table 1.

In the same-expert setting the K demos of a novel environment carry the agent's own actions, so a policy may
train on them before it is tested there (paper, Table 1 and supplementary: learning rate 2e-5). For every
environment and K this command

1. picks the K demos the meta-test conditions on (the policy's own draw: `DemoBank.eval_demos`, keyed on the
   environment's task and `--seed`), and writes them as a dataset of their own with LeRobot's
   `delete_episodes`, carrying the start policy's normalisation statistics (`lerobot-train` re-fits the
   normaliser to a new dataset's statistics, which for 5 demos of one scene would move every input);
2. fine-tunes a copy of the policy on them with the real `lerobot-train` (`--policy.path`, `--policy.lr`):
   the playout windows are the K demos, each conditioned on the others;
3. meta-tests the fine-tuned copy on that environment with `lerobot-eval`, conditioned on the same K demos.

A policy trained with an EMA of its weights starts from the average (what it evaluates), baked in by
`scan-export`, and the fine-tuned weights are evaluated as they are (`--policy.ema_decay=0`: an average over
100 steps would stay at the start). The results.json has the schema of `scan-fewshot-eval`'s, with
``fine_tuned`` true and the fine-tuning's settings, so `scan-table` files it in the fine-tuned rows. Finished
environments are reused on a rerun; a fine-tuned checkpoint is deleted once its environment is evaluated
(``--keep-checkpoints`` keeps them).

    scan-finetune-eval --policy-path $SAME_EXPERT_CHECKPOINT \\
        --task ScanPickPlace-v0 --demo-root data/state/pp_novel_panda --shots 5 1 --env-indices all \\
        --episodes-per-env 20 --workers 2 --output-dir outputs/state_track/pp_same/test_scan_panda_finetuned
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from gym_scan.bowls import ENVIRONMENTS, get_environment
from gym_scan.collect_plan import parse_env_indices
from gym_scan.tasks import get_task
from lerobot_scan.protocol.cli import exit_without_teardown
from lerobot_scan.protocol.fewshot_eval import (
    NUM_STAGES,
    FewShotRun,
    console_script,
    merge_eval_infos,
    plot_results,
    results_head,
    summarize_shots,
)
from lerobot_scan.protocol.preflight import check_checkpoint, check_demos, demo_keys
from lerobot_scan.protocol.provenance import result_provenance
from lerobot_scan.protocol.report import format_mean_std, write_json_atomic
from lerobot_scan.protocol.swap import TASK_OF_GYM_ID

NORMALIZER_STATE = "policy_preprocessor_step_*_normalizer_processor.safetensors"


def eval_demo_episodes(
    config: dict[str, Any], demo_root: Path, task: str, shots: int, seed: int
) -> list[int]:
    """The episodes of ``demo_root`` a policy with ``config`` conditions on for ``task`` at evaluation."""
    return _demo_bank(demo_keys(config)[0], Path(demo_root)).eval_demos(task, shots, seed)


@functools.cache
def _demo_bank(key: str, demo_root: Path) -> Any:
    """The policy's own demo reader, opened once per dataset; it decodes nothing until asked."""
    from lerobot_scan.policies.common.demos import DemoBank

    return DemoBank("local/demos", demo_root, key, None, max_frames=2)


def policy_stats(policy_path: Path) -> dict[str, dict[str, Any]]:
    """The normalisation statistics of a policy folder's preprocessor, as a dataset's stats.json has them."""
    from safetensors.torch import load_file

    files = sorted(Path(policy_path).glob(NORMALIZER_STATE))
    if not files:
        raise ValueError(f"{policy_path} has no normaliser statistics ({NORMALIZER_STATE}).")
    stats: dict[str, dict[str, Any]] = {}
    for name, value in load_file(files[0]).items():
        feature, _, stat = name.rpartition(".")
        stats.setdefault(feature, {})[stat] = value.numpy()
    return stats


def write_demo_subset(source: Any, episodes: list[int], stats: dict[str, Any], out: Path) -> Path:
    """``episodes`` of the LeRobotDataset ``source`` as a dataset at ``out`` (LeRobot's ``delete_episodes``),
    with ``stats`` as its statistics. Written beside ``out`` and renamed, so ``out`` is always complete."""
    if (out / "meta" / "info.json").is_file():
        return out
    from lerobot.datasets.dataset_tools import delete_episodes
    from lerobot.datasets.io_utils import write_stats

    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    root = Path(source.root)
    drop = [ep for ep in range(source.meta.total_episodes) if ep not in set(episodes)]
    if drop:
        delete_episodes(source, drop, output_dir=partial, repo_id=f"local/{out.parent.name}_{out.name}")
    else:  # the dataset holds exactly these episodes
        shutil.copytree(root, partial)
    write_stats(stats, partial)
    record = root / "meta" / "scan_collection.json"  # gym-scan-collect's: split, robot, seeds
    if record.is_file():
        shutil.copy2(record, partial / "meta" / record.name)
    partial.rename(out)
    return out


def start_policy(policy_path: Path, out: Path) -> Path:
    """The weights fine-tuning starts from: the folder itself, or, for a checkpoint trained with an EMA, an
    export of it with the average baked in."""
    config = json.loads((policy_path / "config.json").read_text())
    if float(config.get("ema_decay") or 0) == 0:
        return policy_path
    if not (out / "model.safetensors").is_file():
        from lerobot_scan.protocol.export import export

        export(policy_path, out, {"title": f"start of fine-tuning: {policy_path}"})
    return out


def finetune_command(args: argparse.Namespace, start: Path, demos: Path, shots: int, out: Path) -> list[str]:
    """`lerobot-train` of ``start`` on the K-demo dataset ``demos``."""
    return [
        console_script("lerobot-train"),
        f"--policy.path={start}",
        f"--policy.lr={args.lr}",
        f"--policy.vision_lr={args.lr}",  # the image recipe trains the visual heads at their own rate
        "--policy.ema_decay=0",
        f"--policy.n_demos={shots}",
        f"--policy.demo_root={demos}",
        "--policy.demo_repo_id=local/finetune_demos",
        f"--policy.device={args.device}",
        "--policy.push_to_hub=false",
        "--dataset.repo_id=local/finetune_demos",
        f"--dataset.root={demos}",
        f"--steps={args.steps}",
        f"--batch_size={args.train_batch_size}",
        f"--save_freq={args.steps}",
        f"--log_freq={max(1, args.steps // 4)}",
        "--num_workers=0",
        f"--seed={args.train_seed}",
        f"--output_dir={out}",
    ]


def env_folder(args: argparse.Namespace, shots: int, index: int) -> Path:
    return args.output_dir / f"k{shots}" / f"env{index:03d}"


def prepare(
    args: argparse.Namespace, config: dict[str, Any], source: Any, stats: dict[str, Any], shots: int,
    index: int,
) -> tuple[list[int], Path]:  # fmt: skip
    """The K demos of one environment the meta-test conditions on, and the dataset of them."""
    task = get_task(TASK_OF_GYM_ID[args.task]).describe(get_environment(args.split, index))
    episodes = eval_demo_episodes(config, args.demo_root, task, shots, args.seed)
    return episodes, write_demo_subset(source, episodes, stats, env_folder(args, shots, index) / "demos")


def finetune_and_eval(
    args: argparse.Namespace, template: FewShotRun, start: Path, shots: int, index: int, episodes: list[int],
    demos: Path,
) -> dict[str, Any]:  # fmt: skip
    """One environment: the fine-tuning on its K demos, then its meta-test (reused when finished);
    ``template`` is the meta-test of every environment, run here on the tuned copy and its K demos."""
    folder = env_folder(args, shots, index)
    eval_dir = folder / "eval"
    if (eval_dir / "eval_info.json").is_file():
        return json.loads((eval_dir / "eval_info.json").read_text())
    train = folder / "train"
    tuned = train / "checkpoints" / f"{args.steps:06d}" / "pretrained_model"
    began = time.perf_counter()
    if not (tuned / "model.safetensors").is_file():
        shutil.rmtree(train, ignore_errors=True)  # an interrupted fine-tuning is short: redo it
        log = folder / "train.log"
        with log.open("w") as f:
            code = subprocess.run(
                finetune_command(args, start, demos, shots, train), stdout=f, stderr=subprocess.STDOUT
            ).returncode
        if code != 0:
            raise RuntimeError(f"lerobot-train of env {index} (K={shots}) exited with {code}: see {log}")
    run = dataclasses.replace(template, policy_path=tuned, demo_root=demos, env_indices=[index])
    info = run.run(shots, eval_dir)
    if not args.keep_checkpoints:
        shutil.rmtree(train / "checkpoints", ignore_errors=True)
    seconds, success = time.perf_counter() - began, info["overall"]["pc_success"]
    print(
        f"[scan-finetune-eval] K={shots} env {index}: demos {episodes}, fine-tuned and tested in "
        f"{seconds:.0f} s, success {success:.0f} %",
        flush=True,
    )
    return info


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="scan-finetune-eval", description=__doc__.splitlines()[0])
    p.add_argument("--policy-path", required=True, type=Path, help="a pretrained_model folder")
    p.add_argument("--task", default="ScanPickPlace-v0", choices=sorted(NUM_STAGES))
    p.add_argument(
        "--demo-root",
        required=True,
        type=Path,
        help="novel-env demos with the agent's actions (same expert: Panda)",
    )
    p.add_argument("--split", default="novel", choices=["base", "novel"])
    p.add_argument("--shots", type=int, nargs="+", default=[5])
    p.add_argument("--env-indices", default="all", help='"all" or e.g. "0-7,12"')
    p.add_argument("--episodes-per-env", type=int, default=20, help="trials per environment (paper: 20)")
    p.add_argument(
        "--steps", type=int, default=100, help="fine-tuning steps per environment (paper: not given)"
    )
    p.add_argument("--lr", type=float, default=2e-5, help="fine-tuning learning rate (paper: 2e-5)")
    p.add_argument("--train-batch-size", type=int, default=8, help="windows per fine-tuning step")
    p.add_argument("--train-seed", type=int, default=1)
    p.add_argument("--batch-size", type=int, default=10, help="trials of an env stepped together")
    p.add_argument("--workers", type=int, default=1, help="environments fine-tuned and tested in parallel")
    p.add_argument("--seed", type=int, default=1000, help="seeds the trials and the choice of demos")
    p.add_argument("--max-episode-steps", type=int, default=100)
    p.add_argument("--device", default="cpu")
    p.add_argument("--render-size", type=int, default=64)
    p.add_argument("--videos-per-env", type=int, default=2)
    p.add_argument("--keep-checkpoints", action="store_true", help="keep every environment's fine-tuned copy")
    p.add_argument("--output-dir", type=Path, default=Path("outputs/finetune_eval"))
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    env_indices = list(parse_env_indices(args.env_indices, len(ENVIRONMENTS[args.split])))
    try:  # before any process starts: one line naming the problem, exit 2
        if args.steps < 1 or args.lr <= 0:
            raise ValueError(f"--steps must be >= 1 and --lr > 0, not {args.steps} and {args.lr}")
        config = check_checkpoint(args.policy_path)
        if config["type"] == "bc":
            raise ValueError(
                "BC reads no demonstrations: fine-tune it with lerobot-train on the demos instead"
            )
        check_demos(config, args.demo_root, args.task, args.split, env_indices, max(args.shots))
    except ValueError as e:
        print(f"scan-finetune-eval: error: {e}", file=sys.stderr)
        return 2
    start = start_policy(args.policy_path, args.output_dir / "start_policy")
    stats = policy_stats(start)
    if args.workers > 1:  # the subprocesses share the cores: a thread per core each would thrash
        os.environ.setdefault("OMP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // args.workers)))
    from lerobot.datasets import LeRobotDataset

    source = LeRobotDataset("local/demos", root=args.demo_root)
    template = FewShotRun.from_args(args, env_indices)
    provenance = result_provenance(args.policy_path, args.demo_root, trained_weights=False)
    results = results_head(
        template,
        provenance,
        swapped_demos=False,
        fine_tuned=True,
        init_from=str(args.policy_path),  # every environment's fine-tuned copy started from it
        fine_tune={
            "steps": args.steps,
            "lr": args.lr,
            "batch_size": args.train_batch_size,
            "ema_start": start != args.policy_path,
        },
    )
    for shots in args.shots:
        # Datasets in this process, one after the other; fine-tuning and tests in parallel subprocesses.
        prepared = {i: prepare(args, config, source, stats, shots, i) for i in env_indices}
        with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
            jobs = [
                pool.submit(finetune_and_eval, args, template, start, shots, i, *prepared[i])
                for i in env_indices
            ]
            try:
                infos = [job.result() for job in jobs]
            except (RuntimeError, ValueError, subprocess.CalledProcessError) as e:
                print(
                    f"scan-finetune-eval: error: {e}; rerun the same command to go on (finished "
                    "environments are kept)",
                    file=sys.stderr,
                )
                return 1
        summary = results["shots"][str(shots)] = summarize_shots(
            merge_eval_infos(infos), args.task, args.split
        )
        print(
            f"[scan-finetune-eval] K={shots}: success {format_mean_std(summary)} over "
            f"{summary['n_envs']} envs ({summary['n_episodes']} episodes), fine-tuned {args.steps} steps "
            f"at lr {args.lr}"
        )
    write_json_atomic(args.output_dir / "results.json", results)
    plot_results(results, args.output_dir / "results.png")
    print(f"[scan-finetune-eval] wrote {args.output_dir / 'results.json'} and results.png")
    return 0


cli = exit_without_teardown(main)  # the console script (see lerobot_scan.protocol.cli)


if __name__ == "__main__":
    cli()
