#!/bin/busybox sh
# /init of the emulated board: mounts, loads the modules, creates the gpio-sim
# chip, mounts the host's 9p share on /out, runs the guest tests and powers off.
# Everything the host needs comes back through /out and the FVTEST lines on
# the serial console.
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
mount -t tmpfs tmpfs /tmp
echo "FVBOOT init uptime $(cut -d' ' -f1 /proc/uptime)"

for m in $(cat /lib/modules/load.list); do
  insmod /lib/modules/$m 2>/tmp/insmod.err || { echo "FVBOOT insmod $m failed: $(cat /tmp/insmod.err)"; }
done
echo "FVBOOT modules uptime $(cut -d' ' -f1 /proc/uptime)"

mount -t configfs none /sys/kernel/config
mount -t debugfs none /sys/kernel/debug
mount -t tracefs none /sys/kernel/tracing
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 fvout /out || echo "FVBOOT no 9p share: results only on the console"

# One simulated chip, 8 lines: the marker on line 3, a spare on line 5.
G=/sys/kernel/config/gpio-sim
mkdir $G/fovea $G/fovea/bank0
echo 8 > $G/fovea/bank0/num_lines
echo fovea-sim > $G/fovea/bank0/label
mkdir $G/fovea/bank0/line3 $G/fovea/bank0/line5
echo fovea-marker > $G/fovea/bank0/line3/name
echo spare > $G/fovea/bank0/line5/name
echo 1 > $G/fovea/live
export GPIOCHIP=/dev/$(cat $G/fovea/bank0/chip_name)
export SIMDIR=$(ls -d /sys/devices/platform/$(cat $G/fovea/dev_name)/$(cat $G/fovea/bank0/chip_name))
echo "FVBOOT gpio-sim $GPIOCHIP ready, video: $(ls /dev/video* | tr '\n' ' ')"

sh /bin/guest_tests.sh
echo "FVBOOT done uptime $(cut -d' ' -f1 /proc/uptime)"
sync
poweroff -f
