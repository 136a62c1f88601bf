"""Closed-loop trace of one trial: the policy's commands next to the measured TCP and the privileged cube
position, every few steps, to see *how* a checkpoint fails (e.g. where it stops relative to the cube and
whether it ever closes the gripper). Runs the policy exactly as `lerobot-eval` does: LeRobot's observation
conversion, the `scan` env processors, the policy's pre/post-processors and `select_action`.

    .venv/bin/python tools/closed_loop_trace.py --demo-root data/pp_base_ur5e --split base --env-index 0 \\
        --seed 2000 --policy-path outputs/recipe_pp/train/checkpoints/005500/pretrained_model
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from lerobot.envs.factory import make_env_pre_post_processors
from lerobot.envs.utils import preprocess_observation
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

import gym_scan  # noqa: F401  (registers the env ids)
import lerobot_scan
from gym_scan.scenes import SCENE_MODES, scene_seed
from lerobot_scan.envs import ScanEnvConfig


def main() -> None:
    lerobot_scan.register()  # every policy type, for LeRobot's factories
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy-path", type=Path, required=True)
    p.add_argument("--demo-root", type=Path, required=True)
    p.add_argument("--task", default="ScanPickPlace-v0")
    p.add_argument("--split", default="novel")
    p.add_argument("--env-index", type=int, default=0)
    p.add_argument("--seed", type=int, default=1000, help="the trial seed, as scan-fewshot-eval's --seed + i")
    p.add_argument("--demo-seed", type=int, default=1000, help="scan-fewshot-eval's --seed (its demo draw)")
    p.add_argument("--scenes", default="pair", choices=list(SCENE_MODES), help="as in scan-fewshot-eval")
    p.add_argument(
        "--every", type=int, default=3, help="print every n-th step (and every closed-gripper step)"
    )
    p.add_argument("--frames", type=Path, default=None, help="save the cameras at --frame-steps to this PNG")
    p.add_argument("--frame-steps", default="0,6,9,12,18", help="steps shown in --frames")
    p.add_argument(
        "--repaint-target",
        default=None,
        help="an intervention: repaint the target bowl in the scene, not in the demos, 'r,g,b'...",
    )
    p.add_argument("--repaint-from", type=int, default=0, help="...from this step on...")
    p.add_argument(
        "--repaint-cameras",
        default="front,crop",
        help="...as these cameras see it (the others are rendered with the bowl's own colour)",
    )
    p.add_argument("--json", type=Path, default=None, help="write the trial's outcome to this JSON file")
    args = p.parse_args()
    torch.set_num_threads(1)
    frame_steps = [int(t) for t in args.frame_steps.split(",")]
    painted_cameras = args.repaint_cameras.split(",")
    shots: list[tuple[int, np.ndarray, np.ndarray]] = []

    config = json.loads((args.policy_path / "config.json").read_text())
    policy = get_policy_class(config["type"]).from_pretrained(args.policy_path)
    policy.config.demo_root, policy.config.demo_repo_id = str(args.demo_root), "local/demos"
    policy.config.demo_seed = args.demo_seed  # the K demos scan-fewshot-eval conditions the trial on
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(args.policy_path))
    obs_type = "state" if config.get("obs_type") == "state" else "pixels_agent_pos"
    env_cfg = ScanEnvConfig(task=args.task, split=args.split, obs_type=obs_type)
    env_pre, _ = make_env_pre_post_processors(env_cfg, policy.config)
    env = gym.make(args.task, split=args.split, env_index=args.env_index, obs_type=obs_type)
    scan = env.unwrapped
    obs, info = env.reset(seed=scene_seed(scan.environment, args.seed, args.scenes))
    policy.reset()
    print(f"{scan.task_description} (target slot: {scan.environment.target_slot})")
    for t in range(100):  # the registered time limit; the loop also stops at truncation
        if args.repaint_target is not None and t >= args.repaint_from:
            if t == args.repaint_from:
                own_colours = repaint_target_bowl(scan, args.repaint_target)
            if t == args.repaint_from or set(painted_cameras) != set(obs["pixels"]):  # else: env.step's
                obs = observe_repainted(scan, own_colours, painted_cameras)
        batched = {k: {c: v[None] for c, v in obs[k].items()} if isinstance(obs[k], dict) else obs[k][None]
                   for k in obs}  # fmt: skip
        batch = pre(env_pre({**preprocess_observation(batched), "task": [scan.task_description]}))
        with torch.inference_mode():
            action = post(policy.select_action(batch))[0].numpy()
        cube = scan.object_positions()["cube"]
        if args.frames is not None and t in frame_steps and "pixels" in obs:
            shots.append((t, obs["pixels"]["front"], obs["pixels"]["crop"]))
        if t % args.every == 0 or action[3] < 0.5:
            gap = 100 * np.linalg.norm(scan.tcp_pos[:2] - cube[:2])
            print(f"{t:3d} command {np.round(action, 3)} tcp {np.round(scan.tcp_pos, 3)} "
                  f"cube {np.round(cube, 3)} tcp-cube xy {gap:.1f} cm, stage {info['stage']}")  # fmt: skip
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    print(f"success: {info['is_success']}, stages: {info['stages_completed']}")
    positions = scan.object_positions()
    offset = 100 * (scan.tcp_pos[:2] - positions["target_bowl"][:2])
    print(f"end: tcp - target bowl xy {np.round(offset, 1)} cm, tcp z {scan.tcp_pos[2]:.3f}, "
          f"gripper command {action[3]:.2f}, cube - target bowl xy "
          f"{np.round(100 * (positions['cube'][:2] - positions['target_bowl'][:2]), 1)} cm")  # fmt: skip
    if shots:
        save_frames(shots, args.frames, scan.task_description)
    if args.json is not None:
        outcome = {
            "env_index": args.env_index, "seed": args.seed, "policy_path": str(args.policy_path),
            "target": scan.environment.target.colour, "target_slot": scan.environment.target_slot,
            "repaint_target": args.repaint_target, "repaint_from": args.repaint_from,
            "repaint_cameras": args.repaint_cameras if args.repaint_target else None,
            "success": bool(info["is_success"]), "stages_completed": int(info["stages_completed"]),
            "steps": t + 1, "end_tcp_minus_target_cm": np.round(offset, 1).tolist(),
        }  # fmt: skip
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(outcome, indent=1) + "\n")


def repaint_target_bowl(scan: gym.Env, rgb: str) -> np.ndarray:
    """Every geom of the target bowl's body in ``rgb`` ("r,g,b" in 0-1), opaque; the physics is unchanged.
    Returns the geoms' colours before."""
    own_colours = scan.model.geom_rgba.copy()
    body = scan.model.body("target_bowl").id
    geoms = np.flatnonzero(scan.model.geom_bodyid == body)
    scan.model.geom_rgba[geoms] = [*(float(c) for c in rgb.split(",")), 1.0]
    print(f"repainted the target bowl's {len(geoms)} geoms {rgb}")
    return own_colours


def observe_repainted(scan: gym.Env, own_colours: np.ndarray, cameras: list[str]) -> dict:
    """The observation of the current state with the repainted scene in ``cameras`` and the scene's own
    colours in the other cameras (colour changes no depth)."""
    obs = scan._observation()
    if set(cameras) != set(obs["pixels"]):
        painted = scan.model.geom_rgba.copy()
        scan.model.geom_rgba[:] = own_colours
        own = scan._observation()["pixels"]
        scan.model.geom_rgba[:] = painted
        obs["pixels"] = {c: obs["pixels"][c] if c in cameras else own[c] for c in obs["pixels"]}
    return obs


def save_frames(shots: list[tuple[int, np.ndarray, np.ndarray]], path: Path, title: str) -> None:
    """Front (top row) and crop (bottom row) observations of the chosen steps, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(shots), figsize=(1.8 * len(shots), 3.8), squeeze=False)
    for column, (t, front, crop) in enumerate(shots):
        for row, image in enumerate((front, crop)):
            axes[row][column].imshow(image)
            axes[row][column].axis("off")
        axes[0][column].set_title(f"step {t}", fontsize=8)
    fig.suptitle(title, fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
