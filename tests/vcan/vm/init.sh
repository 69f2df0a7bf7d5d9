#!/bin/sh
# PID 1 of the throwaway vcan VM (busybox initramfs built by tests/vcan/vm/build-initramfs,
# booted by tests/vcan/run-vcan-suite). It
#   1. mounts proc/sys/dev and loads the modules listed in /lib/modules/load.order,
#   2. mounts the host's root filesystem (9p over virtio, mount tag ngarig.tag) on /host,
#   3. creates the vcan interface (ngarig.iface, default vcan0) and shows it,
#   4. chroots into /host and runs <rundir>/payload.sh (same absolute paths as on the host),
#   5. writes "payload <exit status>" to <rundir>/status, syncs and powers off. A failure of
#      the VM set-up itself writes "init <code> <message>" there instead (once /host is mounted).
# <rundir> comes base64-encoded in ngarig.run= on the kernel command line (so any path works).
# Every line the host harness relies on starts with "NGARIG-VM:".
/bin/busybox mkdir -p /bin /proc /sys /dev /tmp /host
/bin/busybox --install -s /bin
export PATH=/bin HOME=/ TERM="${TERM:-linux}"
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
mkdir -p /dev/pts /dev/shm
mount -t devpts -o gid=5,mode=620,ptmxmode=666 devpts /dev/pts
mount -t tmpfs -o mode=1777 tmpfs /dev/shm
echo "NGARIG-VM: init running (kernel $(uname -r), uptime $(cut -d' ' -f1 /proc/uptime) s)"

status_file=
finish() {  # finish <status> <message> [payload]
  echo "NGARIG-VM: $2"
  echo "NGARIG-VM: status $1"
  if [ -n "$status_file" ]; then
    if [ "${3:-}" = payload ]; then echo "payload $1"; else echo "init $1 $2"; fi > "$status_file.tmp" \
      && mv "$status_file.tmp" "$status_file"
  fi
  sync
  umount /host/tmp /host/dev/shm /host/dev/pts /host/dev /host/sys /host/proc 2>/dev/null
  umount /host 2>/dev/null
  sync
  poweroff -f
  sleep 5
  echo o > /proc/sysrq-trigger
}

run_b64=; iface=vcan0; tag=ngarig_host; p9opts=
# shellcheck disable=SC2013  # the command line is words
for w in $(cat /proc/cmdline); do
  case "$w" in
    ngarig.run=*)    run_b64=${w#*=} ;;
    ngarig.iface=*)  iface=${w#*=} ;;
    ngarig.tag=*)    tag=${w#*=} ;;
    ngarig.p9opts=*) p9opts=${w#*=} ;;
  esac
done
[ -n "$run_b64" ] || finish 120 "no ngarig.run= on the kernel command line"
rundir=$(echo "$run_b64" | base64 -d) || finish 120 "ngarig.run= is not base64"

while read -r m; do
  [ -n "$m" ] || continue
  insmod "/lib/modules/$m" || finish 121 "insmod $m failed"
done < /lib/modules/load.order

mount -t 9p -o "trans=virtio,version=9p2000.L${p9opts:+,$p9opts}" "$tag" /host \
  || finish 122 "cannot mount the host root (9p tag $tag)"
[ -x "/host$rundir/payload.sh" ] || finish 122 "no executable /host$rundir/payload.sh"
status_file=/host$rundir/status
rm -f "$status_file"

# The host's /proc, /sys, /dev are the VM's own inside the chroot.
for d in proc sys dev; do
  mount --rbind "/$d" "/host/$d" || finish 123 "cannot bind /$d into the host root"
done

ip link add dev "$iface" type vcan || finish 124 "ip link add dev $iface type vcan failed"
ip link set up "$iface" || finish 124 "ip link set up $iface failed"
echo "NGARIG-VM: uname -r: $(uname -r)"
echo "NGARIG-VM: ip -details link show $iface:"
# The host's iproute2 (through the chroot) prints the vcan details; busybox ip as a fallback.
chroot /host /bin/sh -c "PATH=/usr/sbin:/usr/bin:/sbin:/bin ip -details link show '$iface'" 2>/dev/null \
  || ip link show "$iface"

echo "NGARIG-VM: payload start: $rundir/payload.sh"
chroot /host "$rundir/payload.sh" < /dev/console
rc=$?
finish "$rc" "payload exit status $rc" payload
