#!/usr/bin/env bash
# tests/systemd-vm/run.sh: the Debian package under a real systemd, in a QEMU VM.
#
#   bash tests/systemd-vm/run.sh
#
# Builds the package (`cargo deb --locked --strip`, unless GYROLAT_SDVM_DEB names one), makes a
# minimal Debian bookworm root with mmdebstrap (systemd, udev, kmod, iproute2, can-utils; no
# procps, no /usr/share/doc: what a small vehicle image has; cached under GYROLAT_CACHE,
# default /var/cache/gyrolat),
# adds the package, tests/systemd-vm/scenarios.sh and a candump log, and boots it as an
# initramfs with systemd as PID 1 on the Debian kernel of tests/vm (KVM if it works, else TCG).
# A QEMU pci-serial (the guest's 16550) is fed from here with `gyrolat simulate` KVH bytes at
# 1 kHz whenever the guest asks (`FEED seconds seed` on its console). Inside, as root:
#
#   install     apt-get install of the .deb: active (READY), StatusText, socket 0660 gyrolat:gyrolat
#   users       a member of group gyrolat reads reports; a non-member is refused
#   uart        KVH on the PCI UART at 921600 baud: converged within 3σ
#   stall       the daemon SIGSTOPped for 30 s (watchdog off for it): no frame lost, serving again
#   policy      a port of a group the unit does not allow: the drop-in advised at start works
#   usb         QEMU's usb-serial (FTDI) plugged in after the daemon started with no USB serial
#               driver loaded: probed, named /dev/imu by the probe's udev rule, converged
#   replug      unplugged and plugged in again (QEMU monitor): reading within 2 s, logged once
#   can         vcan0 and canplayer through the sandbox: converged within 3σ
#   record      [record] in /var/lib/gyrolat (StateDirectory): its candump -L log replays to the
#               daemon's own report
#   watchdog    SIGSTOP: systemd restarts it (NRestarts + 1) and it converges again
#   activation  service stopped and /run/gyrolat gone: a member's connect starts it
#   reload      a bad config keeps the old one (journal names the key); a good one is applied
#   gnss        Debian's gpsd on loopback, fed over UDP: the hardened unit follows it, and the
#               report's gnss agrees at 50.45°
#   nmea        [nmea] on the PCI UART: every sentence the host reads there has a good checksum,
#               THS mode S and HDT once converged, $PGYL with the latitude (checked on the host)
#   journal     systemd-analyze security ≤ 2.0; status changes with priorities; no doubled time
#   metrics     [metrics] in the package's folder for it: the unit writes the textfile, Debian's
#               node_exporter (its own unit and user) reads it through the package's link and
#               serves the report's values; remove takes the file and the link away
#   ros2        the ROS 2 bridge's package beside it: its unit active under its sandbox (a
#               dynamic user in group gyrolat, exposure ≤ 2.0), read back on a veth pair of the
#               guest's own (the VM has no other network) by a DDS reader of ours
#               (ros2/examples/dds_listen.rs): imu/data_raw at the daemon's rate, /diagnostics
#   mqtt        the MQTT bridge's package beside it: not enabled until configured; then its unit
#               under its sandbox (a dynamic user in group gyrolat, the password a credential)
#               publishes over TLS to Debian's mosquitto in the VM: retained latitude, fix and
#               status online for a late mosquitto_sub, offline at a stop
#   upgrade     a newer package over the installed one while converged: converged again
#               within 5 s of the new daemon's start ([state])
#   remove      apt remove stops it and keeps the config; purge removes the config
#   powercut    [state] on the VM's virtio disk; QEMU killed mid-window, the same disk booted
#               again: the daemon starts and resumes or starts afresh
#
# Exit 0 when all pass; otherwise 1, with the VM console (journal excerpts included). Needs
# root: installs qemu-system-x86, mmdebstrap and cpio with apt-get. Environment:
#   GYROLAT_SDVM_DEB       a prebuilt .deb (skips cargo deb)
#   GYROLAT_SDVM_ROS2_DEB  a prebuilt gyrolat-ros2 .deb (skips cargo deb -p gyrolat-ros2)
#   GYROLAT_SDVM_MQTT_DEB  a prebuilt gyrolat-mqtt .deb (skips cargo deb -p gyrolat-mqtt)
#   GYROLAT_SDVM_BREAK     a line for a drop-in [Service] section, to see a scenario fail, e.g.
#                          'SystemCallFilter=~read'
#   GYROLAT_VM_ACCEL       auto (kvm if /dev/kvm is usable, else tcg) | kvm | tcg
#   GYROLAT_VM_TIMEOUT     seconds before the VM is killed (default 1200)
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
work=$target/systemd-vm
truth_lat=50.45
accel=${GYROLAT_VM_ACCEL:-auto}
vm_timeout=${GYROLAT_VM_TIMEOUT:-1200}
t_start=$SECONDS
say() { printf 'systemd-vm [%3ds]: %s\n' $((SECONDS - t_start)) "$*"; }
die() { say "ERROR: $*"; exit 1; }
mkdir -p "$work"

