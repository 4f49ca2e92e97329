#!/usr/bin/env bash
# netns.sh COMMAND...: runs COMMAND in a network namespace of its own, made here and gone when
# COMMAND ends, so that DDS's multicast discovery never reaches the machine's own interfaces.
# Inside: loopback, and a veth pair with both its ends in the namespace, up, multicast on, on
# one subnet, with the multicast route on one end (RustDDS does not discover over loopback;
# this kernel has no dummy interfaces). Needs ip (iproute2) and unshare (util-linux); as root
# the namespace is the network's alone, as another user also a user namespace of its own, where
# that user is root (unprivileged user namespaces; a chroot allows only the first).
set -euo pipefail
if [[ ${GYROLAT_NETNS:-} != inside ]]; then
  user=()
  [[ $(id -u) == 0 ]] || user=(--user --map-root-user)
  exec env GYROLAT_NETNS=inside unshare "${user[@]}" --net -- bash "${BASH_SOURCE[0]}" "$@"
fi
ip link set lo up
ip link add dds0 type veth peer name dds1
ip addr add 10.77.0.1/24 dev dds0
ip addr add 10.77.0.2/24 dev dds1
ip link set dds0 multicast on up
ip link set dds1 multicast on up
ip route add 224.0.0.0/4 dev dds0
exec "$@"
