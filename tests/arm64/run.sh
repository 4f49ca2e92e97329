#!/usr/bin/env bash
# tests/arm64/run.sh: the arm64 package, built on amd64 and run under qemu-user.
#
#   bash tests/arm64/run.sh
#
# Builds `cargo deb --locked --strip --target aarch64-unknown-linux-gnu` (Debian's cross linker,
# named in .cargo/config.toml; in target/arm64), checks the package is arm64 with AArch64 binaries, and runs its
# gyrolat under qemu-aarch64-static beside the host's (target/release, built if missing):
#
#   solve    the paper's Kyiv input: the same latitude and σ
#   replay   a simulated 60 s KVH capture through the daemon's pipeline: the same report
#   ros2     the ROS 2 bridge's package (`cargo deb -p gyrolat-ros2`, the same target): arm64,
#            AArch64, and its `--check-config` the host's, byte for byte
#   mqtt     the MQTT bridge's package likewise: arm64, and --check-config (with the TLS config
#            on the system's CA store) the same as the host's
#
# Needs root: installs gcc-aarch64-linux-gnu, libc6-dev-arm64-cross and qemu-user-static with
# apt-get and the Rust target with rustup. Exit 0 when all pass.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
t_start=$SECONDS
say() { printf 'arm64 [%3ds]: %s\n' $((SECONDS - t_start)) "$*"; }
die() { say "ERROR: $*"; exit 1; }

. "$repo/tests/vm/lib.sh"
vm_apt_need aarch64-linux-gnu-gcc:gcc-aarch64-linux-gnu qemu-aarch64-static:qemu-user-static
# The C runtime objects the linker needs (Scrt1.o, crti.o) are in the -dev package; the
# libraries alone come with gcc-aarch64-linux-gnu, so the folder is not the test.
[[ -e /usr/aarch64-linux-gnu/lib/Scrt1.o ]] || vm_apt_install libc6-dev-arm64-cross
rustup target list --installed | grep -qx aarch64-unknown-linux-gnu ||
  rustup target add aarch64-unknown-linux-gnu

say "cargo deb --locked --strip --target aarch64-unknown-linux-gnu"
build_log=$(mktemp)
# In a target folder of its own: a cross build keeps its build scripts and proc macros in the
# host's release folder and holds that folder's lock for its whole length, which stalled the
# host's own release build (cargo deb in .ci/run) for minutes.
deb=$(cd "$repo" && CARGO_TARGET_DIR=$target/arm64 cargo deb --locked --strip --target aarch64-unknown-linux-gnu 2>"$build_log" | tail -n 1) || true
if [[ ! -f $deb ]]; then
  grep -v '^ *\(Compiling\|Downloaded\|Downloading\)' "$build_log" | tail -n 20 >&2
  die "no package at '$deb' (the build's errors above)"
fi
rm -f "$build_log"
[[ -x $target/release/gyrolat ]] || (cd "$repo" && cargo build --release --locked --bin gyrolat)
host=$target/release/gyrolat
work=$target/arm64-check
rm -rf "$work" && mkdir -p "$work"
dpkg-deb -x "$deb" "$work/pkg"
arm=(qemu-aarch64-static -L /usr/aarch64-linux-gnu "$work/pkg/usr/bin/gyrolat")

failed=0
verdict() { # NAME OK WHAT
  if [[ $2 == yes ]]; then echo "ARM64 $1 PASS $3"; else echo "ARM64 $1 FAIL $3"; failed=$((failed + 1)); fi
}
arch=$(dpkg-deb -f "$deb" Architecture)
machines=$(for b in gyrolat gyrolatd; do readelf -h "$work/pkg/usr/bin/$b" | sed -n 's/ *Machine: *//p'; done | sort -u | tr '\n' ' ')
ok=no
[[ $arch == arm64 && $machines == "AArch64 " ]] && ok=yes
verdict package $ok "$(basename "$deb"): Architecture $arch, binaries ${machines}"

# The same JSON numbers, to 1e-9 relative (libm may round its last bit otherwise).
same() { # JSON_A JSON_B KEYS...
  local a=$1 b=$2 k va vb
  shift 2
  for k in "$@"; do
    va=$(sed -n "s/.*\"$k\":\([^,}]*\).*/\1/p" <<<"$a")
    vb=$(sed -n "s/.*\"$k\":\([^,}]*\).*/\1/p" <<<"$b")
    awk -v a="$va" -v b="$vb" 'BEGIN { d = a - b; if (d < 0) d = -d; s = (a < 0 ? -a : a); exit !(a != "" && d <= 1e-9 * (s > 1 ? s : 1)) }' ||
      { echo "$k: amd64 $va, arm64 $vb"; return 1; }
  done
}
kyiv=(solve --gyro 9.426,11.663,1.055 --accel 0.0437,9.8117,0.0070 --json)
a=$("$host" "${kyiv[@]}")
b=$("${arm[@]}" "${kyiv[@]}" 2>&1) || true
ok=no why=$(same "$a" "$b" lat_deg earth_rate_deg_h gravity_m_s2) && ok=yes
verdict solve $ok "amd64 $a | arm64 $b ${why:-}"

"$host" simulate --protocol kvh1750 --rate 1000 --duration 60 --seed 4 --roll 1.5 --pitch -2 \
  --heading 75 --out "$work/capture.bin" 2>/dev/null
