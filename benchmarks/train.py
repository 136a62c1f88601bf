"""Training throughput, data loading included: playout states per second of every policy type on one dataset.

Every policy is built by LeRobot's own factories (``lerobot_scan.training.make_training_setup``) and trained
as ``lerobot-train`` trains it: a shuffling DataLoader with ``--num-workers`` processes over the dataset with
the policy's delta timestamps, the preprocessor, forward + backward + Adam step. A step's time runs from
asking the loader for a batch to the end of the optimiser step, so a data path that cannot keep up shows.
Each policy sees ``--states`` playout states per step: windows of ``train_window`` states for the
demo-conditioned types (batch = states / W), single states for ACT and for ``scan_w1`` (SCAN without
windows, the training path before them). Policies run one after the other (DataLoader workers would
otherwise share the cores); medians over ``--repeats`` steps. Targets: SCAN >= 0.5x BC and >= 10x scan_w1;
``scan_task`` (SCAN on batches of one task, ``--policy.windows_per_task``) >= 0.8x BC (``scan_task_nograd``:
the same with ``demo_grad=False``). The demo-reading types' demo banks are decoded before the timed steps, as
a run of thousands of steps has them after its first few hundred (``--cold-demos``: a run's first steps,
where each draw decodes its demos).

The default dataset is synthetic with 37 tasks (the number of distinct environments that made SCAN's
demo encoding dominate), 6 episodes each, ~40 frames, 64 px; ``--root`` times a real dataset instead.
``--obs-type state`` times the state track (``observation.environment_state`` MLPs instead of the visual
heads; ACT then runs on the environment state too) on a dataset given with ``--root``:

    .venv/bin/python benchmarks/train.py --threads 1
    .venv/bin/python benchmarks/train.py --threads 1 --root data/pp_base_panda_dart \\
        --repo-id local/scan_pp_base_panda_dart --demo-root data/pp_base_ur5e \\
        --demo-repo-id local/scan_pp_base_ur5e
    .venv/bin/python benchmarks/train.py --threads 1 --obs-type state --states 128 \
        --root data/state/pp_base_panda_dart --repo-id local/scan_pp_base_panda_dart_state \
        --demo-root data/state/pp_base_ur5e --demo-repo-id local/scan_pp_base_ur5e_state
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch
from lerobot.configs import PreTrainedConfig
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.utils.constants import ACTION

from lerobot_scan.policies.bc.configuration_bc import BCConfig
from lerobot_scan.policies.metabc.configuration_metabc import MetaBCConfig
from lerobot_scan.policies.scan.configuration_scan import ScanConfig
from lerobot_scan.policies.tanet.configuration_tanet import TANetConfig
from lerobot_scan.policies.taskemb.configuration_taskemb import TaskEmbConfig
from lerobot_scan.synthetic import make_synthetic_dataset
from lerobot_scan.training import make_training_setup


def policy_configs(
    window: int,
    batch: int,
    demo_root: str | None,
    demo_repo_id: str | None,
    demo_frames: int | None = None,
    obs_type: str = "images",
) -> dict[str, PreTrainedConfig]:
    """SCAN, the baselines (cpu preset, K = 5, ``batch`` windows of ``window``), SCAN without windows, SCAN on
    batches of one task, and ACT.
    ``demo_frames`` overrides the preset's demo length (TaskEmb keeps its first and last frame)."""
    common = dict(device="cpu", push_to_hub=False, preset="cpu", n_demos=5, train_window=window,
                  demo_root=demo_root, demo_repo_id=demo_repo_id, obs_type=obs_type)  # fmt: skip
    taskemb = dict(common)
    if demo_frames is not None:
        common["max_demo_frames"] = demo_frames
    return {
        "scan": ScanConfig(**common),
        "tanet": TANetConfig(**common),
        "taskemb": TaskEmbConfig(**taskemb),
        "bc": BCConfig(**common),
        "metabc_daml": MetaBCConfig(**common, algorithm="daml"),
        # The same on batches of one task: one inner loop per step instead of one per task of the batch.
        "metabc_task": MetaBCConfig(**common, algorithm="daml", windows_per_task=batch),
        "scan_w1": ScanConfig(**{**common, "train_window": 1}),
        # Batches of one task (Algorithm 1): one draw of K demos per step (lerobot_scan.task_batches).
        "scan_task": ScanConfig(**common, windows_per_task=batch),
        # The same, its demo frames through the visual head without gradient (demo_grad=False).
        "scan_task_nograd": ScanConfig(**common, windows_per_task=batch, demo_grad=False),
        "act": ACTConfig(device="cpu", push_to_hub=False, pretrained_backbone_weights=None),
    }


