#!/bin/bash
# The package under a real systemd: run by gyrolat-test.service inside the VM that
# tests/systemd-vm/run.sh boots (Debian bookworm, systemd as PID 1, the package and this folder
# in /root/payload). Each scenario prints `SCENARIO name PASS|FAIL what was seen`, and a failure
# prints the journal of gyrolatd beside it. The host feeds the guest's PCI UART when asked with a
# `FEED seconds seed` line, and reads the verdicts from the console.
set -u
P=/root/payload
. "$P/expect" # EXPECT_LAT, SEEDS
SOCK=/run/gyrolat/gyrolat.sock
CONF=/etc/gyrolat/gyrolatd.toml
FAILS=0
now() { cut -d' ' -f1 /proc/uptime; }
log() { echo "vm: [$(now)] $*"; }
journal() {
  echo "---- journal of gyrolatd (last 40 lines) ----"
  journalctl -u gyrolatd.service -u gyrolatd.socket --no-pager -n 40 -o short-monotonic
  echo "---- end of the journal ----"
}
pass() { echo "SCENARIO $1 PASS $2"; }
fail() { echo "SCENARIO $1 FAIL $2"; FAILS=$((FAILS + 1)); journal; }
check() { # NAME WHAT CONDITION...: PASS if the command succeeds
  local name=$1 what=$2
  shift 2
  if "$@"; then pass "$name" "$what"; else fail "$name" "$what"; fi
}
# The latest LATITUDE report a subscriber gets (as user $1, default root) within $2 s.
report() {
  local user=${1:-root} wait=${2:-5}
  runuser -u "$user" -- timeout "$wait" gyrolat watch --json --socket "$SOCK" 2>/dev/null |
    grep -m 1 '"class":"LATITUDE"'
}
# kill for the daemon's MainPID only: 0 (none) would signal this script's own process group.
signal() { # SIGNAL PID
  [[ $2 -gt 1 ]] && kill "-$1" "$2"
}
field() { # FIELD REPORT: a number or string field's value, where it first occurs (the report's
  # own keys come before its objects', which may use the same names: gnss's lat_deg)
  grep -o "\"$1\":\"\{0,1\}[^\",}]*" <<<"$2" | head -n 1 | sed "s/^\"$1\":\"\{0,1\}//"
}
within_3sigma() { # REPORT
  awk -v l="$(field lat_deg "$1")" -v s="$(field sigma_deg "$1")" -v t="$EXPECT_LAT" \
    'BEGIN { d = l - t; if (d < 0) d = -d; exit !(s > 0 && d <= 3 * s) }'
}
# wait_status STATUS TIMEOUT_S: polls reports until one has STATUS; the report in REPORT.
wait_status() {
  local end=$(($(date +%s) + $2))
  while (($(date +%s) < end)); do
    REPORT=$(report root 3)
    [[ $(field status "$REPORT") == "$1" ]] && return 0
    sleep 1
  done
  return 1
}
summary() { # REPORT: the figures a verdict quotes
  echo "lat $(field lat_deg "$1") sigma $(field sigma_deg "$1") status $(field status "$1")" \
    "frames good $(field good "$1") bad $(field bad "$1") dropped $(field dropped "$1")"
}
restart_with() { # CONFIG_TEXT: writes the config and restarts the service
  printf '%s\n' "$1" >"$CONF"
  systemctl restart gyrolatd.service
}
SENSOR='[sensor]
gyro_arw_deg_rt_h = 0.002
gyro_bias_instability_deg_h = 0.003
accel_vrw_m_s_rt_h = 0.01
accel_bias_instability_m_s2 = 0.0002
gyro_turn_on_bias_deg_h = 0.0
accel_turn_on_bias_m_s2 = 0.0'
SIMULATOR="[source]
kind = \"simulator\"
latitude_deg = $EXPECT_LAT
roll_deg = 2.5
pitch_deg = -1.2
heading_deg = 137.0
rate_hz = 200.0
speed = 1.0
seed = 1
$SENSOR"

# The simulator with the state kept, on the powercut scenario's disk.
STATE_CONF="$SIMULATOR
[state]
file = \"/var/lib/gyrolat/state\"
resume_s = 600.0"
BOOT=$(sed -n 's/.*gyrolat\.boot=\([0-9]*\).*/\1/p' /proc/cmdline)

log "boot ${BOOT:-1}: systemd $(systemctl --version | head -n 1 | cut -d' ' -f2), kernel $(uname -r), $(nproc) CPUs"
for m in $(cat "$P/mods/order"); do insmod "$P/mods/$m" 2>/dev/null || log "insmod $m failed"; done
udevadm settle 2>/dev/null

# --- powercut, after it: the same disk (the root, in RAM, is new: the package again) -------------
if [[ ${BOOT:-1} == 2 ]]; then
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$P/gyrolat.deb" >/tmp/apt.log 2>&1 || tail -n 20 /tmp/apt.log
  systemctl stop gyrolatd.service
  mkdir -p /var/lib/gyrolat
  mount /dev/vda /var/lib/gyrolat || log "mount /dev/vda failed"
  kept=$(ls -A /var/lib/gyrolat | tr '\n' ' ')
  header=$(head -n 1 /var/lib/gyrolat/state 2>/dev/null | cut -d' ' -f1-2)
  restart_with "$STATE_CONF"
  sleep 3
  active=$(systemctl show -p ActiveState --value gyrolatd.service)
  r=$(report root 15)
  how=$(journalctl -u gyrolatd.service --no-pager -o cat | grep -m 1 -E 'state: (resumed|.*not resumed|.*afresh)')
  check powercut "after the cut the folder held '$kept' (header '$header'); service $active, status $(field status "$r"), window $(field window_s "$r") s, resumed_s $(field resumed_s "$r"); the log: '$how'" \
    test "$active" = active -a -n "$r" -a -n "$how"
  log "done, $FAILS failed"
  echo "VM_EXIT=$FAILS"
  exit 0
