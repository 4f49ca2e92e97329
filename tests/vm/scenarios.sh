#!/bin/sh
# The SocketCAN scenarios, run by busybox sh inside the test VM (tests/vm/run.sh boots it with
# vcan0 up, can-utils, gyrolatd and gyrolat on PATH, and this folder as /payload).
#
# One gyrolatd (config /payload/can.toml: config/can.toml on vcan0) runs through all of them; one
# `gyrolat watch --json` subscriber logs every report to /tmp/out/reports.jsonl, and the checks
# read that log. Each scenario prints `SCENARIO n PASS|FAIL what was seen` (4: `RECORDED`, the
# host gives the verdict once it has replayed the log); the exit status is
# the number of failures. /tmp/out goes back to the host, which finishes scenario 4.
. /payload/expect                 # EXPECT_LAT: the latitude the checks expect

# iproute2's ip, not busybox's applet (which ash would prefer, and which has no -d).
IP=/usr/local/bin/ip
SOCK=/run/gyrolat/gyrolat.sock
OUT=/tmp/out
REPORTS=$OUT/reports.jsonl
FAILS=0
PLAYER=
# The flood: random extended-id frames, bursts of FLOOD_BURST every FLOOD_GAP_MS ms: 20 kHz
# nominal; under TCG the sleeps run long and the sends are slow, and some 9 kHz remain. The
# check wants at least 5 kHz as measured. Extended ids never match the DBC's standard ids
# 0x180/0x181, so every one is an unknown id; no RTR frames (-R, -m), which the decoder ignores
# rather than counts.
FLOOD_GAP_MS=5
FLOOD_BURST=100
now() { cut -d' ' -f1 /proc/uptime; }
log() { echo "vm: [$(now)] $*"; }
lines() { wc -l <"$1" | tr -d ' '; }
pass() { echo "SCENARIO $1 PASS $2"; }
fail() { echo "SCENARIO $1 FAIL $2"; FAILS=$((FAILS + 1)); }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }

