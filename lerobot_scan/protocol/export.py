"""`scan-export`: turn a `lerobot-train` checkpoint into a self-contained, hub-style policy folder.

The folder keeps what `from_pretrained` and `lerobot-eval --policy.path=...` read (config.json,
model.safetensors, the processor files) and drops what ties it to the training machine: `train_config.json`
(dataset paths, output dir) and the training demo dataset in config.json (`demo_root`, `demo_repo_id`:
demonstrations are given at evaluation, `--policy.demo_root=...`). A model card README.md states the training
data, command and meta-test result given with ``--card-json``.

    scan-export outputs/recipe_pp/train/checkpoints/003500/pretrained_model checkpoints/scan_pp_cpu \\
        --card-json results/recipe_pp/card.json
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

KEPT = ("config.json", "model.safetensors")


def model_card(config: dict[str, Any], card: dict[str, Any]) -> str:
    """Markdown model card (Hugging Face front matter + what a user needs to run and judge the policy)."""
    lines = [
        "---",
        "library_name: lerobot",
        "tags: [robotics, lerobot, few-shot-imitation, scan]",
        "license: apache-2.0",
        "---",
        "",
        f"# {card.get('title', config['type'])}",
        "",
        card.get("summary", ""),
        "",
        "## Use",
        "",
        "```bash",
        "lerobot-eval --policy.path=<this folder> --policy.device=cpu "
        "--policy.demo_root=<demo dataset of the target environments> --policy.n_demos=5 \\",
        f"  --env.type=scan --env.task={card.get('task', 'ScanPickPlace-v0')} --env.split=novel "
        + ("--env.obs_type=state " if config.get("obs_type") == "state" else "")
        + "--eval.batch_size=1 --eval.use_async_envs=false",
        "```",
        "",
    ]
    for title in ("training data", "training command", "meta-test"):
        if title in card:
            lines += [f"## {title.capitalize()}", "", str(card[title]), ""]
    return "\n".join(lines)


def export(src: Path, dst: Path, card: dict[str, Any]) -> Path:
    if not (src / "config.json").exists() or not (src / "model.safetensors").exists():
        raise ValueError(f"{src} is not a pretrained_model folder (needs config.json and model.safetensors)")
    partial = dst.with_name(dst.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    for path in src.iterdir():
        if path.name in KEPT or path.name.startswith("policy_"):  # processors: policy_*.json/.safetensors
            shutil.copy2(path, partial / path.name)
    config = json.loads((partial / "config.json").read_text())
    config["demo_root"] = config["demo_repo_id"] = None
    (partial / "config.json").write_text(json.dumps(config, indent=4) + "\n")
    (partial / "README.md").write_text(model_card(config, card))
    shutil.rmtree(dst, ignore_errors=True)
    partial.rename(dst)
    return dst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="scan-export", description=__doc__.splitlines()[0])
    p.add_argument("src", type=Path, help="a pretrained_model folder written by lerobot-train")
    p.add_argument("dst", type=Path)
    p.add_argument(
        "--card-json", type=Path, default=None, help="title, summary, training data, ... for README"
    )
    args = p.parse_args(argv)
    card = json.loads(args.card_json.read_text()) if args.card_json else {}
    try:
        print(f"[scan-export] wrote {export(args.src, args.dst, card)}")
    except ValueError as e:
        print(f"scan-export: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