# --- 1. Host tools -------------------------------------------------------------------------------
. "$repo/tests/vm/lib.sh"
vm_apt_need qemu-system-x86_64:qemu-system-x86 mmdebstrap:mmdebstrap cpio:cpio depmod:kmod openssl:openssl

# --- 2. The package, and the host's gyrolat from it ----------------------------------------------
if [[ -n ${GYROLAT_SDVM_DEB:-} ]]; then
  deb=$GYROLAT_SDVM_DEB
else
  say "cargo deb --locked --strip"
  deb=$(cd "$repo" && cargo deb --locked --strip 2>/dev/null | tail -n 1)
fi
[[ -f $deb ]] || die "no package at '$deb'"
run=$work/run
rm -rf "$run" && mkdir -p "$run/host" "$run/payload/mods"
# A copy: cargo deb below clears the packages it made before from target/debian.
cp "$deb" "$run/host/gyrolat.deb"
deb=$run/host/gyrolat.deb
# The same build under a newer version, for the upgrade scenario (apt installs it over the first).
upgrade=$run/host/gyrolat-upgrade.deb
(cd "$repo" && cargo deb --locked --strip --deb-version "$(dpkg-deb -f "$deb" Version)+upgrade" \
  -o "$upgrade" >/dev/null 2>&1) || die "cargo deb of the upgrade package failed"
if [[ -n ${GYROLAT_SDVM_ROS2_DEB:-} ]]; then
  ros2_deb=$GYROLAT_SDVM_ROS2_DEB
else
  say "cargo deb --locked --strip -p gyrolat-ros2"
  ros2_deb=$(cd "$repo" && cargo deb --locked --strip -p gyrolat-ros2 2>/dev/null | tail -n 1)
fi
[[ -f $ros2_deb ]] || die "no gyrolat-ros2 package at '$ros2_deb'"
cp "$ros2_deb" "$run/host/gyrolat-ros2.deb"
if [[ -n ${GYROLAT_SDVM_MQTT_DEB:-} ]]; then
  mqtt_deb=$GYROLAT_SDVM_MQTT_DEB
else
  say "cargo deb --locked --strip -p gyrolat-mqtt"
  mqtt_deb=$(cd "$repo" && cargo deb --locked --strip -p gyrolat-mqtt 2>/dev/null | tail -n 1)
fi
[[ -f $mqtt_deb ]] || die "no gyrolat-mqtt package at '$mqtt_deb'"
cp "$mqtt_deb" "$run/host/gyrolat-mqtt.deb"
# The DDS reader of the ros2 scenario: ours, on the bridge's own DDS (the guest has no PyPI).
(cd "$repo" && cargo build --release --locked -p gyrolat-ros2 --example dds_listen >/dev/null 2>&1) ||
  die "cargo build --example dds_listen failed"
