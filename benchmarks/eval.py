"""Meta-test throughput: trials per second of a checkpoint through the real `lerobot-eval`, against the
scripted expert rolling out the same environments, seeds and observations in the same run, with the time
split of the policy's run.

The policy run is `lerobot-eval` itself (its ``main()`` in this process, with the command line and the
videos per environment that `scan-fewshot-eval` builds; ``--videos-per-env 10`` for LeRobot's own), with
timers around the parts it is made of: building the envs and the policy (start-up), the env step (physics
+ IK) and its observation (camera renders), the rollout-video frames (``env.render``) and their encoding,
the processors and the policy's ``select_action``. What is left of the
wall time is the harness (tensor conversion, bookkeeping). The peer is the scripted expert on the very same
vector envs (``ScanEnvConfig.create_envs``, same batch, same trial seeds, same scene keying), stepped the way
`lerobot-eval`'s rollout steps them (until every env of the batch is done); it needs no policy, no
processors and no video. The printed ratio is policy-run time per trial / expert time per trial
(target <= 1.5; with ``--repeats N`` the median of N pairs, alternating which runs first); python start-up
(importing torch and LeRobot) is timed once in a subprocess and reported beside it, since every
`lerobot-eval` process pays it.

    .venv/bin/python benchmarks/eval.py --policy-path checkpoints/scan_pp_image \\
        --demo-root data/images/pp_novel_ur5e --env-indices 0-3 --batch-size 10
    .venv/bin/python benchmarks/eval.py --policy-path checkpoints/scan_pp_state \\
        --demo-root data/state/pp_novel_ur5e --render-size 32
"""

from __future__ import annotations

import argparse
import functools
import json
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.envs.utils import NEW_ROLLOUT_OPTION

import gym_scan
from gym_scan.bowls import ENVIRONMENTS
from gym_scan.collect_plan import parse_env_indices
from gym_scan.env import ScanEnv
from gym_scan.ik import DLSSolver
from lerobot_scan.envs.configs import ScanEnvConfig
from lerobot_scan.protocol.eval_videos import as_scan_eval
from lerobot_scan.protocol.fewshot_eval import FewShotRun, env_obs_type


