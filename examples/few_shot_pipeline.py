"""The whole few-shot pipeline of the SCAN paper, end to end, with the project's real commands.

    gym-scan-collect  ->  lerobot-train --policy.type=scan  ->  scan-fewshot-eval (meta-test)

1. Base-split datasets: Panda playouts (the agent) and UR5e demonstrations (a different expert) of the same
   base environments, so they share task strings.
2. Novel-split UR5e demonstrations: the K demos the policy is conditioned on at meta-test time.
3. `lerobot-train` on the Panda playouts, each sample conditioned on K UR5e demos of its environment.
4. `scan-fewshot-eval` on novel environments the policy never saw (K-shot, different expert), giving the
   paper's success mean ± std over environments and per-stage success, as JSON + PNG.

Two tracks run by default (`--track both`):

- **state** (`observation.environment_state`, no images): a policy that imitates, trained in a few minutes
  on 2 CPU cores, evaluated on novel environments next to the swap control (demos of the reverse
  environment: a policy that reads its demos must then fail) and its trained weights without their EMA
  (`--trained-weights`; the EMA is what the policy evaluates), and the shipped checkpoint
  `checkpoints/scan_pp_state` evaluated the same way.
- **images** (the paper's inputs): the tiny embedded pipeline, which proves every stage works in minutes
  and is far too small to learn the task, the shipped image SCAN `checkpoints/scan_pp_image` on the same
  novel environments and demos (84.55 % on all 56 x 20: results/image_track/random_cubes/), then the
  shipped image BC `checkpoints/bc_pp_image` (BC from the cameras alone) on the 4 base environments it was
  trained on.

It ends in one page, `<output-dir>/report.html` (`scan-report` over all of it), whose path it prints last.
Every step is skipped when its output is already complete, so an interrupted run continues where it stopped.
`--scale cpu` is the recipe of the first real image run reported in the README (about an hour on 2 cores).

    python examples/few_shot_pipeline.py [--track both|state|images] [--scale tiny|cpu] [--policy scan|...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from lerobot_scan.protocol.fewshot_eval import console_script
from lerobot_scan.protocol.report import format_mean_std


@dataclass(frozen=True)
class Scale:
    base_envs: str  # gym-scan-collect --env-indices of the base split
    base_episodes: int  # demos per base environment and arm
    novel_envs: str  # environments of the meta-test (novel unless the evaluation says --split=base)
    novel_demos: int  # demos per novel environment (the bank the K are drawn from)
    steps: int  # lerobot-train steps
    batch_size: int
    max_demo_frames: int  # demos subsampled to this many frames in training and evaluation
    episodes_per_env: int  # meta-test trials per novel environment (paper: 20)
    shots: tuple[int, ...]
    collect_flags: tuple[str, ...] = ()  # extra gym-scan-collect flags of the playouts
    policy_flags: tuple[str, ...] = ("--policy.preset=cpu",)
    obs_type: str = "all"  # gym-scan-collect --obs-type
    task_batches: bool = False  # every batch of one task (--policy.windows_per_task = batch_size)


# Every third base environment (all 11 target bowls, both slots) and one novel environment per target bowl,
# alternating front and rear target slots.
BASE_EVERY_THIRD = ",".join(str(i) for i in range(0, 110, 3))
NOVEL_BALANCED = "3,7,18,22,33,37,48,52"
# Four reverse pairs (each bowl pair in both orders: 4 front + 4 rear targets), so the swap control finds
# every environment's reverse among the collected demos.
NOVEL_REVERSE_PAIRS = "0,7,16,23,32,39,48,55"
SCALES = {
    # Proves every stage of the image track runs (2 base environments, 30 steps), far too small to learn.
    "tiny": Scale("0-1", 6, "0-1", 5, 30, 8, 10, 2, (5,), task_batches=True),
    # The first real run of the README (about 15-45 min of training per policy on 2 CPU cores).
    "cpu": Scale(BASE_EVERY_THIRD, 6, NOVEL_BALANCED, 5, 500, 16, 10, 5, (5,), task_batches=True),
}  # batches of one task, as the image recipe (examples/recipe_image_scan.sh) trains
# The state track: all base environments, noise-injected playouts (DART), demos as environment states.
STATE_SCALE = Scale(
    "all", 4, NOVEL_REVERSE_PAIRS, 6, 1500, 8, 25, 5, (5,),
    collect_flags=("--action-noise=0.01", "--gripper-flip=0.01"),
    # The EMA of the weights is evaluated: the trained weights swing from checkpoint to checkpoint.
    policy_flags=("--policy.obs_type=state", "--policy.ema_decay=0.999"),
    obs_type="state",
    # One demo draw per step; with the EMA as good as the mixed order (results/state_track/pp/task_batches/).
    task_batches=True,
)  # fmt: skip
SHIPPED_STATE_CHECKPOINT = Path(__file__).resolve().parent.parent / "checkpoints" / "scan_pp_state"
# Image BC that grasps (results/perception/, rung (a)), on the 4 base environments it was trained on.
SHIPPED_IMAGE_BC = SHIPPED_STATE_CHECKPOINT.parent / "bc_pp_image"
SHIPPED_IMAGE_SCAN = SHIPPED_STATE_CHECKPOINT.parent / "scan_pp_image"
SHIPPED_IMAGE_SCAN_PPP = SHIPPED_STATE_CHECKPOINT.parent / "scan_ppp_image"
IMAGE_BC_ENVS = "0,21,46,63"
# Baselines' own settings in the different-expert setting of the pipeline (UR5e demos, Panda agent).
# TaskEmb keeps its own max_demo_frames default (2: it only reads first and last frames).
POLICY_FLAGS = {"metabc": ["--policy.algorithm=daml"]}


# Lines of the subprocesses worth showing live; everything is in the log files.
SHOWN = ("[scan-", "dataset:", " step:")


def run(cmd: list[str], log: Path) -> None:
    """Run one command, teeing its output to a log file, and stop the pipeline if it fails."""
    print(f"\n$ {' '.join(cmd)}", flush=True)
    log.parent.mkdir(parents=True, exist_ok=True)
    start = time.time()
    with log.open("w") as f:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert proc.stdout is not None
        for line in proc.stdout:
            f.write(line)
            if any(marker in line for marker in SHOWN):
                sys.stdout.write(line)
        if proc.wait() != 0:
            f.flush()
            tail = "".join(log.read_text().splitlines(keepends=True)[-30:])
            raise SystemExit(f"{tail}\ncommand failed (exit {proc.returncode}); full log: {log}")
    print(f"[pipeline] done in {time.time() - start:.0f} s (log: {log})", flush=True)


def collect(
    out: Path, task: str, split: str, robot: str, envs: str, episodes: int, seed: int, *flags: str
) -> Path:
    root = out / "data" / f"{task}_{split}_{robot}"
    if (root / "meta" / "info.json").exists():
        print(f"[pipeline] {root} exists, skipping collection")
        return root
    run(
        [
            console_script("gym-scan-collect"),
            f"--task={task}",
            f"--split={split}",
            f"--robot={robot}",
            f"--env-indices={envs}",
            f"--episodes-per-env={episodes}",
            f"--seed={seed}",
            f"--root={root}",
            f"--repo-id=local/scan_{task}_{split}_{robot}",
            "--workers=2",
            *flags,
        ],
        out / "logs" / f"collect_{task}_{split}_{robot}.log",
    )
    return root


def train(out: Path, policy: str, task: str, playouts: Path, demos: Path, scale: Scale) -> Path:
    run_dir = out / "train" / policy
    checkpoint = run_dir / "checkpoints" / f"{scale.steps:06d}" / "pretrained_model"  # the final step's
    if (checkpoint / "model.safetensors").exists():
        print(f"[pipeline] {checkpoint} exists, skipping training")
        return checkpoint
    cmd = [
        console_script("lerobot-train"),
        f"--policy.type={policy}",
        *scale.policy_flags,
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        *POLICY_FLAGS.get(policy, []),
        *([f"--policy.windows_per_task={scale.batch_size}"] if scale.task_batches else []),
        *([] if policy == "taskemb" else [f"--policy.max_demo_frames={scale.max_demo_frames}"]),
        f"--policy.demo_root={demos}",
        f"--policy.demo_repo_id=local/scan_{task}_base_ur5e",
        f"--dataset.repo_id=local/scan_{task}_base_panda",
        f"--dataset.root={playouts}",
        f"--steps={scale.steps}",
        f"--batch_size={scale.batch_size}",
        "--policy.n_demos=5",
        f"--save_freq={max(1, scale.steps // 5)}",  # intermediate checkpoints to resume from
        f"--log_freq={max(1, scale.steps // 20)}",
        "--num_workers=1",  # loads the next batch while the step runs: 1.5x (state), 1.8x (images) here
        "--seed=1",
        f"--output_dir={run_dir}",
    ]
    if run_dir.exists():  # interrupted after a checkpoint: let lerobot-train resume it
        last = run_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        if not last.exists():
            raise SystemExit(f"{run_dir} exists without a checkpoint; delete it to retrain")
        cmd = [console_script("lerobot-train"), f"--config_path={last}", "--resume=true"]
    run(cmd, out / "logs" / f"train_{policy}.log")
    return checkpoint


def fewshot_eval(
    out: Path, name: str, checkpoint: Path, task: str, novel_demos: Path, scale: Scale, *flags: str
) -> Path:
    eval_dir = out / "eval" / name
    gym_id = {"pp": "ScanPickPlace-v0", "ppp": "ScanPickPlacePush-v0"}[task]
    run(
        [
            console_script("scan-fewshot-eval"),
            f"--policy-path={checkpoint}",
            f"--task={gym_id}",
            f"--demo-root={novel_demos}",
            f"--demo-repo-id=local/scan_{task}_novel_ur5e",
            f"--env-indices={scale.novel_envs}",
            f"--episodes-per-env={scale.episodes_per_env}",
            f"--batch-size={scale.episodes_per_env}",  # an env's trials step together
            "--workers=2",  # one lerobot-eval per core, each over half of the envs
            "--render-size=64",
            "--shots",
            *map(str, scale.shots),
            f"--output-dir={eval_dir}",
            *flags,
        ],
        out / "logs" / f"eval_{name}.log",
    )
    return eval_dir


def pipeline(out: Path, policy: str, task: str, scale: Scale, shipped: Path | None = None) -> list[str]:
    """Collect, train and meta-test one track; returns the result lines to print."""
    obs = f"--obs-type={scale.obs_type}"
    base = (scale.base_envs, scale.base_episodes)
    playouts = collect(out, task, "base", "panda", *base, 0, obs, *scale.collect_flags)
    base_demos = collect(out, task, "base", "ur5e", *base, 0, obs)
    novel_demos = collect(out, task, "novel", "ur5e", scale.novel_envs, scale.novel_demos, 100, obs)
    checkpoint = train(out, policy, task, playouts, base_demos, scale)
    runs = {policy: checkpoint}
    if shipped is not None and (shipped / "config.json").exists():
        runs[f"shipped_{shipped.name}"] = shipped
    lines = []
    for name, path in runs.items():
        controls = {"": ()}
        # The controls of the run trained here (the shipped checkpoint's are in results/state_track/).
        if name == policy and scale.obs_type == "state":
            controls["_swapped"] = ("--swap-demos",)
        if name == policy and any(f.startswith("--policy.ema_decay=") for f in scale.policy_flags):
            controls["_trained_weights"] = ("--trained-weights",)  # the same run without its EMA
        for suffix, flags in controls.items():
            eval_dir = fewshot_eval(out, name + suffix, path, task, novel_demos, scale, *flags)
            lines += result_lines(name + suffix, eval_dir)
    return lines


def result_lines(name: str, eval_dir: Path) -> list[str]:
    """One line per K of a `scan-fewshot-eval` output folder, for the job's closing summary."""
    results = json.loads((eval_dir / "results.json").read_text())
    return [
        f"  {name:28s} K={shots}: success {format_mean_std(summary)} over "
        f"{summary['n_envs']} novel environments ({eval_dir / 'results.json'})"
        for shots, summary in results["shots"].items()
    ]


