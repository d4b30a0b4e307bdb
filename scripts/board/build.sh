#!/bin/bash
# Builds fovea-board for a board profile with one compiled model linked in.
#   scripts/board/build.sh [--board NAME] [--model FILE.c|FILE.o] [--lib LIB.a ...] [--out DIR]
#     --board  a boards/NAME.mk profile (default a53: ARMv8.0, so it also runs on the
#              emulated board's Cortex-A72) or host (the x86-64 reference build)
#     --model  the generated model (default tests/board/toy_model.c, a hand-written stand-in)
#     --lib    extra archives the model needs, e.g. build/a76/libfovea_runtime.a
#     --out    output folder (default build/board/NAME); the binary is OUT/fovea-board
# Targets link statically (glibc and libgpiod.a from Debian's libgpiod-dev for the
# target architecture, unpacked by scripts/board/sysroot.sh); host links libgpiod
# dynamically.  Same warnings as the Makefile, plus -Wstack-usage: the runner's
# stack is bounded and the build proves it.
set -euo pipefail
cd "$(dirname "$0")/../.."
board=a53 model=tests/board/toy_model.c out= libs=()
while [ $# -gt 0 ]; do
  case $1 in
    --board) board=$2; shift 2 ;;
    --model) model=$2; shift 2 ;;
    --lib) libs+=("$2"); shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) echo "build.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
[ -f boards/$board.mk ] || { echo "build.sh: no boards/$board.mk" >&2; exit 2; }
out=${out:-build/board/$board}
mkvar() { sed -n "s/^$1 *:= *//p" boards/$board.mk; }
arch=$(mkvar BOARD_ARCH)
bflags=$(mkvar BOARD_CFLAGS)
case $arch in
  x86_64) cc=gcc; inc=; link=(-lgpiod) ;;
  aarch64) cc=aarch64-linux-gnu-gcc; S=$(scripts/board/sysroot.sh arm64)
           inc=-I$S/usr/include; link=(-static $S/usr/lib/aarch64-linux-gnu/libgpiod.a) ;;
  armv7) cc=arm-linux-gnueabihf-gcc; S=$(scripts/board/sysroot.sh armhf)
         inc=-I$S/usr/include; link=(-static $S/usr/lib/arm-linux-gnueabihf/libgpiod.a) ;;
  *) echo "build.sh: board $board has unknown arch $arch" >&2; exit 2 ;;
esac
[ "$(mkvar BOARD_DOTPROD)" = 1 ] && bflags+=" -DFV_HAVE_DOTPROD=1"
[ "$(mkvar BOARD_FP16)" = 1 ] && bflags+=" -DFV_HAVE_FP16=1"
# the Makefile's flags; fp-contract=off keeps board and host results bit-identical
cflags="-std=c11 -D_GNU_SOURCE -O2 -Wall -Wextra -Werror -Wshadow -Wvla -Wstrict-prototypes -ffp-contract=off
 -Wstack-usage=16384 $bflags -Iinclude $inc"
mkdir -p $out/obj
objs=()
for src in runtime/board/fovea_board.c runtime/platform/*.c; do
  o=$out/obj/$(basename "${src%.c}").o
  $cc $cflags -c "$src" -o "$o"
  objs+=("$o")
done
case $model in
  *.c) $cc $cflags -c "$model" -o $out/obj/model.o; objs+=($out/obj/model.o) ;;
  *) objs+=("$model") ;;
esac
$cc "${objs[@]}" "${libs[@]}" "${link[@]}" -lm -o $out/fovea-board
echo "$out/fovea-board"
