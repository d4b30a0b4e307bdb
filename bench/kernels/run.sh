#!/bin/bash
# Builds and runs the convolution kernel benchmark (bench/kernels/conv_bench.c)
# on the host, one thread, against build/host/libfovea_runtime.a.
#   bench/kernels/run.sh                         3x3 C->C at 1280x720, C = 16,21,32,43
#   bench/kernels/run.sh --shapes 14:32,32:3 --reps 11
# Arguments go to conv_bench (see its header).
set -eu
cd "$(dirname "$0")/../.."
make --no-print-directory build/host/libfovea_runtime.a >/dev/null
mkdir -p build/host/bench
gcc -O2 -g -std=c11 -D_GNU_SOURCE -Wall -Wextra -Werror -Wshadow -Wvla -Wstrict-prototypes -ffp-contract=off \
  -march=native -Iinclude bench/kernels/conv_bench.c build/host/libfovea_runtime.a -lm -o build/host/bench/conv_bench
grep -m1 'model name' /proc/cpuinfo | sed 's/^.*: /cpu: /'
exec taskset -c "${BENCH_CPU:-1}" build/host/bench/conv_bench "$@"
