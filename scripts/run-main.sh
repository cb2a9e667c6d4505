#!/usr/bin/env bash
# The main job: builds everything, starts lidar-focusd on simulated hardware (the embedded
# default configuration), runs a focus calibration through lidarctl with its progress bar,
# and prints the found s0 and its sigma beside the simulator's hidden truth. The daemon
# then stays up for you to explore with lidarctl (the commands are printed) until Ctrl-C.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh

run_dir=$(mktemp -d -t lidar-focusd.XXXXXX)
socket="$run_dir/api.sock"
# The operator's web page on loopback (docs/WEB.md): the first free port from 8080, and an
# operator token of this run's own for its controls.
web_port=8080
while [ "$web_port" -lt 8180 ] && (exec 3<>"/dev/tcp/127.0.0.1/$web_port") 2>/dev/null; do
  web_port=$((web_port + 1))
done
token="$run_dir/operator-token"
(umask 077; head -c 18 /dev/urandom | base64 > "$token")
build/bin/lidar-focusd --simulate --socket "$socket" --state-dir "$run_dir/state" \
  --set web.enabled=true --set "web.port=$web_port" --set "api.operator_token_file=$token" \
  "$@" 2> "$run_dir/daemon.log" &
daemon=$!
stop() {
  kill -TERM "$daemon" 2>/dev/null && wait "$daemon" 2>/dev/null || true
  echo "lidar-focusd stopped; its log: $run_dir/daemon.log"
}
trap stop EXIT
for _ in $(seq 100); do [ -S "$socket" ] && break; sleep 0.1; done
ctl=(build/bin/lidarctl --socket "$socket")

echo "== lidar-focusd on simulated hardware (socket $socket)"
"${ctl[@]}" status
echo
echo "== home the focus axis and arm the laser"
"${ctl[@]}" stage home
"${ctl[@]}" laser arm
echo
echo "== focus calibration"
result=$("${ctl[@]}" --json focus calibrate)
"${ctl[@]}" focus history --limit 1
status=$("${ctl[@]}" --json status)
python3 - "$result" "$status" <<'PY'
import json, sys
done = json.loads(sys.argv[1]); status = json.loads(sys.argv[2])
r = done.get("result", done)
truth = status["sim_truth"]["s0_um"]
s0, sigma = r["s0_um"], r["sigma_um"]
print()
print(f"found s0       = {s0:10.2f} um  +- {sigma:.2f} um (1 sigma), verdict {r['verdict']}")
print(f"hidden truth   = {truth:10.2f} um  (the simulator's; real hardware has none)")
print(f"error          = {s0 - truth:+10.2f} um = {(s0 - truth) / sigma:+.2f} sigma")
print(f"fiber now at   = {r['target_position_um']:10.2f} um ({r['target']} target, q = {r['target_q_um']:.1f} um)")
PY
echo
echo "The daemon keeps running. Its web page: http://127.0.0.1:$web_port/ (the controls"
echo "unlock with the operator token in $token)."
echo "Try, in another shell:"
echo "  ${ctl[*]} status"
echo "  ${ctl[*]} stage move 1500"
echo "  ${ctl[*]} acquire --shots 4000"
echo "  ${ctl[*]} model efficiency --z-m 50,100,200,500,1000"
echo "  ${ctl[*]} events"
echo "  ${ctl[*]} stage home --axis x; ${ctl[*]} stage home --axis y; ${ctl[*]} focus align"
echo "     (restart with --set sim.truth.fiber_dx_um=250 to give it something to centre)"
echo "Ctrl-C stops it."
wait "$daemon"
