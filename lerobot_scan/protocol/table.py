"""`scan-table`: the paper's Table 1 from `scan-fewshot-eval` results, with the paper's numbers beside ours.

Reads every ``results.json`` under the given folders and places it by its provenance fields
(:mod:`lerobot_scan.protocol.provenance`), not by its path: track (``obs_type``: images or state), task,
method (``policy_type``), setting (the robots of the training and the test demos: Panda and Panda = same
expert, UR5e and UR5e = different expert, UR5e-trained tested with Panda demos = neither, its own row; "EMA"
where the weights' average was evaluated, "fine-tuned" where the policy was), K and the swap control. Only
meta-tests on novel environments of the full model count (not the cube-colour diagnostics of
`scan-fewshot-eval --cube-rgba`, nor a result whose ``ablations`` names a component left out: Table 5).
Where several runs fill one cell, the cell takes the model of the lowest training seed (``train_seed``;
unknown counts as 1, every recipe's default), then the run with the most trials, then one on pair-keyed
scenes, then one whose checkpoint step is known (a ``checkpoints/last`` run's is not), then the first path;
the other seeds' results stand beside it in the cell (``other_seeds``), so a seed's spread is in view, and
so does a run's checkpoint spread where `tools/checkpoint_spread.py` wrote one beside its meta-test
(``spread``: the mean and range of its last checkpoints on the same trials).
Writes ``table1.md`` and ``table1.json`` (into the first folder, or ``--out``): success mean ± std over
environments for K = 1 and 5, the swapped-demos control, the success by target slot and each cell's trials
and scene keying. Missing runs are left blank, so the table can be built while evaluations are still
running. Where ablations were meta-tested, ``table5.md``/``.json`` is the supplementary Table 5 beside them:
SCAN on PP, different expert, K = 5, by the components left out, the full model's row included.

    scan-table results/state_track
    scan-table results/state_track results/image_track/shipped_pair_scenes results/perception --out results
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from lerobot_scan.protocol.report import format_mean_std, write_json_atomic

TYPES = ("act", "bc", "metabc", "taskemb", "tanet", "scan")  # LeRobot's ACT first: demo-blind
NAMES = {"act": "ACT (LeRobot)", "bc": "BC", "metabc": "meta-BC", "taskemb": "TaskEmb", "tanet": "TANet",
         "scan": "SCAN"}  # fmt: skip
TRACKS = ("images", "state")  # obs_type: camera images, or the objects' low-dimensional state
SETTINGS = ("same", "differ", "differ, Panda demos at test")
TASKS = {"ScanPickPlace-v0": "pp", "ScanPickPlacePush-v0": "ppp"}
SHOTS = ("1", "5")  # the K of Table 1's columns
# Table 1 of the paper (meta-BC adapts by construction): (PP 1, PP 5, PPP 1, PPP 5).
PAPER: dict[tuple[str, str], tuple[str, str, str, str]] = {
    ("same", "bc"): ("01.70 ± 03.31", "01.70 ± 03.31", "03.30 ± 04.04", "03.30 ± 04.04"),
    ("same", "metabc"): ("12.86 ± 12.74", "28.84 ± 09.82", "05.54 ± 09.76", "28.57 ± 12.67"),
    ("same", "taskemb"): ("35.09 ± 34.99", "34.11 ± 34.50", "17.77 ± 18.47", "18.39 ± 19.66"),
    ("same", "tanet"): ("28.75 ± 14.24", "40.75 ± 12.37", "46.43 ± 21.69", "48.13 ± 18.79"),
    ("same", "scan"): ("67.05 ± 21.31", "75.45 ± 17.66", "46.34 ± 13.18", "47.86 ± 13.69"),
    # The rows with fine-tuning (same expert: the demos carry the agent's actions).
    ("same, fine-tuned", "taskemb"): ("54.20 ± 25.74", "83.39 ± 13.47", "47.23 ± 18.85", "58.39 ± 18.49"),
    ("same, fine-tuned", "tanet"): ("53.93 ± 20.54", "64.82 ± 15.84", "52.05 ± 21.04", "68.57 ± 14.16"),
    ("same, fine-tuned", "scan"): ("64.64 ± 21.50", "85.00 ± 10.69", "55.80 ± 20.24", "58.48 ± 22.56"),
    ("differ", "metabc"): ("06.52 ± 09.95", "05.80 ± 08.17", "00.00 ± 00.00", "00.00 ± 00.00"),
    ("differ", "taskemb"): ("18.04 ± 09.81", "18.66 ± 09.61", "12.32 ± 14.70", "12.23 ± 15.12"),
    ("differ", "tanet"): ("42.50 ± 14.82", "47.95 ± 14.63", "24.02 ± 26.30", "25.54 ± 27.20"),
    ("differ", "scan"): ("60.89 ± 14.70", "65.27 ± 13.74", "31.52 ± 10.60", "32.41 ± 11.38"),
}


def setting(results: dict[str, Any]) -> str | None:
    """The Table-1 setting of a result from its demo robots (BC takes no demos: its test demos name it)."""
    test = results.get("demo_robot")
    train = results.get("train_demo_robot") or test
    base = {("panda", "panda"): "same", ("ur5e", "ur5e"): "differ", ("ur5e", "panda"): SETTINGS[2]}.get(
        (train, test)
    )
    if base is None:
        return None
    ema = ", EMA" if results.get("ema") else ""
    return base + ema + (", fine-tuned" if results.get("fine_tuned") else "")


# Supplementary Table 5 (SCAN, PP, different expert, K = 5), by the components left out (provenance names).
PAPER_TABLE5 = {
    (): "65.27 ± 13.74",
    ("visual_self_attention",): "12.41 ± 13.98",
    ("inverse_model",): "31.96 ± 17.87",
}
COMPONENTS = {"inverse_model": "inverse model", "visual_self_attention": "self-attention",
              "positional_encoding": "PE_1D"}  # fmt: skip


def _seed(cell: dict[str, Any]) -> int:
    return 1 if cell["train_seed"] is None else cell["train_seed"]


def _preference(cell: dict[str, Any]) -> tuple:
    return (-_seed(cell), cell["n_episodes"], cell["scenes"] == "pair", cell["checkpoint_step"] is not None)


def _pick(candidates: list[dict[str, Any]]) -> dict[str, Any]:
    """The preferred of a cell's runs, with the preferred run of every other training seed beside it."""
    best = max(candidates, key=_preference)
    others: dict[int, dict[str, Any]] = {}
    for cell in candidates:
        seed = _seed(cell)
        if seed != _seed(best) and (seed not in others or _preference(cell) > _preference(others[seed])):
            others[seed] = cell
    keep = ("success_mean", "success_std", "n_envs", "n_episodes", "run", "spread")
    return {**best, "other_seeds": {str(k): {f: c[f] for f in keep} for k, c in sorted(others.items())}}


