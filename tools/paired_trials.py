"""Two meta-tests compared on the very same trials: trial i of environment e starts from the same scene in
every `scan-fewshot-eval` run with the same ``--seed`` and ``--scenes``, so two checkpoints can be compared
trial by trial (common random numbers) rather than by two noisy means. Takes the first min(T_a, T_b) trials
of every environment both runs played, counts the four outcomes and gives McNemar's exact two-sided p-value
(binomial on the discordant trials), the trustworthy test of "A succeeds more often than B on these trials".

Each run is a `scan-fewshot-eval` output folder: per-trial outcomes come from its ``results.json``
(``per_env[e].successes``, recorded since the pair-scene meta-tests) or else from ``k<K>/eval_info.json``.

    .venv/bin/python tools/paired_trials.py outputs/images/scan_pp_hue/test_ur5e_t5 \\
        outputs/images/shipped/scan_pp_image_pair_t10 --labels hue shipped \\
        --out results/image_track/colour_jitter/paired

With ``--swap-control`` the second run may be the first's swap control (``--swap-demos``: the same scenes,
each environment given its reverse's demos) and nothing else: a policy that reads its demos succeeds on other
trials there, one that ignores them on the same ones.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any


def trials(run: Path, shots: str) -> tuple[dict[str, list[bool]], dict[str, Any]]:
    """Per-environment trial successes of one K of a meta-test folder, and its results.json head."""
    results = json.loads((run / "results.json").read_text())
    head = {k: results.get(k) for k in ("seed", "scenes", "split", "task", "swapped_demos")}
    head["scenes"] = head["scenes"] or "shared"
    summary = results["shots"].get(shots)
    if summary is None:
        raise ValueError(f"{run} has no K={shots} result (it has K = {sorted(results['shots'])})")
    if all("successes" in env for env in summary["per_env"].values()):
        return {e: env["successes"] for e, env in summary["per_env"].items()}, head
    info_path = run / f"k{shots}" / "eval_info.json"
    if not info_path.is_file():
        raise ValueError(f"{run}: neither results.json nor {info_path.name} records each trial's outcome")
    info = json.loads(info_path.read_text())
    return {str(t["task_id"]): [bool(x) for x in t["metrics"]["successes"]] for t in info["per_task"]}, head


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact p-value of McNemar's test: the discordant trials as a fair coin under H0."""
    n, k = only_a + only_b, min(only_a, only_b)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def compare(a: dict[str, list[bool]], b: dict[str, list[bool]]) -> dict[str, Any]:
    """Outcome counts over the environments both played, on their first common trials."""
    envs = sorted(set(a) & set(b), key=int)
    if not envs:
        raise ValueError("the two runs share no environment")
    counts = {"both": 0, "only_a": 0, "only_b": 0, "neither": 0}
    per_env = {}
    for env in envs:
        n = min(len(a[env]), len(b[env]))
        pairs = list(zip(a[env][:n], b[env][:n], strict=True))
        for x, y in pairs:
            counts["both" if x and y else "only_a" if x else "only_b" if y else "neither"] += 1
        per_env[env] = {"trials": n, "a": sum(x for x, _ in pairs), "b": sum(y for _, y in pairs)}
    total = sum(counts.values())
    return {
        "envs": len(envs),
        "trials": total,
        **counts,
        "success_a": (counts["both"] + counts["only_a"]) / total,
        "success_b": (counts["both"] + counts["only_b"]) / total,
        "mcnemar_p": mcnemar_exact(counts["only_a"], counts["only_b"]),
        "per_env": per_env,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_a", type=Path)
    p.add_argument("run_b", type=Path)
    p.add_argument("--shots", default="5")
    p.add_argument("--labels", nargs=2, default=None)
    p.add_argument("--out", type=Path, default=None, help="writes OUT.json")
    p.add_argument(
        "--swap-control",
        action="store_true",
        help="run_b is run_a's swap control (same scenes, the reverse environments' demos)",
    )
    args = p.parse_args(argv)
    label_a, label_b = args.labels or (args.run_a.name, args.run_b.name)
    try:
        (a, head_a), (b, head_b) = trials(args.run_a, args.shots), trials(args.run_b, args.shots)
        differ = [k for k in head_a if head_a[k] != head_b[k]]
        if args.swap_control:  # the swap keeps every scene: only the demos, and so the target, change
            if head_a["swapped_demos"] or not head_b["swapped_demos"]:
                raise ValueError(f"{args.run_b} is not the swap control of {args.run_a}")
            differ.remove("swapped_demos")
        if differ:  # other seeds or scene keying: trial i is not the same scene in both
            raise ValueError(f"the runs differ in {', '.join(differ)}: their trials are not the same scenes")
        result = compare(a, b)
    except ValueError as e:
        print(f"paired_trials: error: {e}", file=sys.stderr)
        return 2
    print(
        f"{result['envs']} envs, {result['trials']} common trials (K={args.shots}, {head_a['scenes']} "
        f"scenes, seed {head_a['seed']}): {label_a} {100 * result['success_a']:.2f} %, "
        f"{label_b} {100 * result['success_b']:.2f} %\n"
        f"  both {result['both']}, only {label_a} {result['only_a']}, only {label_b} {result['only_b']}, "
        f"neither {result['neither']}; McNemar exact p = {result['mcnemar_p']:.3g}"
    )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        record = {
            "a": str(args.run_a),
            "b": str(args.run_b),
            "labels": [label_a, label_b],
            **head_a,
            "swapped_demos": [head_a["swapped_demos"], head_b["swapped_demos"]],
            **result,
        }
        args.out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