dpkg-deb -x "$deb" "$run/host/pkg"
gyrolat=$run/host/pkg/usr/bin/gyrolat
say "package $(basename "$deb") ($(du -h "$deb" | cut -f1))"

# --- 3. The kernel (shared with tests/vm) and the root image (cached) ----------------------------
vm_kernel "$vm_cache"
# Debian's node_exporter reads [metrics]' textfile (its own unit, as its own user); mosquitto is
# the broker a fleet's bridge publishes to, mosquitto_sub the fleet's subscriber.
include=systemd,systemd-sysv,udev,kmod,iproute2,can-utils,gpsd,prometheus-node-exporter,mosquitto,mosquitto-clients
# Minimal images drop the documentation; so does this one, to show the package does not need it.
excludes=(--dpkgopt='path-exclude=/usr/share/doc/*' --dpkgopt='path-exclude=/usr/share/man/*'
  --dpkgopt='path-exclude=/usr/share/locale/*' --dpkgopt='path-exclude=/usr/share/info/*')
key=$(printf '%s ' bookworm minbase "$include" "${excludes[@]}" | sha256sum | cut -c1-12)
image=$vm_cache/sdvm-root-$key.tar
if [[ ! -s $image ]]; then
  say "mmdebstrap bookworm ($include), once; cached as $image"
  mkdir -p "$vm_cache"
  # (mmdebstrap tells a tarball from a folder by the name's .tar)
  mmdebstrap --quiet --variant=minbase --include="$include" "${excludes[@]}" bookworm "$image.partial.tar"
  mv "$image.partial.tar" "$image"
fi

# --- 4. Inputs and the initramfs -----------------------------------------------------------------
payload=$run/payload
cp "$deb" "$payload/gyrolat.deb"
cp "$upgrade" "$payload/gyrolat-upgrade.deb"
cp "$run/host/gyrolat-ros2.deb" "$payload/gyrolat-ros2.deb"
cp "$run/host/gyrolat-mqtt.deb" "$payload/gyrolat-mqtt.deb"
# The mqtt scenario's broker certificate: a CA and a server certificate for IP 127.0.0.1 (the
# guest has no openssl).
mkdir -p "$payload/mqtt"
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 2 \
  -subj "/CN=gyrolat VM test CA" -addext "basicConstraints=critical,CA:TRUE" \
  -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -keyout "$run/host/ca.key" -out "$payload/mqtt/ca.pem" 2>/dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=127.0.0.1" \
  -keyout "$payload/mqtt/server.key" -out "$run/host/server.csr" 2>/dev/null
printf 'subjectAltName=IP:127.0.0.1\nbasicConstraints=CA:FALSE\n' >"$run/host/server.ext"
openssl x509 -req -days 2 -in "$run/host/server.csr" -CA "$payload/mqtt/ca.pem" \
  -CAkey "$run/host/ca.key" -CAcreateserial -extfile "$run/host/server.ext" \
  -out "$payload/mqtt/server.pem" 2>/dev/null || die "openssl: the broker's certificate"
cp "$target/release/examples/dds_listen" "$payload/dds_listen"
cp "$here/scenarios.sh" "$payload/scenarios.sh"
while read -r m; do cp "$kcache/$m" "$payload/mods/"; done <"$kcache/order"
cp "$kcache/order" "$payload/mods/order"
# The CAN scenario's log, from the packaged example config and its DBC (beside it).
sed -e 's/^interface = "can0"/interface = "vcan0"/' \
  "$run/host/pkg/usr/share/gyrolat/can.toml" >"$run/host/pkg/usr/share/gyrolat/vcan.toml"
"$gyrolat" simulate --protocol candump --config "$run/host/pkg/usr/share/gyrolat/vcan.toml" --iface vcan0 \
  --latitude "$truth_lat" --grade navigation --seed 9 --roll 2.5 --pitch -1.2 --heading 137 \
  --duration 90 --out "$payload/can.log" 2>/dev/null
