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
# TRANSCRIPT_WS: a workspace to reuse (its install/ is built only when missing); default a new temporary one
WS=${TRANSCRIPT_WS:-$(mktemp -d /tmp/ros2cli-ws.XXXX)}
mkdir -p "$WS" "$(dirname "$OUT")"
TMP_OUT=$OUT.partial
: > "$TMP_OUT"
log() { echo "$@" | tee -a "$TMP_OUT"; }
run() {   # run a command, its text in the transcript
  log "\$ $*"
  "$@" 2>&1 | tee -a "$TMP_OUT"
  log ""
}
PIDS=()
stop_nodes() { for p in "${PIDS[@]}"; do kill -INT -- -"$p" 2>/dev/null; done; sleep 2;
               for p in "${PIDS[@]}"; do kill -KILL -- -"$p" 2>/dev/null; done; PIDS=(); }
cleanup() { stop_nodes; ros2 daemon stop > /dev/null 2>&1; }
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
if [ -d install ]; then
  log "# colcon build --base-paths src: reused $WS/install"
else
  t0=$(date +%s.%N)
  colcon build --base-paths "$ROOT/src" > colcon.log 2>&1 || { log "colcon build failed: $(tail -3 colcon.log)"; exit 1; }
  log "# colcon build --base-paths src: $(python -c "print(round($(date +%s.%N) - $t0, 1))") s"
fi
set +u; source install/setup.bash; set -u
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-77}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
PARAMS=$ROOT/config/closing.yaml
cd "$ROOT"
ros2 daemon stop > /dev/null 2>&1; ros2 daemon start > /dev/null 2>&1   # the graph cache for list / info / param
run ros2 pkg executables clamp_harness
run ros2 pkg executables clamp_io
run ros2 interface show clamp_interfaces/msg/ValveTelegram
# the loop topics and their types, from the topic table; `ros2 topic echo NAME TYPE` subscribes before the topic
# exists, so the echoes are started first and each prints the graph's first message of its topic
TOPIC_TYPES=$(python -c "
from clamp_io import topics
for t in topics.TOPICS:
    if t.qos == 'loop' or t.name == '/diagnostics':
        print(t.name, t.msg_type)")
echo_file() { echo "$WS/echo_${1//\//_}.txt"; }
while read -r topic type; do
  timeout 90 ros2 topic echo --once "$topic" "$type" > "$(echo_file "$topic")" 2>&1 &
done <<< "$TOPIC_TYPES"
ECHOS=$(jobs -p)
sleep 10
# lockstep: the clock master holds the graph at tick 0 until all four nodes are ready, then runs the closing
# (paced at 100 ticks per wall second so that the CLI sees it running: about 30 s)
setsid ros2 run clamp_harness clock --bag "$WS/attached-$$" --max-ticks 15000 --max-rate 100 > "$WS/clock.log" 2>&1 &
PIDS+=($!)
for pn in "clamp_io io_rack" "clamp_plant plant" "clamp_reference reference" "clamp_controller controller"; do
  set -- $pn
  setsid ros2 run "$1" "$2" --ros-args -p use_sim_time:=true --params-file "$PARAMS" > "$WS/$2.log" 2>&1 &
  PIDS+=($!)
done
for i in $(seq 1 60); do grep -q 'graph matched' "$WS/clock.log" && break; sleep 1; done
sleep 3
run ros2 node list
run ros2 topic list -t
run ros2 topic info /io/valve --verbose
run ros2 param get /controller estimator
run ros2 param get /controller actuator
run ros2 param get /plant mold_mass_kg
run ros2 param get /io_rack adc_bits
wait $ECHOS 2>/dev/null
while read -r topic type; do
  log "\$ ros2 topic echo --once $topic $type"
  head -60 "$(echo_file "$topic")" | tee -a "$TMP_OUT"
  log ""
done <<< "$TOPIC_TYPES"
for i in $(seq 1 120); do grep -q '^ok\|FAILED' "$WS/clock.log" && break; sleep 1; done
log "# clock master's last lines:"; tail -3 "$WS/clock.log" | tee -a "$TMP_OUT"; log ""
stop_nodes
# wall clock: the rack starts the epoch once every node reported ready; hz of the valve telegram, then the rack's
# own /diagnostics status (its ticks per wall second: what the rack ran, beside what `ros2 topic hz` received)
for pn in "clamp_io io_rack" "clamp_plant plant" "clamp_reference reference" "clamp_controller controller"; do
  set -- $pn
  setsid ros2 run "$1" "$2" --ros-args --params-file "$PARAMS" > "$WS/rt_$2.log" 2>&1 &
  PIDS+=($!)
done
for i in $(seq 1 60); do grep -q 'every node ready' "$WS/rt_io_rack.log" && break; sleep 1; done
sleep 4
log "# load average before hz: $(cut -d' ' -f1-3 /proc/loadavg)"
# 30 s: the first reports of `ros2 topic hz` include its own start (a Python subscriber of a 1 kHz topic); the last
# ones are over the last 2000 messages only (about 2 s at 1 kHz)
log "\$ timeout -s INT 30 ros2 topic hz /io/valve --window 2000 --wall-time   (first and last reports)"
timeout -s INT 30 ros2 topic hz /io/valve --window 2000 --wall-time > "$WS/hz.txt" 2>&1
{ head -4 "$WS/hz.txt"; echo "..."; tail -6 "$WS/hz.txt"; } | tee -a "$TMP_OUT"
log "# load average after hz: $(cut -d' ' -f1-3 /proc/loadavg)"
log ""
FILTER='m.status[0].name == "/io_rack"'
log "\$ ros2 topic echo --once /diagnostics diagnostic_msgs/msg/DiagnosticArray --filter '$FILTER'   (wall clock)"
timeout 20 ros2 topic echo --once /diagnostics diagnostic_msgs/msg/DiagnosticArray --filter "$FILTER" 2>&1 | head -70 | tee -a "$TMP_OUT"
log ""
log "# nodes' last log lines (wall clock):"
for n in io_rack plant reference controller; do log "## $n"; tail -4 "$WS/rt_$n.log" | tee -a "$TMP_OUT"; done
stop_nodes
log "# load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
log "# complete: true"
mv "$TMP_OUT" "$OUT"
echo "transcript: $OUT"