# Field access for report lines in awk: get("lat_deg") → the value ("null" when null), strings
# unquoted; parse() sets st lat sg good bad dropped faults (faults as "a,b", "" for none).
AWKLIB='
function get(k,   r) {
  if (!match($0, "\"" k "\":(\"[^\"]*\"|[^,}]*)")) return ""
  r = substr($0, RSTART + length(k) + 3, RLENGTH - length(k) - 3); gsub(/"/, "", r); return r
}
function parse() {
  st = get("status"); lat = get("lat_deg"); sg = get("sigma_deg")
  good = get("good") + 0; bad = get("bad") + 0; dropped = get("dropped") + 0
  faults = ""
  if (match($0, /"faults":\[[^]]*\]/)) {
    faults = substr($0, RSTART + 9, RLENGTH - 9); gsub(/"/, "", faults); gsub(/\[/, "", faults); gsub(/\]/, "", faults)
  }
}'

# wait_report FROM TIMEOUT_S CONDITION: the first LATITUDE report after line FROM of the report
# log for which the awk CONDITION (on st, lat, sg, good, bad, dropped, faults) holds, into HIT
# (the line) and HIT_N (its line number). 1 on timeout.
wait_report() {
  _end=$(($(date +%s) + $2))
  while :; do
    _hit=$(awk -v from="$1" "$AWKLIB"'
      NR > from && /"class":"LATITUDE"/ { parse(); if ('"$3"') { print NR " " $0; exit } }' "$REPORTS")
    if [ -n "$_hit" ]; then
      HIT_N=${_hit%% *}
      HIT=${_hit#* }
      return 0
    fi
    [ "$(date +%s)" -ge "$_end" ] && return 1
    sleep 0.3
  done
}
# The last LATITUDE report so far, into HIT.
last_report() { HIT=$(grep '"class":"LATITUDE"' "$REPORTS" | tail -n 1); }
# Once the bus is quiet: the first report whose frame counts equal the previous report's (the
# daemon has read everything queued), into HIT and its fields. 1 on timeout.
settled_report() {
  _end=$(($(date +%s) + $1))
  _prev=
  while [ "$(date +%s)" -lt "$_end" ]; do
    wait_report "$(lines "$REPORTS")" 3 '1' || continue
    hit_vars
    [ "$GOOD $BAD $DROPPED" = "$_prev" ] && return 0
    _prev="$GOOD $BAD $DROPPED"
  done
  return 1
}
# HIT's fields into ST LAT SIG GOOD BAD DROPPED FAULTS.
hit_vars() {
  eval "$(printf '%s\n' "$HIT" | awk "$AWKLIB"'{ parse()
    printf "ST=%s LAT=%s SIG=%s GOOD=%d BAD=%d DROPPED=%d FAULTS=\"%s\"\n", st, lat, sg, good, bad, dropped, faults }')"
}
# within3 LAT SIGMA: |LAT − EXPECT_LAT| ≤ 3 σ.
within3() {
  awk -v l="$1" -v s="$2" -v t="$EXPECT_LAT" 'BEGIN { d = l - t; if (d < 0) d = -d; exit !(l != "null" && s > 0 && d <= 3 * s) }'
}
# The error in σ, for the record.
err_sigmas() { awk -v l="$1" -v s="$2" -v t="$EXPECT_LAT" 'BEGIN { d = l - t; if (d < 0) d = -d; printf "%.2f", (s > 0 ? d / s : -1) }'; }
describe() { echo "lat $LAT σ $SIG (truth $EXPECT_LAT, |err| $(err_sigmas "$LAT" "$SIG") σ) frames good $GOOD bad $BAD dropped $DROPPED"; }

# converged_after FROM TIMEOUT_S: a converged report after line FROM, within 3σ. MSG says.
converged_after() {
  if ! wait_report "$1" "$2" 'st == "converged"'; then
    last_report
    hit_vars
    MSG="no converged report within $2 s (last: $ST lat $LAT σ $SIG faults [$FAULTS])"
    return 1
  fi
  hit_vars
  MSG="converged: $(describe)"
  if [ -n "$FAULTS" ] || ! within3 "$LAT" "$SIG"; then
    MSG="$MSG, faults [$FAULTS]: NOT within 3σ of $EXPECT_LAT"
    return 1
  fi
  return 0
}

# canplayer again and again: it exits when its interface goes down or away.
play_loop() {
  trap 'kill $_cp 2>/dev/null; exit 0' TERM
  while :; do
    canplayer -I "$1" >/dev/null 2>&1 &
    _cp=$!
    wait $_cp
    sleep 0.2
  done
}
start_player() { play_loop "$1" & PLAYER=$!; }
stop_player() {
  [ -n "$PLAYER" ] && kill "$PLAYER" 2>/dev/null && wait "$PLAYER" 2>/dev/null
  PLAYER=
}
# Stop the IMU and wait for the daemon's staleness reset (no_data), so that the next scenario
# averages from its own first frame.
quiet() {
  stop_player
  _m=$(lines "$REPORTS")
  wait_report "$_m" 10 'st == "no_data"'
}
daemon_alive() { kill -0 "$DPID" 2>/dev/null; }
link() { $IP -d link show vcan0 | tr -s ' \n' ' '; }
# Frames sent on vcan0, by vcan's own count (every frame, whoever sent it).
tx_packets() { cat /sys/class/net/vcan0/statistics/tx_packets; }

# --- The daemon and the subscriber ---------------------------------------------------------------
log "$(link)"
mkdir -p /run/gyrolat
gyrolatd --config /payload/can.toml 2>"$OUT/gyrolatd.log" &
DPID=$!
i=0
while [ ! -S "$SOCK" ] && [ $i -lt 200 ]; do sleep 0.1; i=$((i + 1)); done
if [ ! -S "$SOCK" ]; then
  log "gyrolatd made no socket; its log:"
  cat "$OUT/gyrolatd.log"
  exit 4
fi
gyrolat watch --socket "$SOCK" --json >"$REPORTS" 2>"$OUT/watch.err" &
WPID=$!
log "gyrolatd $DPID listening on $SOCK; subscriber $WPID"

# --- 1. Real-pace replay on vcan0 ----------------------------------------------------------------
s1() {
  log "S1: canplayer plays l1.log (200 Hz CAN FD) at real pace; gyrolat watch --until-converged"
  gyrolat watch --socket "$SOCK" --json --until-converged --timeout 90 >"$OUT/s1.watch" 2>&1 &
  _w=$!
  _t=$(now)
  start_player /payload/l1.log
  wait $_w
  _rc=$?
  HIT=$(grep '"class":"LATITUDE"' "$OUT/s1.watch" | tail -n 1)
  hit_vars
  if [ $_rc -ne 0 ]; then
    fail 1 "gyrolat watch --until-converged exited $_rc (last: $ST lat $LAT σ $SIG faults [$FAULTS])"
  elif [ "$ST" != converged ] || [ -n "$FAULTS" ] || ! within3 "$LAT" "$SIG"; then
    fail 1 "$ST, faults [$FAULTS]: $(describe): not within 3σ"
  else
    pass 1 "converged after $(since "$_t") s: $(describe)"
  fi
}

# --- 2. The interface goes down and up, then away and back ---------------------------------------
# outage WHAT DOWN_CMD UP_CMD: no_data soon after DOWN_CMD and all the while, recovery after UP_CMD.
outage() {
  _m=$(lines "$REPORTS")
  _t=$(now)
  log "S2: $2"
  sh -c "$2"
  if ! wait_report "$_m" 15 'st == "no_data"'; then
    MSG="$1: no no_data report within 15 s"
    return 1
  fi
  hit_vars
  _nodata="no_data after $(since "$_t") s (faults [$FAULTS])"
  sleep 4
  # From the first no_data on, nothing else while the interface is away.
  _down=$(awk -v from="$HIT_N" "$AWKLIB"'NR >= from && /"class":"LATITUDE"/ { parse(); n++; if (st != "no_data") other++ } END { print n + 0, other + 0 }' "$REPORTS")
  if [ "${_down#* }" -ne 0 ]; then
    MSG="$1: $_nodata, then ${_down#* } of ${_down% *} reports other than no_data while it was down"
    return 1
  fi
  _nodata="$_nodata, ${_down% *} no_data reports while down"
  _m=$(lines "$REPORTS")
  _t=$(now)
  log "S2: $3"
  sh -c "$3"
  if ! wait_report "$_m" 30 'lat != "null" && lat != ""'; then
    MSG="$1: $_nodata; no estimate within 30 s of: $3"
    return 1
  fi
  _back=$(since "$_t")
  if ! converged_after "$_m" 60; then
    MSG="$1: $_nodata; estimate again after $_back s; $MSG"
    return 1
  fi
  MSG="$1: $_nodata; estimate again $_back s after it was back, $MSG after $(since "$_t") s"
  return 0
}
s2() {
  last_report
  hit_vars
  _good0=$GOOD
  log "S2: the player goes on (restarting whenever vcan0 comes back); $ST lat $LAT σ $SIG"
  if ! outage "down/up" "$IP link set vcan0 down" "$IP link set vcan0 mtu 72 && $IP link set vcan0 up"; then
    fail 2 "$MSG"
    return
  fi
  _r1=$MSG
  if ! outage "delete/add" "$IP link delete vcan0" "$IP link add dev vcan0 type vcan && $IP link set vcan0 mtu 72 && $IP link set vcan0 up"; then
    fail 2 "$_r1; $MSG"
    return
  fi
  _r2=$MSG
  log "S2: $(link)"
  _listening=$(grep -c 'listening on' "$OUT/gyrolatd.log")
  last_report
  hit_vars
  if ! daemon_alive || [ "$_listening" -ne 1 ] || [ "$GOOD" -le "$_good0" ]; then
    fail 2 "$_r1; $_r2; but the daemon restarted or died (alive: $(daemon_alive && echo yes || echo no), started $_listening times, frames.good $_good0 → $GOOD)"
    return
  fi
  pass 2 "$_r1; $_r2; same gyrolatd (pid $DPID, started once, frames.good $_good0 → $GOOD since its start)"
}

# --- 3. A cangen flood beside the IMU ------------------------------------------------------------
s3() {
  if ! quiet; then
    fail 3 "the daemon did not go no_data when the IMU stopped"
    return
  fi
  last_report
  hit_vars
  _bad0=$BAD _good0=$GOOD _drop0=$DROPPED
  _imu_sent=$(grep -c '^(' /payload/l2.log)
  _tx0=$(tx_packets)
  _m=$(lines "$REPORTS")
  log "S3: cangen vcan0 -e -g $FLOOD_GAP_MS -c $FLOOD_BURST -I r -L r -D r, and canplayer l2.log ($_imu_sent frames)"
  _t=$(now)
  cangen vcan0 -e -g "$FLOOD_GAP_MS" -c "$FLOOD_BURST" -I r -L r -D r &
  _cg=$!
  canplayer -I /payload/l2.log &
  _cp=$!
  converged_after "$_m" 60
  _conv=$?
  _cmsg="$MSG after $(since "$_t") s"
  # The whole log under the flood: the flood lasts all the averaging, and the IMU frames sent
  # are exactly the log's.
  wait $_cp
  _during=no
  kill -0 $_cg 2>/dev/null && _during=yes
  kill $_cg 2>/dev/null
  wait $_cg 2>/dev/null
  _dt=$(since "$_t")
  # Every frame sent on vcan0, by vcan's own count, against the daemon's counts once it has read
  # all that was queued.
  _flood=$(($(tx_packets) - _tx0 - _imu_sent))
  settled_report 15 || log "S3: the daemon's frame counts did not settle within 15 s"
  _unknown=$((BAD - _bad0))
  _imu=$((GOOD - _good0))
  _rate=$(awk -v n="$_flood" -v t="$_dt" 'BEGIN { printf "%.0f", n / t }')
  _what="$_cmsg; flood: $_flood frames in $_dt s = $_rate Hz (still on at the end: $_during); frames.bad +$_unknown (unknown ids), good +$_imu of the $_imu_sent IMU frames, dropped +$((DROPPED - _drop0))"
  # Unknown ids counted: all of them, or all but what the kernel dropped at the daemon's socket
  # when the flood out-ran it (at most 1 %; seen under TCG at 13 kHz) — and never more.
  _lost=$((_flood - _unknown))
  if ! daemon_alive; then
    fail 3 "gyrolatd died: $_what"
  elif [ $_conv -ne 0 ] || [ "$_during" != yes ]; then
    fail 3 "$_what"
  elif [ "$_lost" -lt 0 ] || [ $((_lost * 100)) -gt "$_flood" ]; then
    fail 3 "frames.bad grew by $_unknown for $_flood unknown-id frames sent: $_what"
  elif [ "$_rate" -lt 5000 ]; then
    fail 3 "the flood ran below 5 kHz: $_what"
  else
    [ "$_lost" -eq 0 ] && _what="$_what: every flood frame counted" || _what="$_what: $_lost flood frames not seen (socket overrun)"
    pass 3 "$_what"
  fi
}

# --- 4. candump -L of the live bus, for a replay on the host -------------------------------------
s4() {
  if ! quiet; then
    fail 4 "the daemon did not go no_data when the IMU stopped"
    return
  fi
  last_report
  hit_vars
  _good0=$GOOD
  echo "$_good0" >"$OUT/s4.good0"
  _m=$(lines "$REPORTS")
  candump -L vcan0 >"$OUT/s4.candump.log" &
  _cd=$!
  sleep 1
  log "S4: candump -L vcan0 records while canplayer plays l3.log"
  _t=$(now)
  canplayer -I /payload/l3.log
  _prc=$?
  _m_end=$(lines "$REPORTS")
  # After the last frame: the daemon's periodic report with everything read, then (stale_s
  # later) its staleness reset, which ends the run the log holds.
  if ! wait_report "$_m_end" 10 'st == "no_data"'; then
    kill -INT $_cd
    fail 4 "no no_data report after the IMU stopped"
    return
  fi
  _n_nodata=$HIT_N
  kill -INT $_cd
  wait $_cd
  _frames=$(grep -c '^(' "$OUT/s4.candump.log")
  # The daemon's last estimate before the reset.
  HIT=$(awk -v from="$_m" -v to="$_n_nodata" "$AWKLIB"'
    NR > from && NR < to && /"class":"LATITUDE"/ { parse(); if (lat != "null") last = $0 } END { print last }' "$REPORTS")
  if [ -z "$HIT" ]; then
    fail 4 "the daemon gave no estimate while the log played (canplayer exit $_prc)"
    return
  fi
  printf '%s\n' "$HIT" >"$OUT/s4.report.json"
  hit_vars
  _read=$((GOOD - _good0))
  if [ "$_read" -ne "$_frames" ]; then
    fail 4 "the daemon's last estimate saw $_read frames; candump recorded $_frames (canplayer exit $_prc)"
    return
  fi
  # The verdict is the host's, once it has replayed the log.
  echo "SCENARIO 4 RECORDED played $(since "$_t") s; daemon's last estimate before its reset: $ST, $(describe); it read $_read frames = the $_frames candump -L recorded"
}

# --- 5. The IMU flags a channel: the DBC's status signal ------------------------------------------
# l5.log flags gyro x failed (STATUS bit 0) from 20 s to 30 s of its 40. The fault must show at
# once (a status change is reported at once; one interval of slack for the VM's pace) and clear
# once the flag has been clear for the estimator's hold of 1 s.
s5() {
  if ! quiet; then
    fail 5 "the daemon did not go no_data when the IMU stopped"
    return
  fi
  _m=$(lines "$REPORTS")
  log "S5: canplayer plays l5.log (gyro x flagged failed from 20 s to 30 s)"
  _t=$(now)
  canplayer -I /payload/l5.log &
  _cp=$!
  if ! wait_report "$_m" 40 'index(faults, "sensor_status") > 0'; then
    wait $_cp
    fail 5 "no sensor_status fault while the IMU flagged its gyro x"
    return
  fi
  _on=$(since "$_t")
  hit_vars
  _on_st=$ST
  if ! wait_report "$HIT_N" 20 'index(faults, "sensor_status") == 0 && st != "no_data"'; then
    wait $_cp
    fail 5 "sensor_status at $_on s ($_on_st), never cleared"
    return
  fi
  _off=$(since "$_t")
  hit_vars
  wait $_cp
  _what="sensor_status ($_on_st) at $_on s for the flag at 20 s, cleared ($ST) at $_off s for the flag's end at 30 s"
  if awk -v on="$_on" -v off="$_off" 'BEGIN { exit !(on >= 19.5 && on <= 22.0 && off >= 30.5 && off <= 33.5) }'; then
    pass 5 "$_what"
  else
    fail 5 "$_what: outside 20–22 s / 31–33.5 s"
  fi
}

# --- 6. The daemon falls behind: the kernel drops frames, and frames.dropped says how many -----
# A cangen flood (unknown ids, ≥ 5 kHz) while the daemon is stopped (SIGSTOP) for 2 s: its
# socket's queue overflows. Every flood frame vcan0 sent is either read (frames.bad, unknown id)
# or dropped by the kernel, which the daemon counts by SO_RXQ_OVFL into frames.dropped.
s6() {
  last_report
  hit_vars
  _bad0=$BAD _drop0=$DROPPED
  _tx0=$(tx_packets)
  log "S6: cangen flood; SIGSTOP gyrolatd for 2 s after 2 s; SIGCONT; 2 s more"
  cangen vcan0 -e -g "$FLOOD_GAP_MS" -c "$FLOOD_BURST" -I r -L r -D r &
  _cg=$!
  sleep 2
  kill -STOP "$DPID"
  sleep 2
  kill -CONT "$DPID"
  sleep 2
  kill $_cg 2>/dev/null
  wait $_cg 2>/dev/null
  _sent=$(($(tx_packets) - _tx0))
  settled_report 15 || log "S6: the daemon's frame counts did not settle within 15 s"
  _read=$((BAD - _bad0))
  _kernel=$((_sent - _read))
  _drop=$((DROPPED - _drop0))
  _what="sent $_sent flood frames; the daemon read $_read, so the kernel dropped $_kernel; frames.dropped +$_drop"
  _diff=$((_drop - _kernel))
  [ $_diff -lt 0 ] && _diff=$((-_diff))
  if ! daemon_alive; then
    fail 6 "gyrolatd died: $_what"
  elif [ "$_kernel" -le 0 ]; then
    fail 6 "no overrun happened: $_what"
  elif [ $((_diff * 100)) -gt "$_kernel" ]; then
    fail 6 "frames.dropped is not the kernel's count within 1 %: $_what"
  else
    pass 6 "$_what (off by $_diff); $(grep -c 'by the kernel' "$OUT/gyrolatd.log") summary lines name the kernel's drops"
  fi
}

# --- 7. gyrolat probe: which of the DBC's messages arrive, and the mapping that fits ---------------
s7() {
  quiet
  log "S7: gyrolat probe vcan0 --dbc: silent, then with canplayer playing l3.log"
  gyrolat probe vcan0 --dbc /payload/imu.dbc --seconds 1 >/dev/null 2>"$OUT/s7-silent.err"
  _silent=$?
  start_player /payload/l3.log
  sleep 1
  gyrolat probe vcan0 --dbc /payload/imu.dbc --seconds 3 --toml >"$OUT/s7.toml" 2>"$OUT/s7.err"
  _rc=$?
  gyrolat probe vcan0 --dbc /payload/imu.dbc --seconds 3 --json >"$OUT/s7.json" 2>>"$OUT/s7.err"
  stop_player
  gyrolatd --check-config --config "$OUT/s7.toml" >/dev/null 2>"$OUT/s7.check"
  _valid=$?
  _signals=$(grep -E '^(gyro|accel)_[xyz] = |^counter = |^status = ' "$OUT/s7.toml" | tr -d '"' | tr '\n' ' ')
  _want='gyro_x = IMU_RATE.RATE_X gyro_y = IMU_RATE.RATE_Y gyro_z = IMU_RATE.RATE_Z accel_x = IMU_ACCEL.ACCEL_X accel_y = IMU_ACCEL.ACCEL_Y accel_z = IMU_ACCEL.ACCEL_Z counter = IMU_RATE.COUNTER status = IMU_RATE.STATUS '
  # Both messages heard at the DBC's 200 Hz, within 5 %.
  # (each message an object of its own; serde_json writes the keys in order: name before rate_hz)
  _rates=$(grep -o '{[^{}]*"name":"IMU_[A-Z]*"[^{}]*}' "$OUT/s7.json" |
    sed 's/.*"name":"\([A-Z_]*\)".*"rate_hz":\([0-9.]*\).*/\1 \2/' | tr '\n' ' ')
  _near=$(echo "$_rates" | awk '{ n = 0; for (i = 2; i <= NF; i += 2) if ($i > 190 && $i < 210) n++; print n }')
  _what="silent bus: exit $_silent ($(tail -n 1 "$OUT/s7-silent.err")); playing: exit $_rc, rates $_rates, check-config $_valid, signals $_signals"
  if [ "$_silent" = 1 ] && [ "$_rc" = 0 ] && [ "$_valid" = 0 ] && [ "$_signals" = "$_want" ] && [ "$_near" = 2 ]; then
    pass 7 "$_what"
  else
    fail 7 "$_what; $(cat "$OUT/s7.err" "$OUT/s7.check" | tail -n 5)"
  fi
}

s1
s2
s3
s4
s5
s6
s7

stop_player
kill -TERM "$DPID"
wait "$DPID"
_drc=$?
kill "$WPID" 2>/dev/null
_sock=kept
[ -e "$SOCK" ] || _sock=removed
log "gyrolatd stopped by SIGTERM: exit $_drc, socket $_sock"
if [ $_drc -ne 0 ]; then
  log "FAIL: gyrolatd should exit 0 after SIGTERM"
  FAILS=$((FAILS + 1))
fi
if [ $FAILS -ne 0 ]; then
  echo "----- gyrolatd log -----"
  cat "$OUT/gyrolatd.log"
  echo "----- the last 60 reports -----"
  grep '"class":"LATITUDE"' "$REPORTS" | tail -n 60
  echo "----- end -----"
fi
exit $FAILS
