#!/usr/bin/env bash
# The state-feedback results of the README: logs of c_0 plus held Gaussian
# exploration on the torque-limited pendulum and the non-normal linear system
# (cwp log), offline D-learning on each with seeds 1..5 (cwp learn), and the
# closed loop of each learned policy beside c_0, its behaviour clone and the LQR
# optimum from 50 held-out starts inside the training box and 50 outside it
# (cwp compare). Prints the tables (cwp tables). Usage: scripts/state_feedback_results.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/state_feedback}
cwp=./build/cwp
mkdir -p "$out"
declare -A flags=(
  [pendulum]="--exploration held --noise 0.1 --hold 0.25"
  [linear]="--exploration held --noise 0.05 --hold 0.2 --grid 27 --horizon 6"
)
for system in pendulum linear; do
  $cwp log "$system" --quiet ${flags[$system]} --out "$out/$system-log"
  for seed in 1 2 3 4 5; do
    $cwp learn --quiet --data "$out/$system-log/log.csv" --out "$out/$system-learned-$seed" --iterations 8 --seed "$seed"
    $cwp compare "$system" --quiet --policy "$out/$system-learned-$seed" --out "$out/$system-compare-$seed"
  done
  $cwp tables "$out"/"$system"-compare-*/compare.json
  echo
done
