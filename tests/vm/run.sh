#!/usr/bin/env bash
# tests/vm/run.sh: gyrolatd's SocketCAN scenarios in a QEMU VM (the host kernel may have no CAN).
#
#   bash tests/vm/run.sh
#
# Installs what it needs with apt-get (qemu-system-x86, busybox-static, can-utils, cpio, iproute2),
# fetches a Debian kernel once (`apt-get download` + `dpkg -x`, cached under GYROLAT_CACHE),
# builds the release gyrolatd and gyrolat (cargo build --release --locked), makes the scenario
# inputs with `gyrolat simulate --protocol candump`, packs an initramfs with the binaries, their
# shared libraries and can-utils, boots it, and runs tests/vm/scenarios.sh inside:
#
#   1. canplayer at real pace → gyrolatd (kind = "can") converges within 3σ of the truth
#   2. vcan0 down/up, then deleted and added again: no_data, then recovery, same daemon process
#   3. cangen floods vcan0 (extended ids, ≥ 5 kHz) beside the IMU: no crash, every flood frame
#      counted in frames.bad, latitude still within 3σ
#   4. candump -L records the bus while the daemon reads it; here on the host, `gyrolat replay`
#      (kind = "replay", protocol = "candump") of that log gives the daemon's very estimate
#   5. the DBC's status signal flags gyro x: the sensor_status fault, then cleared
#   6. the daemon falls behind: the kernel drops frames, and frames.dropped says how many
#   7. gyrolat probe vcan0 --dbc: exit 1 on a silent bus; with the IMU playing, both messages at
#      200/s and the example's [source.can_signals], in a section gyrolatd --check-config accepts
#
# Exit 0 when all pass; otherwise 1 and the VM console is printed. Environment:
#   GYROLAT_VM_EXPECT_LAT  latitude the checks expect (default: the simulated truth, 50.45)
#   GYROLAT_VM_ACCEL       auto (kvm if /dev/kvm is usable, else tcg) | kvm | tcg
#   GYROLAT_VM_BIN         folder with prebuilt gyrolatd and gyrolat (skips cargo build)
#   GYROLAT_VM_TIMEOUT     seconds before the VM is killed (default 600)
#   GYROLAT_VM_WORK        work folder (default target/can-vm)
#   GYROLAT_CACHE          the kernel's cache folder (default /var/cache/gyrolat)
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
work=${GYROLAT_VM_WORK:-$target/can-vm}
truth_lat=50.45
expect_lat=${GYROLAT_VM_EXPECT_LAT:-$truth_lat}
accel=${GYROLAT_VM_ACCEL:-auto}
vm_timeout=${GYROLAT_VM_TIMEOUT:-600}
t_start=$SECONDS

say() { printf 'vm-harness [%3ds]: %s\n' $((SECONDS - t_start)) "$*"; }
die() { say "ERROR: $*"; exit 1; }
mkdir -p "$work"

# --- 1. Host tools -------------------------------------------------------------------------------
. "$here/lib.sh"
vm_apt_need qemu-system-x86_64:qemu-system-x86 cansend:can-utils candump:can-utils \
  canplayer:can-utils cangen:can-utils cpio:cpio ip:iproute2
# The static build: one file, no libraries, and the same applets on every machine.
dpkg-query -W -f='${Status}' busybox-static 2>/dev/null | grep -q 'ok installed' ||
  vm_apt_install busybox-static
busybox=$(dpkg -L busybox-static | awk '/\/bin\/busybox$/ && !found { print; found = 1 }')
[[ -x $busybox ]] || die "busybox-static installed no /bin/busybox"

# --- 2. The binaries -----------------------------------------------------------------------------
if [[ -n ${GYROLAT_VM_BIN:-} ]]; then
  bindir=$GYROLAT_VM_BIN
else
  say "cargo build --release --locked"
  (cd "$repo" && cargo build --release --locked --bin gyrolatd --bin gyrolat)
  bindir=$target/release
