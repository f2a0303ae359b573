#!/usr/bin/env bash
# Runs a command inside a QEMU VM whose kernel has SocketCAN, with vcan0 up (CAN FD MTU),
# for hosts whose kernel has none. The VM sees the host's root file system read-only
# through 9p (so the host's builds, the venv's SUMO and every tool run inside it as they
# are) and one writable folder, OUT, where results come back. It has no network
# interface but loopback (SUMO's TraCI inside the VM). Usage:
#
#   bash hil/vm/vcan-vm.sh [--out DIR] [--memory MB] -- COMMAND [ARG...]
#
# COMMAND runs as root in the host's root (chroot), in the current directory, with
# TMPDIR and HOME a fresh tmpfs (/mnt; the rest of the host is read-only); its output appears on this terminal and its exit code is this
# script's. OUT defaults to target/vm/out. Needs root (apt-get, and 9p's passthrough
# security model writes files as the guest's root). On a fresh Debian machine it installs
# qemu-system-x86, busybox-static and cpio, and downloads (does not install) the Debian
# kernel package whose modules it loads.
set -euo pipefail

KERNEL_PACKAGE="linux-image-6.1.0-58-amd64"
KERNEL_VERSION="6.1.0-58-amd64"
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
CACHE="$REPO_ROOT/target/vm"
OUT="$CACHE/out"
MEMORY_MB=4096

fail() {
    echo "vcan-vm: error: $*" >&2
    exit 1
}

while [ $# -gt 0 ]; do
    case "$1" in
        --out) OUT="$2"; shift 2 ;;
        --memory) MEMORY_MB="$2"; shift 2 ;;
        --) shift; break ;;
        *) fail "unknown argument '$1' (usage: vcan-vm.sh [--out DIR] [--memory MB] -- COMMAND...)" ;;
    esac
