"""Give every committed results.json the provenance fields new runs record (lerobot_scan.protocol.provenance).

Results written before the fields existed name their checkpoint and demos only by path, mostly of folders
that are not in the repo (outputs/). The rules read those paths once, here, so no reader has to:

- policy_type: the shipped folder's provenance.json, else ``train_<type>`` in the path, else ``bc_``/``scan``;
- obs_type: "state" for paths under a state folder (``data/state``, ``state_track``, ``*_state``);
- demo_robot: "ur5e" or "panda" in the demo folder's name (the swap control's copy keeps it);
- train_demo_robot: the shipped folder's provenance.json, else None for BC (it takes no demos), "panda" for
  runs of a same-expert output folder (``*_same*``), "ur5e" otherwise (every other run trained on UR5e demos);
- checkpoint_step: ``checkpoints/<step>/``; None for ``checkpoints/last`` (its step was not recorded);
- ema: True for runs of an ``*_ema`` output folder that evaluated the average (every EMA run lives in one);
- train_dataset: None (the training command is in each results README), fine_tuned: False (none was).

`scan-robustness` results (several policies, no ``policy_path``) get ``policies``: each curve's name is the
shipped checkpoint it ran (``checkpoints/<name>_<task>_image``, every such run so far; their READMEs give the
commands), with ``demo_robot`` the results' ``robot``.

Only missing fields are filled (a field added later reaches files that have the others); each file filled gets
``"provenance_backfilled": true``; a file that has every field is left alone.

    python tools/backfill_provenance.py results
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from lerobot_scan.protocol.provenance import FIELDS, PROVENANCE_FILE
from lerobot_scan.protocol.report import write_json_atomic
from lerobot_scan.protocol.swap import TASK_OF_GYM_ID

ROOT = Path(__file__).resolve().parents[1]


def inferred(results: dict) -> dict:
    policy, demos = results["policy_path"], results["demo_root"]
    shipped = ROOT / policy / PROVENANCE_FILE
    if shipped.is_file():
        fields = json.loads(shipped.read_text())
    else:
        typed = re.search(r"train_([a-z]+)/", policy)
        step = re.search(r"checkpoints/(\d+)/", policy)
        ema_run = re.search(r"_ema/", policy) is not None and not results.get("trained_weights")
        policy_type = typed.group(1) if typed else ("bc" if "/bc_" in policy else "scan")
        fields = {
            "policy_type": policy_type,
            "obs_type": "state" if re.search(r"state", policy) else "images",
            "checkpoint_step": int(step.group(1)) if step else None,
            "ema": ema_run,
            "train_dataset": None,
            "fine_tuned": False,
            "train_demo_robot": None if policy_type == "bc" else ("panda" if "_same" in policy else "ur5e"),
        }
    robot = re.search(r"(ur5e|panda)", Path(demos).name) or re.search(r"(ur5e|panda)", demos)
    fields["demo_robot"] = robot.group(1) if robot else None
    return {key: fields.get(key) for key in FIELDS}


def robustness_policies(results: dict) -> dict:
    task = TASK_OF_GYM_ID[results["task"]]
    policies = {}
    for name in results["success"]:
        shipped = ROOT / "checkpoints" / f"{name}_{task}_image" / PROVENANCE_FILE
        fields = json.loads(shipped.read_text())  # a name with no shipped folder stops the backfill
        policies[name] = {**{key: fields.get(key) for key in FIELDS}, "demo_robot": results["robot"]}
    return policies


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path)
    args = p.parse_args(argv)
    done = 0
    for path in sorted(args.folder.rglob("results.json")):
        results = json.loads(path.read_text())
        if "demo_length" in results and "policies" not in results:  # scan-robustness's
            write_json_atomic(
                path, {**results, "policies": robustness_policies(results), "provenance_backfilled": True}
            )
            done += 1
            print(f"{path}: policies {sorted(results['success'])}")
            continue
        missing = [key for key in FIELDS if key not in results]
        if "policy_path" not in results or not missing:
            continue
        head = {k: v for k, v in results.items() if k != "shots"}
        found = inferred(results)
        fields = {**{k: found[k] for k in missing}, "provenance_backfilled": True}
        write_json_atomic(path, {**head, **fields, "shots": results.get("shots", {})})
        done += 1
        print(f"{path}: {fields}")
    print(f"backfilled {done} results.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
