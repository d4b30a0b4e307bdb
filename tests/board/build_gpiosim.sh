#!/bin/bash
# Builds gpio-sim.ko for the fetched Debian arm64 kernel, out of tree: the
# driver and irq_sim from linux-source (with the one-line patch in
# tests/board/gpiosim/), cross-compiled against the arm64 headers package.
# Needs tests/board/fetch.sh first.  Prints the module path.
set -euo pipefail
cd "$(dirname "$0")/../.."
B=build/board
kver=$(cat $B/kver)
M=$B/gpiosim-$kver
if [ ! -e $M/gpio-sim.ko ] || [ tests/board/gpiosim/Kbuild -nt $M/gpio-sim.ko ] ||
   [ tests/board/gpiosim/irq_sim-generic-handle-irq.patch -nt $M/gpio-sim.ko ]; then
  rm -rf $M; mkdir -p $M/kernel/irq
  cp $B/src/drivers/gpio/gpio-sim.c $M/gpio-sim-main.c
  cp $B/src/drivers/gpio/gpiolib.h $M/
  cp $B/src/kernel/irq/irq_sim.c $M/kernel/irq/
  patch -s -d $M -p1 < tests/board/gpiosim/irq_sim-generic-handle-irq.patch
  mv $M/kernel/irq/irq_sim.c $M/irq_sim.c
  cp tests/board/gpiosim/Kbuild $M/
  make -s -C $B/hdr/usr/src/linux-headers-$kver M="$PWD/$M" ARCH=arm64 CROSS_COMPILE=aarch64-linux-gnu- -j2 modules >&2
  aarch64-linux-gnu-strip --strip-debug $M/gpio-sim.ko
fi
echo $M/gpio-sim.ko
