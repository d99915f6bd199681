#!/usr/bin/env bash
# The main job (set-up included): bash scripts/main.sh
# Runs the emulator end to end and leaves bags in bags/ and reports in reports/:
#   1. the knee-lever table (clamp kinematics)
#   2. a full cycle in process (clamp simulate) and the same cycle as a ROS 2 lockstep graph (clamp launch),
#      compared sample for sample (clamp compare)
#   3. a real-time closing run of the graph with its timing
#   4. the validation loop on the development recordings in data/measurements (clamp validate), then the held-out
#      measurements played open loop through the plant node with the thesis and the fitted model (clamp import,
#      clamp play --fitted-model; benchmarks/measurement_replay.py, with a plot)
#   5. cycle-to-cycle tuning of the closing deceleration points (clamp tune)
#   6. the flow-valve chain: C2C of the opening on the fitted twin (hydraulic actuator, flow-valve controller),
#      the tuned params file written with its provenance, and a run that loads it (clamp tune --write-params)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
CLAMP=.venv/bin/clamp
stamp=$(date +%Y%m%d-%H%M%S)
mkdir -p bags reports
echo "== 1. kinematics (Table D-1 points)"
$CLAMP kinematics --at 1.59 1.304 0.89 0.6136 0.4529 0.005
echo "== 2. cycle in process and as a lockstep graph"
$CLAMP simulate cycle --bag "bags/cycle-sim-$stamp"
$CLAMP launch cycle --mode lockstep --bag "bags/cycle-lockstep-$stamp"
$CLAMP compare "bags/cycle-sim-$stamp" "bags/cycle-lockstep-$stamp"
echo "== 3. closing in real time"
# a real-time failure does not stop the other stages, but the job says so and exits non-zero at the end
realtime_exit=0
$CLAMP launch closing --mode realtime --bag "bags/closing-realtime-$stamp" || realtime_exit=$?
MEAS=data/measurements     # the development recordings, shipped (a copy of ../shared/measurements)
echo "== 4. validation: fit M01 M03 M05, hold out M02 M04"
$CLAMP validate "$MEAS/M01.csv" "$MEAS/M03.csv" "$MEAS/M05.csv" --holdout "$MEAS/M02.csv" "$MEAS/M04.csv" \
  --report "reports/validation-$stamp"
echo "== 4b. held-out M02 M04 replayed open loop through the plant node: thesis vs fitted model"
.venv/bin/python benchmarks/measurement_replay.py M02 M04 --model "reports/validation-$stamp/fitted_model.json" \
  --plot "reports/validation-$stamp/replay_open_loop.png"
echo "== 5. cycle-to-cycle tuning of the closing"
$CLAMP tune closing --cycles 10
echo "== 6. the flow-valve chain: tune the opening on the twin stage 4 fitted, write the params file, load it"
$CLAMP tune opening --actuator hydraulic --fitted-model "reports/validation-$stamp/fitted_model.json" --cycles 4 \
  --write-params "reports/validation-$stamp/tuned_opening.yaml" --bag "bags/opening-tune-$stamp"
$CLAMP simulate opening --params "reports/validation-$stamp/tuned_opening.yaml" --bag "bags/opening-tuned-$stamp"
if [ "$realtime_exit" -ne 0 ]; then
  echo "main: FAILED: the real-time closing run (stage 3) exited $realtime_exit (its outcome line above says why;" \
       "bag bags/closing-realtime-$stamp); every other stage finished"
  exit "$realtime_exit"
fi
echo "main: ok (every stage, the real-time closing included)"
