"""`scan-fewshot-eval`: the paper's meta-test (Algorithm 2) through the real `lerobot-eval`.

For each K in `--shots`, one `lerobot-eval` run plays `--episodes-per-env` seeded trials in every chosen
novel environment, conditioned on K demonstrations per environment that the policy picks once by seed from
`--demo-root` (a Panda dataset = same expert, a UR5e dataset = different expert). The per-environment results
are then reduced to the paper's "mean ± std over environments" plus per-stage success, written to
`<output-dir>/results.json` and plotted to `<output-dir>/results.png`.

``--swap-demos`` is the control of a demo-reading policy: every environment is conditioned on the demos of its
reverse environment (same scene, the other bowl as target; see :mod:`lerobot_scan.protocol.swap`).
Success is also split by the target's slot (front / rear), which the scene alone cannot tell.

``--scenes pair`` (default) keys each trial's scene on the environment's bowl pair (:mod:`gym_scan.scenes`):
56 environments x 20 trials start from 28 x 20 scenes, each shared by an environment and its reverse, and
the same for every method evaluated with the same seed; ``shared`` reproduces the runs before it (trial i
starts from one scene in every environment).

Resumable: a finished K keeps its `k<K>/eval_info.json` and is not run again; an interrupted one is rerun from
scratch in a `.partial` folder, so a folder without `.partial` is always complete.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gym_scan.bowls import ENVIRONMENTS, get_environment, reverse_environment
from gym_scan.collect_plan import parse_env_indices
from gym_scan.scenes import SCENE_MODES
from lerobot_scan.protocol.cli import exit_without_teardown
from lerobot_scan.protocol.preflight import EVALUATED_TYPES, POLICY_TYPES, check_checkpoint, check_demos
from lerobot_scan.protocol.provenance import policy_obs_type, result_provenance
from lerobot_scan.protocol.report import format_mean_std, summarize_eval_info, write_json_atomic
from lerobot_scan.protocol.swap import write_swapped_demos

NUM_STAGES = {"ScanPickPlace-v0": 2, "ScanPickPlacePush-v0": 3}


def env_obs_type(policy_path: Path) -> str:
    """The env observations a checkpoint needs: ``state`` for a state-track policy, else the cameras."""
    config = json.loads((Path(policy_path) / "config.json").read_text())
    return "state" if policy_obs_type(config) == "state" else "pixels_agent_pos"


def takes_demo_flags(policy_path: Path) -> bool:
    """Whether the checkpoint is one of ours (it takes ``--policy.n_demos`` and the demo flags; BC ignores
    them) rather than one of LeRobot's own demo-blind policies."""
    return json.loads((Path(policy_path) / "config.json").read_text()).get("type") in POLICY_TYPES


def console_script(name: str) -> str:
    """A console script of this Python environment (works without activating the venv), else from PATH."""
    local = Path(sys.executable).parent / name
    return str(local) if local.exists() else name


# What a finished K played when its eval_info.json predates the flag: runs before the pair keying recorded
# no scenes ("shared"), before --cube-rgba no colour. The policy and demo folders, recorded since session 38,
# are not compared for older runs.
UNRECORDED: dict[str, Any] = {"scenes": "shared", "cube_rgba": None}


