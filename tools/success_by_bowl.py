"""Success of a `scan-fewshot-eval` run by target bowl and slot, and by bowl pair in both orders.

A policy that reads its demos but cannot place into some bowl fails that bowl as a target in either slot; one
that ignores its demos succeeds in one order of a pair and fails the other. Writes a JSON of both splits and
prints them as Markdown.

    python tools/success_by_bowl.py outputs/images/scan_ppp_task/test_ur5e --shots 5 \\
        --out results/image_track/ppp_task_ema/test_ur5e/success_by_bowl.json
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from gym_scan.bowls import get_environment


def bowl_name(bowl) -> str:
    return f"{bowl.colour} {bowl.shape}"


def split_by_bowl(results: dict, shots: int) -> dict:
    """Per target bowl (and slot) and per unordered bowl pair: trials and success rate."""
    per_env = results["shots"][str(shots)]["per_env"]
    by_target: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    by_pair: dict[str, dict[str, float]] = defaultdict(dict)
    for index, env in per_env.items():
        environment = get_environment(results["split"], int(index))
        n, rate = env["n_episodes"], env["success_rate"]
        for key in (
            bowl_name(environment.target),
            f"{bowl_name(environment.target)}, {environment.target_slot}",
        ):
            by_target[key][0] += n
            by_target[key][1] += round(rate * n)
        pair = " / ".join(sorted((bowl_name(environment.target), bowl_name(environment.distractor))))
        by_pair[pair][f"{bowl_name(environment.target)} ({environment.target_slot})"] = rate
    return {
        "run": results.get("policy_path"),
        "shots": shots,
        "by_target": {k: {"episodes": n, "success": s / n} for k, (n, s) in sorted(by_target.items())},
        "by_pair": dict(sorted(by_pair.items())),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("eval_dir", type=Path, help="a scan-fewshot-eval output folder (its results.json)")
    p.add_argument("--shots", type=int, default=5)
    p.add_argument("--out", type=Path, default=None, help="write the JSON here")
    args = p.parse_args(argv)
    split = split_by_bowl(json.loads((args.eval_dir / "results.json").read_text()), args.shots)
    print("| target bowl | trials | success |\n|---|---|---|")
    for name, row in split["by_target"].items():
        print(f"| {name} | {row['episodes']} | {100 * row['success']:.1f} % |")
    print("\n| bowl pair | success of each order |\n|---|---|")
    for pair, orders in split["by_pair"].items():
        print(f"| {pair} | " + ", ".join(f"{k}: {100 * v:.0f} %" for k, v in orders.items()) + " |")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(split, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