def _results(roots: Iterable[Path], ablated: bool = False) -> Iterable[tuple[Path, dict[str, Any]]]:
    """Meta-tests on novel environments under ``roots``: of the full model, or also ablations."""
    for root in roots:
        for path in sorted(Path(root).rglob("results.json")):
            results = json.loads(path.read_text())
            meta_test = results.get("split") == "novel" and results.get("cube_rgba") is None  # no diagnostic
            if (
                meta_test
                and results.get("policy_type") in TYPES
                and (ablated or not results.get("ablations"))
            ):
                yield path.parent, results


def _make_cell(summary: dict[str, Any], results: dict[str, Any], run: Path, shots: str) -> dict[str, Any]:
    return {
        **{k: summary[k] for k in ("success_mean", "success_std", "n_envs", "n_episodes")},
        "by_slot": summary.get("success_by_slot"),
        "scenes": results.get("scenes", "shared"),  # runs before the pair keying recorded none
        "checkpoint_step": results.get("checkpoint_step"),
        "train_seed": results.get("train_seed"),  # results from before it was recorded: None
        "run": str(run),
        "spread": _checkpoint_spread(run, summary, results, shots),
    }


def _checkpoint_spread(
    run: Path, summary: dict[str, Any], results: dict[str, Any], shots: str
) -> dict[str, Any] | None:
    """The meta-tests of the run's neighbouring checkpoints on as many trials, where
    `tools/checkpoint_spread.py` wrote them beside this one (``../checkpoint_spread.json``) for this K with
    this checkpoint among them."""
    path = run.parent / "checkpoint_spread.json"
    if results.get("swapped_demos") or not path.is_file():
        return None
    spread = json.loads(path.read_text())
    steps = [row["step"] for row in spread["rows"]]
    if (
        str(spread["shots"]) != shots
        or results.get("checkpoint_step") not in steps
        or any(row["n_episodes"] != summary["n_episodes"] for row in spread["rows"])
    ):
        return None
    return {k: spread[k] for k in ("checkpoints", "mean", "min", "max")} | {"steps": steps}


