#!/usr/bin/env bash
# benches/mqtt.sh: gyrolat-mqtt against Debian's mosquitto over TLS with a password file (a CA
# made here with openssl), two measures, each beside its yardstick in the same run.
#
#   bash benches/mqtt.sh outage [MINUTES]   # default 10
#   bash benches/mqtt.sh fleet [N [SPEED]]  # default 50 vehicles, the simulator at 1× real time
#
# outage: one daemon reporting 10 times a second ([publish] interval_s = 0.1), its bridge at
#   interval_s 0 (every report). 60 s with the broker up (the yardstick: the bridge's RSS while
#   it publishes), then the broker stopped for MINUTES, the bridge's RSS (VmRSS) read every
#   10 s, and its CPU share over the outage; then the broker started again and the time to the
#   first message a subscriber gets. Flat memory: the last RSS of the outage within 1 MiB of
#   the first.
# fleet: N daemons (the simulator at 100 Hz, distinct seeds, SPEED× real time: at 10 they
#   converge within the 40 s, so that the late subscriber finds a fix) and N bridges (distinct ids,
#   interval_s 1) on one broker. After 40 s, a late subscriber with --retained-only counts the
#   vehicles whose status, latitude and fix it holds; then for 60 s a subscriber to every
#   latitude takes each message's arrival (its clock) against the report's own time: the
#   latency, whose worst must be under 2 s. Per bridge: CPU share and RSS over those 60 s,
#   beside the daemons' (the yardstick: what each vehicle runs already).
#
# Needs mosquitto, mosquitto-clients and openssl (bash tests/run.sh installs them). Not part
# of .ci/run: the outage alone is ten minutes.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
mode=${1:-}
(cd "$repo" && cargo build --release --locked --quiet --bin gyrolatd --bin gyrolat-mqtt)
work=$(mktemp -d)
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"' EXIT

# --- the broker ------------------------------------------------------------------------------------
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 2 -subj "/CN=bench CA" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -keyout "$work/ca.key" -out "$work/ca.pem" 2>/dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=127.0.0.1" \
  -keyout "$work/server.key" -out "$work/server.csr" 2>/dev/null
printf 'subjectAltName=IP:127.0.0.1\nbasicConstraints=CA:FALSE\n' >"$work/server.ext"
openssl x509 -req -days 2 -in "$work/server.csr" -CA "$work/ca.pem" -CAkey "$work/ca.key" \
  -CAcreateserial -extfile "$work/server.ext" -out "$work/server.pem" 2>/dev/null
mosquitto_passwd -c -b "$work/passwd" fleet bench-password
echo bench-password >"$work/password"
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cat >"$work/mosquitto.conf" <<EOF
user $(id -un)
per_listener_settings false
allow_anonymous false
password_file $work/passwd
persistence false
max_queued_messages 100000
listener $port 127.0.0.1
cafile $work/ca.pem
certfile $work/server.pem
keyfile $work/server.key
EOF
broker=
broker_start() {
  mosquitto -c "$work/mosquitto.conf" 2>"$work/mosquitto.log" &
  broker=$!
  pids+=("$broker")
  while ! (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; do sleep 0.05; done
}
broker_stop() { kill "$broker" && wait "$broker" 2>/dev/null || true; }
sub() { # SECONDS ARGS...: mosquitto_sub on the broker, as the fleet's subscriber, for SECONDS
  local secs=$1
  shift
  timeout "$secs" mosquitto_sub -V mqttv5 -h 127.0.0.1 -p "$port" --cafile "$work/ca.pem" \
    -u fleet -P bench-password "$@" || true
}

# --- a vehicle: a daemon and its bridge ------------------------------------------------------------
speed=1.0
vehicle() { # N REPORT_INTERVAL BRIDGE_INTERVAL
  local d=$work/v$1
  mkdir -p "$d"
  cat >"$d/gyrolatd.toml" <<EOF
[source]
kind = "simulator"
rate_hz = 100.0
latitude_deg = 50.45
seed = $1
speed = $speed
[publish]
socket = "$d/gyrolat.sock"
interval_s = $2
EOF
  cat >"$d/mqtt.toml" <<EOF
[daemon]
socket = "$d/gyrolat.sock"
[mqtt]
url = "mqtts://127.0.0.1:$port"
ca_file = "$work/ca.pem"
username = "fleet"
password_file = "$work/password"
id = "vehicle-$1"
interval_s = $3
EOF
  "$target/release/gyrolatd" --config "$d/gyrolatd.toml" 2>"$d/gyrolatd.log" &
  echo $! >"$d/daemon.pid"
  pids+=($!)
  "$target/release/gyrolat-mqtt" --config "$d/mqtt.toml" 2>"$d/mqtt.log" &
  echo $! >"$d/bridge.pid"
  pids+=($!)
}
ticks() { # PID: user + system CPU ticks (USER_HZ, 100 /s)
  awk '{ sub(/.*\) /, ""); print $12 + $13 }' "/proc/$1/stat"
}
rss_kib() { awk '/^VmRSS:/ { print $2 }' "/proc/$1/status"; }

case $mode in
outage)
  minutes=${2:-10}
  broker_start
  vehicle 1 0.1 0
  bridge=$(cat "$work/v1/bridge.pid")
  sleep 60
  rss_up=$(rss_kib "$bridge")
  got=$(sub 5 -t 'gyrolat/vehicle-1/latitude' -C 20 | wc -l)
  echo "broker up: the bridge's RSS ${rss_up} KiB; a subscriber got $got latitudes in 5 s at most"
  broker_stop
  t0=$SECONDS c0=$(ticks "$bridge")
  first= last= max=0
  while ((SECONDS - t0 < minutes * 60)); do
    sleep 10
    r=$(rss_kib "$bridge")
    first=${first:-$r} last=$r
    ((r > max)) && max=$r
  done
  cpu=$(awk -v a="$c0" -v b="$(ticks "$bridge")" -v s=$((SECONDS - t0)) 'BEGIN { printf "%.2f", (b - a) / s }')
  echo "broker away $minutes min: RSS first ${first} KiB, last ${last} KiB, most ${max} KiB; CPU ${cpu} % of a core"
  broker_start
  back=$(date +%s.%N)
  at=$(sub 10 -t 'gyrolat/vehicle-1/latitude' -C 1 -F '%U' | head -n 1)
  awk -v a="$back" -v b="${at:-0}" 'BEGIN { if (b == 0) print "nothing within 10 s of the broker'"'"'s return"; else printf "broker back: the first latitude %.2f s after its start\n", b - a }'
  echo "the bridge's log:"
  sed 's/^/  /' "$work/v1/mqtt.log"
  awk -v f="$first" -v l="$last" 'BEGIN { exit !(l - f <= 1024) }'
  ;;
