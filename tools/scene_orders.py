"""Both orders of every scene: an environment and its reverse (the same bowl pair, the other bowl the target)
play trial i from the same scene on pair-keyed meta-tests, so a policy that reads its demos can succeed in
both orders of a scene, while one that picks a bowl from the scene alone succeeds in one order at most.
Counts the scenes of a `scan-fewshot-eval` folder whose trial succeeded in both orders, in one, in neither.

    .venv/bin/python tools/scene_orders.py results/image_track/taskemb_ppp/test_ur5e --out \\
        results/image_track/taskemb_ppp/test_ur5e/scene_orders.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gym_scan.bowls import ENVIRONMENTS, reverse_environment


def scene_orders(results: dict, shots: str = "5") -> dict[str, int]:
    """Scene counts (both / one / neither order succeeded) over the env pairs a results.json holds."""
    if results.get("scenes") != "pair":
        raise ValueError("the meta-test's scenes are not keyed on the bowl pair: trial i differs by order")
    per_env = results["shots"][shots]["per_env"]
    envs = ENVIRONMENTS[results.get("split", "novel")]
    index = {env: i for i, env in enumerate(envs)}
    counts = {"both": 0, "one": 0, "neither": 0}
    for i, env in enumerate(envs):
        j = index[reverse_environment(env)]
        if j < i or str(i) not in per_env or str(j) not in per_env:
            continue
        for a, b in zip(per_env[str(i)]["successes"], per_env[str(j)]["successes"], strict=False):
            counts["both" if a and b else "one" if a or b else "neither"] += 1
    return counts


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="a scan-fewshot-eval output folder")
    p.add_argument("--shots", default="5")
    p.add_argument("--out", type=Path, default=None, help="writes this JSON")
    args = p.parse_args(argv)
    try:
        counts = scene_orders(json.loads((args.run / "results.json").read_text()), args.shots)
    except (ValueError, KeyError, FileNotFoundError) as e:
        print(f"scene_orders: error: {e}", file=sys.stderr)
        return 2
    print(f"{sum(counts.values())} scenes: both orders {counts['both']}, one {counts['one']}, "
          f"neither {counts['neither']}")  # fmt: skip
    if args.out:
        record = {"run": str(args.run), "shots": args.shots, **counts}
        args.out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
