#!/usr/bin/env bash
# benches/ros2_cpu.sh: what gyrolat-ros2 costs at 1 kHz, beside the daemon it reads, in one run.
#
#   bash benches/ros2_cpu.sh [SECONDS]     # 30 s per phase by default
#
# gyrolatd runs the simulator at 1000 Hz (real time); the bridge reads its every sample and
# publishes each on imu/data_raw, plus imu/data, gyrolat/latitude and /diagnostics, in a network
# namespace of its own (ros2/tests/netns.sh: nothing of DDS leaves it). Two phases of SECONDS,
# after 5 s of warm-up each: first with no DDS reader (the bridge's own work: the socket, the
# messages, RustDDS's writer), then with a reliable Cyclone DDS reader of imu/data_raw (PyPI's
# cyclonedds, ros2/tests/cyclone_read.py), so that every sample also goes out on the wire and
# is acknowledged. Each phase takes, from /proc/PID/stat, the CPU time (user + system, every
# thread) of the bridge, of the daemon and of the reader, as a share of one core, and the
# bridge's RSS. The goal: the bridge under 5 % of one core. Needs the venv of ros2/tests
# (target/dds-venv; made here if missing, from PyPI).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
secs=${1:-30}
(cd "$repo" && cargo build --release --locked --quiet --bin gyrolatd --bin gyrolat-ros2)
venv=$target/dds-venv
if ! "$venv/bin/python" -c 'import cyclonedds' 2>/dev/null; then
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    cyclonedds==11.0.1 rosbags==0.11.9
fi
work=$(mktemp -d)
trap 'kill "$daemon" 2>/dev/null || true; rm -rf "$work"' EXIT
cat >"$work/gyrolatd.toml" <<EOF
[source]
kind = "simulator"
rate_hz = 1000.0
latitude_deg = 50.45
[publish]
socket = "$work/gyrolat.sock"
EOF
"$target/release/gyrolatd" --config "$work/gyrolatd.toml" 2>"$work/gyrolatd.log" &
daemon=$!
for _ in $(seq 100); do [[ -S $work/gyrolat.sock ]] && break; sleep 0.1; done
export GYROLAT_BENCH_DAEMON=$daemon GYROLAT_BENCH_SECS=$secs
export GYROLAT_BENCH_BRIDGE="$target/release/gyrolat-ros2" GYROLAT_BENCH_SOCKET="$work/gyrolat.sock"
export GYROLAT_BENCH_PYTHON="$venv/bin/python" GYROLAT_BENCH_READER="$repo/ros2/tests/cyclone_read.py"
bash "$repo/ros2/tests/netns.sh" bash -c '
  set -euo pipefail
  hz=$(getconf CLK_TCK)
  # CPU ticks (user + system) of a process, all its threads.
  ticks() { awk "{print \$14 + \$15}" "/proc/$1/stat"; }
  rss() { awk "/VmRSS/ {print \$2}" "/proc/$1/status"; }
  pct() { awk -v a="$1" -v b="$2" -v hz="$hz" -v s="$GYROLAT_BENCH_SECS" \
    "BEGIN {printf \"%.2f %%\", 100 * (b - a) / hz / s}"; }
  "$GYROLAT_BENCH_BRIDGE" --socket "$GYROLAT_BENCH_SOCKET" 2>/dev/null & bridge=$!
  phase() {
    local name=$1 reader=${2:-}
    sleep 5
    local b0 d0 r0=0
    b0=$(ticks "$bridge"); d0=$(ticks "$GYROLAT_BENCH_DAEMON")
    [[ -n $reader ]] && r0=$(ticks "$reader")
    sleep "$GYROLAT_BENCH_SECS"
    local b1 d1 r1=0
    b1=$(ticks "$bridge"); d1=$(ticks "$GYROLAT_BENCH_DAEMON")
    [[ -n $reader ]] && r1=$(ticks "$reader")
    printf "%-26s bridge %s  daemon %s  reader %s  bridge RSS %.1f MiB\n" "$name" \
      "$(pct "$b0" "$b1")" "$(pct "$d0" "$d1")" \
      "$([[ -n $reader ]] && pct "$r0" "$r1" || echo -)" "$(awk -v k="$(rss "$bridge")" "BEGIN {print k / 1024}")"
  }
  phase "no DDS reader"
  "$GYROLAT_BENCH_PYTHON" "$GYROLAT_BENCH_READER" rt/imu/data_raw $((GYROLAT_BENCH_SECS + 10)) \
    reliable >"/tmp/ros2-bench-reader.$$" & reader=$!
  phase "a reliable Cyclone reader" "$reader"
  got=$(grep -c "\"sec\"" "/tmp/ros2-bench-reader.$$" || true)
  rm -f "/tmp/ros2-bench-reader.$$"
  echo "the reader took $got messages in $((GYROLAT_BENCH_SECS + 5)) s"
  kill "$reader" 2>/dev/null || true
  kill -TERM "$bridge"; wait "$bridge"
'