fi
for b in gyrolatd gyrolat; do [[ -x $bindir/$b ]] || die "no $bindir/$b"; done

# --- 3. The kernel (cached: only vmlinuz and the CAN modules are kept) ---------------------------
vm_kernel "$vm_cache"

# --- 4. Inputs -----------------------------------------------------------------------------------
run=$work/run
rm -rf "$run" && mkdir -p "$run/payload" "$run/host" "$run/out"
payload=$run/payload
# The config the daemon runs in the VM: config/can.toml with only the interface changed (the
# DBC sits beside it, as in config/, and the socket path is the example's own).
sed -e 's/^interface = "can0"/interface = "vcan0"/' "$repo/config/can.toml" >"$payload/can.toml"
cp "$repo/config/imu.dbc" "$payload/imu.dbc"
changed=$(diff "$repo/config/can.toml" "$payload/can.toml" | grep -c '^>' || true)
[[ $changed == 1 ]] || die "the VM config should differ from config/can.toml in one line, not $changed"
"$bindir/gyrolatd" --check-config --config "$payload/can.toml" >/dev/null 2>&1 ||
  die "the VM config does not pass --check-config"

simulate() { # NAME SECONDS SEED ROLL PITCH HEADING [MORE ARGS]
  local name=$1 seconds=$2 seed=$3 roll=$4 pitch=$5 heading=$6
  shift 6
  # The VM's own config: its DBC and [source.can_signals] (the status signal too).
  "$bindir/gyrolat" simulate --protocol candump --config "$payload/can.toml" --iface vcan0 \
    --latitude "$truth_lat" --grade navigation --seed "$seed" \
    --roll "$roll" --pitch "$pitch" --heading "$heading" --duration "$seconds" "$@" \
    --out "$payload/$name" 2>/dev/null
}
# Fixed seeds, each chosen (of the first dozen) so that its noise puts the first 25 s within
# 0.4σ of the truth from any start in the first seconds (the player restarts after an outage,
# and the daemon joins a second or so late): the 3σ checks then fail for a wrong daemon, not for
# an unlucky draw.
simulate l1.log 60 9 2.5 -1.2 137   # scenarios 1 and 2 (restarted after every interface event)
simulate l2.log 40 7 -3.0 4.0 250   # scenario 3, played whole under the flood
simulate l3.log 40 3 1.0 0.5 30     # scenario 4, recorded with candump -L
simulate l5.log 40 5 0.0 0.0 0 --fail-gyro-x 20,30  # scenario 5: the IMU flags gyro x failed
say "inputs: $(wc -l <"$payload/l1.log") + $(wc -l <"$payload/l2.log") + $(wc -l <"$payload/l3.log") CAN frames simulated at $truth_lat°; the checks expect $expect_lat°"
cat >"$payload/expect" <<EOF
EXPECT_LAT=$expect_lat
EOF
cp "$here/scenarios.sh" "$payload/scenarios.sh"

# --- 5. The initramfs ----------------------------------------------------------------------------
root=$run/root
mkdir -p "$root"/{bin,dev,proc,sys,tmp,run,mods,usr/local/bin}
cp "$busybox" "$root/bin/busybox"
while read -r m; do cp "$kcache/$m" "$root/mods/"; done <"$kcache/order"
cp "$kcache/order" "$root/mods/order"
copy_with_libs() { # FILE
  local dest=$root/usr/local/bin/$(basename "$1") lib
  cp "$1" "$dest"
  # Debug line tables are most of the release binaries' size; the VM needs none of them.
  if command -v strip >/dev/null; then strip --strip-debug "$dest" 2>/dev/null || true; fi
  for lib in $(ldd "$1" 2>/dev/null | grep -o '/[^ ]*'); do
    [[ -e $root$lib ]] && continue
    mkdir -p "$root$(dirname "$lib")"
    cp -L "$lib" "$root$lib"
  done
}
for b in "$(command -v ip)" "$(command -v cansend)" "$(command -v candump)" \
  "$(command -v canplayer)" "$(command -v cangen)" "$bindir/gyrolatd" "$bindir/gyrolat"; do
  copy_with_libs "$b"