cat >"$work/replay.toml" <<'EOF'
[source]
kind = "replay"
protocol = "kvh1750"
file = "capture.bin"
speed = 0.0

[sensor]
gyro_arw_deg_rt_h = 0.002
gyro_bias_instability_deg_h = 0.003
accel_vrw_m_s_rt_h = 0.01
accel_bias_instability_m_s2 = 0.0002
gyro_turn_on_bias_deg_h = 0.0
accel_turn_on_bias_m_s2 = 0.0
EOF
a=$("$host" replay --config "$work/replay.toml" --json)
b=$("${arm[@]}" replay --config "$work/replay.toml" --json 2>&1) || true
ok=no why=$(same "$a" "$b" lat_deg sigma_deg samples good) && ok=yes
verdict replay $ok "amd64 lat $(sed -n 's/.*"lat_deg":\([^,]*\).*/\1/p' <<<"$a") sigma $(sed -n 's/.*"sigma_deg":\([^,]*\).*/\1/p' <<<"$a"); arm64 $(sed -n 's/.*"lat_deg":\([^,]*\).*"sigma_deg":\([^,]*\).*/lat \1 sigma \2/p' <<<"$b") ${why:-}"

say "cargo deb --locked --strip -p gyrolat-ros2 --target aarch64-unknown-linux-gnu"
build_log=$(mktemp)
ros2=$(cd "$repo" && CARGO_TARGET_DIR=$target/arm64 cargo deb --locked --strip -p gyrolat-ros2 --target aarch64-unknown-linux-gnu 2>"$build_log" | tail -n 1) || true
if [[ -f $ros2 ]]; then
  rm -f "$build_log"
  [[ -x $target/release/gyrolat-ros2 ]] || (cd "$repo" && cargo build --release --locked --bin gyrolat-ros2)
  dpkg-deb -x "$ros2" "$work/ros2"
  arch=$(dpkg-deb -f "$ros2" Architecture)
  machine=$(readelf -h "$work/ros2/usr/bin/gyrolat-ros2" | sed -n 's/ *Machine: *//p')
  check=(--check-config --config "$work/ros2/etc/gyrolat/gyrolat-ros2.toml" --namespace robot1)
  a=$("$target/release/gyrolat-ros2" "${check[@]}")
  b=$(qemu-aarch64-static -L /usr/aarch64-linux-gnu "$work/ros2/usr/bin/gyrolat-ros2" "${check[@]}" 2>&1) || true
  ok=no
  [[ $arch == arm64 && $machine == AArch64 && -n $a && $a == "$b" ]] && ok=yes
  verdict ros2 $ok "$(basename "$ros2"): Architecture $arch, binary $machine; --check-config $( [[ $a == "$b" ]] && echo "the host's" || echo "amd64 ${a//$'\n'/ } | arm64 ${b//$'\n'/ }")"
else
  grep -v '^ *\(Compiling\|Downloaded\|Downloading\)' "$build_log" | tail -n 20 >&2
  verdict ros2 no "no package at '$ros2' (the build's errors above)"
fi

say "cargo deb --locked --strip -p gyrolat-mqtt --target aarch64-unknown-linux-gnu"
build_log=$(mktemp)
mqtt=$(cd "$repo" && CARGO_TARGET_DIR=$target/arm64 cargo deb --locked --strip -p gyrolat-mqtt --target aarch64-unknown-linux-gnu 2>"$build_log" | tail -n 1) || true
if [[ -f $mqtt ]]; then
  rm -f "$build_log"
  [[ -x $target/release/gyrolat-mqtt ]] || (cd "$repo" && cargo build --release --locked --bin gyrolat-mqtt)
  dpkg-deb -x "$mqtt" "$work/mqtt"
  arch=$(dpkg-deb -f "$mqtt" Architecture)
  machine=$(readelf -h "$work/mqtt/usr/bin/gyrolat-mqtt" | sed -n 's/ *Machine: *//p')
  # The packaged config with a broker set: its check builds the TLS config on the system's CA
  # store, so aws-lc's arm64 build runs too.
  sed -e 's|^url = ""|url = "mqtts://broker.example:8883"|' -e 's|^# id = .*|id = "arm"|' \
    "$work/mqtt/etc/gyrolat/gyrolat-mqtt.toml" >"$work/mqtt.toml"
  a=$("$target/release/gyrolat-mqtt" --check-config --config "$work/mqtt.toml")
  b=$(qemu-aarch64-static -L /usr/aarch64-linux-gnu "$work/mqtt/usr/bin/gyrolat-mqtt" --check-config --config "$work/mqtt.toml" 2>&1) || true
  ok=no
  [[ $arch == arm64 && $machine == AArch64 && -n $a && $a == "$b" ]] && ok=yes
  verdict mqtt $ok "$(basename "$mqtt"): Architecture $arch, binary $machine; --check-config $( [[ $a == "$b" ]] && echo "the host's" || echo "amd64 ${a//$'\n'/ } | arm64 ${b//$'\n'/ }")"
else
  grep -v '^ *\(Compiling\|Downloaded\|Downloading\)' "$build_log" | tail -n 20 >&2
  verdict mqtt no "no package at '$mqtt' (the build's errors above)"
fi

say "done in $((SECONDS - t_start)) s"
echo "arm64 checks: $((5 - failed)) passed, $failed failed"
((failed == 0))