def time_policy(
    cfg: PreTrainedConfig, repo_id: str, root: Path, states: int, args
) -> tuple[float, float, str]:
    """Median seconds per step, the mean number of real (unpadded) states per step, and a note on the demo
    bank's warm-up (empty for policies that read no demos)."""
    window = getattr(cfg, "train_window", 1)
    setup = make_training_setup(
        cfg, repo_id, root, max(1, states // window), seed=0, num_workers=args.num_workers
    )
    note = ""
    if getattr(setup.policy, "uses_demos", False) and not args.cold_demos:
        # A run decodes each demo episode once, on first draw, and keeps it: in the steps timed here
        # (a dozen) nearly every draw would be a first one, which a run of thousands of steps never sees.
        start = time.perf_counter()
        n = setup.policy.demo_bank.preload()
        note = f" (demo bank: {n} episodes decoded first, {time.perf_counter() - start:.1f} s, once a run)"
    optim = torch.optim.Adam(setup.policy.get_optim_params(), lr=1e-4)
    setup.policy.train()
    batches = setup.batches()
    times, real = [], []
    for i in range(args.warmup + args.repeats):
        start = time.perf_counter()
        batch = next(batches)
        loss, _ = setup.policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        optim.step()
        if i >= args.warmup:
            times.append(time.perf_counter() - start)
            pad = batch[f"{ACTION}_is_pad"]
            real.append(float((~pad[:, :window]).sum()))  # ACT: its chunk's first action, always real
    return statistics.median(times), statistics.mean(real), note


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--root", type=Path, default=None, help="dataset folder (default: synthetic, 37 tasks)"
    )
    parser.add_argument("--repo-id", default="local/scan_synthetic")
    parser.add_argument("--demo-root", default=None, help="demo dataset (default: the training dataset)")
    parser.add_argument("--demo-repo-id", default=None)
    parser.add_argument("--states", type=int, default=64, help="playout states per step")
    parser.add_argument("--window", type=int, default=16, help="train_window of the demo-conditioned types")
    parser.add_argument("--demo-frames", type=int, default=None, help="max_demo_frames (default: preset's)")
    parser.add_argument("--num-workers", type=int, default=1, help="DataLoader processes (lerobot-train's)")
    parser.add_argument("--repeats", type=int, default=8)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=None, help="subset of the policies")
    parser.add_argument("--obs-type", choices=["images", "state"], default="images", help="policy track")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument(
        "--cold-demos",
        action="store_true",
        help="time the first steps of a run, demos decoded as drawn (default: the demo bank warmed first)",
    )
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.obs_type == "state" and args.root is None:
        parser.error("--obs-type state needs --root: a dataset with observation.environment_state")

    with tempfile.TemporaryDirectory() as tmp:
        root = args.root
        if root is None:
            root = Path(tmp) / "synthetic"
            make_synthetic_dataset(root, n_tasks=37, episodes_per_task=6, episode_length=38, image_size=64)
        configs = policy_configs(
            args.window,
            max(1, args.states // args.window),
            args.demo_root,
            args.demo_repo_id,
            args.demo_frames,
            args.obs_type,
        )
        results = {}
        for name, cfg in configs.items():
            if args.only and name not in args.only:
                continue
            seconds, real, note = time_policy(cfg, args.repo_id, root, args.states, args)
            results[name] = (seconds, real, real / seconds)
            print(f"  {name}: {seconds:.3f} s/step, {real / seconds:.1f} states/s{note}", flush=True)

    source = root if args.root else "synthetic: 37 tasks x 6 episodes x 38-42 frames, 64 px"
    print(f"dataset {args.repo_id} ({source}); {args.obs_type} track; {args.states} states/step, "
          f"W = {args.window}, "
          f"demo frames {args.demo_frames or 'preset'}, "
          f"{args.num_workers} DataLoader worker(s), {torch.get_num_threads()} torch thread(s), "
          f"demos {'decoded as drawn' if args.cold_demos else 'decoded before timing'}, "
          f"median of {args.repeats} steps")  # fmt: skip
    print(f"{'policy':<16} {'s/step':>7} {'real states':>12} {'states/s':>9} {'x BC':>6}")
    bc = results.get("bc", (0, 0, float("nan")))[2]
    for name, (seconds, real, rate) in results.items():
        print(f"{name:<16} {seconds:>7.3f} {real:>12.1f} {rate:>9.1f} {rate / bc:>6.2f}")
    if {"scan", "bc", "scan_w1"} <= results.keys():
        scan = results["scan"][2]
        print(f"SCAN/BC {scan / bc:.2f} (target >= 0.5); SCAN windows / SCAN single states "
              f"{scan / results['scan_w1'][2]:.1f}x (target >= 10)")  # fmt: skip
    for name, what in (("scan_task", "SCAN on batches of one task"),
                       ("scan_task_nograd", "... its demo frames without gradient")):  # fmt: skip
        if {name, "bc"} <= results.keys():
            print(f"{what} / BC {results[name][2] / bc:.2f} (target >= 0.8)")


if __name__ == "__main__":
    main()