# The UART feeds' seeds (scenarios uart and stall), fixed so that a failure is the daemon's.
seeds=(3 5)
cat >"$payload/expect" <<EOF
EXPECT_LAT=$truth_lat
SEEDS=(${seeds[*]})
EOF

root=$run/root
mkdir -p "$root"
tar -xf "$image" -C "$root"
cp -r "$payload" "$root/root/payload"
chmod +x "$root/root/payload/scenarios.sh"
# The USB modules (and ttyprintk) where modprobe and udev find them, as a real system has them:
# the xHCI controller's loads at boot, usbserial by the unit's modprobe@, ftdi_sio when the
# adapter is plugged in.
kver=$(basename "$kcache")
kver=${kver#kernel-}
mkdir -p "$root/lib/modules/$kver/kernel/extra"
while read -r m; do cp "$kcache/$m" "$root/lib/modules/$kver/kernel/extra/"; done <"$kcache/modprobe"
cp "$kcache/modules.builtin" "$kcache/modules.builtin.modinfo" "$kcache/modules.order" "$root/lib/modules/$kver/"
depmod -b "$root" "$kver" || die "depmod of the modules for modprobe failed"
sd=$root/etc/systemd/system
cat >"$sd/gyrolat-test.service" <<'EOF'
[Unit]
Description=gyrolat package scenarios
After=multi-user.target
[Service]
Type=oneshot
ExecStart=/root/payload/scenarios.sh
ExecStopPost=/usr/bin/systemctl poweroff --force --force
StandardOutput=tty
StandardError=tty
TTYPath=/dev/ttyS0
TimeoutStartSec=infinity
[Install]
WantedBy=multi-user.target
EOF
mkdir -p "$sd/multi-user.target.wants"
ln -sf ../gyrolat-test.service "$sd/multi-user.target.wants/gyrolat-test.service"
# The console is the scenarios' output: no login prompt on it.
ln -sf /dev/null "$sd/serial-getty@ttyS0.service"
if [[ -n ${GYROLAT_SDVM_BREAK:-} ]]; then
  # Shipped with the image, so the package's unit runs broken from its first start.
  mkdir -p "$sd/gyrolatd.service.d"
  printf '[Service]\n%s\n' "$GYROLAT_SDVM_BREAK" >"$sd/gyrolatd.service.d/break.conf"
  say "breaking the unit on purpose: $GYROLAT_SDVM_BREAK"
fi
echo gyrolat-test >"$root/etc/hostname"
(cd "$root" && find . | cpio -o -H newc 2>/dev/null | gzip -1 >"$run/initrd.gz")
rm -rf "$root"
say "initramfs $(du -h "$run/initrd.gz" | cut -f1)"

# --- 5. Boot, feeding the UART when asked --------------------------------------------------------
vm_accel "$accel" "$run"
# The disk that outlives a power cut: /var/lib/gyrolat of the powercut scenario (the guest makes
# its file system), the same image in both boots.
disk=$run/state.img
truncate -s 64M "$disk"
mkfifo "$run/uart.in" "$run/uart.out" "$run/usb.in" "$run/usb.out"
# monitor COMMAND: one command to QEMU's monitor (the usb scenario's plugging), its answer kept.
monitor() {
  python3 - "$run/monitor.sock" "$1" >>"$run/monitor.log" 2>&1 <<'MONEOF'
import socket, sys
s = socket.socket(socket.AF_UNIX)
s.connect(sys.argv[1])
s.settimeout(2)
def answer():
    out = b""
    try:
        while not out.endswith(b"(qemu) "):
            out += s.recv(4096)
    except socket.timeout:
        pass
    return out.decode("utf-8", "replace")
answer()
s.sendall(sys.argv[2].encode() + b"\n")
# The monitor echoes the command as a terminal would (cursor moves and all); the lines after the
# echo are its answer (for device_add and device_del, an error or nothing).
said = [l for l in answer().replace("(qemu) ", "").split("\r\n")[1:] if l.strip()]
print(sys.argv[2], "->", " | ".join(said) or "ok")
MONEOF
}
# boot N: boots the VM (its scenarios.sh reads gyrolat.boot=N), follows the console, feeds the
# UART when asked, and kills QEMU outright (no shutdown: a power cut) when the guest says
# POWERCUT, then sets powercut=yes. The console is $run/console-N.log.
boot() {
  local n=$1 console=$run/console-$1.log line seconds seed qemu_rc=0 cut=
  : >"$console"
  say "boot $n (${accel_args[*]}); progress:"
  t_boot=$SECONDS
  timeout "$vm_timeout" qemu-system-x86_64 "${accel_args[@]}" -cpu max -smp 2 -m 2048 \
    -nic none -display none -monitor "unix:$run/monitor.sock,server=on,wait=off" -no-reboot \
    -serial "file:$console" -pidfile "$run/qemu.pid" \
    -chardev "pipe,id=imu,path=$run/uart" -device pci-serial,chardev=imu \
    -device qemu-xhci,id=xhci -chardev "pipe,id=usbimu,path=$run/usb" \
    -drive "file=$disk,if=virtio,format=raw,cache=writeback" \
    -kernel "$kcache/vmlinuz" -initrd "$run/initrd.gz" \
    -append "console=ttyS0 quiet loglevel=3 systemd.show_status=0 rdinit=/lib/systemd/systemd panic=-1 gyrolat.boot=$n" \
    </dev/null >"$run/qemu-$n.log" 2>&1 &
  qemu=$!
  # What the guest writes to the UART: [nmea]'s sentences in the gnss scenario, checked below.
  cat "$run/uart.out" >>"$run/uart-out.bin" &
  drain=$!
  cat "$run/usb.out" >/dev/null &
  drain_usb=$!
  trap 'kill ${qemu:-} ${drain:-} ${drain_usb:-} 2>/dev/null || true' EXIT
  while IFS= read -r line; do
    line=${line%$'\r'}
    case $line in
      FEED\ *)
        read -r _ seconds seed <<<"$line"
        feeds=$((feeds + 1))
        say "feeding the UART: $seconds s of KVH at 1 kHz (seed $seed)"
        "$gyrolat" simulate --protocol kvh1750 --rate 1000 --latitude "$truth_lat" --grade navigation \
          --seed "$seed" --roll -3 --pitch 4 --heading 250 --duration "$seconds" --speed 1 \
          --out "$run/uart.in" 2>"$run/host/feed$feeds.err" &
        ;;
      USBFEED\ *)
        read -r _ seconds seed <<<"$line"
        say "feeding the USB adapter: $seconds s of KVH at 1 kHz (seed $seed)"
        "$gyrolat" simulate --protocol kvh1750 --rate 1000 --latitude "$truth_lat" --grade navigation \
          --seed "$seed" --roll -3 --pitch 4 --heading 250 --duration "$seconds" --speed 1 \
          --out "$run/usb.in" 2>"$run/host/usbfeed.err" &
        ;;
      USBPLUG*)
        say "plugging the USB adapter in (QEMU monitor device_add)"
        monitor "device_add usb-serial,id=adapter,chardev=usbimu,bus=xhci.0,serial=GYRO0042"
        ;;
      USBUNPLUG*)
        say "unplugging the USB adapter (QEMU monitor device_del)"
        monitor "device_del adapter"
        ;;
      POWERCUT*)
        say "power cut: kill -9 of QEMU"
        cut=yes
        # QEMU itself (\$qemu is the timeout around it), so that nothing of it writes on.
        kill -9 "$(cat "$run/qemu.pid")" 2>/dev/null
        ;;
      vm:* | SCENARIO*) echo "  | $line" ;;
    esac
  done < <(tail -n +1 -F --pid=$qemu "$console" 2>/dev/null)
  wait $qemu || qemu_rc=$?
  kill $drain $drain_usb 2>/dev/null || true
  say "boot $n ran $((SECONDS - t_boot)) s (qemu exit $qemu_rc${cut:+, killed})"
  powercut=$cut
}
feeds=0
boot 1
# The power came back: the same disk, a fresh RAM.
if [[ -n $powercut ]]; then boot 2; fi

