"""`scan-visualize`: the paper's figures for one playout (Figures "Attention maps of SCAN" and "t-SNE of SCAN
contexts", supplementary Figures 6-7).

Plays one seeded trial of a trained SCAN policy in one environment through LeRobot's own `rollout` (the
function `lerobot-eval` uses), conditioned on K demonstrations from a demo dataset, and records at every step
the stage conscious attention over each demo's frames and the K contexts. Writes into `--output-dir`:

- `attention.png`: one heat map per demo (rows: playout steps, columns: demo frames), with the stage of each
  playout step and demo frame as colour bars, as in the paper;
- `tsne.png`: t-SNE of the contexts, plotted against time (x, y, t), one marker per demo;
- `rollout.mp4`: the playout; `attention.json`: the raw attention, stages and outcome.

A TANet policy works too (the paper's Figure "Attention in extremely length-biased case" compares the two):
its global attention runs over one sequence fused across the demos at each absolute timestamp, so it gives
one map and no per-demo contexts (no t-SNE).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gym_scan.bowls import get_environment
from gym_scan.render_demo import write_mp4
from lerobot_scan.protocol.cli import exit_without_teardown
from lerobot_scan.protocol.preflight import check_checkpoint, check_demos
from lerobot_scan.protocol.report import write_json_atomic
from lerobot_scan.protocol.swap import TASK_OF_GYM_ID

STAGE_COLOURS = [
    "#9e9e9e",
    "#e53935",
    "#1e88e5",
    "#43a047",
]  # before pick, after pick, after place, after push


def record_playout(
    policy_path: Path,
    task: str,
    split: str,
    env_index: int,
    demo_root: Path,
    demo_repo_id: str | None,
    n_demos: int,
    seed: int,
    max_episode_steps: int = 100,
) -> dict[str, Any]:
    """Run one trial with LeRobot's `rollout` and collect attention, contexts, frames and stages."""
    from lerobot.configs import PreTrainedConfig
    from lerobot.envs.factory import make_env, make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.scripts.lerobot_eval import rollout

    import lerobot_scan
    from lerobot_scan.envs.configs import ScanEnvConfig
    from lerobot_scan.policies.common.demos import subsample_indices

    lerobot_scan.register()  # every policy type, for PreTrainedConfig.from_pretrained
    cfg = PreTrainedConfig.from_pretrained(policy_path)
    if not hasattr(cfg, "n_demos"):
        raise ValueError(f"{policy_path} holds a {cfg.type!r} policy, not a demo-conditioned one.")
    cfg.pretrained_path = str(policy_path)
    cfg.device = "cpu"
    cfg.n_demos, cfg.demo_root, cfg.demo_seed = n_demos, str(demo_root), seed
    cfg.demo_repo_id = demo_repo_id or cfg.demo_repo_id
    env_cfg = ScanEnvConfig(
        task=task,
        split=split,
        env_indices=[env_index],
        max_episode_steps=max_episode_steps,
        obs_type="state" if getattr(cfg, "obs_type", "images") == "state" else "pixels_agent_pos",
    )
    envs = make_env(env_cfg, n_envs=1, use_async_envs=False)
    env = envs[task][env_index]
    policy = make_policy(cfg=cfg, env_cfg=env_cfg)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=cfg,
        pretrained_path=str(policy_path),
        preprocessor_overrides={"device_processor": {"device": "cpu"}},
    )
    env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=cfg)

    steps: list[dict[str, np.ndarray]] = []
    frames: list[np.ndarray] = []

    def on_action(p) -> None:
        extras = next(iter(p.last_extras.values()), {})
        if "attention" in extras:
            keys = [k for k in ("attention", "contexts") if k in extras]
            steps.append({k: extras[k][0].detach().cpu().numpy() for k in keys})

    with torch.no_grad():
        data = rollout(
            env,
            policy,
            env_pre,
            env_post,
            preprocessor,
            postprocessor,
            seeds=[seed],
            render_callback=lambda e: frames.append(e.call("render")[0]),
            predicted_latents_callback=on_action,
        )
    task_description = env.call("task_description")[0]
    env.close()
    if not steps:
        raise ValueError(f"The {cfg.type!r} policy exposes no attention; scan-visualize needs SCAN or TANet.")

    done = data["done"][0].numpy()
    length = int(np.argmax(done)) + 1 if done.any() else len(done)
    playout_stages = np.cumsum(data["reward"][0].numpy()[:length]).astype(int)
    playout_stages = np.concatenate(
        [[0], playout_stages[:-1]]
    )  # stage in progress when the action was chosen
    bank = policy.demo_bank
    demos = []
    for ep in bank.eval_demos(task_description, n_demos, seed):
        start = bank.dataset.meta.episodes[ep]["dataset_from_index"]
        end = bank.dataset.meta.episodes[ep]["dataset_to_index"]
        rel = subsample_indices(end - start, cfg.max_demo_frames, getattr(cfg, "demo_stride", None))
        stage = bank.dataset.hf_dataset.select_columns(["stage"])[(start + rel).tolist()]["stage"]
        demos.append({"episode": int(ep), "frame_index": rel.tolist(), "stage": [int(s) for s in stage]})
    attention = [s["attention"] for s in steps[:length]]
    if attention[0].ndim == 1:
        # TANet attends over one sequence fused across the demos at each absolute timestamp: one map, whose
        # columns are the timestamps, with the stage bar of the first demo.
        stride = getattr(cfg, "demo_stride", None) or 1
        n = attention[0].shape[0]
        first = demos[0]["stage"]
        demos = [{"episode": "fused", "frame_index": [j * stride for j in range(n)],
                  "stage": [first[min(j, len(first) - 1)] for j in range(n)]}]  # fmt: skip
        attention = [a[None] for a in attention]
    return {
        "policy_type": cfg.type,
        "task": task,
        "task_description": task_description,
        "env_index": env_index,
        "seed": seed,
        "success": bool(data["success"][0, :length].any()),
        "length": length,
        "playout_stage": playout_stages.tolist(),
        "demos": demos,
        "attention": [a.tolist() for a in attention],
        "contexts": np.stack([s["contexts"] for s in steps[:length]]) if "contexts" in steps[0] else None,
        "frames": frames[: length + 1],
    }


