#!/bin/sh
# Fused tiles against whole tensors, in the same run: each zoo model compiled
# for BOARD (default host) at SIZE, int8 and fp16, with the board's tile plan
# and with --untiled; the arena (model.h) and the median frame time of
# model_run --repeat REPS on one frame (1 thread).  Prints a markdown table.
#   bench/tiling/measure.sh [MODELS]   (default rdae8,rdae16,rdae32,unet16,deepfocus)
set -eu
cd "$(dirname "$0")/../.."
FOVEA=${FOVEA_BIN:-build/host/fovea}; SIZE=${SIZE:-1280x720}; REPS=${REPS:-5}; BOARD=${BOARD:-host}
W=build/bench/tiling; mkdir -p $W
W_=${SIZE%x*}; H_=${SIZE#*x}
echo "| model | precision | chains | arena untiled (MB) | arena tiled (MB) | smaller by | ms untiled | ms tiled | tiled / untiled |"
echo "|---|---|---:|---:|---:|---:|---:|---:|---:|"
for model in $(echo "${1:-rdae8,rdae16,rdae32,unet16,deepfocus}" | tr , ' '); do
  onnx=models/$model.onnx
  case $model in deepfocus*) calib="tests/data/focus/*.exr" ;; *) calib="tests/data/denoise/seq_0900[12]/*.exr" ;; esac
  [ -f $W/$model.fvq ] || $FOVEA calibrate $onnx --frames "$calib" -o $W/$model.fvq >/dev/null
  frame=$W/$model.frame/f0
  if [ ! -d $frame ]; then  # one frame of the fixture's inputs, resized to SIZE (nearest)
    /usr/bin/python3 - $onnx $frame $W_ $H_ <<'PYEOF'
import os, sys, numpy as np
sys.path.insert(0, "tests/py")
import test_codegen as T
onnx, out, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
name = os.path.basename(onnx)[:-5]
tmp = out + ".src"
if not os.path.isdir(tmp): T.zoo_frames(name, tmp, h=32, w=32, count=1)
src = os.path.join(tmp, "frame00")
os.makedirs(out, exist_ok=True)
for f in os.listdir(src):
    a = np.load(os.path.join(src, f))
    if a.shape[2] > 1:
        a = a[:, :, (np.arange(h) * a.shape[2]) // h][:, :, :, (np.arange(w) * a.shape[3]) // w]
    np.save(os.path.join(out, f), np.ascontiguousarray(a))
PYEOF
  fi
  for prec in int8 fp16; do
    q=""; [ $prec = int8 ] && q="--qparams $W/$model.fvq"
    for mode in untiled tiled; do
      d=$W/${model}_${prec}_${mode}_$SIZE
      flag=""; [ $mode = untiled ] && flag=--untiled
      $FOVEA compile $onnx --precision $prec $q --board $BOARD --size $SIZE $flag -o $d > $d.compile.txt
      make -s -C $d model_run >/dev/null
      ms=$($d/model_run --frames "$W/$model.frame/*" --out $d/out --repeat $((REPS + 1)) --times 2>&1 |
           awk '/^time_ms/ { if (n++) print $2 }' | sort -n | awk '{ v[NR] = $1 } END { print v[int((NR + 1) / 2)] }')
      arena=$(sed -n 's/.*GMAC\/frame, arena \([0-9]*\) bytes.*/\1/p' $d.compile.txt)
      chains=$(sed -n 's/.*; \([0-9]*\) fused chain.*/\1/p' $d.compile.txt)
      eval "${mode}_ms=$ms ${mode}_arena=$arena ${mode}_chains=$chains"
    done
    awk -v m=$model -v p=$prec -v c=$tiled_chains -v au=$untiled_arena -v at=$tiled_arena -v mu=$untiled_ms -v mt=$tiled_ms \
      'BEGIN { printf "| %s | %s | %d | %.2f | %.2f | %.2fx | %.1f | %.1f | %.2f |\n", m, p, c, au / 1e6, at / 1e6, au / at, mu, mt, mt / mu }'
  done
done
