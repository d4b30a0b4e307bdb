#!/bin/bash
# A zoo denoiser for the emulated board: rdae8 calibrated on the fixtures,
# compiled to int8 for the board (a53 profile: NEON, the guest's cortex-a72 has
# no dot product) and for the host (the replay), each linked into fovea-board.
set -euo pipefail
cd "$(dirname "$0")/../.."
B=build/board; M=${BOARD_ZOO_MODEL:-rdae8}; SIZE=${BOARD_ZOO_SIZE:-160x96}
F=build/host/fovea
[ -x $F ] || make -s
$F calibrate models/$M.onnx --frames 'tests/data/denoise/seq_0900[12]/*.exr' -o $B/$M.fvq
for board in a53 host; do
  d=$B/zoo-$board
  $F compile models/$M.onnx --precision int8 --qparams $B/$M.fvq --board $board --size $SIZE -o $d/gen
  cross=; [ $board = a53 ] && cross=aarch64-linux-gnu-
  make -s -C $d/gen CROSS_COMPILE=$cross libmodel.a
  scripts/board/build.sh --board $board --model $d/gen/libmodel.a --out $d
done