# --- 6. Verdict ----------------------------------------------------------------------------------
# nmea: what the guest's daemon wrote on the PCI UART in the gnss scenario, each line's checksum
# checked here, the heading's mode S (the simulator) once converged, $PGYL with the latitude.
python3 - "$run/uart-out.bin" >"$run/host.verdicts" <<'EOF'
import functools, re, sys
data = open(sys.argv[1], "rb").read().decode("ascii", "replace")
# Ours only (the talker HE, or $PGYL): the bytes before are the UART's other scenarios'.
lines = re.findall(r"\$((?:HE|PGYL)[^$*\r\n]*)\*([0-9A-F]{2})\r\n", data)
xor = lambda body: functools.reduce(lambda a, c: a ^ ord(c), body, 0)
good = [b for b, c in lines if int(c, 16) == xor(b)]
ths_s = [b for b in good if re.fullmatch(r"HETHS,\d+\.\d\d,S", b)]
hdt = [b for b in good if b.startswith("HEHDT,")]
# $PGYL with a latitude within 4σ of the truth (the daemon's own σ; a converging one is wide).
def near(b):
    f = b.split(",")
    return len(f) == 5 and f[1] and f[2] and abs(float(f[1]) - 50.45) <= 4 * float(f[2]) + 0.01
pgyl = [b for b in good if b.startswith("PGYL,") and near(b)]
ok = bool(lines) and len(good) == len(lines) and bool(ths_s and hdt and pgyl)
print(f"SCENARIO nmea {'PASS' if ok else 'FAIL'} {len(lines)} sentences on the UART, "
      f"{len(good)} with a good checksum; THS mode S {len(ths_s)}, HDT {len(hdt)}, "
      f"PGYL within 4σ of 50.45 {len(pgyl)}; the last: {good[-3:]}")
