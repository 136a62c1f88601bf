"""`scan-report RESULTS_DIR`: one self-contained HTML page of a results folder.

What it shows, from whatever is there: the Table-1 table of `scan-table` with the paper's numbers beside
ours; every `scan-fewshot-eval` run's per-environment success figure (its `results.png`) and summary; every
`scan-robustness` run's success by number of sub-optimal demos (Experiment 2: a table and its curves); the
attention maps and t-SNE figures of `scan-visualize` (`attention.png`, `tsne.png`); and, for each run, rollout
videos of a few successes and failures (lerobot-eval's MP4s) next to the demonstrations they were conditioned
on (the K demos Algorithm 2 picks by seed, drawn as the cube's path from their `environment_state`).
Every figure and video is embedded as a data URI, so the page is one file that opens anywhere.

    scan-report results/state_track --out results/state_track/report.html
"""

from __future__ import annotations

import argparse
import base64
import functools
import html
import io
import json
import sys
from pathlib import Path
from typing import Any

from lerobot_scan.protocol.report import format_mean_std
from lerobot_scan.protocol.table import collect_rows, markdown

STYLE = """body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #bbb;padding:3px 6px}
figure{display:inline-block;margin:6px;vertical-align:top}figcaption{font-size:12px;max-width:320px}
img{max-width:560px}.pair{display:flex;gap:8px;align-items:flex-start}"""


def data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode()}"


def markdown_table_to_html(text: str) -> str:
    rows = [line for line in text.splitlines() if line.startswith("|") and not line.startswith("|---")]
    cells = [[html.escape(c.strip()) for c in row.strip("|").split("|")] for row in rows]
    if not cells:
        return ""
    head = "".join(f"<th>{c}</th>" for c in cells[0])
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in cells[1:])
    return f"<table><tr>{head}</tr>{body}</table>"


@functools.lru_cache(maxsize=8)
def _open_dataset(root: str):
    """One open per demo dataset, shared by every rollout of the page."""
    from lerobot.datasets import LeRobotDataset

    return LeRobotDataset("local/report_demos", root=root)


def demo_paths_png(results: dict[str, Any], env_index: int, shots: int) -> str | None:
    """PNG data URI of the cube's (x, y) path in each demo the run conditioned ``env_index`` on."""
    demo_root = Path(results["demo_root"])
    if not (demo_root / "meta" / "info.json").exists():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from gym_scan.bowls import get_environment
    from gym_scan.tasks import get_task
    from lerobot_scan.policies.common.demos import eval_rng

    ds = _open_dataset(str(demo_root))
    if "observation.environment_state" not in ds.meta.features:
        return None
    task_name = "ppp" if "Push" in results["task"] else "pp"
    task = get_task(task_name).describe(get_environment(results["split"], env_index))
    episodes = [e["episode_index"] for e in ds.meta.episodes if task in e["tasks"]]
    # Algorithm 2's draw, as DemoBank.eval_demos makes it (seeded by the run's seed and the task).
    chosen = [int(e) for e in eval_rng(task, results["seed"]).permutation(episodes)[:shots]]
    names = ds.meta.features["observation.environment_state"]["names"]
    ix, iy = names.index("cube_x"), names.index("cube_y")
    fig, ax = plt.subplots(figsize=(2.6, 2.6), dpi=80)
    for ep in chosen:
        meta = ds.meta.episodes[ep]
        rows = ds.hf_dataset.select_columns(["observation.environment_state"])[
            int(meta["dataset_from_index"]) : int(meta["dataset_to_index"])
        ]
        state = np.stack([np.asarray(r) for r in rows["observation.environment_state"]])
        ax.plot(state[:, iy], state[:, ix], lw=1.2, label=f"ep {ep}")
        ax.scatter(state[:1, iy], state[:1, ix], s=8)
    ax.set_xlabel("y (m)")
    ax.set_ylabel("x (m)")
    ax.set_title(f"K={shots} demos: cube path", fontsize=8)
    ax.legend(fontsize=6)
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode()


