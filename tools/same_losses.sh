#!/usr/bin/env bash
# Whether two lerobot-train logs (a queue's log, or a cell's train_log.txt) logged the same losses: the step,
# loss, grad norm and every loss term of each INFO line (not the timings), compared line by line. A seeded
# run retraced on another machine (same data, threads and flags) gives the same digits, so a lost checkpoint
# retrained this way is the one that was evaluated. Exit 0 when they agree over the steps both logged.
#   bash tools/same_losses.sh outputs/queue_s45b.log results/image_track/scan_ppp_same/train_log.txt
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -ne 2 ]; then sed -n 2,6p "$0" >&2; exit 2; fi
source examples/recipe_lib.sh  # train_log_lines
losses() {  # one line a logged step: its step:, loss:, grdn: and l_*: fields
  { train_log_lines "$1" || true; } \
    | awk '{ s = ""; for (i = 1; i <= NF; i++) if ($i ~ /^(step|loss|grdn|l_[a-z_]+):/) s = s (s ? " " : "") $i; print s }'
}
a=$(losses "$1")
[ -n "$a" ] || { echo "no lerobot-train loss lines in $1" >&2; exit 2; }
b=$(losses "$2")
[ -n "$b" ] || { echo "no lerobot-train loss lines in $2" >&2; exit 2; }
n=$(printf '%s\n' "$(wc -l <<< "$a")" "$(wc -l <<< "$b")" | sort -n | head -1)
a=$(head -n "$n" <<< "$a") b=$(head -n "$n" <<< "$b")
differ=$(diff <(echo "$a") <(echo "$b") | grep -c '^<' || true)
echo "$n logged steps compared ($(tail -1 <<< "$a" | cut -d' ' -f1)): $differ differ"
[ "$differ" -eq 0 ]