done
cp -r "$payload" "$root/payload"
cp "$here/init.sh" "$root/init"
chmod +x "$root/init"
(cd "$root" && find . | cpio -o -H newc 2>/dev/null | gzip -1 >"$run/initrd.gz")
say "initramfs $(du -h "$run/initrd.gz" | cut -f1)"

# --- 6. Boot -------------------------------------------------------------------------------------
vm_accel "$accel" "$run"
console=$run/console.log
data=$run/data.b64
: >"$console"
: >"$data"
say "booting (${accel_args[*]}); progress:"
t_boot=$SECONDS
timeout "$vm_timeout" qemu-system-x86_64 "${accel_args[@]}" -cpu max -smp 2 -m 1024 \
  -display none -monitor none -no-reboot \
  -serial "file:$console" -serial "file:$data" \
  -kernel "$kcache/vmlinuz" -initrd "$run/initrd.gz" \
  -append "console=ttyS0 quiet loglevel=4 panic=-1" </dev/null >"$run/qemu.log" 2>&1 &
qemu=$!
trap 'kill $qemu 2>/dev/null || true' EXIT
# Show the VM's progress lines as they come.
tail -n +1 -F --pid=$qemu "$console" 2>/dev/null | sed -u 's/\r$//' |
  grep --line-buffered -E '^(vm:|SCENARIO)' | sed -u 's/^/  | /' || true
qemu_rc=0
wait $qemu || qemu_rc=$?
say "VM ran $((SECONDS - t_boot)) s (qemu exit $qemu_rc)"

vm_exit=$(vm_clean "$console" | grep -ao 'VM_EXIT=[0-9]*' | tail -n 1 | cut -d= -f2 || true)
out=$run/out
if ! tr -d '\r' <"$data" | base64 -d 2>/dev/null | tar -xz -C "$run" 2>/dev/null; then
  say "no results came back from the VM (ttyS1)"
fi

# --- 7. Scenario 4, host side: replay the VM's candump -L log ------------------------------------
declare -A result
# (The VM says RECORDED for its half of scenario 4: the verdict is the host's.)
while read -r n verdict rest; do result[$n]="$verdict $rest"; done < <(vm_clean "$console" | sed -n 's/^SCENARIO \([0-9]\) \(PASS\|FAIL\|RECORDED\)/\1 \2/p')

