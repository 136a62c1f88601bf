"""Overlay the closed-loop validation curves (`scan-checkpoint-eval`'s ``val/curve.json``) of several training
runs, e.g. a recipe with and without the weights' EMA, on one figure plus a JSON of the plotted points.

    .venv/bin/python tools/compare_curves.py outputs/state_track/ppp_same/train_scan \\
        outputs/state_track/ppp_same_ema/train_scan --labels "no EMA" "EMA 0.999" \\
        --out results/state_track/ppp/ema_same_expert
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", type=Path, nargs="+", help="training run folders (with val/curve.json)")
    p.add_argument("--labels", nargs="+", help="one per run (default: the folder names)")
    p.add_argument("--set", default=None, help="validation set to plot (default: each curve's first)")
    p.add_argument("--success-only", action="store_true", help="leave the first-stage curves out")
    p.add_argument(
        "--paired", action="store_true", help="runs come in pairs (e.g. without, with EMA): one colour each"
    )
    p.add_argument("--out", type=Path, required=True, help="writes OUT.png and OUT.json")
    args = p.parse_args()
    labels = args.labels or [str(run) for run in args.runs]
    if len(labels) != len(args.runs):
        p.error(f"--labels: {len(labels)} given for {len(args.runs)} runs")

    fig, ax = plt.subplots(figsize=(6, 3.5))
    record = {}
    for i, (run, label) in enumerate(zip(args.runs, labels, strict=True)):
        path = run / "val" / "curve.json"
        if not path.exists():
            p.error(f"{path} does not exist: run scan-checkpoint-eval on {run} first")
        curve = json.loads(path.read_text())
        name = args.set or next(iter(curve["sets"]))
        rows = curve["rows"]
        steps = [r["step"] for r in rows]
        success = [100 * r["sets"][name]["success_mean"] for r in rows]
        first = [100 * r["sets"][name]["stage_success_mean"][0] for r in rows]
        colour, style = (f"C{i // 2}", "o:" if i % 2 == 0 else "o-") if args.paired else (f"C{i}", "o-")
        name_success = label if args.success_only else f"{label}: success"
        ax.plot(steps, success, style, color=colour, label=name_success)
        if not args.success_only:
            ax.plot(steps, first, "x--", color=colour, alpha=0.6, label=f"{label}: first stage")
        record[label] = {"run": str(run), "set": name, "episodes_per_env": curve["episodes_per_env"],
                         "env_indices": curve["sets"][name]["env_indices"], "steps": steps,
                         "success": success, "first_stage": first}  # fmt: skip
    ax.set_xlabel("training step")
    ax.set_ylabel("success, % of validation episodes" if args.success_only else "% of validation episodes")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out.with_suffix(".png"), dpi=120)
    args.out.with_suffix(".json").write_text(json.dumps(record, indent=2))
    print(f"wrote {args.out.with_suffix('.png')} and .json")


if __name__ == "__main__":
    main()
