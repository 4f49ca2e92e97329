#!/usr/bin/env bash
# tests/run.sh: the README's test command. Installs what the tests run beside our own programs,
# then runs every test of the workspace.
#
#   bash tests/run.sh [CARGO TEST ARGUMENTS...]     e.g. bash tests/run.sh -- serial_pty
#
# The tests run real outside programs (Debian's gpsd, Python with venv, systemd's
# socket-activate, a TrueType font); the packages below are the whole list, and the fresh-machine
# check (tests/fresh-machine/run.sh, in .ci/run) holds it to a Debian 12 root that has nothing
# else. As root on Debian, the missing ones are installed with apt-get; otherwise the command to
# run first is printed and the tests do not start. Packages from PyPI (pynmea2, setuptools) are
# installed by the tests themselves, into venvs under target/.
#
# Arguments go to `cargo test --locked --no-fail-fast` (every failing test binary is reported,
# not only the first). GYROLAT_TEST_PACKAGES replaces the list (the fresh-machine check uses it
# to show that a missing package is named).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

# PACKAGE: what needs it.
packages=(
  gpsd              # tests/peers/gnss.rs: [gnss] against Debian's gpsd, run in the foreground
  iproute2          # ip: the network namespace of the ROS 2 bridge's DDS tests (ros2/tests/netns.sh)
  python3           # the README's Python subscriber, the Python client, pynmea2
  python3-venv      # the venvs the Python client and pynmea2 are installed into (ensurepip)
  systemd           # systemd-socket-activate: socket activation (tests/daemon/systemd.rs)
  fonts-dejavu-core # DejaVu Sans, the text of `gyrolat allan --plot` (tests/daemon/cli_allan.rs)
  mosquitto         # the broker of the MQTT bridge's tests (mqtt/tests/mosquitto.rs), run by them
  mosquitto-clients # mosquitto_sub and mosquitto_passwd: the fleet's subscriber, the password file
  openssl           # the tests' CA and the broker's certificate (mqtt/tests/common)
)
if [[ -n ${GYROLAT_TEST_PACKAGES+set} ]]; then
  read -r -a packages <<<"$GYROLAT_TEST_PACKAGES"
fi

missing=()
if command -v dpkg-query >/dev/null; then
  for p in "${packages[@]}"; do
    [[ $(dpkg-query -W -f='${Status}' "$p" 2>/dev/null) == *" installed" ]] || missing+=("$p")
  done
  if ((${#missing[@]})); then
    if [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
      echo "tests/run.sh: installing ${missing[*]} (apt-get)"
      apt-get update -qq
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    else
      echo "tests/run.sh: the tests need Debian packages that are not installed; run first:" >&2
      echo "  sudo apt-get install --no-install-recommends ${missing[*]}" >&2
      exit 1
    fi
  fi
else
  echo "tests/run.sh: not Debian (no dpkg-query): the tests need what these Debian packages" \
    "hold: ${packages[*]}" >&2
fi

# PACKAGE: what needs it; unpacked into target/peer-debs/root, not installed (installing them
# would start their services).
unpack=(
  prometheus-node-exporter # tests/peers/prometheus.rs: node_exporter's textfile collector
  prometheus               # tests/peers/prometheus.rs: promtool check metrics
)
peer=target/peer-debs
for p in "${unpack[@]}"; do
  [[ -e $peer/$p.done ]] && continue
  command -v apt-get >/dev/null || { echo "tests/run.sh: no apt-get to fetch $p" >&2; exit 1; }
  mkdir -p "$peer/root"
  rm -f "$peer/${p}"_*.deb
  if ! (cd "$peer" && apt-get download -qq "$p" 2>/dev/null); then
    [[ $(id -u) == 0 ]] && apt-get update -qq
    (cd "$peer" && apt-get download -qq "$p")
  fi
  dpkg-deb -x "$peer/${p}"_*.deb "$peer/root"
  touch "$peer/$p.done"
done

# Most of the daemon's tests wait on real time (reports at their interval, a simulator at 10×
# real time, a pty fed at a device's pace) far more than they compute: four tests a core.
export RUST_TEST_THREADS=${RUST_TEST_THREADS:-$(($(nproc) * 4))}
exec cargo test --locked --no-fail-fast "$@"
