#!/bin/bash
# Builds and runs the convolution kernel benchmark (bench/kernels/conv_bench.c, or BENCH_PROG.c beside it)
# on the host, one thread, once per x86 tier build: build/host (-march=native)
# and, on x86, build/host-avx2 (boards/host-avx2.mk, -march=haswell: the AVX2
# tier as an AVX2-only machine runs it).  Each run prints its tier and the
# register-only peaks of the same run.
#   bench/kernels/run.sh                         3x3 C->C at 1280x720, C = 16,21,32,43
#   bench/kernels/run.sh --shapes 14:32,32:3 --reps 11
#   BENCH_BOARDS=host-avx2 bench/kernels/run.sh --int8 --no-ref
#   BENCH_PROG=pool_bench bench/kernels/run.sh     int8 MaxPool (bench/kernels/pool_bench.c)
# Arguments go to conv_bench, or to ${BENCH_PROG} (see its header).
set -eu
cd "$(dirname "$0")/../.."
prog=${BENCH_PROG:-conv_bench}
boards=${BENCH_BOARDS:-host}
if [ -z "${BENCH_BOARDS:-}" ] && [ "$(uname -m)" = x86_64 ]; then boards="host host-avx2"; fi
grep -m1 'model name' /proc/cpuinfo | sed 's/^.*: /cpu: /'
for b in $boards; do
  march=native
  [ "$b" = host-avx2 ] && march=haswell
  make --no-print-directory BOARD="$b" "build/$b/libfovea_runtime.a" >/dev/null
  mkdir -p "build/$b/bench"
  gcc -O2 -g -std=c11 -D_GNU_SOURCE -Wall -Wextra -Werror -Wshadow -Wvla -Wstrict-prototypes -ffp-contract=off \
    -march=$march -Iinclude "bench/kernels/$prog.c" "build/$b/libfovea_runtime.a" -lm -o "build/$b/bench/$prog"
  echo "== board $b (-march=$march)"
  taskset -c "${BENCH_CPU:-1}" "build/$b/bench/$prog" "$@"
  echo
done
