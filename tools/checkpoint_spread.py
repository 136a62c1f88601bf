"""How much a meta-test moves with the checkpoint: several checkpoints of one training run, each meta-tested
on the same trials, beside what validation said of each.

A run's checkpoints are chosen on base environments (`scan-checkpoint-eval`); where validation ties, the
choice is a rule, not a measurement, and neighbouring checkpoints of one run can differ on the meta-test by
more than two training seeds do. This prints, per checkpoint, the meta-test success (mean ± std over
environments) next to its validation sets' success, then the mean and range over the checkpoints: the
spread any single-checkpoint figure of the run carries. Writes ``--out`` as .json and .png.

    R=outputs/images/scan_pp_seed2
    .venv/bin/python tools/checkpoint_spread.py $R/test_ur5e_step{5000,6000,7000,8000} \\
        --curve $R/train/val/curve.json --out results/image_track/scan_pp_seed2/checkpoint_spread
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any


def meta_test(folder: Path, shots: str) -> dict[str, Any]:
    results = json.loads((folder / "results.json").read_text())
    summary = results["shots"].get(shots)
    if summary is None:
        raise ValueError(f"{folder} has no K={shots} result (it has K = {sorted(results['shots'])})")
    step = results.get("checkpoint_step")
    if step is None:
        raise ValueError(f"{folder}/results.json records no checkpoint_step")
    head = (results.get("seed"), results.get("scenes"), results.get("episodes_per_env"))
    keys = ("success_mean", "success_std", "n_episodes")
    return {"step": int(step), "folder": str(folder), **{k: summary[k] for k in keys}, "head": head}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="scan-fewshot-eval folders of one run's checkpoints")
    p.add_argument("--shots", default="5")
    p.add_argument("--curve", type=Path, default=None, help="the run's val/curve.json (scan-checkpoint-eval)")
    p.add_argument("--out", type=Path, required=True, help="output path without suffix (.json and .png)")
    args = p.parse_args(argv)
    try:
        rows = sorted((meta_test(folder, args.shots) for folder in args.runs), key=lambda r: r["step"])
    except (ValueError, FileNotFoundError) as e:
        print(f"checkpoint_spread: error: {e}", file=sys.stderr)
        return 2
    if len({r.pop("head") for r in rows}) > 1:
        print("checkpoint_spread: error: the meta-tests differ in seed, scenes or trials", file=sys.stderr)
        return 2
    val = {}
    if args.curve is not None:
        val = {r["step"]: r["sets"] for r in json.loads(args.curve.read_text())["rows"]}
    for row in rows:
        row["validation"] = {name: s["success_mean"] for name, s in val.get(row["step"], {}).items()}
    means = [r["success_mean"] for r in rows]
    summary = {"checkpoints": len(rows), "mean": statistics.fmean(means),
               "std": statistics.pstdev(means), "min": min(means), "max": max(means)}  # fmt: skip
    sets = sorted({name for r in rows for name in r["validation"]})
    print("| step | meta-test | " + " | ".join(f"validation {s}" for s in sets) + " |")
    print("|---|---|" + "---|" * len(sets))
    for r in rows:
        cells = [f"{100 * r['validation'][s]:.1f} %" if s in r["validation"] else "" for s in sets]
        print(f"| {r['step']} | {100 * r['success_mean']:.2f} % ± {100 * r['success_std']:.2f} % | "
              + " | ".join(cells) + " |")  # fmt: skip
    print(f"{len(rows)} checkpoints: mean {100 * summary['mean']:.2f} %, std {100 * summary['std']:.2f}, "
          f"range {100 * summary['min']:.2f}-{100 * summary['max']:.2f} %")  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"shots": int(args.shots), "rows": rows, **summary}
    args.out.with_suffix(".json").write_text(json.dumps(payload, indent=2) + "\n")
    plot(rows, sets, args.out.with_suffix(".png"))
    return 0


def plot(rows: list[dict[str, Any]], sets: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["step"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps, [100 * r["success_mean"] for r in rows], "o-", label="meta-test")
    for name in sets:
        ys = [100 * r["validation"].get(name, float("nan")) for r in rows]
        ax.plot(steps, ys, "s--", label=f"validation, {name}")
    ax.set_xlabel("training step")
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 102)
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