fleet)
  n=${2:-50} speed=${3:-1.0}
  broker_start
  for ((i = 1; i <= n; i++)); do vehicle "$i" 1.0 1; done
  sleep 40
  retained=$(sub 20 -t 'gyrolat/+/+' --retained-only -F '%t' | sort -u)
  status=$(grep -c '/status$' <<<"$retained" || true)
  latitude=$(grep -c '/latitude$' <<<"$retained" || true)
  fix=$(grep -c '/fix$' <<<"$retained" || true)
  echo "a late subscriber holds: status of $status, latitude of $latitude, fix of $fix vehicles (of $n)"
  declare -A c0
  for ((i = 1; i <= n; i++)); do
    c0[b$i]=$(ticks "$(cat "$work/v$i/bridge.pid")")
    c0[d$i]=$(ticks "$(cat "$work/v$i/daemon.pid")")
  done
  t0=$(date +%s.%N)
  # The yardstick: the same reports of every vehicle straight from their sockets, stamped on
  # arrival by the same clock.
  python3 - "$work" "$n" >"$work/direct.txt" <<'EOF2' &
import json, selectors, socket, sys, time
work, n = sys.argv[1], int(sys.argv[2])
sel = selectors.DefaultSelector()
for i in range(1, n + 1):
    s = socket.socket(socket.AF_UNIX)
    s.connect(f"{work}/v{i}/gyrolat.sock")
    sel.register(s, selectors.EVENT_READ, [b""])
end = time.time() + 60
while time.time() < end:
    for key, _ in sel.select(timeout=1):
        data = key.fileobj.recv(65536)
        at = time.time()
        buf = key.data[0] + data
        *lines, key.data[0] = buf.split(b"\n")
        for line in lines:
            if b'"LATITUDE"' in line:
                print(f"{at:.6f} {line.decode()}")
EOF2
  direct=$!
  sub 60 -t 'gyrolat/+/latitude' -F '%U %p' >"$work/latency.txt"
  wait "$direct" || true
  t1=$(date +%s.%N)
  bcpu=0 dcpu=0 brss=0 drss=0
  for ((i = 1; i <= n; i++)); do
    b=$(cat "$work/v$i/bridge.pid") d=$(cat "$work/v$i/daemon.pid")
    bcpu=$((bcpu + $(ticks "$b") - c0[b$i])) dcpu=$((dcpu + $(ticks "$d") - c0[d$i]))
    brss=$((brss + $(rss_kib "$b"))) drss=$((drss + $(rss_kib "$d")))
  done
  awk -v n="$n" -v bc="$bcpu" -v dc="$dcpu" -v br="$brss" -v dr="$drss" -v t0="$t0" -v t1="$t1" 'BEGIN {
    s = t1 - t0
    printf "per vehicle over %.0f s: bridge %.2f %% of a core, RSS %.1f MiB; daemon %.2f %% of a core, RSS %.1f MiB\n",
      s, bc / s / n, br / n / 1024, dc / s / n, dr / n / 1024 }'
  python3 - "$work/latency.txt" "$work/direct.txt" <<'EOF'
import datetime, json, sys
def latencies(path):
    lat = []
    for line in open(path):
        at, _, payload = line.partition(" ")
        r = json.loads(payload)
        t = datetime.datetime.fromisoformat(r["time"].replace("Z", "+00:00")).timestamp()
        lat.append(float(at) - t)
    return sorted(lat)
for name, path in (("through the broker", sys.argv[1]), ("from the sockets", sys.argv[2])):
    lat = latencies(path)
    n = len(lat)
    print(f"{name}: {n} reports, report time to arrival: median {lat[n // 2]:.3f} s, "
          f"99th {lat[int(n * 0.99)]:.3f} s, worst {lat[-1]:.3f} s")
sys.exit(0 if latencies(sys.argv[1])[-1] < 2.0 else 1)
EOF
  ;;
*)
  echo "usage: bash benches/mqtt.sh outage [MINUTES] | fleet [N]" >&2
  exit 2
  ;;
esac