fi

# --- install: apt, the service started and READY, its status line, the socket -------------------
log "apt-get install $P/gyrolat.deb"
if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$P/gyrolat.deb" >/tmp/apt.log 2>&1; then
  tail -n 20 /tmp/apt.log
fi
state=$(systemctl show -p ActiveState --value gyrolatd.service)
status_text=$(systemctl show -p StatusText --value gyrolatd.service)
sock=$(stat -c '%a %U:%G' "$SOCK" 2>/dev/null)
conf=$(stat -c '%a %U:%G' "$CONF" 2>/dev/null)
procps=$(dpkg-query -W -f='${Status}' procps 2>/dev/null | grep -c 'ok installed')
admin=$(getent group gyrolat-admin | cut -d: -f1)
check install "active: $state; StatusText: '$status_text'; socket $sock; config $conf; procps installed: $procps; control group '$admin'" \
  test "$state" = active -a -n "$status_text" -a "$sock" = "660 gyrolat:gyrolat" \
  -a "$conf" = "640 root:gyrolat" -a -f /usr/share/gyrolat/imu.dbc -a "$procps" = 0 \
  -a "$admin" = gyrolat-admin

# --- users: a member of group gyrolat reads reports, anyone else is refused -----------------------
useradd -m -G gyrolat alice
useradd -m bob
r=$(report alice 5)
bob_err=$(runuser -u bob -- timeout 5 gyrolat watch --json --socket "$SOCK" 2>&1 >/dev/null)
bob_rc=$?
check users "alice (in gyrolat): '$(field class "$r")' report; bob: exit $bob_rc, '$bob_err'" \
  test -n "$r" -a "$bob_rc" = 1 -a -n "$(grep 'Permission denied' <<<"$bob_err")"

