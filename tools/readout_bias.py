"""Where an image policy's cameras put the objects: its own auxiliary read-out (trained with it, on base
playouts; `lerobot_scan/policies/common/readout.py`) applied to the frames of datasets, against the
recorded `observation.environment_state`. Per dataset, stage (0: before the grasp, 1: carrying the cube) and
position, the signed error (bias) and the mean absolute error in cm: a bias that appears on novel bowls and
not on base ones is a generalisation gap of the visual heads, not of the actor. And per bowl (``by_bowl``),
the planar error of its own position over the frames it stands in: a bowl the cameras cannot find.

    python tools/readout_bias.py --policy-path checkpoints/scan_pp_image \\
        --dataset novel=data/images/pp_novel_panda_probe \\
        --dataset base=data/images/pp_base_panda_dart_random_cubes --episodes 224 \\
        --out results/image_track/random_cubes/readout_bias.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from success_by_bowl import bowl_name  # tools/ is on sys.path when run

import lerobot_scan
from gym_scan.bowls import BOWLS
from gym_scan.dataset import ENV_STATE_KEY

PLANAR = ("_x", "_y")  # the heights are constant; x and y are what a placement needs
SLOTS = ("front", "rear")


def readout_errors(policy, pre, root: Path, episodes: int, batch_size: int) -> dict[str, np.ndarray]:
    """Per frame: the stage and the read-out's error (prediction - truth, m) of every planar position."""
    info = json.loads((root / "meta" / "info.json").read_text())
    names = info["features"][ENV_STATE_KEY]["names"]
    total = info["total_episodes"]
    chosen = sorted({int(i) for i in np.linspace(0, total - 1, min(episodes, total)).round()})
    dataset = LeRobotDataset(f"local/{root.name}", root=root, episodes=chosen, video_backend="pyav")
    readout = policy.state_readout
    dims = [names[i] for i in readout.index.tolist()]
    keep = [j for j, name in enumerate(dims) if name.endswith(PLANAR)]
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=0)
    errors, stages, colours = [], [], []
    rgb = {slot: [names.index(f"{slot}_bowl_{c}") for c in "rgb"] for slot in SLOTS}
    with torch.inference_mode():
        for batch in loader:
            colours.append(np.stack([batch[ENV_STATE_KEY][:, rgb[slot]].numpy() for slot in SLOTS], axis=1))
            truth = batch[ENV_STATE_KEY][:, readout.index].float()
            emb_p, emb_crp = policy._encode_playout(pre(dict(batch)), flat=lambda x: x)
            pred = readout.linear(torch.cat([emb_p, emb_crp], dim=-1)) * readout.scale + readout.loc
            errors.append((pred - truth)[:, keep].numpy())
            stages.append(batch["stage"].long().numpy().reshape(-1))
    kept = [dims[j] for j in keep]
    return {
        "names": kept,
        "error": np.concatenate(errors),
        "stage": np.concatenate(stages),
        "bowl_rgb": np.concatenate(colours),  # (frames, slot, 3): the bowl in each slot, by its colour
    }


def summarise(result: dict[str, np.ndarray]) -> dict[str, dict[str, dict[str, float]]]:
    out = {}
    for stage in sorted(set(result["stage"].tolist())):
        rows = result["error"][result["stage"] == stage]
        out[f"stage {stage}"] = {
            name: {
                "frames": len(rows),
                "bias_cm": 100 * float(rows[:, j].mean()),
                "mae_cm": 100 * float(np.abs(rows[:, j]).mean()),
            }  # fmt: skip
            for j, name in enumerate(result["names"])
        }
    return out


def bowl_names(rgb: np.ndarray) -> list[str]:
    """The bowl of each (r, g, b) row: the split's bowl of nearest colour (every bowl's colour is its own)."""
    bowls = [b for split in BOWLS.values() for b in split]
    table = np.array([b.rgba[:3] for b in bowls])
    nearest = np.abs(rgb[:, None, :] - table[None]).sum(-1).argmin(1)
    return [bowl_name(bowls[i]) for i in nearest]


def summarise_by_bowl(result: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per bowl: the read-out's mean absolute error (cm) of its own planar position, over every frame in which
    it stands in either slot: a bowl the cameras cannot find has a large error whatever its slot."""
    out: dict[str, list[np.ndarray]] = {}
    for k, slot in enumerate(SLOTS):
        cols = [result["names"].index(f"{slot}_bowl{axis}") for axis in PLANAR]
        dist = np.hypot(*result["error"][:, cols].T)
        for name, d in zip(bowl_names(result["bowl_rgb"][:, k]), dist, strict=True):
            out.setdefault(name, []).append(d)
    return {name: {"frames": len(d), "mae_cm": 100 * float(np.mean(d))} for name, d in sorted(out.items())}


def main() -> None:
    lerobot_scan.register()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy-path", type=Path, required=True)
    p.add_argument("--dataset", action="append", required=True, help="NAME=ROOT (repeatable)")
    p.add_argument("--episodes", type=int, default=224, help="episodes per dataset, spread over it")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--out", type=Path, default=None, help="write the summary as JSON here")
    args = p.parse_args()
    torch.set_num_threads(1)
    config = json.loads((args.policy_path / "config.json").read_text())
    policy = get_policy_class(config["type"]).from_pretrained(args.policy_path).eval()
    if policy.state_readout is None:
        raise SystemExit(f"{args.policy_path} has no auxiliary read-out (trained with aux_state_weight=0)")
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(args.policy_path))
    summary = {"policy_path": str(args.policy_path), "datasets": {}}
    for spec in args.dataset:
        name, root = spec.split("=", 1)
        errors = readout_errors(policy, pre, Path(root), args.episodes, args.batch_size)
        result = summarise(errors)
        by_bowl = summarise_by_bowl(errors)
        summary["datasets"][name] = {"root": root, **result, "by_bowl": by_bowl}
        for stage, dims in result.items():
            cells = ", ".join(f"{d} {v['bias_cm']:+.1f}/{v['mae_cm']:.1f}" for d, v in dims.items())
            print(f"{name} {stage} (bias/MAE cm): {cells}", flush=True)
        cells = ", ".join(f"{bowl} {v['mae_cm']:.1f}" for bowl, v in by_bowl.items())
        print(f"{name} by bowl (planar error of its position, cm): {cells}", flush=True)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
