"""Perception probe: the error (cm) with which a policy's visual encoders localise the cube and the bowls.

Labels come from ``observation.environment_state`` (every ``gym-scan-collect`` dataset records it). Episodes
are split by index: every ``--holdout``-th episode is held out, the rest fit the read-out. Two modes:

- ``--policy-path CKPT``: the checkpoint's own encoders, frozen (eval mode: no dropout), with a linear
  read-out fit by ridge regression on the training episodes.
- fresh (default): the visual heads the policy config builds (``--preset``, ``--trunk``, ``--image-size``,
  ``--dropout``) and a linear read-out, trained end to end on the labels for ``--steps`` Adam steps. This is
  what the architecture can learn from a direct label, an upper bound on what the action loss teaches it.

The peer, measured in the same run, is predicting the training mean. Cube errors are over the frames in
which the cube rests where the episode placed it (before the grasp: what the policy must see to grasp);
bowl errors are over all frames. A grasp needs about 1 cm:

    .venv/bin/python benchmarks/perception.py --root data/pp_base_panda --repo-id local/scan_pp_base_panda
    .venv/bin/python benchmarks/perception.py --root ... --repo-id ... --policy-path CKPT/pretrained_model
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.utils.constants import OBS_STATE
from torch import Tensor, nn

from gym_scan.dataset import ENV_STATE_KEY
from gym_scan.scene import CUBE_REGION
from lerobot_scan.policies.common.config import PRESETS
from lerobot_scan.policies.common.visual import POOLINGS, VisualHead, random_shift

TARGETS = {"cube": ("cube_x", "cube_y"), "front bowl": ("front_bowl_x", "front_bowl_y"),
           "rear bowl": ("rear_bowl_x", "rear_bowl_y")}  # fmt: skip
CAMERAS = {"front": "observation.images.front", "crop": "observation.images.crop"}
DEPTH = "observation.images.depth"
NEAR_M = 0.05  # "near" frames: the TCP within 5 cm (xy) of the resting cube, the final approach of a grasp
# "by the bowls": the resting cube in the quarter of its region nearest the bowls, where image SCAN fails
BY_BOWLS_Y = CUBE_REGION.high[1] - (CUBE_REGION.high[1] - CUBE_REGION.low[1]) / 4


def load(root: Path, repo_id: str) -> dict[str, Tensor | np.ndarray]:
    """Every frame of the dataset: uint8 images, the target labels (m), episode index, resting-cube mask and
    near mask (resting, TCP within ``NEAR_M`` of the cube in xy) and by-the-bowls mask (resting, cube y above
    ``BY_BOWLS_Y``)."""
    ds = LeRobotDataset(repo_id, root=root)
    names = ds.meta.features[ENV_STATE_KEY]["names"]
    cols = [names.index(n) for pair in TARGETS.values() for n in pair]
    z = names.index("cube_z")
    frames: dict[str, list[Tensor]] = {
        key: [] for key in (*CAMERAS.values(), DEPTH) if key in ds.meta.features
    }
    states, tcps, episodes = [], [], []
    for i in range(len(ds)):
        item = ds[i]
        for key, out in frames.items():
            image = item[key] if key != DEPTH else item[key][:1]
            out.append((image * 255).round().to(torch.uint8))
        states.append(item[ENV_STATE_KEY].numpy())
        tcps.append(item[OBS_STATE][:2].numpy())
        episodes.append(int(item["episode_index"]))
    state, episode = np.stack(states), np.array(episodes)
    first_z = {e: state[episode == e][0, z] for e in np.unique(episode)}
    resting = np.abs(state[:, z] - np.array([first_z[e] for e in episode])) < 0.005
    data: dict[str, Tensor | np.ndarray] = {key: torch.stack(v) for key, v in frames.items()}
    labels = state[:, cols].astype(np.float32)
    near = resting & (np.linalg.norm(np.stack(tcps) - labels[:, :2], axis=1) < NEAR_M)
    by_bowls = resting & (labels[:, 1] > BY_BOWLS_Y)
    data.update(labels=labels, episode=episode, resting=resting, near=near, by_bowls=by_bowls)
    return data


def errors_cm(
    pred: np.ndarray, labels: np.ndarray, resting: np.ndarray, near: np.ndarray, by_bowls: np.ndarray
) -> dict[str, float]:
    """Mean xy distance (cm) per target; the cube over resting frames, and over the near and the
    by-the-bowls ones of those."""
    dist = {name: np.linalg.norm(pred[:, 2 * j : 2 * j + 2] - labels[:, 2 * j : 2 * j + 2], axis=1)
            for j, name in enumerate(TARGETS)}  # fmt: skip
    out = {name: float(100 * (d[resting] if name == "cube" else d).mean()) for name, d in dist.items()}
    for name, mask in (("cube near", near), ("cube by bowls", by_bowls)):
        out[name] = float(100 * dist["cube"][mask].mean()) if mask.any() else float("nan")
    return out


def images(data: dict, camera: str, rows: np.ndarray) -> tuple[Tensor, Tensor | None]:
    rgb = data[CAMERAS[camera]][rows].float() / 255
    depth = data[DEPTH][rows].float() / 255 if camera == "front" and DEPTH in data else None
    return rgb, depth


@torch.no_grad()
def embed(head: VisualHead, data: dict, camera: str, rows: np.ndarray, batch: int = 256) -> np.ndarray:
    head.eval()
    out = []
    for start in range(0, len(rows), batch):
        out.append(head(*images(data, camera, rows[start : start + batch])).numpy())
    return np.concatenate(out)


def ridge(x: np.ndarray, y: np.ndarray, lam: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    mean_x, mean_y = x.mean(0), y.mean(0)
    xc = x - mean_x
    w = np.linalg.solve(xc.T @ xc + lam * len(x) * np.eye(x.shape[1]), xc.T @ (y - mean_y))
    return w, mean_y - mean_x @ w


def probe_frozen(
    head: VisualHead, data: dict, camera: str, train: np.ndarray, test: np.ndarray
) -> np.ndarray:
    w, b = ridge(embed(head, data, camera, train), data["labels"][train])
    return embed(head, data, camera, test) @ w + b


def head_spec(args) -> tuple[str, int]:
    """The fresh heads' trunk and image size: the flags, else the preset's."""
    trunk, size, _ = PRESETS[args.preset]
    return args.trunk or trunk, args.image_size or size


def probe_fresh(args, data: dict, camera: str, train: np.ndarray, test: np.ndarray) -> np.ndarray:
    trunk, size = head_spec(args)
    head = VisualHead(trunk, camera == "front" and DEPTH in data, 128, args.dropout, size, args.pooling)
    readout = nn.Linear(128, data["labels"].shape[1])
    labels = torch.from_numpy(data["labels"])
    loc, scale = labels[train].mean(0), labels[train].std(0) + 1e-6
    optim = torch.optim.Adam([*head.parameters(), *readout.parameters()], lr=args.lr)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for step in range(args.steps):
        rows = rng.choice(train, size=args.batch_size)
        rgb, depth = images(data, camera, rows)
        if args.random_shift:
            x = random_shift(rgb if depth is None else torch.cat([rgb, depth], 1), args.random_shift)
            rgb, depth = x[:, :3], (None if depth is None else x[:, 3:])
        head.train()
        loss = nn.functional.mse_loss(readout(head(rgb, depth)), (labels[rows] - loc) / scale)
        optim.zero_grad()
        loss.backward()
        optim.step()
        if (step + 1) % max(1, args.steps // 10) == 0:
            print(f"  {camera}: step {step + 1}/{args.steps} loss {loss.item():.4f} "
                  f"({time.perf_counter() - start:.0f} s)", flush=True)  # fmt: skip
    with torch.no_grad():
        return (
            readout(torch.from_numpy(embed(head, data, camera, test))).numpy() * scale.numpy() + loc.numpy()
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--root", type=Path, required=True, help="image dataset with environment_state")
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--policy-path", type=Path, default=None, help="probe this checkpoint's encoders")
    parser.add_argument("--holdout", type=int, default=5, help="every n-th episode is held out")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    parser.add_argument("--trunk", default=None)
    parser.add_argument("--image-size", type=int, default=None)
    parser.add_argument("--dropout", type=float, default=0.5)
    parser.add_argument("--pooling", choices=POOLINGS, default="mean")
    parser.add_argument("--random-shift", type=int, default=0)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--cameras", nargs="+", choices=sorted(CAMERAS), default=sorted(CAMERAS))
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--json", type=Path, default=None, help="also write the errors here")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    data = load(args.root, args.repo_id)
    test_mask = data["episode"] % args.holdout == 0
    train, test = np.flatnonzero(~test_mask), np.flatnonzero(test_mask)
    if len(train) == 0 or len(test) == 0:
        raise SystemExit(f"need episodes on both sides of the split (--holdout {args.holdout})")
    labels = data["labels"][test]
    masks = (data["resting"][test], data["near"][test], data["by_bowls"][test])
    results = {
        "mean": errors_cm(np.broadcast_to(data["labels"][train].mean(0), labels.shape), labels, *masks)
    }
    policy = None
    if args.policy_path is not None:
        from lerobot.policies.factory import get_policy_class

        import lerobot_scan

        lerobot_scan.register()  # the policy types, for LeRobot's factories

        kind = json.loads((args.policy_path / "config.json").read_text())["type"]
        policy = get_policy_class(kind).from_pretrained(args.policy_path)
    for camera in args.cameras:
        if CAMERAS[camera] not in data:
            continue
        start = time.perf_counter()
        if policy is not None:
            head = policy.visual_rgbd if camera == "front" else policy.visual_crop
            pred = probe_frozen(head, data, camera, train, test)
        else:
            pred = probe_fresh(args, data, camera, train, test)
        results[camera] = {**errors_cm(pred, labels, *masks), "seconds": time.perf_counter() - start}

    trunk, size = head_spec(args)
    heads = f"{trunk}, {size} px, {args.pooling} pooling, dropout {args.dropout}"
    mode = f"frozen encoders of {args.policy_path}" if policy else f"fresh {heads}, {args.steps} steps"
    n_train, n_test = len(np.unique(data["episode"][train])), len(np.unique(data["episode"][test]))
    print(f"{args.repo_id}: {n_train} training / {n_test} held-out episodes, {len(test)} frames; {mode}")
    columns = (*TARGETS, "cube near", "cube by bowls")
    print(
        f"{'read-out from':<14} " + " ".join(f"{t + ' cm':>14}" for t in columns) + f" {'x mean (cube)':>14}"
    )
    for source, errs in results.items():
        ratio = errs["cube"] / results["mean"]["cube"]
        print(f"{source:<14} " + " ".join(f"{errs[t]:>14.2f}" for t in columns) + f" {ratio:>14.2f}")
    if args.json:
        args.json.write_text(json.dumps({"mode": mode, "errors_cm": results}, indent=2) + "\n")


if __name__ == "__main__":
    main()