def rollouts_html(run_dir: Path, results: dict[str, Any], per_kind: int) -> str:
    """Up to ``per_kind`` successful and failed rollouts of the run's largest K, each beside its demos."""
    shots = max(results["shots"], key=int)
    info_path = run_dir / f"k{shots}" / "eval_info.json"
    if not info_path.exists():
        return ""
    picked: dict[bool, list[tuple[int, Path]]] = {True: [], False: []}
    for entry in json.loads(info_path.read_text())["per_task"]:
        metrics = entry["metrics"]
        for success, video in zip(metrics["successes"], metrics.get("video_paths", []), strict=False):
            if len(picked[bool(success)]) < per_kind and Path(video).exists():
                picked[bool(success)].append((int(entry["task_id"]), Path(video)))
    parts = []
    for success, items in picked.items():
        for env_index, video in items:
            demos = demo_paths_png(results, env_index, int(shots))
            demo_img = f'<img src="{demos}" alt="demos of env {env_index}">' if demos else ""
            parts.append(
                f'<figure class="pair"><video controls loop muted src="{data_uri(video, "video/mp4")}" '
                f'width="192"></video>{demo_img}<figcaption>{"success" if success else "failure"}, '
                f"{results['split']} env {env_index}, K={shots}</figcaption></figure>"
            )
    return "".join(parts)


def robustness_html(run_dir: Path, results: dict[str, Any], title: str) -> str:
    """Experiment 2 of one `scan-robustness` run: success per policy and number of sub-optimal demos, and its
    curves."""
    counts = [str(n) for n in range(results["k"] + 1)]
    head = "".join(f"<th>{n}</th>" for n in counts)
    body = "".join(
        f"<tr><td>{html.escape(name)}</td>"
        + "".join(f"<td>{100 * by_n[n]:.1f}%</td>" if n in by_n else "<td></td>" for n in counts)
        + "</tr>"
        for name, by_n in results["success"].items()
    )
    where = f"{len(results['env_indices'])} {results['split']} envs x {results['episodes']} trials"
    parts = [
        f"<h2>Experiment 2: {title}</h2><p>K = {results['k']} {results['robot']} demos, n of them "
        f"sub-optimal (detours {results['detours']}); {where} per point.</p>",
        f"<table><tr><th>n sub-optimal of {results['k']}:</th>{head}</tr>{body}</table>",
    ]
    if (run_dir / "results.png").exists():
        parts.append(f'<img src="{data_uri(run_dir / "results.png", "image/png")}" alt="{title}">')
    return "".join(parts)


def build_report(root: Path, rollouts_per_kind: int = 2) -> str:
    sections = [f"<h1>SCAN results: {html.escape(str(root))}</h1>"]
    rows = collect_rows(root)
    if rows:
        sections += ["<h2>Table 1 (ours beside the paper's)</h2>", markdown_table_to_html(markdown(rows))]
    for results_path in sorted(root.rglob("results.json")):
        results = json.loads(results_path.read_text())
        run_dir = results_path.parent
        title = html.escape(str(run_dir.relative_to(root)))
        if "demo_length" in results:  # scan-robustness's
            sections.append(robustness_html(run_dir, results, title))
            continue
        if "shots" not in results:
            continue
        lines = "".join(
            f"<li>K={k}: {format_mean_std(s)} over {s['n_envs']} envs ({s['n_episodes']} episodes); by slot "
            + ", ".join(f"{slot} {100 * r:.1f}%" for slot, r in s.get("success_by_slot", {}).items())
            + "</li>"
            for k, s in results["shots"].items()
        )
        swapped = " (swapped demos)" if results.get("swapped_demos") else ""
        sections.append(f"<h2>{title}{swapped}</h2><ul>{lines}</ul>")
        if (run_dir / "results.png").exists():
            sections.append(f'<img src="{data_uri(run_dir / "results.png", "image/png")}" alt="{title}">')
        sections.append(rollouts_html(run_dir, results, rollouts_per_kind))
    figures = [p for name in ("attention.png", "tsne.png") for p in sorted(root.rglob(name))]
    if figures:
        sections.append("<h2>Attention maps and contexts (scan-visualize)</h2>")
        sections += [
            f'<figure><img src="{data_uri(p, "image/png")}" alt="{p.name}"><figcaption>'
            f"{html.escape(str(p.relative_to(root)))}</figcaption></figure>"
            for p in figures
        ]
    body = "\n".join(sections)
    return f'<!doctype html><html><head><meta charset="utf-8"><title>SCAN report</title>' \
           f"<style>{STYLE}</style></head><body>{body}</body></html>"  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scan-report", description=__doc__.splitlines()[0])
    parser.add_argument("results_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="default: <results_dir>/report.html")
    parser.add_argument("--rollouts", type=int, default=2, help="successes and failures shown per run")
    args = parser.parse_args(argv)
    if not args.results_dir.is_dir():
        print(f"scan-report: error: {args.results_dir} is not a folder", file=sys.stderr)
        return 2
    out = args.out or args.results_dir / "report.html"
    page = build_report(args.results_dir, args.rollouts)
    tmp = out.with_suffix(".html.tmp")
    tmp.write_text(page)
    tmp.replace(out)
    print(f"[scan-report] wrote {out} ({len(page) / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
