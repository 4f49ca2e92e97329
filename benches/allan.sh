#!/usr/bin/env bash
# benches/allan.sh: `gyrolat allan` on long captures, beside allantools in the same run.
#
#   bash benches/allan.sh
#
# Simulates 1 h and 6 h of a navigation-grade IMU as KVH bytes at 1 kHz (3.6 M and 21.6 M
# frames, 130 MB and 778 MB; cached under target/allan-bench/), then times `gyrolat allan --json`
# on each (wall time and peak RSS by /usr/bin/time), and on the 1 h capture allantools' oadev
# at the same τ on the arrays already decoded in memory (tests/allan/peer.py, which also checks
# the numbers agree). Needs the venv of tests/allan/peer.sh (it makes it).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
work=$target/allan-bench
mkdir -p "$work"
(cd "$repo" && cargo build --release --locked --bin gyrolat >/dev/null 2>&1)
gyrolat=$target/release/gyrolat
for hours in 1 6; do
  cap=$work/capture-${hours}h.bin
  if [[ ! -s $cap ]]; then
    "$gyrolat" simulate --protocol kvh1750 --rate 1000 --duration $((hours * 3600)) --seed 11 \
      --roll 2 --pitch -1 --heading 40 --out "$cap.tmp" 2>/dev/null
    mv "$cap.tmp" "$cap"
  fi
  printf '[source]\nkind = "replay"\nprotocol = "kvh1750"\nfile = "%s"\n' "$(basename "$cap")" >"$work/replay.toml"
  /usr/bin/time -f "%e %M" -o "$work/time-${hours}h" \
    "$gyrolat" allan --config "$work/replay.toml" --json >"$work/ours-${hours}h.json"
  read -r secs kib <"$work/time-${hours}h"
  printf 'gyrolat allan, %d h (%s, %d frames): %s s, peak RSS %.1f MiB\n' "$hours" \
    "$(du -h "$cap" | cut -f1)" $((hours * 3600000)) "$secs" "$(awk -v k="$kib" 'BEGIN { print k / 1024 }')"
done
# The peer on the same 1 h bytes (its venv: tests/allan/peer.sh makes it).
venv=$target/allan-venv
[[ -x $venv/bin/python ]] || bash "$repo/tests/allan/peer.sh" 60 >/dev/null
"$venv/bin/python" "$repo/tests/allan/peer.py" "$work/capture-1h.bin" "$work/ours-1h.json" | tail -n 2