class Timers:
    """Wall time spent inside wrapped callables, by name (patched on classes or modules, then restored)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._restore: list[tuple[Any, str, Any]] = []

    def wrap(self, owner: Any, name: str, key: str) -> None:
        original = getattr(owner, name)

        @functools.wraps(original)
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[key] += time.perf_counter() - start
                self.calls[key] += 1

        self.replace(owner, name, timed)

    def replace(self, owner: Any, name: str, replacement: Any) -> None:
        self._restore.append((owner, name, getattr(owner, name)))
        setattr(owner, name, replacement)

    def restore(self) -> None:
        for owner, name, original in reversed(self._restore):
            setattr(owner, name, original)
        self._restore.clear()


def expert_run(env_cfg: ScanEnvConfig, episodes: int, batch: int, seed: int) -> dict[str, Any]:
    """The scripted expert on the envs `lerobot-eval` builds, batch by batch with its trial seeds."""
    timers = Timers()
    timers.wrap(ScanEnv, "step", "env_step")
    timers.wrap(ScanEnv, "reset", "env_reset")  # renders an observation too
    timers.wrap(ScanEnv, "_observation", "observation")
    timers.wrap(DLSSolver, "solve", "ik")
    start = time.perf_counter()
    try:
        envs = env_cfg.create_envs(n_envs=batch)[env_cfg.task]
        made = time.perf_counter()
        successes, steps = [], 0
        for vec in envs.values():
            experts = [gym_scan.ScriptedExpert(sub) for sub in vec.envs]
            for first in range(0, episodes, batch):
                seeds = list(range(seed + first, seed + first + batch))
                vec.reset(seed=seeds, options={NEW_ROLLOUT_OPTION: True})  # thaws frozen sub-envs
                for expert in experts:
                    expert.reset()
                done = np.zeros(batch, dtype=bool)
                success = np.zeros(batch, dtype=bool)
                for _ in range(env_cfg.max_episode_steps):  # lerobot-eval's rollout loop
                    # Privileged state; an ended trial's (frozen) env ignores its action.
                    actions = np.stack([np.zeros(vec.single_action_space.shape) if d else e.act()
                                        for e, d in zip(experts, done, strict=True)])  # fmt: skip
                    _, _, terminated, truncated, info = vec.step(actions)
                    steps += 1
                    ended = (terminated | truncated) & ~done
                    final = info.get("final_info", {})  # the ended episodes' info (same-step autoreset)
                    success |= ended & np.asarray(final.get("is_success", np.zeros(batch, bool)), bool)
                    done |= terminated | truncated
                    if done.all():
                        break
                successes.extend(success[: min(batch, episodes - first)].tolist())
            vec.close()
        end = time.perf_counter()
    finally:
        timers.restore()
    t = timers.seconds
    return {
        "trials": len(successes),
        "success": float(np.mean(successes)),
        "batch_steps": steps,
        "env_steps": timers.calls["env_step"],  # sub-env steps simulated (a frozen sub-env's are not)
        "startup_s": made - start,
        "rollout_s": end - made,
        "split_s": {
            "env_physics": t["env_step"] + t["env_reset"] - t["observation"],  # steps and resets
            "env_ik": t["ik"],  # part of env_physics
            "observation_render": t["observation"],
        },
    }


def policy_run(run: FewShotRun, shots: int, out: Path) -> dict[str, Any]:
    """`lerobot-eval` in this process, timed by part."""
    import lerobot.scripts.lerobot_eval as lerobot_eval
    from lerobot.processor import DataProcessorPipeline

    from lerobot_scan.policies.common.policy import DemoConditionedPolicy

    timers = Timers()
    timers.wrap(ScanEnvConfig, "create_envs", "startup_envs")
    timers.wrap(lerobot_eval, "make_policy", "startup_policy")
    timers.wrap(ScanEnv, "step", "env_step")
    timers.wrap(ScanEnv, "reset", "env_reset")  # renders an observation too
    timers.wrap(ScanEnv, "_observation", "observation")
    timers.wrap(DLSSolver, "solve", "ik")
    timers.wrap(ScanEnv, "render", "video_frames")
    timers.wrap(lerobot_eval, "write_video", "video_encode")  # in threads, overlapping the rollouts
    timers.wrap(DataProcessorPipeline, "__call__", "processors")
    timers.wrap(DemoConditionedPolicy, "select_action", "policy")
    rollouts_start: list[float] = []  # when lerobot-eval, set up, starts its rollouts
    eval_policy_all = lerobot_eval.eval_policy_all

    def first_rollout(*args: Any, **kwargs: Any) -> Any:
        rollouts_start.append(time.perf_counter())
        return eval_policy_all(*args, **kwargs)

    timers.replace(lerobot_eval, "eval_policy_all", first_rollout)
    argv = sys.argv
    sys.argv = ["lerobot-eval", *run.eval_args(shots, out)]
    start = time.perf_counter()
    try:
        with as_scan_eval(run.videos_per_env, sys.argv):  # as scan-fewshot-eval runs it
            lerobot_eval.main()
    finally:
        wall = time.perf_counter() - start
        sys.argv = argv
        timers.restore()
    info = json.loads((out / "eval_info.json").read_text())
    s = timers.seconds
    # Set-up before the rollouts that is neither the envs nor the policy: parsing the command line (draccus
    # reads every config class's docstrings), plugins, processors. Paid once per `lerobot-eval` process.
    setup = rollouts_start[0] - start
    split = {
        "startup_envs": s["startup_envs"],
        "startup_policy": s["startup_policy"],
        "startup_cli_processors": setup - s["startup_envs"] - s["startup_policy"],
        "env_physics": s["env_step"] + s["env_reset"] - s["observation"],  # steps and resets
        "observation_render": s["observation"],
        "video_frames": s["video_frames"],
        "processors": s["processors"],
        "policy": s["policy"],
    }
    split["harness_other"] = wall - sum(split.values())
    split["env_ik"] = s["ik"]  # part of env_physics; not in the sum
    split["video_encode_threads"] = s["video_encode"]  # overlaps the above; not in the sum
    return {
        "trials": info["overall"]["n_episodes"],
        "success": info["overall"]["pc_success"] / 100,
        "wall_s": wall,
        "setup_s": setup,
        "split_s": split,
        "policy_calls": timers.calls["policy"],
        "env_steps": timers.calls["env_step"],
    }


def python_startup_s() -> float:
    """Seconds a fresh interpreter takes to import what every `lerobot-eval` process imports."""
    start = time.perf_counter()
    code = "import lerobot.scripts.lerobot_eval, lerobot_policy_scan, gym_scan"
    subprocess.run([sys.executable, "-c", code], check=True)
    return time.perf_counter() - start


REPEAT_KEYS = (
    "policy_first",
    "ratio_policy_to_expert",
    "ratio_env_steps",
    "ratio_s_per_env_step",
    "ratio_rollouts",
    "s_per_trial",
)


def measure(
    run: FewShotRun, env_cfg: ScanEnvConfig, args: argparse.Namespace, out: Path, policy_first: bool
) -> dict[str, Any]:
    """One policy run and one expert run, back to back, and their ratios."""
    expert_fn = functools.partial(expert_run, env_cfg, args.episodes_per_env, args.batch_size, args.seed)
    if policy_first:
        policy = policy_run(run, args.shots, out)
        expert = expert_fn()
    else:
        expert = expert_fn()
        policy = policy_run(run, args.shots, out)
    expert_s = expert["startup_s"] + expert["rollout_s"]
    per_trial = {"policy": policy["wall_s"] / policy["trials"], "expert": expert_s / expert["trials"]}
    return {
        "policy_first": policy_first,
        "policy": policy,
        "expert": expert,
        "s_per_trial": per_trial,
        "ratio_policy_to_expert": per_trial["policy"] / per_trial["expert"],
        # The ratio's two factors: how many more steps the policy's trials take than the expert's, and what
        # each simulated step costs beyond the expert's (policy, processors, harness, videos).
        "ratio_env_steps": policy["env_steps"] / expert["env_steps"],
        "ratio_s_per_env_step": (policy["wall_s"] / policy["env_steps"]) / (expert_s / expert["env_steps"]),
        # Without either run's set-up (a process's fixed cost, which a 56 x 20 meta-test pays twice, once
        # per worker, over 1,120 trials): what the policy and the harness add to every trial.
        "ratio_rollouts": ((policy["wall_s"] - policy["setup_s"]) / policy["trials"])
        / (expert["rollout_s"] / expert["trials"]),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy-path", type=Path, required=True)
    p.add_argument("--demo-root", type=Path, required=True)
    p.add_argument("--task", default="ScanPickPlace-v0")
    p.add_argument("--env-indices", default="0-3")
    p.add_argument("--episodes-per-env", type=int, default=20, help="the meta-test's (paper: 20)")
    p.add_argument("--batch-size", type=int, default=10)
    p.add_argument("--shots", type=int, default=5)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--render-size", type=int, default=64)
    p.add_argument("--videos-per-env", type=int, default=2, help="as scan-fewshot-eval's (lerobot-eval: 10)")
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="policy and expert runs, alternating which goes first; the median ratio is reported "
        "(one pair's ratio moves by about +-0.2 on a 2-core machine)",
    )
    p.add_argument("--out", type=Path, default=None, help="write the measurements as JSON here")
    args = p.parse_args(argv)
    indices = list(parse_env_indices(args.env_indices, len(ENVIRONMENTS["novel"])))
    run = FewShotRun(
        policy_path=args.policy_path, task=args.task, demo_root=args.demo_root, env_indices=indices,
        episodes_per_env=args.episodes_per_env, batch_size=args.batch_size, seed=args.seed,
        render_size=args.render_size, videos_per_env=args.videos_per_env,
    )  # fmt: skip
    env_cfg = ScanEnvConfig(
        task=args.task, env_indices=indices, obs_type=env_obs_type(args.policy_path),
        render_size=args.render_size,
    )  # fmt: skip
    import_s = python_startup_s()
    measured = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            # Every other repeat runs the policy first: a drift of the machine's speed sides with neither.
            measured.append(measure(run, env_cfg, args, Path(tmp) / f"eval{i}", policy_first=i % 2 == 1))
    ratios = [m["ratio_policy_to_expert"] for m in measured]
    median = sorted(range(len(measured)), key=ratios.__getitem__)[len(measured) // 2]
    result = {
        "policy_path": str(args.policy_path),
        "obs_type": env_cfg.obs_type,
        "envs": len(indices),
        "episodes_per_env": args.episodes_per_env,
        "batch_size": args.batch_size,
        "videos_per_env": args.videos_per_env,
        "python_startup_s": import_s,
        **measured[median],  # the repeat of the median ratio, with its time split
        "repeats": [{k: m[k] for k in REPEAT_KEYS} for m in measured],
    }
    policy, expert, per_trial = result["policy"], result["expert"], result["s_per_trial"]
    expert_s = expert["startup_s"] + expert["rollout_s"]
    show: Callable[[float], str] = lambda x: f"{x:7.2f} s"  # noqa: E731
    trials, wall = policy["trials"], policy["wall_s"]
    print(f"policy run: {trials} trials in {show(wall)}, success {policy['success']:.0%}", flush=True)
    for key, value in policy["split_s"].items():
        print(f"  {key:22s}{show(value)}  ({value / policy['wall_s']:5.1%})")
    print(f"expert: {expert['trials']} trials in {show(expert_s)}, success {expert['success']:.0%}")
    for key, value in expert["split_s"].items():
        print(f"  {key:22s}{show(value)}")
    print(f"python start-up per process: {show(import_s)}")
    print(
        f"s per trial: policy {per_trial['policy']:.3f}, expert {per_trial['expert']:.3f}; "
        f"ratio {result['ratio_policy_to_expert']:.2f} (target <= 1.5) = steps per trial "
        f"x{result['ratio_env_steps']:.2f} * s per step x{result['ratio_s_per_env_step']:.2f}"
    )
    print(f"rollouts alone (set-up of both runs left out): ratio {result['ratio_rollouts']:.2f}")
    if args.repeats > 1:
        each = ", ".join(f"{r:.2f}" for r in ratios)
        print(f"ratio of each repeat: {each}; the median's split above")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
