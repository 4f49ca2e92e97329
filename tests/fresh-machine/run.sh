#!/usr/bin/env bash
# tests/fresh-machine/run.sh: the README's two quick-start commands, as the README writes them,
# on a fresh Debian 12 machine: a root made for the purpose that holds only what the Rust
# toolchain needs (a C compiler, libc headers, ca-certificates), with the host's toolchain bound
# in read-only (none can be downloaded here).
#
#   bash tests/fresh-machine/run.sh
#
#   demo    the first command (the daemon on config/demo.toml) logs `converged` within 60 s of
#           the daemon's start, then stops on SIGINT (Ctrl-C) with exit 0
#   tests   the second command (the README's test command) exits 0: it installs what the tests
#           need and every test passes
#
# What it checks is what is installed, not what is compiled: the repository is bound at its own
# path and shares the host's ~/.cargo (the registry) and target/, so a build the host made is
# not made again. The root is made with mmdebstrap once and cached, keyed by what it holds,
# under GYROLAT_CACHE (default /var/cache/gyrolat, outside the clone, so that a fresh clone finds
# it); every run unpacks it afresh. The machine's own trust (the CAs under
# /usr/local/share/ca-certificates) and its CA-bundle and proxy variables go in with it, as any
# machine of this workplace has them.
#
# Needs root (mmdebstrap, a mount namespace, chroot). Exit 0 when both pass. Environment:
#   GYROLAT_FRESH_PACKAGES   the test command's package list (GYROLAT_TEST_PACKAGES), e.g. with
#                            gpsd left out, to see the check fail and name it
#   GYROLAT_CACHE            the cache folder
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
target=${CARGO_TARGET_DIR:-$repo/target}
work=$target/fresh-machine
t_start=$SECONDS
say() { printf 'fresh-machine [%3ds]: %s\n' $((SECONDS - t_start)) "$*"; }
die() { say "ERROR: $*"; exit 1; }
[[ $(id -u) == 0 ]] || die "needs root (mmdebstrap, mounts, chroot)"

