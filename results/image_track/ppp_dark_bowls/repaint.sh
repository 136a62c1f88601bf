#!/usr/bin/env bash
# The repaint intervention (README.md): trial 0 of 12 dark-target and 12 light-target novel PPP envs, replayed
# as they are and with the target bowl repainted (dark -> light grey, light -> black) from step 25 on, in the
# scene only (the demos keep their colours). One JSON per trial in OUT; summarised by repaint_summary.py.
#   bash results/image_track/ppp_dark_bowls/repaint.sh [policy_path] [out]
# SPLIT=base DEMOS=data/images/ppp_base_ur5e SEED=2000 DARK=... LIGHT=...: the same on base envs (held-out seed);
# CAMERAS=front or crop: only that camera sees the repaint (the other the bowl's own colour).
# GYM_ID=ScanPickPlace-v0 DEMOS=<PP demos>: the same on pick & place.
set -euo pipefail
cd "$(dirname "$0")/../../.."
POLICY=${1:-outputs/images/tanet_ppp/train/checkpoints/012000/pretrained_model}
OUT=${2:-results/image_track/ppp_dark_bowls/repaint_tanet}
SPLIT=${SPLIT:-novel} DEMOS=${DEMOS:-data/images/ppp_novel_ur5e} SEED=${SEED:-1000} GYM_ID=${GYM_ID:-ScanPickPlacePush-v0}
DARK=${DARK-0 1 2 3 14 15 16 17 42 43 44 48}     # black, maroon, dark green targets, front and rear
LIGHT=${LIGHT-8 9 21 24 25 28 32 35 37 41 49 50}  # lime, silver, lavender, coral, beige
CAMERAS=${CAMERAS:-front,crop} SEEN=$([ "${CAMERAS:-front,crop}" = front,crop ] || echo "_$CAMERAS")
trace() {  # env, condition name, extra flags
  local json=$OUT/env$(printf %03d "$1")_$2.json
  [ -f "$json" ] && return  # a rerun goes on where it stopped
  OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1 .venv/bin/python tools/closed_loop_trace.py --policy-path "$POLICY" \
    --demo-root "$DEMOS" --split "$SPLIT" --task "$GYM_ID" --env-index "$1" --seed "$SEED" \
    --every 1000 --json "$json" "${@:3}" > /dev/null
  echo "env $1 $2: $(grep -o '"stages_completed": [0-9]' "$json")"
}
R=(--repaint-from 25 --repaint-cameras "$CAMERAS")
for e in $DARK; do trace "$e" asis; trace "$e" grey$SEEN --repaint-target 0.8,0.8,0.8 "${R[@]}"; done
for e in $LIGHT; do trace "$e" asis; trace "$e" black$SEEN --repaint-target 0.08,0.08,0.08 "${R[@]}"; done
