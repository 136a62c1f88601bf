#!/usr/bin/env bash
# Whether two lerobot-train logs (a queue's log, or a cell's train_log.txt) logged the same losses: the step,
# loss, grad norm and every loss term of each INFO line (not the timings), compared line by line. A seeded
# run retraced on another machine (same data, threads and flags) gives the same digits, so a lost checkpoint
# retrained this way is the one that was evaluated. Exit 0 when they agree over the steps both logged.
#   bash tools/same_losses.sh outputs/queue_s45b.log results/image_track/scan_ppp_same/train_log.txt
set -euo pipefail
if [ $# -ne 2 ]; then sed -n 2,6p "$0" >&2; exit 2; fi
losses() {
  grep -a "ot_train.py:[0-9]* step:" "$1" | sed 's/.*INFO/INFO/' \
    | grep -o -e "step:[0-9K]*" -e " loss:[-0-9.]*" -e " grdn:[-0-9.]*" -e " l_[a-z_]*:[-0-9.]*" \
    | paste -sd' ' | sed 's/ step:/\nstep:/g'
}
a=$(losses "$1") b=$(losses "$2")
n=$(( $(wc -l <<< "$a") < $(wc -l <<< "$b") ? $(wc -l <<< "$a") : $(wc -l <<< "$b") ))
if [ -z "$a" ] || [ -z "$b" ]; then echo "no lerobot-train loss lines in $([ -z "$a" ] && echo "$1" || echo "$2")" >&2; exit 2; fi
differ=$(diff <(head -n "$n" <<< "$a") <(head -n "$n" <<< "$b") | grep -c '^<' || true)
echo "$n logged steps compared ($(head -n "$n" <<< "$a" | tail -1 | cut -d' ' -f1)): $differ differ"
[ "$differ" -eq 0 ]
