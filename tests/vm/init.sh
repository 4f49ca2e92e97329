#!/bin/busybox sh
# /init of the SocketCAN test VM (tests/vm/run.sh packs it): mounts, loads the CAN modules,
# makes vcan0 (CAN FD MTU), runs /payload/scenarios.sh, sends /tmp/out back on ttyS1, powers off.
/bin/busybox --install -s /bin
export PATH=/usr/local/bin:/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mount -t tmpfs tmp /tmp
mount -t tmpfs run /run
echo "vm: kernel $(uname -r), $(nproc) CPUs, up $(cut -d' ' -f1 /proc/uptime) s"
for m in $(cat /mods/order); do
  insmod "/mods/$m" || echo "vm: insmod $m failed"
done
IP=/usr/local/bin/ip   # iproute2's, not busybox's applet
$IP link set lo up
$IP link add dev vcan0 type vcan && $IP link set vcan0 mtu 72 && $IP link set vcan0 up
mkdir -p /tmp/out
cd /payload && sh ./scenarios.sh
rc=$?
# Results to the host: a gzipped tar, base64 (so no tty setting can mangle it), on ttyS1.
stty -F /dev/ttyS1 raw -echo 2>/dev/null
(cd /tmp && tar -czf - out | base64) >/dev/ttyS1
echo "VM_EXIT=$rc"
sync
poweroff -f
