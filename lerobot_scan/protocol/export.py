"""`scan-export`: turn a `lerobot-train` checkpoint into a self-contained, hub-style policy folder.

The folder keeps what `from_pretrained` and `lerobot-eval --policy.path=...` read (config.json,
model.safetensors, the processor files) and drops what ties it to the training machine: `train_config.json`
(dataset paths, output dir) and the training demo dataset in config.json (`demo_root`, `demo_repo_id`:
demonstrations are given at evaluation, `--policy.demo_root=...`). What results need of it (step, training
dataset id, EMA; :mod:`lerobot_scan.protocol.provenance`) goes to `provenance.json`. A checkpoint trained with
``--policy.ema_decay`` is exported with the EMA of its weights as the weights (what it evaluates). A model
card README.md states the training data, command and meta-test result given with ``--card-json``, the
measured meta-test from a ``scan-fewshot-eval`` results.json with ``--results``; ``--push-to-hub ORG/NAME``
uploads the folder.

    scan-export outputs/recipe_pp/train/checkpoints/003500/pretrained_model checkpoints/scan_pp_cpu \\
        --card-json results/recipe_pp/card.json --results results/recipe_pp/test/results.json
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from safetensors.torch import load_file, save_file

from lerobot_scan import checksums
from lerobot_scan.policies.common import card as card_sections
from lerobot_scan.policies.common import ema
from lerobot_scan.protocol.provenance import PROVENANCE_FILE, checkpoint_provenance, portable_init_from

KEPT = ("config.json", "model.safetensors")


def model_card(config: dict[str, Any], card: dict[str, Any], results: dict[str, Any] | None = None) -> str:
    """Markdown model card (Hugging Face front matter + what a user needs to run and judge the policy).
    ``results``: a ``scan-fewshot-eval`` results.json, rendered into the meta-test section."""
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
        card_sections.usage(config, card.get("task"), card.get("env flags")),
        "",
    ]
    for title in ("training data", "training command"):
        if title in card:
            lines += [f"## {title.capitalize()}", "", str(card[title]), ""]
    if results or "meta-test" in card:
        measured = card_sections.meta_test(results) + "\n\n" if results else ""
        lines += ["## Meta-test", "", measured + str(card.get("meta-test", "")), ""]
    return "\n".join(lines)


def export(src: Path, dst: Path, card: dict[str, Any], results: dict[str, Any] | None = None) -> Path:
    if not (src / "config.json").exists() or not (src / "model.safetensors").exists():
        raise ValueError(f"{src} is not a pretrained_model folder (needs config.json and model.safetensors)")
    partial = dst.with_name(dst.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    for path in src.iterdir():
        if path.name in KEPT or path.name.startswith("policy_"):  # processors: policy_*.json/.safetensors
            shutil.copy2(path, partial / path.name)
    provenance = checkpoint_provenance(src)
    provenance["init_from"] = portable_init_from(provenance.get("init_from"))
    config = json.loads((partial / "config.json").read_text())
    # No path of the training machine: the demos are given at evaluation and the folder is its own source.
    config["demo_root"] = config["demo_repo_id"] = config["pretrained_path"] = None
    if config.get("ema_decay", 0) > 0:  # the averaged weights are the policy: bake them in
        weights = partial / "model.safetensors"
        save_file(ema.bake(load_file(weights)), weights, metadata={"format": "pt"})
        config["ema_decay"] = 0.0
    (partial / PROVENANCE_FILE).write_text(json.dumps(provenance, indent=4) + "\n")
    (partial / "config.json").write_text(json.dumps(config, indent=4) + "\n")
    (partial / "README.md").write_text(model_card(config, card, results))
    checksums.write_sums(partial)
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
    p.add_argument(
        "--results", type=Path, default=None, help="a scan-fewshot-eval results.json for the meta-test"
    )
    p.add_argument(
        "--push-to-hub", metavar="REPO_ID", default=None, help="upload the folder as this model repo"
    )
    args = p.parse_args(argv)
    card = json.loads(args.card_json.read_text()) if args.card_json else {}
    try:
        results = json.loads(args.results.read_text()) if args.results else None
        dst = export(args.src, args.dst, card, results)
    except (ValueError, OSError) as e:
        print(f"scan-export: error: {e}", file=sys.stderr)
        return 2
    print(f"[scan-export] wrote {dst}")
    if args.push_to_hub:
        from huggingface_hub import HfApi

        api = HfApi()
        repo_id = api.create_repo(args.push_to_hub, exist_ok=True).repo_id
        url = api.upload_folder(repo_id=repo_id, folder_path=dst, commit_message="scan-export")
        print(f"[scan-export] pushed {dst} to {url}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