def collect_rows(roots: Path | Iterable[Path]) -> list[dict[str, Any]]:
    """One row per (track, setting, method) with whatever novel-environment results exist under ``roots``."""
    roots = [roots] if isinstance(roots, Path) else list(roots)
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for run, results in _results(roots):
        track, task, where = results.get("obs_type"), TASKS.get(results["task"]), setting(results)
        if track not in TRACKS or task is None or where is None:
            continue
        key = (track, where, results["policy_type"])
        swapped = "_swapped" if results.get("swapped_demos") else ""
        for shots, summary in results.get("shots", {}).items():
            if shots not in SHOTS:  # e.g. a K = 4 diagnostic: no column of Table 1, and no empty row
                continue
            row = rows.setdefault(key, {"track": track, "setting": where, "method": key[2], "cells": {}})
            cell = _make_cell(summary, results, run, shots)
            row["cells"].setdefault(f"{task}_k{shots}{swapped}", []).append(cell)
    for row in rows.values():
        row["cells"] = {name: _pick(candidates) for name, candidates in row["cells"].items()}
    order = {key: i for i, key in enumerate(_row_order())}
    ordered = [rows[key] for key in sorted(rows, key=lambda key: order.get(key, len(order)))]
    for row in ordered:
        row["paper"] = PAPER.get((row["setting"].replace(", EMA", ""), row["method"]))
    return ordered


def ablation_rows(roots: Iterable[Path]) -> list[dict[str, Any]]:
    """Supplementary Table 5: SCAN on PP, different expert (with or without the EMA), K = 5, not swapped,
    one row per (track, components left out), in the tracks where any ablation was meta-tested."""
    rows: dict[tuple[str, tuple[str, ...]], list[dict[str, Any]]] = {}
    for run, results in _results(roots, ablated=True):
        where, summary = setting(results) or "", results.get("shots", {}).get("5")
        if (results["policy_type"] != "scan" or TASKS.get(results["task"]) != "pp" or summary is None
                or results.get("swapped_demos") or where.removesuffix(", EMA") != "differ"):  # fmt: skip
            continue
        key = (results.get("obs_type"), tuple(sorted(results.get("ablations") or [])))
        rows.setdefault(key, []).append(_make_cell(summary, results, run, "5"))
    tracks = {track for track, left_out in rows if left_out}
    keys = sorted((k for k in rows if k[0] in tracks), key=lambda k: (k[0], len(k[1]), k[1]))
    return [{"track": t, "without": list(left_out), "cell": _pick(rows[(t, left_out)]),
             "paper": PAPER_TABLE5.get(left_out)} for t, left_out in keys]  # fmt: skip


def table5_markdown(rows: list[dict[str, Any]]) -> str:
    head = " | ".join(COMPONENTS.values())
    lines = [f"| track | {head} | SCAN, PP 5-shot, different expert | paper |",
             "|---|" + "---|" * len(COMPONENTS) + "---|---|"]  # fmt: skip
    for row in rows:
        marks = " | ".join("" if c in row["without"] else "✓" for c in COMPONENTS)
        lines.append(f"| {row['track']} | {marks} | {_cell(row['cell'])} | {row['paper'] or ''} |")
    return "\n".join(lines) + "\n\n✓: the component is in the model (supplementary Table 5; PE_1D is ours).\n"