EOF
names=(install users uart stall policy usb replug can record watchdog activation reload gnss nmea journal metrics ros2 mqtt upgrade remove powercut)
consoles=("$run"/console-*.log)
passed=0 failed=0 verdicts=()
echo
for n in "${names[@]}"; do
  r=$(cat "${consoles[@]}" "$run/host.verdicts" | vm_clean /dev/stdin | sed -n "s/^SCENARIO $n \(PASS\|FAIL\)/\1/p" | tail -n 1)
  verdicts+=("SCENARIO $n ${r:-FAIL (no result from the VM)}")
  echo "${verdicts[-1]}"
  if [[ $r == PASS* ]]; then passed=$((passed + 1)); else failed=$((failed + 1)); fi
done
# Every boot says how many of its scenarios failed.
vm_exit=0
for c in "${consoles[@]}"; do
  e=$(vm_clean "$c" | grep -ao 'VM_EXIT=[0-9]*' | tail -n 1 | cut -d= -f2 || true)
  [[ ${e:-x} == 0 ]] || vm_exit=${e:-x}
done
if ((failed)) || [[ $vm_exit != 0 ]]; then
  for c in "${consoles[@]}"; do vm_show_console "$c" "$run/qemu-$(basename "$c" .log | cut -d- -f2).log"; done
fi
say "done in $((SECONDS - t_start)) s"
# The failures again, last: a log cut to its tail (CI's) still shows what failed and why.
for v in "${verdicts[@]}"; do [[ $v == "SCENARIO "*" PASS"* ]] || echo "$v"; done
echo "systemd-vm scenarios: $passed passed, $failed failed"
((failed == 0)) && [[ $vm_exit == 0 ]]
