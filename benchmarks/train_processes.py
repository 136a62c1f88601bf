"""Training throughput of the real ``lerobot-train`` with 1 process and with N processes under accelerate.

Both runs train the same policy on the same dataset with the same per-process batch; the N-process run is
LeRobot's multi-process path, ``accelerate launch --multi_gpu --num_processes N lerobot-train ...``
(``--multi_gpu`` selects accelerate's torchrun launcher; with ``--policy.device=cpu`` every rank runs on the
CPU and gradients are all-reduced over gloo; ``accelerate launch --cpu`` starts a single process). The rate
is the samples (playout windows) per second summed over processes, from lerobot-train's own ``smp/s`` log,
median over the logged intervals after the first. One OpenMP thread per process, so N processes use N cores:

    .venv/bin/python benchmarks/train_processes.py --root data/state/pp_base_panda_dart \\
        --repo-id local/scan_pp_base_panda_dart_state --demo-root data/state/pp_base_ur5e \\
        --demo-repo-id local/scan_pp_base_ur5e_state --obs-type state
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BIN = Path(sys.executable).parent
RATE = re.compile(r"ot_train\.py:\d+ step:\S+ smpl:\S+ .*? smp/s:([\d.]+)")


def train_command(args: argparse.Namespace, processes: int, output_dir: Path) -> list[str]:
    """``lerobot-train`` as a user runs it, under accelerate when ``processes`` > 1."""
    train = [
        str(BIN / "lerobot-train"), f"--dataset.repo_id={args.repo_id}", f"--dataset.root={args.root}",
        f"--policy.type={args.policy}", f"--policy.obs_type={args.obs_type}", "--policy.device=cpu",
        "--policy.push_to_hub=false", f"--batch_size={args.batch_size}", "--num_workers=0",
        f"--steps={args.steps}", f"--save_freq={args.steps}", f"--log_freq={args.log_freq}", "--seed=1",
        f"--output_dir={output_dir}",
        *([f"--policy.demo_root={args.demo_root}", f"--policy.demo_repo_id={args.demo_repo_id}"]
          if args.demo_root else []),
    ]  # fmt: skip
    if processes == 1:
        return train
    launch = [str(BIN / "accelerate"), "launch", "--multi_gpu", f"--num_processes={processes}",
              "--num_machines=1", "--mixed_precision=no", "--dynamo_backend=no"]  # fmt: skip
    return [*launch, *train]


def measure(args: argparse.Namespace, processes: int) -> float:
    """Median samples/s over all processes of one real training run."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as tmp:
        cmd = train_command(args, processes, Path(tmp) / "run")
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    log = proc.stdout + proc.stderr
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd[:4])} ... failed (rc {proc.returncode}):\n{log[-4000:]}")
    rates = [float(r) for r in RATE.findall(log)][1:]
    if not rates:
        sys.exit(f"no smp/s lines in the training log; raise --steps or lower --log-freq\n{log[-2000:]}")
    # lerobot-train logs the effective (all-process) batch over the main process's step time.
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--root", type=Path, required=True, help="training dataset folder")
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--demo-root", default=None, help="demo dataset (default: the training dataset)")
    parser.add_argument("--demo-repo-id", default=None)
    parser.add_argument("--policy", default="scan", help="policy type")
    parser.add_argument("--obs-type", choices=["images", "state"], default="state")
    parser.add_argument("--processes", type=int, default=2, help="processes of the accelerate run")
    parser.add_argument("--batch-size", type=int, default=8, help="per process, as lerobot-train's")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--log-freq", type=int, default=25)
    args = parser.parse_args()

    one = measure(args, 1)
    many = measure(args, args.processes)
    print(f"{args.policy} ({args.obs_type} track) on {args.root}, batch {args.batch_size} per process, "
          f"{args.steps} steps, median smp/s of lerobot-train's log, 1 thread per process")  # fmt: skip
    print(f"{'processes':>9} {'samples/s':>10} {'x 1 process':>12}")
    print(f"{1:>9} {one:>10.1f} {1.0:>12.2f}")
    print(f"{args.processes:>9} {many:>10.1f} {many / one:>12.2f}")


if __name__ == "__main__":
    main()