done
[ $# -gt 0 ] || fail "no command given (usage: vcan-vm.sh [--out DIR] [--memory MB] -- COMMAND...)"
[ "$(id -u)" = 0 ] || fail "needs root (apt-get, and 9p writes files as the guest's root)"

# Debian packages: the emulator, a static shell for the initramfs, and cpio to pack it.
missing=()
command -v qemu-system-x86_64 >/dev/null || missing+=(qemu-system-x86)
[ -x /bin/busybox ] && /bin/busybox --list 2>/dev/null | grep -qx insmod || missing+=(busybox-static)
command -v cpio >/dev/null || missing+=(cpio)
if [ ${#missing[@]} -gt 0 ]; then
    echo "vcan-vm: installing ${missing[*]}"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}") >/dev/null \
        || fail "apt-get install ${missing[*]} failed"
fi

# The kernel and its modules, from the Debian package (downloaded once, unpacked only).
mkdir -p "$CACHE"
KDIR="$CACHE/$KERNEL_PACKAGE"
if [ ! -f "$KDIR/boot/vmlinuz-$KERNEL_VERSION" ]; then
    echo "vcan-vm: downloading $KERNEL_PACKAGE"
    rm -rf "$KDIR" "$CACHE"/*.deb
    (cd "$CACHE" && apt-get download -q "$KERNEL_PACKAGE" 2>/dev/null) \
        || (apt-get update -qq && cd "$CACHE" && apt-get download -q "$KERNEL_PACKAGE") \
        || fail "apt-get download $KERNEL_PACKAGE failed"
    dpkg-deb -x "$CACHE"/"$KERNEL_PACKAGE"_*.deb "$KDIR.part" || fail "unpacking $KERNEL_PACKAGE failed"
    rm -f "$CACHE"/"$KERNEL_PACKAGE"_*.deb
    mv "$KDIR.part" "$KDIR"
fi

# The initramfs: busybox, the modules in load order, and init.
MODULES=(
    drivers/virtio/virtio_ring drivers/virtio/virtio
    drivers/virtio/virtio_pci_modern_dev drivers/virtio/virtio_pci_legacy_dev
    drivers/virtio/virtio_pci fs/netfs/netfs fs/fscache/fscache
    net/9p/9pnet net/9p/9pnet_virtio fs/9p/9p
    net/can/can net/can/can-raw drivers/net/can/dev/can-dev drivers/net/can/vcan
)
INITRD="$CACHE/initrd.gz"
order=""
for m in "${MODULES[@]}"; do
    # Some of these may be built in elsewhere; only the ones the package has load.
    [ -f "$KDIR/lib/modules/$KERNEL_VERSION/kernel/$m.ko" ] && order="$order $(basename "$m")"
done
INIT_TEXT="$(cat <<INIT
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $order; do insmod /lib/modules/\$m.ko || echo "vcan-vm: insmod \$m failed"; done
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144 hostroot /host || echo "vcan-vm: no host root"
out=\$(sed -n 's/.* pj_out=\([^ ]*\).*/\1/p' /proc/cmdline)
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 out "/host\$out" || echo "vcan-vm: no out share"
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -o bind /dev /host/dev
# Scratch space for the guest (TMPDIR). Not over /tmp: the host's /tmp may hold the very
# checkout the command runs from.
mount -t tmpfs scratch /host/mnt
mount -t tmpfs shm /host/dev/shm 2>/dev/null
chroot /host /bin/bash "\$out/job.sh"
echo "vcan-vm: job ended"
sync
poweroff -f
INIT
)"
# Rebuilt whenever its init differs from the cached one's.
if [ ! -f "$INITRD" ] || [ "$(cat "$CACHE/initramfs/init" 2>/dev/null)" != "$INIT_TEXT" ]; then
    ROOT="$CACHE/initramfs"
    rm -rf "$ROOT" "$INITRD"
    mkdir -p "$ROOT"/{bin,dev,proc,sys,host,lib/modules}
    cp /bin/busybox "$ROOT/bin/busybox"
    for name in $order; do
        src="$(find "$KDIR/lib/modules/$KERNEL_VERSION/kernel" -name "$name.ko" | head -n 1)"
        cp "$src" "$ROOT/lib/modules/$name.ko"
    done
    printf '%s\n' "$INIT_TEXT" > "$ROOT/init"
    chmod +x "$ROOT/init"
    (cd "$ROOT" && find . | cpio -o -H newc --quiet | gzip -1) > "$INITRD.part"
    mv "$INITRD.part" "$INITRD"
fi

# The job: vcan0 up with the CAN FD MTU, then the command in this directory.
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
rm -f "$OUT/exit-code"
{
    echo "#!/bin/bash"
    echo "export HOME=/mnt TMPDIR=/mnt PJ_IN_VM=1 PATH=$(printf %q "$PATH")"
    # Loopback only (TraCI inside the VM): no interface reaches outside.
    echo "ip link set lo up"
    echo "ip link add dev vcan0 type vcan && ip link set vcan0 mtu 72 && ip link set up vcan0 || { echo 'vcan-vm: vcan0 did not come up'; echo 97 > $(printf %q "$OUT/exit-code"); exit; }"
    echo "cd $(printf %q "$PWD")"
    printf '%q ' "$@"
    echo
    echo "echo \$? > $(printf %q "$OUT/exit-code")"
} > "$OUT/job.sh"

CPUS="$(nproc)"
echo "vcan-vm: booting ($CPUS CPUs, ${MEMORY_MB} MB, TCG); results in $OUT"
qemu-system-x86_64 -accel tcg -cpu max -smp "$CPUS" -m "$MEMORY_MB" \
    -kernel "$KDIR/boot/vmlinuz-$KERNEL_VERSION" -initrd "$INITRD" \
    -append "console=ttyS0 quiet panic=-1 pj_out=$OUT" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
    -virtfs "local,path=$OUT,mount_tag=out,security_model=passthrough" \
    -nic none -nographic -no-reboot -serial mon:stdio -monitor none </dev/null \
    || fail "qemu-system-x86_64 failed"

[ -f "$OUT/exit-code" ] || fail "the command did not finish inside the VM (see the console above)"
code="$(cat "$OUT/exit-code")"
exit "$code"
