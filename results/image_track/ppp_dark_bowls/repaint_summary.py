"""Summary of repaint.sh's trials: per condition, how many placed the cube (>= 2 stages) and completed the
task, as a markdown table, a JSON file and a bar chart (summary.png) beside the trials.

    cd results/image_track/ppp_dark_bowls && python repaint_summary.py repaint_tanet
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

DARK = {"black", "maroon", "dark green"}
SEEN = {"": "both cameras", "front": "front camera only", "crop": "crop camera only"}


def summarize(folder: Path) -> dict[str, dict[str, int]]:
    rows: dict[str, dict[str, int]] = {}
    for path in sorted(folder.glob("env*_*.json")):
        trial = json.loads(path.read_text())
        condition, _, cameras = path.stem.split("_", 1)[1].partition("_")
        group = "dark target" if trial["target"] in DARK else "other target"  # its colour before a repaint
        name = f"{group}, as it is" if condition == "asis" else f"{group}, {condition} ({SEEN[cameras]})"
        row = rows.setdefault(name, {"trials": 0, "placed": 0, "success": 0})
        row["trials"] += 1
        row["placed"] += trial["stages_completed"] >= 2
        row["success"] += trial["success"]
    return rows


def plot(rows: dict[str, dict[str, int]], title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(rows)
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(names) + 1))
    ax.barh(names, [100 * r["success"] / r["trials"] for r in rows.values()], color="tab:blue")
    for y, r in enumerate(rows.values()):
        ax.text(1, y, f"{r['success']} / {r['trials']}", va="center", color="white", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, 100)
    ax.set_xlabel("trials completing the task (%)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    folder = Path(sys.argv[1])
    rows = summarize(folder)
    (folder / "summary.json").write_text(json.dumps(rows, indent=1) + "\n")
    plot(
        rows,
        f"{folder.name}: the target bowl repainted from step 25 (trial 0 of each env)",
        folder / "summary.png",
    )
    print("| trials | condition | placed | success |\n|---|---|---|---|")
    for name, row in rows.items():
        print(f"| {row['trials']} | {name} | {row['placed']} | {row['success']} |")
