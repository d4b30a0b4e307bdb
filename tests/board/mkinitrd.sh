#!/bin/bash
# Packs the emulated board's initramfs: static busybox as the userland, the
# kernel modules the tests need (vivid and its dependencies, configfs,
# gpio-sim, the 9p share) in load order, fovea-board and the two guest tools,
# and the init and test scripts.  Needs fetch.sh, build_gpiosim.sh and the
# aarch64 builds first.  Prints the image path.
#   tests/board/mkinitrd.sh FOVEA_BOARD_BINARY TOOLS_DIR
set -euo pipefail
cd "$(dirname "$0")/../.."
B=build/board
kver=$(cat $B/kver)
fb=${1:?usage: mkinitrd.sh FOVEA_BOARD TOOLS_DIR} tools=${2:?}
R=$B/initrd
rm -rf $R; mkdir -p $R/bin $R/lib/modules $R/out $R/proc $R/sys $R/dev $R/tmp
cp $B/busybox/bin/busybox $R/bin/
cp tests/board/init.sh $R/init
cp tests/board/guest_tests.sh $R/bin/guest_tests.sh
aarch64-linux-gnu-strip -o $R/bin/fovea-board "$fb"
# the zoo denoiser build (tests/board/build_zoo.sh), when there is one
[ -x $B/zoo-a53/fovea-board ] && aarch64-linux-gnu-strip -o $R/bin/fovea-board-zoo $B/zoo-a53/fovea-board
cp "$tools"/gpiowatch "$tools"/v4l2ctl $R/bin/
chmod +x $R/init $R/bin/*
# Load order from the host's modprobe over the unpacked kernel, so every
# dependency comes before its user; the guest just insmods the list.
: > $R/lib/modules/load.list
for mod in configfs virtio_mmio 9pnet_virtio 9p vivid; do
  modprobe -d $B/kpkg -S "$kver" --show-depends "$mod" | awk '$1 == "insmod" {print $2}'
done | awk '!seen[$0]++' | while read -r ko; do
  cp "$ko" $R/lib/modules/
  basename "$ko" >> $R/lib/modules/load.list
done
cp "$(tests/board/build_gpiosim.sh)" $R/lib/modules/
echo gpio-sim.ko >> $R/lib/modules/load.list
(cd $R && find . | sort | cpio -o -H newc --quiet | gzip -1) > $B/initrd.cpio.gz
echo $B/initrd.cpio.gz
