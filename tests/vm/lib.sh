# tests/vm/lib.sh: what the harnesses share (sourced by tests/vm/run.sh,
# tests/systemd-vm/run.sh and tests/arm64/run.sh, which define say and die): installing the host
# tools, the Debian kernel with its CAN modules, fetched once and cached, and KVM or TCG.

# Where downloads are cached, keyed by their content (a Debian root, a kernel): outside the
# clone, so that a fresh clone finds them.
vm_cache=${GYROLAT_CACHE:-/var/cache/gyrolat}

# vm_apt_install PACKAGE...: apt-get install of them (after an update), quietly. One apt at a
# time: .ci/run's lanes install side by side, and apt-get fails outright on a held lock.
vm_apt_install() {
  (($#)) || return 0
  say "installing $*"
  vm_apt_locked bash -c 'apt-get update -qq;
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$@" >/dev/null' _ "$@"
}

# vm_apt_update: apt-get update, one apt at a time as above.
vm_apt_update() {
  vm_apt_locked apt-get update -qq
}

# vm_apt_locked COMMAND...: COMMAND under the one lock every apt of these scripts takes.
vm_apt_locked() {
  flock "${TMPDIR:-/tmp}/gyrolat-apt.lock" "$@"
}

# vm_apt_need COMMAND:PACKAGE...: installs the packages whose command is not on PATH.
vm_apt_need() {
  local pair missing=()
  for pair in "$@"; do
    command -v "${pair%%:*}" >/dev/null || missing+=("${pair#*:}")
  done
  vm_apt_install "${missing[@]}"
}

# vm_kernel WORK: sets kcache to a folder under WORK (the cache, "$vm_cache") holding vmlinuz, the CAN modules (vcan,
# can-raw and what they need, uncompressed), the disk's (virtio-blk on PCI, ext4: the systemd
# VM's power cut), `order` (the order to insmod them) and `package`; and, listed in `modprobe`
# (not in `order`: the systemd VM installs them for modprobe and udev to load, as a real system
# does), the USB ones (the xHCI controller, usbserial with ftdi_sio: QEMU's usb-serial is an
# FTDI; cdc-acm), ttyprintk (a tty of a group the unit does not allow) and veth (the ROS 2
# bridge's DDS, on a pair of the guest's own), with
# `modules.builtin`, `modules.builtin.modinfo` and `modules.order` for depmod.
vm_kernel() {
  local work=$1 pkg dl kver mdir new order
  mkdir -p "$work"
  kcache=$(ls -d "$work"/kernel-*/ 2>/dev/null | sort -V | tail -n 1 || true)
  if [[ -z $kcache || ! -f $kcache/vmlinuz || ! -f $kcache/order || ! -f $kcache/ext4.ko || ! -f $kcache/modprobe || ! -f $kcache/veth.ko || ! -f $kcache/modules.builtin.modinfo ]]; then
    kpkg() { apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ {print $2; exit}'; }
    pkg=$(kpkg)
    if [[ -z $pkg ]]; then vm_apt_update; pkg=$(kpkg); fi
    [[ -n $pkg ]] || die "apt-cache finds no linux-image-amd64 kernel package"
    say "fetching the kernel $pkg (once; cached in $work)"
    rm -rf "$work"/download.*
    dl=$(mktemp -d "$work/download.XXXXXX")
    if ! (cd "$dl" && apt-get download "$pkg" >/dev/null 2>&1); then
      vm_apt_update
      (cd "$dl" && apt-get download "$pkg" >/dev/null) || die "apt-get download $pkg failed"
    fi
    dpkg -x "$dl"/*.deb "$dl/x"
    kver=$(ls "$dl/x/lib/modules")
    mdir=$dl/x/lib/modules/$kver
    new=$work/kernel-$kver
    rm -rf "$new.tmp" && mkdir -p "$new.tmp"
    cp "$dl/x/boot/vmlinuz-$kver" "$new.tmp/vmlinuz"
    # The modules vcan and can-raw need, dependencies first, from each module's own depends=
    # (the package ships no modules.dep, and the host may have no depmod).
    find "$mdir/kernel" -name '*.ko*' >"$dl/modules"
    order=()
    add_mod() { # NAME
      local want=${1//-/_} f b name dep
      [[ " ${order[*]-} " == *" ${want}.ko "* ]] && return
      f=$(while read -r f; do b=$(basename "$f"); b=${b%%.ko*}; [[ ${b//-/_} == "$want" ]] && { echo "$f"; break; }; done <"$dl/modules")
      [[ -n $f ]] || die "the kernel $kver has no module $1"
      name=$want.ko
      case $f in
        *.xz) xz -dc "$f" >"$new.tmp/$name" ;;
        *.zst) zstd -qdc "$f" >"$new.tmp/$name" ;;
        *.gz) gzip -dc "$f" >"$new.tmp/$name" ;;
        *) cp "$f" "$new.tmp/$name" ;;
      esac
      for dep in $(tr '\0' '\n' <"$new.tmp/$name" | sed -n 's/^depends=//p' | tr ',' ' '); do
        add_mod "$dep"
      done
      order+=("$name")
    }
    add_mod vcan
    add_mod can-raw
    add_mod virtio_pci
    add_mod virtio_blk
    add_mod ext4
    add_mod crc32c_generic
    printf '%s\n' "${order[@]}" >"$new.tmp/order"
    order=()
    add_mod xhci-pci
    add_mod ftdi_sio
    add_mod cdc-acm
    add_mod ttyprintk
    add_mod veth
    printf '%s\n' "${order[@]}" >"$new.tmp/modprobe"
    cp "$mdir/modules.builtin" "$mdir/modules.builtin.modinfo" "$mdir/modules.order" "$new.tmp/"
    echo "$pkg" >"$new.tmp/package"
    rm -rf "$new" && mv "$new.tmp" "$new"
    rm -rf "$dl"
    kcache=$new/
  fi
  kcache=${kcache%/}
  say "kernel $(cat "$kcache/package") ($(basename "$kcache")), modules: $(tr '\n' ' ' <"$kcache/order"); for modprobe: $(tr '\n' ' ' <"$kcache/modprobe")"

}

# vm_accel MODE RUN: sets accel_args for qemu from MODE (auto, kvm or tcg); RUN is a scratch
# folder for the probe. Needs kcache (vm_kernel).
vm_accel() {
  local accel=$1 run=$2
  # KVM where it works; /dev/kvm alone does not say so (under nested virtualisation a KVM guest
  # can hang without a word), so a kernel with no initramfs must print its banner within 5 s.
  kvm_works() {
    [[ -r /dev/kvm && -w /dev/kvm ]] || return 1
    local probe=$run/kvm-probe.log
    timeout 5 qemu-system-x86_64 -accel kvm -cpu max -m 256 -display none -monitor none -no-reboot \
      -serial "file:$probe" -kernel "$kcache/vmlinuz" -append "console=ttyS0 panic=-1" \
      </dev/null >/dev/null 2>&1 || true
    grep -aq 'Linux version' "$probe" 2>/dev/null
  }
  case $accel in
    auto)
      if kvm_works; then
        accel=kvm accel_args=(-accel kvm)
      else
        [[ -e /dev/kvm ]] && say "/dev/kvm is there but a KVM guest printed nothing within 5 s: using TCG"
        accel=tcg accel_args=(-accel tcg)
      fi
      ;;
    kvm) accel_args=(-accel kvm) ;;
    tcg) accel_args=(-accel tcg) ;;
    *) die "GYROLAT_VM_ACCEL=$accel: want auto, kvm or tcg" ;;
  esac
}

# vm_clean CONSOLE: the console log without terminal escapes and carriage returns.
vm_clean() {
  sed -e 's/\x1b\[[0-9;?]*[a-zA-Z]//g' -e 's/\r$//' "$1"
}

# vm_show_console CONSOLE QEMU_LOG: the whole console (and what qemu said), after a failure.
vm_show_console() {
  echo
  echo "==================== VM console ($1) ===================="
  vm_clean "$1"
  echo "==================== end of the VM console ===================="
  if [[ -s $2 ]]; then echo "qemu: "; cat "$2"; fi
}
