"""`gym-scan-collect` with the front camera moved: the perception probe's camera-framing experiment.

The env's cameras are constants of `gym_scan.scene`; this harness overrides the front camera's position,
target and field of view (the crop camera shares the position) before the scene is built, then runs the
collector in this process (``--workers`` must stay 1: worker processes would re-import the constants).
Nothing here changes the registered environments; a framing that helps would become a new env version.

    .venv/bin/python tools/collect_camera_variant.py --pos 0.95 -0.05 0.95 --target 0.44 -0.05 0 --fovy 34 \\
        -- --task pp --split base --robot panda --env-indices 0,21,46,63 --episodes-per-env 40 \\
        --action-noise 0.01 --gripper-flip 0.01 --seed 0 --workers 1 \\
        --root data/images/pp_4env_panda_dart_table --repo-id local/scan_pp_4env_panda_dart_table
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import gym_scan.scene as scene


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pos", type=float, nargs=3, required=True, help="front camera position (m)")
    p.add_argument("--target", type=float, nargs=3, required=True, help="point the camera looks at (m)")
    p.add_argument("--fovy", type=float, required=True, help="vertical field of view (degrees)")
    p.add_argument("collect_args", nargs=argparse.REMAINDER, help="-- then gym-scan-collect's arguments")
    args = p.parse_args()
    collect_args = args.collect_args[1:] if args.collect_args[:1] == ["--"] else args.collect_args
    if "--workers" not in collect_args:
        collect_args += ["--workers", "1"]
    elif collect_args[collect_args.index("--workers") + 1] != "1":
        p.error("--workers must be 1: worker processes rebuild the scene from the unmodified constants")
    scene.FRONT_CAMERA_POS = np.array(args.pos)
    scene.FRONT_CAMERA_TARGET = np.array(args.target)
    scene.FRONT_FOVY = args.fovy

    from gym_scan.collect import main as collect

    return collect(collect_args)


if __name__ == "__main__":
    sys.exit(main())
