#!/bin/bash
# Per-frame CPU time (user + sys) of `fovea run` against the generated code on the
# same .npy frame directories (docs/bench.md, "Reference interpreter (`fovea run`)").
# Each is timed as a whole process on the first frame and on all of them;
# per frame = (cpu(all) - cpu(first)) / (frames - 1): the frame with its .npy I/O,
# without start-up (loading, packing).  The generated code is also timed on
# --repeat 5 of the first frame: (cpu(repeat 5) - cpu(1)) / 4, compute alone.
#   bench/fovea_run_cpu.sh ROUNDS FOVEA MODEL.onnx PRECISION QPARAMS|- FRAMES_DIR [GENERATED_DIR]
# FRAMES_DIR holds one directory per frame (<input>.npy each), at least 2;
# GENERATED_DIR is `fovea compile ... -o D` after `make -C D model_run`.
# Prints "fovea_run ms" and "generated ms compute_ms" lines, one per round.
set -u
R=$1 FOVEA=$2 MODEL=$3 PREC=$4 Q=$5 FRAMES=$6 GEN=${7:-}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
first=$(ls -d "$FRAMES"/*/ | head -1)
n=$(ls -d "$FRAMES"/*/ | wc -l)
qp=()
[ "$Q" != - ] && qp=(--qparams "$Q")
cpu() { /usr/bin/time -o "$OUT/t" -f "%U %S" "$@" >/dev/null 2>&1 && awk '{print $1 + $2}' "$OUT/t"; }
per() { echo "$1 $2 $3" | awk '{printf "%.0f", ($2 - $1) / $3 * 1000}'; }
for r in $(seq 1 "$R"); do
  a=$(cpu "$FOVEA" run "$MODEL" --precision "$PREC" "${qp[@]}" --frames "${first%/}" --out "$OUT/run")
  b=$(cpu "$FOVEA" run "$MODEL" --precision "$PREC" "${qp[@]}" --frames "$FRAMES/*" --out "$OUT/run")
  echo "fovea_run $(per "$a" "$b" $((n - 1)))"
  [ -n "$GEN" ] || continue
  a=$(cpu "$GEN/model_run" --frames "${first%/}" --out "$OUT/gen")
  b=$(cpu "$GEN/model_run" --frames "$FRAMES/*" --out "$OUT/gen")
  c=$(cpu "$GEN/model_run" --frames "${first%/}" --out "$OUT/gen" --repeat 5)
  echo "generated $(per "$a" "$b" $((n - 1))) $(per "$a" "$c" 4)"
done
