#!/bin/bash
# Per-frame CPU time (user + sys) of the generated code that bench/fovea_bench.sh built
# (build/bench/fovea/<model>_<prec>_1280x720, 1 thread): (cpu(--repeat 5) - cpu(--repeat 1)) / 4,
# fp32, int8 and fp16 interleaved, ROUNDS times.  On a shared machine wall-clock frames
# swing with the load; the CPU time a frame takes does not include waiting for a core.
#   bench/fovea_cpu_times.sh ROUNDS MODEL...      prints "model precision ms" lines
set -u
R=$1; shift
W=${FOVEA_BENCH_WORK:-build/bench/fovea}
cpu() { /usr/bin/time -f "%U %S" "$@" 2>&1 >/dev/null | tail -1 | awk '{print $1 + $2}'; }
for r in $(seq 1 "$R"); do
  for m in "$@"; do
    for p in fp32 int8 fp16; do
      d=$W/${m}_${p}_1280x720
      [ -x $d/model_run ] || { echo "$m $p - (run bench/fovea_bench.sh first)"; continue; }
      a=$(cpu $d/model_run --frames "$W/$m.frame/*" --out $d/out_cpu --repeat 1)
      b=$(cpu $d/model_run --frames "$W/$m.frame/*" --out $d/out_cpu --repeat 5)
      echo "$m $p $(echo "$a $b" | awk '{printf "%.1f", ($2 - $1) / 4 * 1000}')"
    done
  done
done