# --- uart: KVH at 1 kHz on the guest's 16550 (a QEMU pci-serial the host feeds) ------------------
uart=
for t in /sys/class/tty/ttyS*; do
  readlink -f "$t/device" | grep -q '/pci' && uart=/dev/${t##*/}
done
log "the PCI UART is ${uart:-missing}"
restart_with "[source]
kind = \"serial\"
protocol = \"kvh1750\"
device = \"$uart\"
baud = 921600
$SENSOR"
echo "FEED 45 ${SEEDS[0]}"
if wait_status converged 90 && within_3sigma "$REPORT"; then
  pass uart "converged within 3σ of $EXPECT_LAT on $uart: $(summary "$REPORT")"
else
  fail uart "no converged report within 3σ of $EXPECT_LAT in 90 s on ${uart:-no UART}: $(summary "${REPORT:-}")"
fi
# Let the feed end (45 s of data).
sleep 20

# --- stall: the daemon stopped for 30 s loses nothing (the UART flow-controls QEMU's chardev) ----
mkdir -p /run/systemd/system/gyrolatd.service.d
printf '[Service]\nWatchdogSec=0\n' >/run/systemd/system/gyrolatd.service.d/stall.conf
systemctl daemon-reload
systemctl restart gyrolatd.service
sleep 2
echo "FEED 60 ${SEEDS[1]}"
sleep 10
pid=$(systemctl show -p MainPID --value gyrolatd.service)
log "SIGSTOP $pid for 30 s"
signal STOP "$pid"
sleep 30
signal CONT "$pid"
t_cont=$(now)
r=$(report root 10)
serving=$(awk -v a="$t_cont" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }')
# Until the feed ends and the counts stop moving.
last=-1
for _ in $(seq 60); do
  r2=$(report root 3)
  total=$(($(field good "$r2") + $(field bad "$r2") + $(field dropped "$r2")))
  [[ $total == "$last" ]] && break
  last=$total
  sleep 2
done
sent=60000
check stall "a report $serving s after SIGCONT; host sent $sent frames, good + bad + dropped = $total ($(summary "$r2"))" \
  test -n "$r" -a "$total" -ge $((sent - 3)) -a "$total" -le $((sent + 3))
rm -f /run/systemd/system/gyrolatd.service.d/stall.conf
systemctl daemon-reload

# --- policy: a port of a device group the unit does not allow is named in the first log lines,
# with the drop-in that allows it; with that drop-in the sandbox opens it. ttyprintk (major 5,
# minor 3, group ttyprintk) stands for a board's UART of a group the unit does not list.
modprobe ttyprintk 2>/dev/null
chmod 666 /dev/ttyprintk 2>/dev/null # its mode is not what is tested: the sandbox is
restart_with "[source]
kind = \"serial\"
protocol = \"kvh1750\"
device = \"/dev/ttyprintk\"
$SENSOR"
sleep 3
pid=$(systemctl show -p MainPID --value gyrolatd.service)
first=$(journalctl -u gyrolatd.service _PID="$pid" --no-pager -o cat | head -n 5)
advice=$(grep -o 'DeviceAllow=char-[A-Za-z0-9_]* rw' <<<"$first" | head -n 1)
refused=$(journalctl -u gyrolatd.service _PID="$pid" --no-pager -o cat | grep -c '/dev/ttyprintk: cannot open.*ermitted')
mkdir -p /etc/systemd/system/gyrolatd.service.d
printf '[Service]\n%s\n' "$advice" >/etc/systemd/system/gyrolatd.service.d/policy.conf
systemctl daemon-reload
systemctl restart gyrolatd.service
sleep 3
pid=$(systemctl show -p MainPID --value gyrolatd.service)
opened=$(journalctl -u gyrolatd.service _PID="$pid" --no-pager -o cat | grep -c 'source open: /dev/ttyprintk')
check policy "$(ls -l /dev/ttyprintk 2>&1 | cut -d' ' -f1,5,6); the first lines advise '${advice:-nothing}'; refused by the sandbox before: $refused; opened with the drop-in: $opened" \
  test "$advice" = "DeviceAllow=char-ttyprintk rw" -a "$refused" -ge 1 -a "$opened" -ge 1
rm -f /etc/systemd/system/gyrolatd.service.d/policy.conf
systemctl daemon-reload

# --- usb: an FTDI adapter (QEMU's usb-serial, driven by ftdi_sio) plugged into a system that had
# none: probed, named by the rule probe --udev prints, read through the sandbox. First, what the
# unit's modprobe@ is for: a unit with the same DevicePolicy started while no USB serial driver
# is loaded (as at a boot with no adapter) is refused an adapter plugged in later.
rmmod ftdi_sio usbserial 2>/dev/null
drivers_before=$(grep -c '^usbserial ' /proc/modules)
systemd-run --unit=nodriver -p DevicePolicy=closed -p 'DeviceAllow=char-ttyUSB rw' /bin/sh -c \
  'until [ -e /dev/ttyUSB0 ]; do sleep 0.1; done; sleep 1; if timeout 3 sh -c ": <>/dev/ttyUSB0"; then echo NODRIVER opened; else echo NODRIVER refused; fi' >/dev/null 2>&1
sleep 1
echo USBPLUG
for _ in $(seq 100); do [[ -e /dev/ttyUSB0 ]] && break; sleep 0.1; done
usb_sent=240
echo "USBFEED $usb_sent 11"
sleep 3
# (its own output: systemd's lines about it quote its command, both words included)
nodriver=$(journalctl _SYSTEMD_UNIT=nodriver.service --no-pager -o cat | grep -o 'NODRIVER [a-z]*')
# What the daemon is to read, found by the probe (the daemon is on ttyprintk still).
gyrolat probe /dev/ttyUSB0 --toml >/tmp/probed.toml 2>/tmp/probe.err
probed=$(grep -E '^(protocol|baud|rotation|acceleration|rate_hz) ' /tmp/probed.toml | tr '\n' ' ')
gyrolat probe --udev /dev/ttyUSB0 >/etc/udev/rules.d/99-gyrolat-imu.rules 2>>/tmp/probe.err
rule=$(tail -n 1 /etc/udev/rules.d/99-gyrolat-imu.rules)
udevadm control --reload
udevadm trigger --subsystem-match=tty --action=add
udevadm settle
imu=$(stat -L -c '%t:%T %G' /dev/imu 2>&1)
# The probe's section as it is, the device by the rule's name.
restart_with "$(sed 's|^device = .*|device = "/dev/imu"|' /tmp/probed.toml)
$SENSOR"
if wait_status converged 90 && within_3sigma "$REPORT"; then
  conv="converged within 3σ: $(summary "$REPORT")"
else
  conv="not converged within 3σ in 90 s: $(summary "${REPORT:-}")"
fi
good_rate=$(grep -c 'protocol = "kvh1750"' /tmp/probed.toml)
awk -v r="$(sed -n 's/^rate_hz = //p' /tmp/probed.toml)" 'BEGIN { exit !(r >= 950 && r <= 1050) }' || good_rate=0
check usb "probe: $probed($(tail -n 1 /tmp/probe.err)); rule: $rule; /dev/imu $imu; $conv; drivers loaded before the adapter: $drivers_before, and a unit started then: ${nodriver:-nothing}" \
  test "$drivers_before" = 0 -a "$good_rate" = 1 \
  -a -n "$(grep 'ATTRS{serial}=="GYRO0042"' <<<"$rule")" -a "${imu#* }" = dialout \
  -a "$nodriver" = "NODRIVER refused" -a "${conv%% *}" = converged

# --- replug: unplugged and plugged in again while the daemon reads it: the outage said once,
# reading again within 2 s; then again after a restart with no driver loaded (the unit loads it).
# At the plug the emulated adapter may lose a few bytes under TCG: up to 10 bad frames, and no
# more dropped ones than bad (a frame its bytes lost is bad, and the counter's gap after it
# counts it dropped: the same frame, once each), so that nothing is lost beyond those.
# The daemon's lines that say it opened /dev/imu, with their journal (monotonic) times.
opens() {
  journalctl -u gyrolatd.service _PID="$(systemctl show -p MainPID --value gyrolatd.service)" --no-pager -o short-monotonic |
    grep 'open again\|source open: /dev/imu'
}
replug() { # PID: unplugs, waits 3 s, plugs in; sets t_plug, after_s (plug to the first read)
  echo USBUNPLUG
  for _ in $(seq 50); do [[ -e /dev/ttyUSB0 ]] || break; sleep 0.1; done
  sleep 3
  [[ -n ${2:-} ]] && eval "$2"
  local opened0 line
  opened0=$(opens | wc -l)
  echo USBPLUG
  for _ in $(seq 200); do [[ -e /dev/imu ]] && break; sleep 0.05; done
  t_plug=$(now)
  after_s=never
  # The delay is the daemon's, from its own line's time: not how long journalctl took to show it
  # (under TCG a poll of the journal alone can take most of a second).
  for _ in $(seq 200); do
    line=$(opens | sed -n "$((opened0 + 1))p")
    if [[ -n $line ]]; then
      after_s=$(awk -v a="$t_plug" -v l="$line" 'BEGIN { sub(/^\[ */, "", l); sub(/\].*/, "", l); printf "%.2f", l - a }')
      break
    fi
    sleep 0.05
  done
}
pid=$(systemctl show -p MainPID --value gyrolatd.service)
r0=$(report root 3)
replug "$pid"
first_s=$after_s
closed=$(journalctl -u gyrolatd.service _PID="$pid" --no-pager -o cat | grep -c '/dev/imu: closed')
sleep 3
r1=$(report root 3)
# Again, and while it is away the daemon restarts with no USB serial driver loaded.
replug "$pid" 'rmmod ftdi_sio usbserial 2>/dev/null; none=$(grep -c "^usbserial " /proc/modules); systemctl restart gyrolatd.service; loaded=$(grep -c "^usbserial " /proc/modules)'
second_s=$after_s
wait_status converged 60
check replug "unplugged for 3 s: reading again $first_s s after /dev/imu came back, the outage logged $closed time(s); frames before $(summary "$r0" | sed 's/.*frames //'), after $(summary "$r1" | sed 's/.*frames //'); then away with a restart (drivers loaded $none before it, $loaded after): reading $second_s s after the plug; $(summary "$REPORT")" \
  awk -v a="$first_s" -v b="$second_s" -v c="$closed" -v n="$none" -v l="$loaded" -v s="$(field status "$REPORT")" \
  -v bad0="$(field bad "$r0")" -v bad1="$(field bad "$r1")" -v d0="$(field dropped "$r0")" -v d1="$(field dropped "$r1")" \
  'BEGIN { exit !(a != "never" && a <= 2.0 && b != "never" && b <= 2.0 && c == 1 && n == 0 && l == 1 && bad1 - bad0 <= 10 && d1 - d0 <= bad1 - bad0 && s == "converged") }'

# --- can: SocketCAN through the sandbox (vcan0, canplayer of a simulated candump log) -------------
# ... with [record] in the unit's StateDirectory, the one place the sandbox lets it write.
ip link add dev vcan0 type vcan && ip link set vcan0 mtu 72 && ip link set vcan0 up
sed -e 's/^interface = "can0"/interface = "vcan0"/' \
  -e 's|^dbc = "imu.dbc"|dbc = "/usr/share/gyrolat/imu.dbc"|' /usr/share/gyrolat/can.toml >/tmp/can.toml
printf '%s\n[record]\ndir = "/var/lib/gyrolat/record"\n' "$(cat /tmp/can.toml)" >"$CONF"
rm -rf /var/lib/gyrolat/record
systemctl restart gyrolatd.service
sleep 1
runuser -u alice -- gyrolat watch --json --socket "$SOCK" >/tmp/can-reports.jsonl 2>/dev/null &
watcher=$!
canplayer -I "$P/can.log" &
player=$!
if wait_status converged 90 && within_3sigma "$REPORT"; then
  pass can "converged within 3σ of $EXPECT_LAT on vcan0: $(summary "$REPORT")"
else
  fail can "no converged report within 3σ of $EXPECT_LAT in 90 s on vcan0: $(summary "${REPORT:-}")"
fi
# --- record: the candump -L log it kept replays to the daemon's own report -----------------------
# The whole log played; then (stale_s = 2 s on) no_data: the last estimate before it has every
# frame the log holds.
wait "$player" 2>/dev/null
sleep 4
kill "$watcher" 2>/dev/null
live=$(grep '"class":"LATITUDE"' /tmp/can-reports.jsonl | grep -v '"lat_deg":null' | tail -n 1)
systemctl stop gyrolatd.service # writes out what is buffered
logs=$(ls /var/lib/gyrolat/record/gyrolat-*.candump.log 2>/dev/null)
owner=$(stat -c '%U:%G %a' /var/lib/gyrolat 2>/dev/null)
sed -e 's/^kind = "can"/kind = "replay"\nprotocol = "candump"\nfile = "REC"/' -e '/^interface = /d' \
  /tmp/can.toml >/tmp/replay.toml
sed -i "s|REC|$(head -n 1 <<<"$logs")|" /tmp/replay.toml
replayed=$(gyrolat replay --config /tmp/replay.toml --json 2>&1)
same=no
for k in lat_deg sigma_deg status samples; do
  [[ $(field "$k" "$live") == "$(field "$k" "$replayed")" ]] || { same="no ($k: daemon $(field "$k" "$live"), replay $(field "$k" "$replayed"))"; break; }
  same=yes
done
check record "$(wc -l <<<"$logs") log(s) in /var/lib/gyrolat ($owner), $(cat $logs 2>/dev/null | wc -l) lines; replay identical: $same; daemon $(summary "$live"); replay $(summary "$replayed")" \
  test "$(wc -l <<<"$logs")" = 1 -a -n "$logs" -a "$same" = yes
systemctl start gyrolatd.service

# --- watchdog: a SIGSTOPped daemon is killed and restarted, and converges again -------------------
restart_with "$SIMULATOR"
wait_status converged 90
n0=$(systemctl show -p NRestarts --value gyrolatd.service)
pid=$(systemctl show -p MainPID --value gyrolatd.service)
signal STOP "$pid"
t0=$(now)
restarted=
for _ in $(seq 40); do
  sleep 1
  n=$(systemctl show -p NRestarts --value gyrolatd.service)
  if [[ $n -gt $n0 ]]; then
    restarted=$(awk -v a="$t0" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }')
    break
  fi
done
wait_status converged 90
check watchdog "NRestarts $n0 → $n, $restarted s after SIGSTOP (WatchdogSec=10s); then $(summary "$REPORT")" \
  test -n "$restarted" -a "$(field status "$REPORT")" = converged

# --- activation: with the service stopped (and /run/gyrolat gone, as at boot), a connect starts it -
systemctl stop gyrolatd.service gyrolatd.socket
rm -rf /run/gyrolat
systemd-tmpfiles --create gyrolatd.conf 2>/dev/null
systemctl start gyrolatd.socket
before=$(systemctl show -p ActiveState --value gyrolatd.service)
r=$(report alice 15)
after=$(systemctl show -p ActiveState --value gyrolatd.service)
check activation "service $before before alice's connect, $after after; she read '$(field class "$r")'" \
  test "$before" = inactive -a "$after" = active -a -n "$r"

# --- reload: a bad config keeps the old one (the journal names the key), a good one is applied ----
pid=$(systemctl show -p MainPID --value gyrolatd.service)
cp "$CONF" /tmp/good.toml
printf '%s\n[averaging]\nwindow_s = -5.0\n' "$SIMULATOR" >"$CONF"
systemctl reload gyrolatd.service
sleep 2
named=$(journalctl -u gyrolatd.service --no-pager -o cat | grep -c 'reload failed.*window_s')
pid_bad=$(systemctl show -p MainPID --value gyrolatd.service)
still=$(field class "$(report root 5)")
printf '%s\n[log]\nsummary_s = 7.0\n' "$SIMULATOR" >"$CONF"
systemctl reload gyrolatd.service
sleep 2
applied=$(journalctl -u gyrolatd.service --no-pager -o cat | grep -c 'config reloaded')
pid_good=$(systemctl show -p MainPID --value gyrolatd.service)
check reload "bad: journal lines naming window_s $named, pid $pid → $pid_bad, still reporting '$still'; good: 'config reloaded' $applied, pid $pid_good" \
  test "$named" -ge 1 -a "$pid_bad" = "$pid" -a "$still" = LATITUDE -a "$applied" -ge 1 -a "$pid_good" = "$pid"

# --- gnss: Debian's gpsd on loopback (fed NMEA over its udp:// source) followed through the -------
# hardened unit (AF_INET to loopback only); [nmea] out on the PCI UART, which the host reads.
nmea_line() { # BODY: $BODY*hh CR LF
  local b=$1 c=0 i o
  for ((i = 0; i < ${#b}; i++)); do printf -v o '%d' "'${b:i:1}"; c=$((c ^ o)); done
  printf '$%s*%02X\r\n' "$b" "$c"
}
printf '%s\n' 'START_DAEMON="true"' 'GPSD_OPTIONS="-n"' 'DEVICES="udp://127.0.0.1:29471"' \
  'USBAUTO="false"' >/etc/default/gpsd
systemctl restart gpsd.socket gpsd.service
(for ((i = 0; i < 900; i++)); do
  nmea_line "GPGGA,$(date -u +%H%M%S).00,5027.0000,N,03031.0000,E,1,09,0.9,120.0,M,0.0,M,," >/dev/udp/127.0.0.1/29471
  sleep 0.2
done) 2>/dev/null &
gnss_feed=$!
restart_with "${SIMULATOR/speed = 1.0/speed = 5.0}
[averaging]
min_duration_s = 10.0
[gnss]
gpsd = \"127.0.0.1:2947\"
[nmea]
device = \"$uart\"
interval_s = 0.5
[log]
summary_s = 2.0"
end=$(($(date +%s) + 120))
gnss=
while (($(date +%s) < end)); do
  REPORT=$(report root 3)
  gnss=$(sed -n 's/.*"gnss":{\([^}]*\)}.*/\1/p' <<<"$REPORT")
  [[ $(field status "$REPORT") == converged && $(field consistent "$gnss") == true ]] && break
  sleep 1
done
# Converged sentences on the UART for the host to read, and a summary that counts them.
sleep 4
nmea=$(journalctl -u gyrolatd.service --no-pager -o cat | grep -o 'nmea [0-9]* sentences written, [0-9]* lost' | tail -n 1)
written=$(awk '{ print $2 }' <<<"$nmea")
kill $gnss_feed 2>/dev/null
check gnss "gpsd $(systemctl show -p ActiveState --value gpsd.service); report $(summary "$REPORT"); gnss {${gnss:-none}}; $nmea on $uart" \
  test "$(field status "$REPORT")" = converged -a "$(field consistent "$gnss")" = true -a "$(field lat_deg "$gnss")" = 50.45 -a "${written:-0}" -gt 0

# --- security and journal: exposure ≤ 2.0; status changes with their priorities, no doubled time --
exposure=$(systemd-analyze security gyrolatd.service 2>/dev/null | sed -n 's/.*exposure level for gyrolatd.service: \([0-9.]*\).*/\1/p')
# A change to no_data or fault is a warning (4), any other an info (6); a message that starts
# with a date or time would be a second timestamp beside the journal's own.
status_json=$(journalctl -u gyrolatd.service --no-pager -o json | grep '"MESSAGE":"status ')
changes=$(grep -c . <<<"$status_json")
prios=$(sed -n 's/.*"PRIORITY":"\([0-9]\)".*/\1/p' <<<"$status_json" | sort | uniq -c | awk '{ printf "%s×%s ", $1, $2 }')
wrong=$(awk '{ p = ($0 ~ /→ (no_data|fault)/) ? 4 : 6; if ($0 !~ "\"PRIORITY\":\"" p "\"") n++ } END { print n + 0 }' <<<"$status_json")
doubled=$(journalctl -u gyrolatd.service --no-pager -o cat | grep -cE '^\[?[0-9]{4}-[0-9]{2}-[0-9]{2}|^[0-9]{2}:[0-9]{2}:[0-9]{2}')
check journal "exposure $exposure; $changes status changes at priorities ${prios:-none}($wrong at the wrong one); lines with their own timestamp $doubled" \
  awk -v e="$exposure" -v c="$changes" -v w="$wrong" -v d="$doubled" 'BEGIN { exit !(e != "" && e <= 2.0 && c >= 1 && w == 0 && d == 0) }'

# --- metrics: [metrics] through the unit's sandbox, read by Debian's node_exporter (its own unit, --
# as user prometheus) through the link the package's tmpfiles made in its folder.
link=/var/lib/prometheus/node-exporter/gyrolat.prom
linked=$(readlink "$link")
restart_with "$SIMULATOR
[metrics]
textfile = \"/run/gyrolat-metrics/gyrolat.prom\"
interval_s = 1.0"
scrape() { # node_exporter's /metrics, by bash's /dev/tcp (the image has no curl)
  (exec 3<>/dev/tcp/127.0.0.1/9100 && printf 'GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3 &&
    timeout 10 cat <&3) 2>/dev/null
}
end=$(($(date +%s) + 60))
scraped=
while (($(date +%s) < end)); do
  scraped=$(scrape)
  grep -q '^gyrolat_latitude_degrees ' <<<"$scraped" && break
  sleep 1
done
file=$(stat -c '%a %U' /run/gyrolat-metrics/gyrolat.prom 2>/dev/null)
as_prometheus=$(runuser -u prometheus -- grep -c '^gyrolat_' "$link" 2>&1)
scrape_error=$(sed -n 's/^node_textfile_scrape_error \(.*\)$/\1/p' <<<"$scraped")
served=$(grep -c '^gyrolat_' <<<"$scraped")
# How old the report in the file is, by its own timestamp metric (written every second).
age=$(awk -v now="$(date +%s)" '/^gyrolat_report_timestamp_seconds / { printf "%.0f", now - $2 }' <<<"$scraped")
lat=$(sed -n 's/^gyrolat_latitude_degrees \(.*\)$/\1/p' <<<"$scraped")
sigma=$(sed -n 's/^gyrolat_latitude_sigma_degrees \(.*\)$/\1/p' <<<"$scraped")
check metrics "link → '$linked'; file $file; lines of gyrolat_ prometheus reads: $as_prometheus; node_exporter $(systemctl show -p ActiveState --value prometheus-node-exporter.service), scrape_error '$scrape_error', $served gyrolat_ samples, report ${age:-?} s old, latitude ${lat:-none} σ ${sigma:-none}" \
  awk -v l="$linked" -v f="$file" -v p="$as_prometheus" -v e="$scrape_error" -v n="$served" -v a="${age:-999}" -v lat="${lat:-0}" -v s="${sigma:-0}" -v t="$EXPECT_LAT" \
  'BEGIN { d = lat - t; if (d < 0) d = -d; exit !(l == "/run/gyrolat-metrics/gyrolat.prom" && f == "644 gyrolat" && p >= 10 && e == "0" && n >= 10 && a <= 5 && s > 0 && d <= 3 * s) }'

# --- ros2: the bridge's own package beside the daemon's; its unit under its sandbox, read back ----
# by a DDS reader of ours on a veth pair of the guest's own (RustDDS does not discover over
# loopback, and the VM has no other network: nothing leaves it).
ip link add dds0 type veth peer name dds1 &&
  ip addr add 10.77.0.1/24 dev dds0 && ip addr add 10.77.0.2/24 dev dds1 &&
  ip link set dds0 multicast on up && ip link set dds1 multicast on up &&
  ip route add 224.0.0.0/4 dev dds0 || log "the veth pair failed: $(ip -br link 2>&1 | tr '\n' ' ')"
restart_with "$SIMULATOR"
log "apt-get install $P/gyrolat-ros2.deb"
DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$P/gyrolat-ros2.deb" >/tmp/apt-ros2.log 2>&1 ||
  tail -n 20 /tmp/apt-ros2.log
sleep 2
state=$(systemctl show -p ActiveState --value gyrolat-ros2.service)
pid=$(systemctl show -p MainPID --value gyrolat-ros2.service)
uid=$(awk '/^Uid:/ { print $2 }' "/proc/$pid/status" 2>/dev/null)
in_group=$(awk -v g="$(getent group gyrolat | cut -d: -f3)" '/^Groups:/ { for (i = 2; i <= NF; i++) if ($i == g) print "yes" }' "/proc/$pid/status" 2>/dev/null)
exposure=$(systemd-analyze security gyrolat-ros2.service 2>/dev/null | sed -n 's/.*exposure level for gyrolat-ros2.service: \([0-9.]*\).*/\1/p')
heard=$(timeout 40 "$P/dds_listen" 15 2>&1 | tail -n 1)
n=$(grep -o '"imu_data_raw":[0-9]*' <<<"$heard" | cut -d: -f2)
rate=$(grep -o '"rate_hz":[0-9.]*' <<<"$heard" | cut -d: -f2)
diags=$(grep -o '"diagnostics":[0-9]*' <<<"$heard" | cut -d: -f2)
hw=$(field hardware_id "$heard")
said=$(journalctl -u gyrolat-ros2.service --no-pager -o cat | grep -c 'connected to gyrolatd')
ros2_ok=no
if [[ $state == active && -n $uid && $uid != 0 && $in_group == yes && $said -ge 1 && $hw == simulator ]] &&
  awk -v e="$exposure" -v n="${n:-0}" -v r="${rate:-0}" -v d="${diags:-0}" \
    'BEGIN { exit !(e != "" && e <= 2.0 && n >= 1000 && r >= 190 && r <= 210 && d >= 5) }'; then
  ros2_ok=yes
fi
if [[ $ros2_ok == yes ]]; then
  pass ros2 "active as uid $uid in group gyrolat, exposure $exposure; the reader heard: $heard"
else
  fail ros2 "state $state, uid '$uid', in group gyrolat '$in_group', exposure '$exposure', 'connected' logged $said; the reader heard: $heard"
  echo "---- journal of gyrolat-ros2 (last 30 lines) ----"
  journalctl -u gyrolat-ros2.service --no-pager -n 30 -o short-monotonic
fi

# --- mqtt: the MQTT bridge's own package beside the daemon's: not enabled until configured; ----
# then its unit, sandboxed, its password a systemd credential, publishes over TLS to Debian's
# mosquitto in the VM (a TLS listener with a password file), read back by mosquitto_sub.
M=/etc/mosquitto
install -o mosquitto -g mosquitto -m 0600 "$P/mqtt/server.key" "$M/certs/gyrolat-test.key"
install -m 0644 "$P/mqtt/server.pem" "$M/certs/gyrolat-test.pem"
install -m 0644 "$P/mqtt/ca.pem" /etc/gyrolat/mqtt-ca.pem
mosquitto_passwd -c -b "$M/gyrolat-test.passwd" vm1 vm1-secret-pw
chown mosquitto:mosquitto "$M/gyrolat-test.passwd"
printf '%s\n' 'per_listener_settings false' 'allow_anonymous false' \
  "password_file $M/gyrolat-test.passwd" 'listener 8883 127.0.0.1' \
  "cafile /etc/gyrolat/mqtt-ca.pem" "certfile $M/certs/gyrolat-test.pem" \
  "keyfile $M/certs/gyrolat-test.key" >"$M/conf.d/gyrolat-test.conf"
systemctl restart mosquitto.service
restart_with "$SIMULATOR"
log "apt-get install $P/gyrolat-mqtt.deb"
DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$P/gyrolat-mqtt.deb" >/tmp/apt-mqtt.log 2>&1 ||
  tail -n 20 /tmp/apt-mqtt.log
enabled_at_install=$(systemctl is-enabled gyrolat-mqtt.service 2>&1)
MQ=/etc/gyrolat/gyrolat-mqtt.toml
sed -i -e 's|^url = ""|url = "mqtts://127.0.0.1:8883"|' -e 's|^ca_file = ""|ca_file = "/etc/gyrolat/mqtt-ca.pem"|' \
  -e 's|^username = ""|username = "vm1"|' -e 's|^# id = .*|id = "vm1"|' "$MQ"
install -m 0600 /dev/null /etc/gyrolat/mqtt-password && echo vm1-secret-pw >/etc/gyrolat/mqtt-password
mkdir -p /etc/systemd/system/gyrolat-mqtt.service.d
printf '[Service]\nLoadCredential=mqtt-password:/etc/gyrolat/mqtt-password\n' \
  >/etc/systemd/system/gyrolat-mqtt.service.d/credential.conf
systemctl daemon-reload
systemctl enable --now gyrolat-mqtt.service 2>/dev/null
sleep 3
state=$(systemctl show -p ActiveState --value gyrolat-mqtt.service)
pid=$(systemctl show -p MainPID --value gyrolat-mqtt.service)
uid=$(awk '/^Uid:/ { print $2 }' "/proc/$pid/status" 2>/dev/null)
exposure=$(systemd-analyze security gyrolat-mqtt.service 2>/dev/null | sed -n 's/.*exposure level for gyrolat-mqtt.service: \([0-9.]*\).*/\1/p')
sub() { # TOPICS SECONDS COUNT [OPTION]: what a late subscriber gets, "topic payload" lines
  timeout "$2" mosquitto_sub -V mqttv5 -h 127.0.0.1 -p 8883 --cafile /etc/gyrolat/mqtt-ca.pem \
    -u vm1 -P vm1-secret-pw -t "$1" -v -C "$3" ${4:+"$4"} 2>&1
}
# The retained messages alone (mosquitto_sub ends at the first live one).
got=$(sub 'gyrolat/vm1/#' 20 10 --retained-only)
lat_json=$(sed -n 's|^gyrolat/vm1/latitude ||p' <<<"$got" | head -n 1)
online=$(grep -c '^gyrolat/vm1/status online$' <<<"$got")
systemctl stop gyrolat-mqtt.service
offline=$(sub 'gyrolat/vm1/status' 5 1)
said=$(journalctl -u gyrolat-mqtt.service --no-pager -o cat | grep -c 'connected to the broker')
if [[ $enabled_at_install == disabled && $state == active && -n $uid && $uid != 0 && $online == 1 &&
  $(field class "$lat_json") == LATITUDE && $offline == "gyrolat/vm1/status offline" && $said -ge 1 ]] &&
  awk -v e="$exposure" 'BEGIN { exit !(e != "" && e <= 2.0) }'; then
  pass mqtt "enabled at install: $enabled_at_install; active as uid $uid, exposure $exposure; a late subscriber: status online $online, latitude $(field status "$lat_json") $(field lat_deg "$lat_json"); after stop: '$offline'"
else
  fail mqtt "enabled at install '$enabled_at_install', state $state, uid '$uid', exposure '$exposure', 'connected' logged $said; got: $(tr '\n' '|' <<<"$got" | cut -c1-400); after stop: '$offline'"
  echo "---- journal of gyrolat-mqtt (last 30 lines) ----"
  journalctl -u gyrolat-mqtt.service -u mosquitto.service --no-pager -n 30 -o short-monotonic
fi

# --- upgrade: a newer package over the installed one, while converged: the new daemon goes on ----
# with the window `[state]` kept (the unit's StateDirectory), converged again within 5 s.
restart_with "$STATE_CONF"
wait_status converged 90
sleep 12 # a state written after the convergence, and the window grown past it
pid0=$(systemctl show -p MainPID --value gyrolatd.service)
log "apt-get install $P/gyrolat-upgrade.deb over $(dpkg-query -W -f='${Version}' gyrolat)"
DEBIAN_FRONTEND=noninteractive apt-get install -y -q -o Dpkg::Options::=--force-confold \
  "$P/gyrolat-upgrade.deb" >/tmp/apt-upgrade.log 2>&1 || tail -n 20 /tmp/apt-upgrade.log
pid1=$(systemctl show -p MainPID --value gyrolatd.service)
started=$(systemctl show -p ExecMainStartTimestampMonotonic --value gyrolatd.service)
r=
for _ in $(seq 20); do
  r=$(report root 3)
  [[ $(field status "$r") == converged ]] && break
  sleep 0.25
done
# When the new process logged its change to converged (the journal's monotonic clock, as the start's):
# the report above only shows it, later, through a `gyrolat watch` that takes its own while under TCG.
t_conv=$(journalctl -u gyrolatd.service _PID="$pid1" -o json --no-pager |
  grep -m 1 '"MESSAGE":"status [a-z_]* → converged' |
  sed -n 's/.*"__MONOTONIC_TIMESTAMP":"\([0-9]*\)".*/\1/p')
after_s=$(awk -v a="$started" -v b="${t_conv:-0}" 'BEGIN { if (b == 0) print "never"; else printf "%.1f", (b - a) / 1e6 }')
check upgrade "$(dpkg-query -W -f='${Version}' gyrolat) installed; pid $pid0 → $pid1; converged ${after_s} s after the new start; resumed_s $(field resumed_s "$r"); $(summary "$r")" \
  awk -v p0="$pid0" -v p1="$pid1" -v s="$(field status "$r")" -v a="$after_s" -v rs="$(field resumed_s "$r")" \
  'BEGIN { exit !(p0 != p1 && s == "converged" && a != "never" && a <= 5.0 && rs > 0) }'

# --- remove and purge ------------------------------------------------------------------------------
cp /tmp/good.toml "$CONF"
apt-get remove -y -q gyrolat >/tmp/apt-remove.log 2>&1
state=$(systemctl show -p ActiveState --value gyrolatd.service)
kept=$([[ -f $CONF ]] && echo kept || echo gone)
metrics_left=$([[ -L /var/lib/prometheus/node-exporter/gyrolat.prom || -e /run/gyrolat-metrics ]] && echo kept || echo gone)
apt-get purge -y -q gyrolat >/tmp/apt-purge.log 2>&1
purged=$([[ -e $CONF ]] && echo still there || echo gone)
check remove "after remove: service $state, config $kept, metrics link and file $metrics_left; after purge: config $purged" \
  test "$state" = inactive -a "$kept" = kept -a "$purged" = gone -a "$metrics_left" = gone

# --- powercut, before it: the package again, /var/lib/gyrolat on a disk, averaging; then the host
# kills QEMU (no shutdown, nothing synced but what the daemon fsynced) and boots it again (above).
DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$P/gyrolat.deb" >/tmp/apt.log 2>&1 || tail -n 20 /tmp/apt.log
systemctl stop gyrolatd.service
mkdir -p /var/lib/gyrolat
if [[ -b /dev/vda ]] && mkfs.ext4 -q -F -O ^metadata_csum /dev/vda && mount /dev/vda /var/lib/gyrolat; then
  chown gyrolat:gyrolat /var/lib/gyrolat && chmod 750 /var/lib/gyrolat
  restart_with "$STATE_CONF"
  wait_status converged 90
  sleep 15 # some state writes, the last a few seconds before the cut
  log "cutting the power at window $(field window_s "$(report root 5)") s; the folder: $(ls -A /var/lib/gyrolat | tr '\n' ' ')"
  log "done, $FAILS failed"
  echo "VM_EXIT=$FAILS"
  echo POWERCUT
  sleep infinity
fi
fail powercut "no disk to keep the state on (/dev/vda: $(ls -l /dev/vda 2>&1))"
log "done, $FAILS failed"
echo "VM_EXIT=$FAILS"