def plot_attention(rec: dict[str, Any], path: Path) -> None:
    """One heat map per demo: rows = playout steps, columns = (subsampled) demo frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    stage_cmap = ListedColormap(STAGE_COLOURS)
    k = len(rec["demos"])
    fig, axes = plt.subplots(1, k, figsize=(max(2.6 * k, 5.0), 4.2), squeeze=False)
    attention = np.array(rec["attention"])  # (T, K, L)
    for i, (ax, demo) in enumerate(zip(axes[0], rec["demos"], strict=True)):
        n = len(demo["frame_index"])
        # Scale from 0 to at least twice the uniform weight, so flat (uninformative) attention looks dark.
        vmax = max(float(attention[:, i, :n].max()), 2.0 / n)
        ax.imshow(attention[:, i, :n], aspect="auto", cmap="magma", vmin=0, vmax=vmax, interpolation="none")
        ax.imshow(np.array(demo["stage"])[None], extent=(-0.5, n - 0.5, -1.5, -0.5), cmap=stage_cmap,
                  vmin=0, vmax=3, aspect="auto")  # fmt: skip
        ax.imshow(np.array(rec["playout_stage"])[:, None], extent=(-1.5, -0.5, len(attention) - 0.5, -0.5),
                  cmap=stage_cmap, vmin=0, vmax=3, aspect="auto")  # fmt: skip
        ax.set_xlim(-1.5, n - 0.5)
        ax.set_ylim(len(attention) - 0.5, -1.5)
        ax.set_yticks(range(0, len(attention), max(1, len(attention) // 10)))
        ax.set_xticks(
            range(0, n, max(1, n // 5)), [demo["frame_index"][j] for j in range(0, n, max(1, n // 5))]
        )
        ax.set_xlabel(
            "fused demos, timestamp"
            if demo["episode"] == "fused"
            else f"demo {i} (episode {demo['episode']}) frame"
        )
        if i == 0:
            ax.set_ylabel("playout step")
    outcome = "success" if rec["success"] else "failure"
    name = {"scan": "SCAN", "tanet": "TANet"}.get(rec.get("policy_type", "scan"), rec.get("policy_type"))
    title = f"{name} attention · {rec['task']} env {rec['env_index']} · {outcome} in {rec['length']} steps"
    legend = "colour bars: stages completed (grey 0, red 1, blue 2, green 3)"
    fig.suptitle(f"{title}\n{legend}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_tsne(rec: dict[str, Any], path: Path, seed: int = 0) -> None:
    """t-SNE of the contexts c^{d_i} of every playout step and demo, drawn over time as in the paper."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.manifold import TSNE

    contexts = rec["contexts"]  # (T, K, H)
    t, k, h = contexts.shape
    points = TSNE(
        perplexity=min(30.0, max(2.0, (t * k - 1) / 3)), random_state=seed, init="pca"
    ).fit_transform(contexts.reshape(t * k, h))
    points = points.reshape(t, k, 2)
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    colours = [STAGE_COLOURS[s] for s in rec["playout_stage"]]
    for i, marker in zip(range(k), "o^sDvP*X", strict=False):
        ax.scatter(points[:, i, 0], points[:, i, 1], np.arange(t), c=colours, marker=marker, s=14,
                   label=f"demo {i}")  # fmt: skip
    ax.set_xlabel("t-SNE x")
    ax.set_ylabel("t-SNE y")
    ax.set_zlabel("playout step")
    ax.legend(fontsize=7)
    ax.set_title("contexts per demo over time (colour: stage of the playout)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="scan-visualize", description=__doc__.splitlines()[0])
    p.add_argument("--policy-path", required=True, type=Path)
    p.add_argument("--demo-root", required=True, type=Path)
    p.add_argument("--demo-repo-id", default=None)
    p.add_argument("--task", default="ScanPickPlace-v0", choices=sorted(TASK_OF_GYM_ID))
    p.add_argument("--split", default="novel", choices=["base", "novel"])
    p.add_argument("--env-index", type=int, default=0)
    p.add_argument("--n-demos", type=int, default=5)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--max-episode-steps", type=int, default=100)
    p.add_argument("--output-dir", type=Path, default=Path("outputs/visualize"))
    args = p.parse_args(argv)
    try:  # before the policy loads: one line naming the problem, exit 2
        config = check_checkpoint(args.policy_path)
        get_environment(args.split, args.env_index)
        check_demos(config, args.demo_root, args.task, args.split, [args.env_index], args.n_demos)
    except ValueError as e:
        print(f"scan-visualize: error: {e}", file=sys.stderr)
        return 2

    rec = record_playout(args.policy_path, args.task, args.split, args.env_index, args.demo_root,
                         args.demo_repo_id, args.n_demos, args.seed, args.max_episode_steps)  # fmt: skip
    out = args.output_dir
    out.mkdir(parents=True, exist_ok=True)
    plot_attention(rec, out / "attention.png")
    if rec["contexts"] is not None:  # TANet has no per-demo contexts
        plot_tsne(rec, out / "tsne.png", seed=args.seed)
    write_mp4(out / "rollout.mp4", rec["frames"], fps=10)
    payload = {k: v for k, v in rec.items() if k not in ("frames", "contexts")}
    write_json_atomic(out / "attention.json", payload)
    print(f"[scan-visualize] {'success' if rec['success'] else 'failure'} in {rec['length']} steps; wrote "
          f"{out}/attention.png, {'tsne.png, ' if rec['contexts'] is not None else ''}rollout.mp4, "
          "attention.json")  # fmt: skip
    return 0


cli = exit_without_teardown(main)  # the console script (see lerobot_scan.protocol.cli)


if __name__ == "__main__":
    cli()
