#!/usr/bin/env bash
# The mechanical part of committing one image Table 1 cell, after the recipe's train / validate / test:
# copies the validation curve and the meta-tests (results.json and .png, no videos) from the run's OUT into
# results/image_track/<cell>/, then the diagnostics every cell has: success by target bowl and by cube start,
# the trials paired with SCAN's on the same scenes, the swap control paired with its K = 5 run, the scenes
# won in both bowl orders; and the checkpoint the meta-test evaluated, exported (scan-export, ~3 MB) into
# <cell>/policy/, so a later session fine-tunes or re-tests it without retraining (the run's outputs/ folder
# does not survive a fresh machine). The cell's README (what it shows) is written by hand.
#   bash tools/finish_cell.sh OUT CELL SCAN_TEST [TRAIN_LOG]
#   bash tools/finish_cell.sh outputs/images/tanet_ppp results/image_track/tanet_ppp \
#     results/image_track/ppp_task_ema/test_ur5e outputs/queue_s42.log
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 3 ]; then sed -n 2,9p "$0" >&2; exit 2; fi
R=$1 D=$2 SCAN=$3 LOG=${4:-} BIN=.venv/bin P=.venv/bin/python
source examples/recipe_lib.sh  # chosen_checkpoint, train_log_lines
NAME=$(basename "$D")
for f in best.json curve.json curve.png; do
  [ -f "$R/train/val/$f" ] || { echo "$R/train/val/$f missing: validate first" >&2; exit 2; }
done
for v in val val_trained; do  # val_trained: an EMA run's trained weights, validated beside it
  [ -f "$R/train/$v/curve.json" ] || continue
  mkdir -p "$D/$v" && cp "$R/train/$v"/{best.json,curve.json,curve.png} "$D/$v/"
done
tests=()
for t in "$R"/test_*/; do
  t=$(basename "$t")
  [ -f "$R/$t/results.json" ] || continue  # a meta-test still running (or stopped) has none yet
  mkdir -p "$D/$t" && cp "$R/$t/results.json" "$R/$t/results.png" "$D/$t/" && tests+=("$t")
done
main=$(printf '%s\n' "${tests[@]}" | grep -v -e _k1 -e _swapped -e _finetuned | head -1)
[ -n "$main" ] || { echo "no finished K = 5 meta-test in $R" >&2; exit 2; }
if [ -n "$LOG" ]; then  # lerobot-train's INFO lines of the run, from the log its queue wrote
  (echo "# lerobot-train log lines (INFO) of $NAME, from $LOG"
   train_log_lines "$LOG") > "$D/train_log.txt"
fi
$P tools/success_by_bowl.py "$R/$main" --shots 5 --out "$D/$main/success_by_bowl.json" | tail -3
$P tools/success_by_cube.py "$R/$main" --shots 5 --out "$D/$main/success_by_cube" | tail -3
$P tools/scene_orders.py "$D/$main" --out "$D/$main/scene_orders.json"
$P tools/paired_trials.py "$R/$main" "$SCAN" --labels "$NAME" scan --out "$D/paired_vs_scan" | tail -3
if [ -f "$R/${main}_swapped/results.json" ]; then
  $P tools/paired_trials.py "$R/$main" "$R/${main}_swapped" --swap-control --labels right_demos swapped_demos \
    --out "$D/paired_swap_control" | tail -3
fi
ckpt=$(chosen_checkpoint "$R/train")
$BIN/scan-export "$ckpt" "$D/policy" --results "$D/$main/results.json" | tail -1
echo "$D: ${tests[*]}, policy/; next: its README.md, then bash tools/image_table1.sh"