def _row_order() -> Iterable[tuple[str, str, str]]:
    for track in TRACKS:
        for where in SETTINGS:
            for suffix in ("", ", EMA", ", fine-tuned", ", EMA, fine-tuned"):
                for method in TYPES:
                    yield track, where + suffix, method


def _cell(cell: dict[str, Any] | None) -> str:
    if cell is None:
        return ""
    slots = cell.get("by_slot") or {}
    slot = "/".join(f"{100 * slots[s]:.0f}" for s in ("front", "rear") if s in slots)
    trials = cell["n_episodes"] // max(1, cell["n_envs"])
    seeds = _spread_text(cell.get("spread")) + "".join(
        f"; seed {seed}: {100 * o['success_mean']:05.2f}% {o['n_envs']}x{o['n_episodes'] // o['n_envs']}"
        + _spread_text(o.get("spread"))
        for seed, o in cell.get("other_seeds", {}).items()
    )
    return f"{format_mean_std(cell)} (f/r {slot}; {cell['n_envs']}x{trials}, {cell['scenes']}{seeds})"


def _spread_text(spread: dict[str, Any] | None) -> str:
    if not spread:
        return ""
    low, high = 100 * spread["min"], 100 * spread["max"]
    return f"; last {spread['checkpoints']} checkpoints: {100 * spread['mean']:05.2f}% ({low:.1f}-{high:.1f})"


def markdown(rows: list[dict[str, Any]]) -> str:
    header = (
        "| track | expert | method | PP 1-shot | PP 5-shot | PP 5-shot, swapped demos | PPP 1-shot "
        "| PPP 5-shot | PPP 5-shot, swapped | paper (PP 1 / PP 5 / PPP 1 / PPP 5) |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for row in rows:
        cells = [
            _cell(row["cells"].get(key))
            for key in ("pp_k1", "pp_k5", "pp_k5_swapped", "ppp_k1", "ppp_k5", "ppp_k5_swapped")
        ]
        paper = " / ".join(row["paper"]) if row["paper"] else ""
        name = f"| {row['track']} | {row['setting']} | {NAMES[row['method']]} | "
        lines.append(name + " | ".join(cells) + f" | {paper} |")
    note = (
        "\nSuccess: mean ± std over novel environments (the paper's Table 1), in %; f/r: success of the "
        "environments whose target is in the front / rear slot; NxT: environments x trials; pair / shared: "
        "each trial's scene keyed on the environment's bowl pair, or trial i of every environment from one "
        "scene (runs before the pair keying); seed N: the same configuration trained with another seed "
        "(the cell's own is the lowest); last N checkpoints: the mean (range) of the meta-tests of the "
        "run's last N checkpoints on the same trials (`tools/checkpoint_spread.py`). Swapped demos: "
        "each environment conditioned on its reverse environment's demos (same scene, other target), "
        "which a demo-reading policy must fail. Same: trained and tested with the agent's own (Panda) demos; "
        "differ: trained and tested with UR5e demos; EMA: the exponential moving average of the trained "
        "weights evaluated (`--policy.ema_decay`); track: camera images or the objects' low-dimensional "
        "state.\n"
    )
    return header + "\n".join(lines) + "\n" + note


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scan-table", description=__doc__.splitlines()[0])
    parser.add_argument("results_dirs", type=Path, nargs="+", help="folders searched for results.json")
    parser.add_argument("--out", type=Path, default=None, help="where table1.md/json go (the first folder)")
    args = parser.parse_args(argv)
    rows = collect_rows(args.results_dirs)
    if not rows:
        names = " ".join(map(str, args.results_dirs))
        print(f"scan-table: no results.json of a novel-environment meta-test under {names}", file=sys.stderr)
        return 2
    out = args.out or args.results_dirs[0]
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "table1.json", {"rows": rows})
    (out / "table1.md").write_text(markdown(rows))
    print(markdown(rows))
    table5 = ablation_rows(args.results_dirs)
    if table5:
        write_json_atomic(out / "table5.json", {"rows": table5})
        (out / "table5.md").write_text(table5_markdown(table5))
        print(table5_markdown(table5))
    return 0


if __name__ == "__main__":
    sys.exit(main())
