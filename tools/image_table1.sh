#!/usr/bin/env bash
# The image track's Table 1 and Table 5 (results/image_track/table1/), its report page and the page's
# screenshot, from the committed result folders below: one line per run, a new cell's folder appended.
set -euo pipefail
cd "$(dirname "$0")/.."
I=results/image_track
RUNS=(
  $I/task_batches_ema $I/ppp_task_ema $I/random_cubes results/state_track $I/shipped_pair_scenes
  $I/taskemb_pp $I/tanet_pp $I/scan_pp_noinv $I/scan_pp_seed2 $I/scan_pp_nosa $I/bc_pp_tb $I/metabc_pp
  $I/taskemb_ppp $I/bc_ppp_tb $I/tanet_ppp $I/scan_ppp_same $I/tanet_ppp_same $I/scan_pp_same $I/tanet_pp_same
  $I/metabc_ppp
)
.venv/bin/scan-table "${RUNS[@]}" --out $I/table1 > /dev/null
.venv/bin/scan-report $I --out $I/report.html
(cd $I && timeout 120 chromium --headless --no-sandbox --disable-gpu --screenshot=report_screenshot.png \
  --window-size=1280,2400 report.html 2>&1 | tail -1)
echo "$I/table1/table1.md, $I/report.html"