def shipped_image_bc(out: Path, any_dataset: Path) -> list[str]:
    """`checkpoints/bc_pp_image` from images on its 4 base environments, held-out trial seeds: an image
    policy that grasps. BC reads no demos, so `--demo-root` can be any dataset."""
    scale = replace(SCALES["tiny"], novel_envs=IMAGE_BC_ENVS, episodes_per_env=2, shots=(5,))
    eval_dir = fewshot_eval(
        out, "shipped_bc_pp_image", SHIPPED_IMAGE_BC, "pp", any_dataset, scale, "--split=base"
    )
    summary = json.loads((eval_dir / "results.json").read_text())["shots"]["5"]
    return [
        f"  {'shipped_bc_pp_image':28s} success {format_mean_std(summary)}, pick "
        f"{100 * summary['stage_success_mean'][0]:.0f} % on base environments {IMAGE_BC_ENVS} "
        f"({eval_dir / 'results.json'})"
    ]


def shipped_image_scan_ppp(out: Path, scale: Scale) -> list[str]:
    """`checkpoints/scan_ppp_image` (pick & place & push from the cameras alone) on the image track's novel
    environments, with K = 5 fresh UR5e image demos of PPP."""
    demos = collect(out, "ppp", "novel", "ur5e", scale.novel_envs, scale.novel_demos, 100, "--obs-type=all")
    eval_dir = fewshot_eval(out, "shipped_scan_ppp_image", SHIPPED_IMAGE_SCAN_PPP, "ppp", demos, scale)
    return result_lines("shipped_scan_ppp_image", eval_dir)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", choices=["both", "state", "images"], default="both")
    parser.add_argument("--scale", choices=sorted(SCALES), default="tiny", help="of the image track")
    parser.add_argument("--policy", default="scan", help="scan or a baseline: bc, taskemb, tanet, metabc")
    parser.add_argument("--task", choices=["pp", "ppp"], default="pp")
    parser.add_argument("--output-dir", type=Path, default=None, help="default: outputs/pipeline_<scale>")
    args = parser.parse_args(argv)
    out = args.output_dir or Path("outputs") / f"pipeline_{args.scale}"
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    # Every subprocess is one of two on the 2 cores (a loader worker, a lerobot-eval worker): one thread each.
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    start = time.time()
    lines = []
    if args.track in ("both", "state"):
        shipped = SHIPPED_STATE_CHECKPOINT if args.task == "pp" else None
        lines += ["state track:", *pipeline(out / "state", args.policy, args.task, STATE_SCALE, shipped)]
    if args.track in ("both", "images"):
        shipped = SHIPPED_IMAGE_SCAN if args.task == "pp" else None
        lines += [
            "image track:",
            *pipeline(out / "images", args.policy, args.task, SCALES[args.scale], shipped),
        ]
        if args.task == "pp":
            lines += shipped_image_bc(out / "images", out / "images" / "data" / "pp_base_panda")
            if (SHIPPED_IMAGE_SCAN_PPP / "config.json").exists():
                lines += shipped_image_scan_ppp(out / "images", SCALES[args.scale])
    # One page of it all (tables, per-environment bars, rollouts beside their demos, the swap control).
    page = out / "report.html"
    run([console_script("scan-report"), str(out), f"--out={page}"], out / "logs" / "report.log")
    minutes = (time.time() - start) / 60
    print(f"\n[pipeline] finished in {minutes:.1f} min")
    print("\n".join(lines))
    print(f"\nreport: {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