@dataclass(frozen=True)
class FewShotRun:
    """One policy evaluated K-shot through `lerobot-eval` on environments of a split, with demos from a
    dataset; shared by `scan-fewshot-eval` and `scan-robustness`."""

    policy_path: Path
    task: str
    demo_root: Path
    demo_repo_id: str | None = None
    split: str = "novel"
    env_indices: list[int] | None = None  # None: every environment of the split
    episodes_per_env: int = 20
    batch_size: int = 1
    seed: int = 1000
    max_episode_steps: int = 100
    device: str = "cpu"
    workers: int = 1  # parallel lerobot-eval processes over disjoint environment subsets
    render_size: int = 64  # side of the rollout videos' frames (the image size: reused observations)
    videos_per_env: int = 2  # rollout videos of the first trials of each env (lerobot-eval alone: 10)
    trained_weights: bool = False  # an EMA checkpoint's trained weights instead of their average (ablation)
    scenes: str = "pair"  # gym_scan.scenes: trial scenes keyed on the bowl pair, or "shared" by all envs
    cube_rgba: list[float] | None = None  # a diagnostic: the cube painted this colour, not the split's
    end_on_failure: bool = True  # end a trial once it has failed (gym_scan Task.has_failed), not at 100 steps

    @classmethod
    def from_args(cls, args: argparse.Namespace, env_indices: list[int], **fields: Any) -> FewShotRun:
        """The run of a command line sharing `scan-fewshot-eval`'s flags (policy, task, demos, trials,
        rendering); ``fields`` sets the rest."""
        return cls(
            policy_path=args.policy_path,
            task=args.task,
            demo_root=args.demo_root,
            split=args.split,
            env_indices=env_indices,
            episodes_per_env=args.episodes_per_env,
            batch_size=args.batch_size,
            seed=args.seed,
            max_episode_steps=args.max_episode_steps,
            device=args.device,
            render_size=args.render_size,
            videos_per_env=args.videos_per_env,
            **fields,
        )

    def command(self, shots: int, output_dir: Path, env_indices: list[int] | None = None) -> list[str]:
        """The command line of one K-shot run over ``env_indices`` (default: the run's): `lerobot-eval`
        with its videos per environment set (:mod:`lerobot_scan.protocol.eval_videos`)."""
        return [
            sys.executable,
            "-m",
            "lerobot_scan.protocol.eval_videos",
            f"--videos-per-env={self.videos_per_env}",
            *self.eval_args(shots, output_dir, env_indices),
        ]

    def eval_args(self, shots: int, output_dir: Path, env_indices: list[int] | None = None) -> list[str]:
        """The `lerobot-eval` flags of one K-shot run over ``env_indices`` (default: the run's)."""
        env_indices = self.env_indices if env_indices is None else env_indices
        ours = takes_demo_flags(self.policy_path)
        demos = [
            f"--policy.n_demos={shots}",
            f"--policy.demo_root={self.demo_root}",
            f"--policy.demo_seed={self.seed}",
        ]
        cmd = [
            f"--policy.path={self.policy_path}",
            f"--policy.device={self.device}",
            *(demos if ours else []),
            "--env.type=scan",
            f"--env.task={self.task}",
            f"--env.split={self.split}",
            f"--env.max_episode_steps={self.max_episode_steps}",
            f"--env.obs_type={env_obs_type(self.policy_path)}",
            f"--env.render_size={self.render_size}",
            f"--env.scenes={self.scenes}",
            f"--env.end_on_failure={str(self.end_on_failure).lower()}",
            f"--eval.n_episodes={self.episodes_per_env}",
            f"--eval.batch_size={self.batch_size}",
            "--eval.use_async_envs=false",
            f"--seed={self.seed}",
            f"--output_dir={output_dir}",
        ]
        if self.demo_repo_id and ours:
            cmd.append(f"--policy.demo_repo_id={self.demo_repo_id}")
        if self.cube_rgba is not None:
            cmd.append(f"--env.cube_rgba=[{','.join(map(str, self.cube_rgba))}]")
        if self.trained_weights:
            cmd.append("--policy.ema_decay=0")  # loads without the average (DemoConditionedPolicy)
        if env_indices is not None:
            cmd.append(f"--env.env_indices=[{','.join(map(str, env_indices))}]")
        return cmd

    def recorded(self) -> dict[str, Any]:
        """What changes a trial beyond its seed, kept in eval_info.json: a finished K is reused only alike
        (the same policy folder, weights, demos, scenes and cube colour)."""
        return {
            "scenes": self.scenes, "cube_rgba": self.cube_rgba,
            "policy_path": str(Path(self.policy_path).resolve()), "trained_weights": self.trained_weights,
            "demo_root": str(Path(self.demo_root).resolve()),
        }  # fmt: skip

    def run(self, shots: int, output_dir: Path) -> dict[str, Any]:
        """Run (or reuse, if `output_dir/eval_info.json` exists) the K-shot evaluation; return eval_info."""
        info_path = output_dir / "eval_info.json"
        indices = (
            self.env_indices if self.env_indices is not None else list(range(len(ENVIRONMENTS[self.split])))
        )
        if info_path.exists():
            info = json.loads(info_path.read_text())
            found, expected = info["overall"]["n_episodes"], len(indices) * self.episodes_per_env
            if found != expected:  # e.g. rerun with more trials into the folder of a smaller run
                raise ValueError(
                    f"{info_path} holds {found} episodes, not {expected} ({len(indices)} environments x "
                    f"{self.episodes_per_env} trials): give another --output-dir, or delete it to rerun."
                )
            for flag, wanted in self.recorded().items():
                if flag not in info and flag not in UNRECORDED:
                    continue  # a run from before the flag was recorded: nothing to compare
                played = info.get(flag, UNRECORDED.get(flag))
                if played != wanted:
                    raise ValueError(
                        f"{info_path} was played with --{flag.replace('_', '-')} {played}, not {wanted}: "
                        "give another --output-dir, or delete it to rerun."
                    )
            print(f"[scan-fewshot-eval] K={shots}: reusing {info_path}")
            return info
        partial = output_dir.with_name(output_dir.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        chunks = [indices[i :: self.workers] for i in range(min(self.workers, len(indices)))]
        if len(chunks) == 1:
            cmds = [(self.command(shots, partial), partial)]
        else:  # one lerobot-eval per worker on its own environments; each trial's seed is unchanged
            cmds = [
                (self.command(shots, partial / f"part{i}", c), partial / f"part{i}")
                for i, c in enumerate(chunks)
            ]
        env = None
        if len(cmds) > 1 and "OMP_NUM_THREADS" not in os.environ:
            # Workers share the cores: torch's default of a thread per core each makes them thrash (two
            # image workers on 2 cores: ~1 s per step instead of ~0.1 s).
            env = {**os.environ, "OMP_NUM_THREADS": str(max(1, (os.cpu_count() or 1) // len(cmds)))}
        procs = []
        for cmd, _ in cmds:
            print("[scan-fewshot-eval] " + " ".join(cmd), flush=True)
            procs.append(subprocess.Popen(cmd, env=env))
        codes = [proc.wait() for proc in procs]
        failed = next((i for i, code in enumerate(codes) if code != 0), None)
        if failed is not None:  # (not max(codes): a worker killed by a signal has a negative code)
            raise subprocess.CalledProcessError(codes[failed], cmds[failed][0])
        if len(cmds) > 1:
            parts = [json.loads((out / "eval_info.json").read_text()) for _, out in cmds]
            write_json_atomic(partial / "eval_info.json", merge_eval_infos(parts))
        # lerobot-eval recorded its video paths inside the .partial folder: point them at the final one.
        partial_info = partial / "eval_info.json"
        info = json.loads(partial_info.read_text().replace(f"{partial}/", f"{output_dir}/"))
        write_json_atomic(partial_info, {**info, **self.recorded()})
        partial.rename(output_dir)
        return json.loads(info_path.read_text())


def merge_eval_infos(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One eval_info from `lerobot-eval` runs over disjoint environments: per-task entries concatenated
    (sorted by environment) and the overall success and reward recomputed over all episodes."""
    per_task = sorted((e for p in parts for e in p["per_task"]), key=lambda e: int(e["task_id"]))
    successes = [float(x) for e in per_task for x in e["metrics"]["successes"]]
    rewards = [float(x) for e in per_task for x in e["metrics"]["sum_rewards"]]
    return {
        "per_task": per_task,
        "overall": {
            "pc_success": 100 * sum(successes) / max(1, len(successes)),
            "avg_sum_reward": sum(rewards) / max(1, len(rewards)),
            "n_episodes": len(successes),
            "eval_s": max(p["overall"].get("eval_s", 0.0) for p in parts),
        },
    }


def plot_results(results: dict[str, Any], path: Path) -> None:
    """Bar chart of per-environment success for each K, with the mean ± std in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(6, 0.35 * max(s["n_envs"] for s in results["shots"].values())), 3.5))
    width = 0.8 / len(results["shots"])
    for i, (shots, summary) in enumerate(sorted(results["shots"].items(), key=lambda kv: int(kv[0]))):
        envs = list(summary["per_env"])
        rates = [100 * summary["per_env"][e]["success_rate"] for e in envs]
        ax.bar(
            [j + i * width for j in range(len(envs))],
            rates,
            width,
            label=f"K={shots}: {format_mean_std(summary)}",
        )
        ax.set_xticks([j + 0.4 - width / 2 for j in range(len(envs))], envs, rotation=90, fontsize=7)
    ax.set_ylabel("success (%)")
    ax.set_xlabel(f"{results.get('split', 'novel')} environment")
    ax.set_ylim(0, 100)
    ax.set_title(f"{results['task']} · demos: {results['demo_root']}", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="scan-fewshot-eval", description=__doc__.splitlines()[0])
    p.add_argument("--policy-path", required=True, type=Path, help="a pretrained_model folder")
    p.add_argument("--task", default="ScanPickPlace-v0", choices=sorted(NUM_STAGES))
    p.add_argument("--demo-root", required=True, type=Path, help="LeRobotDataset of novel-env demos")
    p.add_argument("--demo-repo-id", default=None)
    p.add_argument("--split", default="novel", choices=["base", "novel"])
    p.add_argument("--shots", type=int, nargs="+", default=[1, 5])
    p.add_argument("--env-indices", default="all", help='"all" or e.g. "0-7,12"')
    p.add_argument("--episodes-per-env", type=int, default=20, help="trials per environment (paper: 20)")
    p.add_argument("--batch-size", type=int, default=1, help="parallel envs per lerobot-eval batch")
    p.add_argument("--workers", type=int, default=1, help="parallel lerobot-eval processes (one per core)")
    p.add_argument("--seed", type=int, default=1000, help="seeds the trials and the choice of demos")
    p.add_argument("--max-episode-steps", type=int, default=100, help="trial length limit (paper: 100)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--swap-demos", action="store_true", help="condition each env on its reverse env's demos")
    p.add_argument(
        "--trained-weights",
        action="store_true",
        help="evaluate the trained weights of a checkpoint trained with --policy.ema_decay, not their EMA",
    )
    p.add_argument(
        "--render-size",
        type=int,
        default=64,
        help="side of the rollout videos; at the policy's image size (64) the frames are its "
        "front-camera observations, free; another size renders every step of those trials again",
    )
    p.add_argument(
        "--videos-per-env",
        type=int,
        default=2,
        help="rollout videos of each env's first trials (lerobot-eval's own: 10); their frames are most of "
        "a state-track meta-test's time",
    )
    p.add_argument(
        "--scenes",
        default="pair",
        choices=list(SCENE_MODES),
        help="pair: each trial's scene keyed on the env's bowl pair (default); shared: trial i of every "
        "env starts from one scene (runs before the pair keying)",
    )
    p.add_argument(
        "--cube-rgba",
        type=float,
        nargs=4,
        default=None,
        metavar=("R", "G", "B", "A"),
        help="a diagnostic, not a meta-test: the cube painted this colour instead of the split's (e.g. the "
        "base split's red, 0.85 0.1 0.1 1, on novel envs); scan-table leaves such runs out",
    )
    p.add_argument(
        "--full-episodes",
        action="store_true",
        help="play every trial to its time limit; by default a trial ends, failed, once the cube rests in "
        "the distractor bowl or fell off the table (the same outcomes, fewer steps: docs/design.md)",
    )
    p.add_argument("--output-dir", type=Path, default=Path("outputs/fewshot_eval"))
    return p


def results_head(
    run: FewShotRun, provenance: dict[str, Any], swapped_demos: bool, **extra: Any
) -> dict[str, Any]:
    """What a results.json says of the run before its per-K summaries (``shots``, empty here); ``extra``
    (a caller's own fields) comes after the provenance."""
    return {
        "task": run.task,
        "policy_path": str(run.policy_path),
        "demo_root": str(run.demo_root),
        "split": run.split,
        "episodes_per_env": run.episodes_per_env,
        "seed": run.seed,
        "swapped_demos": swapped_demos,
        "trained_weights": run.trained_weights,
        "scenes": run.scenes,
        "cube_rgba": run.cube_rgba,
        "end_on_failure": run.end_on_failure,
        **provenance,
        **extra,
        "shots": {},
    }


def summarize_shots(info: dict[str, Any], task: str, split: str) -> dict[str, Any]:
    """One K's entry of results.json: the paper's numbers of an eval_info, split by target slot too."""
    summary = summarize_eval_info(info, NUM_STAGES[task])
    summary["success_by_slot"] = by_slot(summary, split)
    return summary


def by_slot(summary: dict[str, Any], split: str) -> dict[str, float]:
    """Mean success over the environments whose target sits in the front and in the rear slot."""
    rates: dict[str, list[float]] = {"front": [], "rear": []}
    for env, entry in summary["per_env"].items():
        rates[get_environment(split, int(env)).target_slot].append(entry["success_rate"])
    return {slot: sum(r) / len(r) for slot, r in rates.items() if r}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    env_indices = list(parse_env_indices(args.env_indices, len(ENVIRONMENTS[args.split])))
    try:  # before any process starts: one line naming the problem, exit 2
        if args.videos_per_env < 0:
            raise ValueError(f"--videos-per-env must be >= 0, not {args.videos_per_env}")
        config = check_checkpoint(args.policy_path, EVALUATED_TYPES)
        if args.trained_weights and config["type"] not in POLICY_TYPES:
            raise ValueError(f"--trained-weights is for our policies' EMA; a {config['type']!r} has none.")
        demo_envs = env_indices
        if args.swap_demos:  # each environment is conditioned on its reverse's demos
            demo_envs = [reverse_environment(get_environment(args.split, i)).index for i in env_indices]
        check_demos(config, args.demo_root, args.task, args.split, demo_envs, max(args.shots))
    except ValueError as e:
        print(f"scan-fewshot-eval: error: {e}", file=sys.stderr)
        return 2
    provenance = result_provenance(args.policy_path, args.demo_root, args.trained_weights)
    if args.swap_demos:
        args.demo_root = write_swapped_demos(
            args.demo_root, args.output_dir / "swapped_demos", args.task, args.split
        )
    run = FewShotRun.from_args(
        args,
        env_indices,
        demo_repo_id=args.demo_repo_id,
        workers=max(1, args.workers),
        trained_weights=args.trained_weights,
        scenes=args.scenes,
        cube_rgba=args.cube_rgba,
        end_on_failure=not args.full_episodes,
    )
    results = results_head(run, provenance, args.swap_demos)
    for shots in args.shots:
        try:
            info = run.run(shots, args.output_dir / f"k{shots}")
        except ValueError as e:
            print(f"scan-fewshot-eval: error: {e}", file=sys.stderr)
            return 2
        except subprocess.CalledProcessError as e:  # its own output is above; nothing was kept of this K
            print(
                f"scan-fewshot-eval: error: a lerobot-eval worker of K={shots} exited with {e.returncode}; "
                "rerun the same command to redo this K (finished ones are kept)",
                file=sys.stderr,
            )
            return 1
        summary = results["shots"][str(shots)] = summarize_shots(info, args.task, args.split)
        stages = ", ".join(f"{100 * s:.1f}%" for s in summary["stage_success_mean"])
        print(
            f"[scan-fewshot-eval] K={shots}: success {format_mean_std(summary)} over {summary['n_envs']} "
            f"envs ({summary['n_episodes']} episodes); stages reached: {stages}; by target slot: "
            + ", ".join(f"{slot} {100 * r:.1f}%" for slot, r in summary["success_by_slot"].items())
        )
    write_json_atomic(args.output_dir / "results.json", results)
    plot_results(results, args.output_dir / "results.png")
    print(f"[scan-fewshot-eval] wrote {args.output_dir / 'results.json'} and results.png")
    return 0


cli = exit_without_teardown(main)  # the console script (see lerobot_scan.protocol.cli)


if __name__ == "__main__":
    cli()
