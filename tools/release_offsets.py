"""Where the teacher lets go: the TCP's offset from the bowl's centre at every release ("open" commanded
after "closed") over the cube's bowl, by slot, in a collected dataset. The reference for a policy that
hovers beside a bowl (`tools/closed_loop_trace.py` prints the same offset at a trial's end).

    python tools/release_offsets.py data/images/pp_base_panda_dart_random_cubes
"""

from __future__ import annotations

import argparse

import numpy as np

from gym_scan.labels import dataset_arrays
from gym_scan.state import SLOTS

NEAR = 0.06  # a release within 6 cm of a bowl's centre is over that bowl


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", help="a gym-scan-collect dataset folder")
    args = p.parse_args()
    state, env_state, action, episode, names = dataset_arrays(args.root)
    tcp, is_open_cmd = state[:, :3], action[:, -1] >= 0.5
    release = np.flatnonzero(is_open_cmd[1:] & ~is_open_cmd[:-1] & (episode[1:] == episode[:-1])) + 1
    for slot in SLOTS:
        bowl = env_state[release][:, [names.index(f"{slot}_bowl_x"), names.index(f"{slot}_bowl_y")]]
        offset = tcp[release, :2] - bowl
        over = np.linalg.norm(offset, axis=1) < NEAR
        mean, std, z = 100 * offset[over].mean(0), 100 * offset[over].std(0), tcp[release][over, 2].mean()
        print(f"{slot}: {over.sum()} releases, TCP - bowl centre x {mean[0]:+.2f} (std {std[0]:.2f}) cm, "
              f"y {mean[1]:+.2f} (std {std[1]:.2f}) cm, TCP z {z:.3f} m")  # fmt: skip


if __name__ == "__main__":
    main()