# --- 1. The README's two commands, as written ----------------------------------------------------
# The indented lines of its "Quick start" section: exactly two, the demo's and the tests'.
mapfile -t commands < <(awk '/^## /{on = ($0 == "## Quick start")} on && /^    [^ ]/{sub(/^    /, ""); print}' "$repo/README.md")
((${#commands[@]} == 2)) || die "the README's Quick start has ${#commands[@]} commands, not 2: ${commands[*]}"
demo=${commands[0]} tests=${commands[1]}
[[ $demo == *config/demo.toml* ]] || die "the first command does not run config/demo.toml: $demo"
say "demo:  $demo"
say "tests: $tests"

# --- 2. The root: Debian 12 with the toolchain's needs only (cached) -----------------------------
. "$repo/tests/vm/lib.sh"
vm_apt_need mmdebstrap:mmdebstrap
include=gcc,libc6-dev,ca-certificates
key=$(printf '%s ' bookworm minbase "$include" | sha256sum | cut -c1-12)
image=$vm_cache/fresh-root-$key.tar
if [[ ! -s $image ]]; then
  say "mmdebstrap bookworm minbase ($include), once; cached as $image"
  mkdir -p "$vm_cache"
  mmdebstrap --quiet --variant=minbase --include="$include" bookworm "$image.partial.tar"
  mv "$image.partial.tar" "$image"
fi
root=$work/root
rm -rf "$work" && mkdir -p "$root"
tar -xf "$image" -C "$root"
cp /etc/resolv.conf "$root/etc/resolv.conf"
# The machine's trust: the CAs it adds to Debian's (a fresh machine here has them too).
if compgen -G '/usr/local/share/ca-certificates/*.crt' >/dev/null; then
  cp /usr/local/share/ca-certificates/*.crt "$root/usr/local/share/ca-certificates/"
  chroot "$root" update-ca-certificates >/dev/null 2>&1 || die "update-ca-certificates in the root failed"
fi
say "root ready ($(du -sh "$root" | cut -f1)): $(chroot "$root" dpkg-query -W -f='${Package}\n' | wc -l) packages"

# --- 3. Inside: a mount namespace of its own, the toolchain and the repository bound in ----------
# The environment a newcomer has: HOME, a PATH with the toolchain, and the machine's CA-bundle
# and proxy variables; nothing of this shell's.
envs=(HOME=/root PATH=/root/.cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
  LANG=C.UTF-8 TERM=dumb CARGO_TERM_COLOR=never)
while IFS= read -r v; do envs+=("$v"); done < <(env | grep -E '^(SSL_CERT_(FILE|DIR)|[A-Z_]*CA_(BUNDLE|CERTS?)[A-Z_]*|PIP_CERT|[a-zA-Z_]*_proxy|[A-Z_]*_PROXY|CARGO_TARGET_DIR|CARGO_HTTP_[A-Z_]*|CI)=' || true)
rustup_home=${RUSTUP_HOME:-$HOME/.rustup} cargo_home=${CARGO_HOME:-$HOME/.cargo}
[[ -d $rustup_home && -d $cargo_home ]] || die "no toolchain at $rustup_home and $cargo_home"

inside() { # SCRIPT: runs SCRIPT with bash in the root, in the repository
  unshare --mount --propagation private bash -c '
    set -e
    root=$1 repo=$2 rh=$3 ch=$4 script=$5; shift 5
    mount -t proc proc "$root/proc"
    mount --rbind /dev "$root/dev"
    mount --rbind /sys "$root/sys"
    mount -t tmpfs -o mode=1777 tmpfs "$root/tmp"
    mount -t tmpfs tmpfs "$root/run"
    mkdir -p "$root/root/.rustup" "$root/root/.cargo" "$root$repo"
    mount --bind "$rh" "$root/root/.rustup"
    mount -o remount,bind,ro "$root/root/.rustup"
    mount --bind "$ch" "$root/root/.cargo"
    mount --bind "$repo" "$root$repo"
    exec chroot "$root" /usr/bin/env -i "$@" bash -c "cd \"$repo\" && $script"
  ' _ "$root" "$repo" "$rustup_home" "$cargo_home" "$1" "${envs[@]}"
}
if [[ -n ${GYROLAT_FRESH_PACKAGES+set} ]]; then
  envs+=("GYROLAT_TEST_PACKAGES=$GYROLAT_FRESH_PACKAGES")
  say "the test command's packages replaced by: $GYROLAT_FRESH_PACKAGES"
fi

failed=()
# --- 4. The demo: `converged` within 60 s of the daemon's start ----------------------------------
say "demo: $demo"
log=$work/demo.log
inside "$demo" >"$log" 2>&1 &
pid=$!
started='' verdict=''
deadline=$((SECONDS + 1800)) # the release build, if the host has not made it
while kill -0 $pid 2>/dev/null; do
  if [[ -z $started ]] && grep -q '^ *Running `.*gyrolatd' "$log"; then
    started=$SECONDS deadline=$((SECONDS + 60))
  fi
  if [[ -n $started ]] && grep -q 'converged' "$log"; then
    verdict="converged $((SECONDS - started)) s after the daemon's start"
    break
  fi
  ((SECONDS < deadline)) || break
  sleep 0.5
done
# Ctrl-C: SIGINT to the daemon in the root (cargo run exits with its status), and to no other:
# the one whose root is this root.
in_root() { # SIGNAL
  local p real
  real=$(realpath "$root")
  for p in $(pgrep -f 'target/release/gyrolatd --config config/demo.toml'); do
    [[ $(readlink "/proc/$p/root") == "$real" ]] && kill "-$1" "$p" 2>/dev/null
  done
  return 0
}
in_root INT
demo_rc=0
for _ in $(seq 100); do kill -0 $pid 2>/dev/null || break; sleep 0.1; done
if kill -0 $pid 2>/dev/null; then
  in_root KILL
  demo_rc=stuck
fi
wait $pid || demo_rc=$?
if [[ -n $verdict && $demo_rc == 0 ]]; then
  say "demo PASS: $verdict, stopped by SIGINT with exit 0"
  grep -m1 'converged' "$log" | sed 's/^/  | /'
else
  say "demo FAIL: ${verdict:-no converged ${started:+within 60 s of the start}${started:-(the daemon never started)}}, exit $demo_rc; its output:"
  tail -n 30 "$log" | sed 's/^/  | /'
  failed+=(demo)
fi

# --- 5. The tests ---------------------------------------------------------------------------------
say "tests: $tests"
log=$work/tests.log
if inside "$tests" >"$log" 2>&1; then
  say "tests PASS: $(grep -c '^test result: ok' "$log") test binaries and doc-test runs, $(grep -o '[0-9]* passed' "$log" | awk '{s += $1} END {print s}') tests passed"
else
  say "tests FAIL; what failed and why:"
  # The installer's own word (a package it could not install or names), then each failing
  # test's panic message.
  grep -E '^tests/run.sh|^E: |panicked at|^---- |FAILED|^error' "$log" | head -n 60 | sed 's/^/  | /'
  grep -A3 'panicked at' "$log" | grep -v 'panicked at\|^--$' | head -n 40 | sed 's/^/  | /'
  failed+=(tests)
fi

say "done in $((SECONDS - t_start)) s"
if ((${#failed[@]})); then
  echo "fresh-machine: ${failed[*]} failed (logs in $work)"
  exit 1
fi
echo "fresh-machine: the README's two commands work on a fresh Debian 12 root"
