"""Summary of repaint.sh's trials: per condition, how many placed the cube (>= 2 stages) and completed the
task, as a markdown table and a JSON file beside the trials.

    cd results/image_track/ppp_dark_bowls && python repaint_summary.py repaint_tanet
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def summarize(folder: Path) -> dict[str, dict[str, int]]:
    rows: dict[str, dict[str, int]] = {}
    for path in sorted(folder.glob("env*_*.json")):
        trial = json.loads(path.read_text())
        condition = path.stem.split("_", 1)[1]
        group = "dark target" if trial["target"] in DARK else "light target"  # its colour before a repaint
        row = rows.setdefault(f"{group}, {condition}", {"trials": 0, "placed": 0, "success": 0})
        row["trials"] += 1
        row["placed"] += trial["stages_completed"] >= 2
        row["success"] += trial["success"]
    return rows


DARK = {"black", "maroon", "dark green"}

if __name__ == "__main__":
    folder = Path(sys.argv[1])
    rows = summarize(folder)
    (folder / "summary.json").write_text(json.dumps(rows, indent=1) + "\n")
    print("| trials | condition | placed | success |\n|---|---|---|---|")
    for name, row in rows.items():
        print(f"| {row['trials']} | {name} | {row['placed']} | {row['success']} |")
