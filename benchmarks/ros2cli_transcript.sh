#!/usr/bin/env bash
# The ROS user's view of the graph, with the real ROS 2 CLI (issue 15 must-show 2; not needed by CI).
# Needs ros2cli: either installed into the project's venv (../shared/tools/ros2cli/README.md), or built outside
# the repository and named by ROS2CLI_SETUP (a setup.bash that puts `ros2` on PATH for the venv's python, e.g.
# /work/wt/ros2ux-ros2cli/setup.bash made by that folder's build.sh). Builds a colcon install
# of src/ in a temporary workspace, starts the clock master and the four nodes with `ros2 run` (lockstep, sim
# time), and records what `ros2 node list`, `ros2 topic list/info/echo --once`, `ros2 param get/list` print; then
# the four nodes on wall clock for `ros2 topic hz /io/valve` (with the load average before and after: the rate
# depends on what else the host runs) and their /diagnostics. Writes reports/ros2cli/transcript.txt (OUT.partial
# while it runs; its last line says whether it is complete).
# Usage: [ROS2CLI_SETUP=.../setup.bash] nice bash benchmarks/ros2cli_transcript.sh [OUT]
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=${1:-$ROOT/reports/ros2cli/transcript.txt}
VENV=$ROOT/.venv
ROS2CLI_SETUP=${ROS2CLI_SETUP:-$VENV/setup.bash}
[ -f "$ROS2CLI_SETUP" ] || { echo "no ros2cli set-up file $ROS2CLI_SETUP (install ros2cli, see ../shared/tools/ros2cli/README.md, or set ROS2CLI_SETUP)" >&2; exit 2; }
WS=$(mktemp -d /tmp/ros2cli-ws.XXXX)
mkdir -p "$(dirname "$OUT")"
TMP_OUT=$OUT.partial
: > "$TMP_OUT"
log() { echo "$@" | tee -a "$TMP_OUT"; }
run() {   # run a command, its text in the transcript
  log "\$ $*"
  "$@" 2>&1 | tee -a "$TMP_OUT"
  log ""
}
PIDS=()
cleanup() { for p in "${PIDS[@]}"; do kill -INT -- -"$p" 2>/dev/null; done; sleep 2;
            for p in "${PIDS[@]}"; do kill -KILL -- -"$p" 2>/dev/null; done; }
trap cleanup EXIT
log "# ros2cli transcript, $(date -u +%Y-%m-%dT%H:%M:%SZ), $(uname -n), commit $(git -C "$ROOT" rev-parse --short HEAD)"
set +u
source "$VENV/bin/activate"
source "$ROS2CLI_SETUP"
set -u
command -v ros2 > /dev/null || { echo "ros2 is not on PATH after sourcing $ROS2CLI_SETUP" >&2; exit 2; }
export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"     # ament_cmake + rosidl for clamp_interfaces
log "# ros2: $(command -v ros2) ($(python -c 'import importlib.metadata as m; print("ros2cli", m.version("ros2cli"))')), load average $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) CPUs"
cd "$WS"
t0=$(date +%s.%N)
colcon build --base-paths "$ROOT/src" > colcon.log 2>&1 || { log "colcon build failed: $(tail -3 colcon.log)"; exit 1; }
log "# colcon build --base-paths src: $(python -c "print(round($(date +%s.%N) - $t0, 1))") s"
set +u; source install/setup.bash; set -u
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-77}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
PARAMS=$ROOT/config/closing.yaml
cd "$ROOT"
run ros2 pkg executables clamp_harness
run ros2 pkg executables clamp_io
run ros2 interface show clamp_interfaces/msg/ValveTelegram
# lockstep: the clock master holds the graph at tick 0 until all four nodes are ready, then runs the closing
setsid ros2 run clamp_harness clock --bag "$WS/attached" --max-ticks 15000 --max-rate 150 > "$WS/clock.log" 2>&1 &
PIDS+=($!)
for pn in "clamp_io io_rack" "clamp_plant plant" "clamp_reference reference" "clamp_controller controller"; do
  set -- $pn
  setsid ros2 run "$1" "$2" --ros-args -p use_sim_time:=true --params-file "$PARAMS" > "$WS/$2.log" 2>&1 &
  PIDS+=($!)
done
sleep 8
TOPICS="/plant/analog /io/measurement /io/valve /reference/setpoint /controller/command /plant/state /plant/forces /io/counters /diagnostics/timing /diagnostics"
for topic in $TOPICS; do     # in parallel: the paced run lasts about 20 s
  timeout 25 ros2 topic echo --once "$topic" --no-daemon > "$WS/echo_${topic//\//_}.txt" 2>&1 &
done
ECHOS=$(jobs -p | tail -10)
run ros2 node list --no-daemon
run ros2 topic list -t --no-daemon
run ros2 topic info /io/valve --verbose --no-daemon
wait $ECHOS 2>/dev/null
for topic in $TOPICS; do
  log "\$ ros2 topic echo --once $topic --no-daemon"
  head -40 "$WS/echo_${topic//\//_}.txt" | tee -a "$TMP_OUT"
  log ""
done
run ros2 param list /controller --no-daemon
run ros2 param get /controller estimator --no-daemon
run ros2 param get /controller actuator --no-daemon
run ros2 param get /plant mold_mass_kg --no-daemon
for i in $(seq 1 120); do grep -q '^ok\|FAILED' "$WS/clock.log" && break; sleep 1; done
log "# clock master's last lines:"; tail -3 "$WS/clock.log" | tee -a "$TMP_OUT"; log ""
cleanup; PIDS=()
# wall clock: the rack starts the epoch once every node reported ready; hz of the valve telegram
for pn in "clamp_io io_rack" "clamp_plant plant" "clamp_reference reference" "clamp_controller controller"; do
  set -- $pn
  setsid ros2 run "$1" "$2" --ros-args --params-file "$PARAMS" > "$WS/rt_$2.log" 2>&1 &
  PIDS+=($!)
done
sleep 6
log "# load average before hz: $(cut -d' ' -f1-3 /proc/loadavg)"
log "\$ timeout -s INT 12 ros2 topic hz /io/valve --window 2000 --wall-time"
timeout -s INT 12 ros2 topic hz /io/valve --window 2000 --wall-time 2>&1 | tail -8 | tee -a "$TMP_OUT"
log "# load average after hz: $(cut -d' ' -f1-3 /proc/loadavg)"
log ""
log "\$ ros2 topic echo --once /diagnostics --filter 'm.status[0].name == \"/io_rack\"' --no-daemon   (wall clock)"
timeout 15 ros2 topic echo --once /diagnostics --filter 'm.status[0].name == "/io_rack"' --no-daemon 2>&1 | head -70 | tee -a "$TMP_OUT"
log ""
log "# nodes' last log lines (wall clock):"
for n in io_rack plant reference controller; do log "## $n"; tail -4 "$WS/rt_$n.log" | tee -a "$TMP_OUT"; done
cleanup; PIDS=()
log "# complete: true"
mv "$TMP_OUT" "$OUT"
echo "transcript: $OUT"
