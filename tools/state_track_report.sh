#!/usr/bin/env bash
# results/state_track/report.html: lay the state track's evaluation folders (with their videos) out under
# the run names of results/state_track (hard links, no copies), then scan-report and a Chromium screenshot.
set -euo pipefail
cd "$(dirname "$0")/.."
S=outputs/state_track T=outputs/report_tree
rm -rf $T && mkdir -p $T/pp $T/ppp
link() { cp -al "$S/$1" "$T/$2"; }
for n in scan_ur5e scan_ur5e_swapped bc_ur5e taskemb_ur5e taskemb_ur5e_swapped tanet_ur5e tanet_ur5e_swapped \
         metabc_ur5e metabc_ur5e_swapped; do link pp_final/test_$n pp/test_$n; done
link pp_final/test_scan_panda pp/test_scan_ur5e2panda   # UR5e-trained, Panda demos at test
link pp_final/test_tanet_panda pp/test_tanet_ur5e2panda
for n in scan tanet taskemb metabc; do link pp_same/test_${n}_panda pp/test_${n}_panda; done  # same expert: Panda demos
for n in taskemb tanet metabc; do link pp_final/test_${n}_ur5e_step3000 pp/test_${n}_ur5e_t20; done  # 20 trials
for n in scan_ur5e scan_ur5e_swapped bc_ur5e taskemb_ur5e taskemb_ur5e_swapped; do link ppp_final/test_$n ppp/test_$n; done
link ppp_final/test_tanet_ur5e_step3000 ppp/test_tanet_ur5e            # checkpoints chosen on base envs
link ppp_final/test_tanet_ur5e_step3000_swapped ppp/test_tanet_ur5e_swapped
link ppp_final/test_metabc_ur5e_step1000 ppp/test_metabc_ur5e
# same expert, each at its checkpoint chosen on base envs; then the same with the EMA of the weights
for n in scan_panda_step4000 tanet_panda_step3000 taskemb_panda_step4000 metabc_panda_step1000; do
  link ppp_same/test_$n ppp/test_${n%_step*}
done
for n in scan_panda_step4000 tanet_panda_step4000 taskemb_panda_step4000 metabc_panda_step4000; do
  link ppp_same_ema/test_$n ppp/test_${n%_step*}_ema
done
link ppp_same_ema/test_scan_panda_step4000_swapped ppp/test_scan_panda_ema_swapped
for n in scan_ur5e_step6000 scan_ur5e_step6000_swapped tanet_ur5e_step4000 tanet_ur5e_step4000_swapped; do
  link ppp_ema/test_$n ppp/test_$(echo $n | sed 's/_step[0-9]*/_ema/')        # UR5e demos, EMA
done
for v in scan_env0 tanet_env0; do link visualize/$v pp/visualize_$v; done
.venv/bin/scan-report $T --out results/state_track/report.html --rollouts 1
"$(command -v chromium || command -v chromium-browser)" --headless --no-sandbox --disable-gpu \
  --window-size=1200,1600 --screenshot=results/state_track/report_screenshot.png \
  "file://$PWD/results/state_track/report.html"
