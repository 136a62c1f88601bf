"""`scan-table`: the paper's Table 1 from `scan-fewshot-eval` results, with the paper's numbers beside ours.

Reads ``<results-dir>/<task>/test_<type>_<expert>[_swapped]/results.json`` and, for more trials of the same
checkpoint, ``test_<type>_<expert>_t<N>/`` (each cell takes the run with the most episodes; the layout
``examples/recipe_state.sh test`` writes; task ``pp`` or ``ppp``; expert ``ur5e`` = different expert,
``panda`` = same expert (trained and tested with Panda demos), ``ur5e2panda`` = trained with UR5e demos and
tested with Panda demos, not a setting of the paper; ``panda_ema`` / ``ur5e_ema``: the same settings with
the EMA of the weights, ``--policy.ema_decay``, evaluated) and writes ``table1.md`` and ``table1.json`` into
``<results-dir>``: success mean ± std over environments for K = 1 and 5, the swapped-demos control and the
success by target slot. Missing runs are left blank, so the table can be built while evaluations are still
running.

    scan-table results/state_track
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from lerobot_scan.protocol.report import format_mean_std, write_json_atomic

TYPES = ("bc", "metabc", "taskemb", "tanet", "scan")
NAMES = {"bc": "BC", "metabc": "meta-BC", "taskemb": "TaskEmb", "tanet": "TANet", "scan": "SCAN"}
EXPERTS = {
    "panda": "same",
    "panda_ema": "same, EMA",
    "ur5e": "differ",
    "ur5e_ema": "differ, EMA",
    "ur5e2panda": "differ, Panda demos at test",
}
# Table 1 of the paper without fine-tuning (meta-BC adapts by construction): (PP 1, PP 5, PPP 1, PPP 5).
PAPER: dict[tuple[str, str], tuple[str, str, str, str]] = {
    ("same", "bc"): ("01.70 ± 03.31", "01.70 ± 03.31", "03.30 ± 04.04", "03.30 ± 04.04"),
    ("same", "metabc"): ("12.86 ± 12.74", "28.84 ± 09.82", "05.54 ± 09.76", "28.57 ± 12.67"),
    ("same", "taskemb"): ("35.09 ± 34.99", "34.11 ± 34.50", "17.77 ± 18.47", "18.39 ± 19.66"),
    ("same", "tanet"): ("28.75 ± 14.24", "40.75 ± 12.37", "46.43 ± 21.69", "48.13 ± 18.79"),
    ("same", "scan"): ("67.05 ± 21.31", "75.45 ± 17.66", "46.34 ± 13.18", "47.86 ± 13.69"),
    ("differ", "metabc"): ("06.52 ± 09.95", "05.80 ± 08.17", "00.00 ± 00.00", "00.00 ± 00.00"),
    ("differ", "taskemb"): ("18.04 ± 09.81", "18.66 ± 09.61", "12.32 ± 14.70", "12.23 ± 15.12"),
    ("differ", "tanet"): ("42.50 ± 14.82", "47.95 ± 14.63", "24.02 ± 26.30", "25.54 ± 27.20"),
    ("differ", "scan"): ("60.89 ± 14.70", "65.27 ± 13.74", "31.52 ± 10.60", "32.41 ± 11.38"),
}


def _load(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.exists() else None


def _shots(run: Path) -> dict[str, Any]:
    return (_load(run / "results.json") or {}).get("shots", {})


def _summary_cell(summary: dict[str, Any], run: Path) -> dict[str, Any]:
    keys = ("success_mean", "success_std", "n_envs", "n_episodes")
    return {**{k: summary[k] for k in keys}, "by_slot": summary.get("success_by_slot"), "run": str(run)}


def collect_rows(root: Path) -> list[dict[str, Any]]:
    """One row per (expert, method) with whatever results exist under ``root``."""
    rows = []
    for expert, setting in EXPERTS.items():
        for method in TYPES:
            row: dict[str, Any] = {"setting": setting, "method": method, "cells": {}}
            for task in ("pp", "ppp"):
                run = root / task / f"test_{method}_{expert}"
                # More trials of the same checkpoint (`..._t<N>`, N per env): each cell takes its largest run.
                runs = [run, *sorted(run.parent.glob(f"{run.name}_t[0-9]*"))]
                for shots in ("1", "5"):
                    found = [(r, _shots(r).get(shots)) for r in runs]
                    found = [(r, summary) for r, summary in found if summary]
                    if found:
                        best, summary = max(found, key=lambda item: item[1]["n_episodes"])
                        row["cells"][f"{task}_k{shots}"] = _summary_cell(summary, best)
                swapped_run = run.with_name(run.name + "_swapped")
                if swapped := _shots(swapped_run).get("5"):
                    row["cells"][f"{task}_k5_swapped"] = _summary_cell(swapped, swapped_run)
            row["paper"] = PAPER.get((setting.removesuffix(", EMA"), method))
            if row["cells"]:
                rows.append(row)
    return rows


def _cell(cell: dict[str, Any] | None) -> str:
    if cell is None:
        return ""
    slots = cell.get("by_slot") or {}
    slot = "/".join(f"{100 * slots[s]:.0f}" for s in ("front", "rear") if s in slots)
    trials = cell["n_episodes"] // max(1, cell["n_envs"])
    return f"{format_mean_std(cell)} (f/r {slot}; {cell['n_envs']}x{trials})"


def markdown(rows: list[dict[str, Any]]) -> str:
    header = (
        "| expert | method | PP 1-shot | PP 5-shot | PP 5-shot, swapped demos | PPP 1-shot | PPP 5-shot "
        "| PPP 5-shot, swapped | paper (PP 1 / PP 5 / PPP 1 / PPP 5) |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for row in rows:
        cells = [
            _cell(row["cells"].get(key))
            for key in ("pp_k1", "pp_k5", "pp_k5_swapped", "ppp_k1", "ppp_k5", "ppp_k5_swapped")
        ]
        paper = " / ".join(row["paper"]) if row["paper"] else ""
        lines.append(f"| {row['setting']} | {NAMES[row['method']]} | " + " | ".join(cells) + f" | {paper} |")
    note = (
        "\nSuccess: mean ± std over novel environments (the paper's Table 1), in %; f/r: success of the "
        "environments whose target is in the front / rear slot; NxT: environments x trials. Swapped demos: "
        "each environment conditioned on its reverse environment's demos (same scene, other target), "
        "which a demo-reading policy must fail. Same: trained and tested with the agent's own (Panda) demos; "
        "differ: trained and tested with UR5e demos; EMA: the exponential moving average of the trained "
        "weights evaluated (`--policy.ema_decay`).\n"
    )
    return header + "\n".join(lines) + "\n" + note


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scan-table", description=__doc__.splitlines()[0])
    parser.add_argument("results_dir", type=Path)
    args = parser.parse_args(argv)
    rows = collect_rows(args.results_dir)
    if not rows:
        print(
            f"scan-table: no results under {args.results_dir}/<pp|ppp>/test_<type>_<expert>/", file=sys.stderr
        )
        return 2
    write_json_atomic(args.results_dir / "table1.json", {"rows": rows})
    (args.results_dir / "table1.md").write_text(markdown(rows))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