s4_host() {
  local log=$out/s4.candump.log vm_report=$out/s4.report.json
  [[ -s $log && -s $vm_report ]] || { echo "FAIL: no candump log or daemon report came back"; return; }
  local cfg=$run/host/replay.toml
  cp "$repo/config/imu.dbc" "$run/host/imu.dbc"
  # The VM's config as a replay of the recorded log: the kind, protocol and file differ, and
  # `interface` goes (a key of kind = "can" only is an error in a replay).
  sed -e 's/^kind = "can"/kind = "replay"\nprotocol = "candump"\nfile = "s4.candump.log"/' \
    -e '/^interface = /d' "$payload/can.toml" >"$cfg"
  cp "$log" "$run/host/s4.candump.log"
  local replay
  if ! replay=$("$bindir/gyrolat" replay --config "$cfg" --json 2>"$run/host/replay.err"); then
    echo "FAIL: gyrolat replay failed: $(cat "$run/host/replay.err")"
    return
  fi
  echo "$replay" >"$out/s4.replay.json"
  local vm_good0 frames
  vm_good0=$(cat "$out/s4.good0")
  frames=$(grep -c '^(' "$log")
  # Played and recorded frames: the same payloads in the same order?
  local same=no
  cmp -s <(awk '{print $3}' "$payload/l3.log") <(awk '{print $3}' "$log") && same=yes
  # And the whole report, but for its time and the frame counts (which count since the daemon's
  # start): the very same JSON, so no field (a new one included) may differ.
  local strip='s/"time":"[^"]*",//; s/"frames":{[^}]*},*//' whole=no
  [[ $(sed "$strip" "$vm_report") == "$(sed "$strip" <<<"$replay")" ]] && whole=yes
  local line
  line=$(awk -v vm="$(cat "$vm_report")" -v rp="$replay" -v good0="$vm_good0" -v frames="$frames" -v same="$same" -v whole="$whole" '
    function get(s, k,   r) {
      if (!match(s, "\"" k "\":(\"[^\"]*\"|[^,}]*)")) return "?"
      r = substr(s, RSTART + length(k) + 3, RLENGTH - length(k) - 3); gsub(/"/, "", r); return r
    }
    BEGIN {
      split("status lat_deg sigma_deg window_s samples eta_s earth_rate_deg_h gravity_m_s2 faults lat_paper_deg roll_deg pitch_deg heading_deg", keys, " ")
      diff = ""
      for (i = 1; i in keys; i++) {
        k = keys[i]
        v = get(vm, k); r = get(rp, k)
        if (k == "faults") { v = (match(vm, /"faults":\[[^]]*\]/) ? substr(vm, RSTART, RLENGTH) : "?"); r = (match(rp, /"faults":\[[^]]*\]/) ? substr(rp, RSTART, RLENGTH) : "?") }
        if (v != r) diff = diff " " k ": daemon " v " replay " r ";"
      }
      vm_read = get(vm, "good") - good0; rp_read = get(rp, "good")
      info = sprintf("lat %s sigma %s status %s samples %s; frames: recorded %d (payloads identical to the played log: %s), read by the daemon %d, by the replay %d, bad in replay %s",
        get(rp, "lat_deg"), get(rp, "sigma_deg"), get(rp, "status"), get(rp, "samples"), frames, same, vm_read, rp_read, get(rp, "bad"))
      if (vm_read != rp_read) print "FAIL: the daemon read " vm_read " frames, the log holds " rp_read " (it missed or gained frames): " info " |" diff
      else if (get(vm, "lat_deg") == "null") print "FAIL: the daemon had no estimate: " info
      else if (diff != "" || whole != "yes") print "FAIL: the same frames gave another estimate:" diff " " info
      else print "PASS: daemon and replay identical in every field but time and frames: " info
    }')
  echo "$line"
}
if [[ ${result[4]-} == RECORDED* ]]; then
  s4=$(s4_host)
  # The truth too, as in the other scenarios.
  if [[ $s4 == PASS* ]]; then
    lat=$(sed -n 's/.*"lat_deg":\([^,}]*\).*/\1/p' "$out/s4.replay.json")
    sig=$(sed -n 's/.*"sigma_deg":\([^,}]*\).*/\1/p' "$out/s4.replay.json")
    if ! awk -v l="$lat" -v s="$sig" -v t="$expect_lat" 'BEGIN { d = l - t; if (d < 0) d = -d; exit !(s > 0 && d <= 3 * s) }'; then
      s4="FAIL: lat $lat is not within 3σ ($sig) of $expect_lat, though daemon and replay agree: ${s4#PASS: }"
    fi
  fi
  result[4]="${s4%%:*} (VM: ${result[4]#RECORDED }; host: ${s4#*: })"
fi

# --- 8. Verdict ----------------------------------------------------------------------------------
passed=0 failed=0
echo
for n in 1 2 3 4 5 6 7; do
  r=${result[$n]:-FAIL (no result from the VM)}
  echo "SCENARIO $n ${r}"
  if [[ $r == PASS* ]]; then passed=$((passed + 1)); else failed=$((failed + 1)); fi
done
if ((failed)) || [[ ${vm_exit:-x} != 0 ]]; then vm_show_console "$console" "$run/qemu.log"; fi
say "done in $((SECONDS - t_start)) s; results in $out"
echo "vm scenarios: $passed passed, $failed failed"
((failed == 0)) && [[ ${vm_exit:-x} == 0 ]]
