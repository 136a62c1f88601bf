"""Several meta-tests side by side by target bowl: success per novel bowl as a target (both slots), the bowls
ordered by their colour's luminance, as grouped bars (PNG) beside a JSON of the same numbers. It shows which
bowls each method can place into, e.g. the dark ones of PPP that only SCAN places into.

    python tools/compare_by_bowl.py scan=results/image_track/ppp_task_ema/test_ur5e \\
        tanet=results/image_track/tanet_ppp/test_ur5e --shots 5 --out results/image_track/ppp_by_bowl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from success_by_bowl import bowl_name, split_by_bowl  # noqa: E402  (tools/ is on sys.path when run)

from gym_scan.bowls import BOWLS  # noqa: E402


def luminance(rgb: tuple[float, ...]) -> float:
    """Relative luminance of an sRGB colour in [0, 1] (Rec. 709 weights on the linear values)."""
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb[:3]]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "runs", nargs="+", help="label=eval_dir (a scan-fewshot-eval output with results.json)"
    )
    parser.add_argument("--shots", type=int, default=5)
    parser.add_argument("--out", type=Path, required=True, help="path prefix of the .json and .png")
    args = parser.parse_args()
    runs: dict[str, dict] = {}
    split = None
    for spec in args.runs:
        label, sep, path = spec.partition("=")
        if not sep:
            parser.error(f"{spec!r} is not label=eval_dir")
        results = json.loads((Path(path) / "results.json").read_text())
        if split not in (None, results["split"]):
            parser.error(f"{path} is a meta-test of the {results['split']} split, the others of {split}")
        split = results["split"]
        runs[label] = {"eval_dir": path, "by_target": split_by_bowl(results, args.shots)["by_target"]}
    bowls = sorted(BOWLS[split], key=lambda b: luminance(b.rgba))
    names = [bowl_name(b) for b in bowls]
    table = {
        "shots": args.shots,
        "split": split,
        "bowls": [{"bowl": bowl_name(b), "luminance": round(luminance(b.rgba), 4)} for b in bowls],
        "runs": {
            label: {
                "eval_dir": run["eval_dir"],
                "success": {name: run["by_target"].get(name) for name in names},
            }
            for label, run in runs.items()
        },
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(json.dumps(table, indent=2))
    fig, ax = plt.subplots(figsize=(1.2 * len(bowls) + 2, 3.6))
    width = 0.8 / len(runs)
    for i, (label, run) in enumerate(table["runs"].items()):
        rates = [100 * (run["success"][name] or {"success": 0})["success"] for name in names]  # none: 0
        ax.bar([x + (i - (len(runs) - 1) / 2) * width for x in range(len(bowls))], rates, width, label=label)
    ax.set_xticks(range(len(bowls)), [name.replace(" ", "\n", 1) for name in names], fontsize=8)
    for tick, bowl in zip(ax.get_xticklabels(), bowls, strict=True):
        tick.set_bbox({"facecolor": bowl.rgba[:3], "alpha": 0.6, "pad": 2, "edgecolor": "none"})
    ax.set_ylabel("success as the target (%)")
    ax.set_ylim(0, 100)
    trials = {v["episodes"] for run in table["runs"].values() for v in run["success"].values() if v}
    each = f"{trials.pop()} trials" if len(trials) == 1 else "all trials"
    ax.set_title(f"{split} bowls, darkest first: K = {args.shots}, each bar {each} with that target bowl")
    ax.legend(fontsize=8, ncol=len(runs))
    fig.tight_layout()
    fig.savefig(args.out.with_suffix(".png"), dpi=120)
    for label, run in table["runs"].items():
        cells = ", ".join(f"{name} {100 * v['success']:.0f}" for name, v in run["success"].items() if v)
        print(f"{label}: {cells}")


if __name__ == "__main__":
    main()
