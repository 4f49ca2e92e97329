#!/usr/bin/env bash
# tests/allan/peer.sh: `gyrolat allan --json` against allantools.oadev on the same capture.
#
#   bash tests/allan/peer.sh [SECONDS]
#
# Simulates SECONDS (default 3600) of a navigation-grade IMU as KVH bytes at 1 kHz, runs
# `gyrolat allan --json` on the bytes (timed), and tests/allan/peer.py decodes the same bytes
# with numpy and runs allantools (PyPI, in a venv cached at target/allan-venv) on the arrays
# (timed): every τ and axis within max(1 %, allantools' error bar). Without PyPI it says SKIP
# and exits 0.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
seconds=${1:-3600}
work=$target/allan-peer
venv=$target/allan-venv
mkdir -p "$work"

if [[ ! -x $venv/bin/python ]] || ! "$venv/bin/python" -c 'import allantools' 2>/dev/null; then
  rm -rf "$venv"
  if ! python3 -m venv "$venv" 2>/dev/null; then
    # Debian's python3 keeps venv in a package of its own.
    say() { echo "allan: $*"; }
    . "$repo/tests/vm/lib.sh"
    vm_apt_install python3-venv
    rm -rf "$venv" && python3 -m venv "$venv"
  fi
  if ! "$venv/bin/pip" install -q allantools==2024.6 numpy 2>"$work/pip.err"; then
    echo "SKIP: allantools could not be installed from PyPI (offline?): $(tail -n 1 "$work/pip.err")"
    rm -rf "$venv"
    exit 0
  fi
fi
[[ -x $target/release/gyrolat ]] || (cd "$repo" && cargo build --release --locked --bin gyrolat)
gyrolat=$target/release/gyrolat
"$gyrolat" simulate --protocol kvh1750 --rate 1000 --duration "$seconds" --seed 11 --roll 2 \
  --pitch -1 --heading 40 --out "$work/capture.bin" 2>/dev/null
cat >"$work/replay.toml" <<'TOML'
[source]
kind = "replay"
protocol = "kvh1750"
file = "capture.bin"
speed = 0.0
TOML
t0=$(date +%s.%N)
"$gyrolat" allan --config "$work/replay.toml" --json >"$work/ours.json"
t1=$(date +%s.%N)
echo "gyrolat allan, bytes in ($(du -h "$work/capture.bin" | cut -f1)): $(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }') s"
"$venv/bin/python" "$here/peer.py" "$work/capture.bin" "$work/ours.json"
