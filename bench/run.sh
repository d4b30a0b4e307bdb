#!/bin/bash
# Fovea peer benchmarks: every benchmark under bench/, one process after another,
# repeated for BENCH_ROUNDS rounds, then one report.  `make bench` runs this.
#
#   bench/run.sh                       the full run (up to 2 rounds within ~10 minutes)
#   BENCH_ROUNDS=1 bench/run.sh        one round
#   BENCH_BUDGET=1200 bench/run.sh     allow 20 minutes (default 600 s: a second round
#                                      starts only if it should end within the budget)
#   BENCH_SIZE=320x192 BENCH_OUT=build/bench/quick bench/run.sh    a quick smoke run
#   BENCH_BOARD=host-avx2 bench/run.sh  Fovea built for the AVX2 tier (default: host,
#                                      -march=native); every table names the tier
#
# Writes $BENCH_OUT/<date>[.<board>].md (tables), <date>.csv (one row per cell) and
# <date>.samples.csv (every timed repeat), BENCH_OUT defaulting to bench/results,
# and prints the tables.  Scratch files go to build/bench/, including a snapshot of
# models/ taken at the start, which every benchmark of the run uses.
#
# Per round, at BENCH_SIZE (default 1280x720):
#   peak       bench/peak/peak.c: register-only int8/fp32 MAC peaks, 1 and 2 threads
#   xnn-conv   bench/peers/xnn_conv.c: one 3x3 conv 16->16 and 32->32, qs8/qc8/f32 (+f16 16->16)
#   xnn-layers qc8 and f32 for every Conv layer of each zoo model (conv layers only)
#   torch      bench/peers/torch_bench.py: fp32 and FX int8, whole models
#   ort        bench/peers/ort_bench.js: fp32 and QDQ int8, whole models
#   fovea      bench/fovea_bench.sh, if it exists (Fovea's generated code; see docs/bench.md)
# Once, after the rounds:
#   kernels    bench/kernels/run.sh --int8: Fovea's int8 3x3 convolutions 16->16, 32->32,
#              8->8, 3->16 per x86 tier build (host, host-avx2), with the run's int8 peaks,
#              into $BENCH_OUT/<date>.kernels.md
#   pool       BENCH_PROG=pool_bench bench/kernels/run.sh: DeepFocus's int8 MaxPool 3x3 / 1
#              per x86 tier build, reference and ukernels, into $BENCH_OUT/<date>.pool.md
# Repeats at 720p are few (a 720p rdae32 frame is 1-10 s in the slower runtimes):
# see BENCH_*_REPS below; the report's medians pool all rounds.
set -u
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=/usr/bin/python3
SIZE=${BENCH_SIZE:-1280x720}
ROUNDS=${BENCH_ROUNDS:-2}
THREADS=${BENCH_THREADS:-1,2}
MODELS=${BENCH_MODELS:-rdae8,rdae16,rdae32,unet16,deepfocus}
PEAK_REPS=${BENCH_PEAK_REPS:-5}
CONV_REPS=${BENCH_CONV_REPS:-3}
LAYER_REPS=${BENCH_LAYER_REPS:-2}
TORCH_REPS=${BENCH_TORCH_REPS:-1}
ORT_REPS=${BENCH_ORT_REPS:-2}
# qdq_u8: uint8 activations, ORT's fastest int8 form on x86 (u8 x s8 is what
# vpdpbusd / vpmaddubsw multiply); qdq_s8 for comparison
ORT_VARIANTS=${BENCH_ORT_VARIANTS:-fp32,qdq_u8,qdq_s8}
# the board profile Fovea's code is compiled for (boards/<name>.mk): its ISA tier
# and this CPU's flags decide which peak each table divides by
BOARD=${BENCH_BOARD:-host}
OUTDIR=${BENCH_OUT:-bench/results}
# 0: thread pools sleep when idle instead of spinning (OMP_WAIT_POLICY=PASSIVE for
# PyTorch's OpenMP, allow_spinning=0 for ORT).  On these 2 shared cores a spinning
# worker steals the time slice its partner needs: 2-thread PyTorch ran 3-10x slower.
SPIN=${BENCH_SPIN:-0}
B=build/bench
DATE=$(date +%Y-%m-%d)
W=${SIZE%x*}
H=${SIZE#*x}
mkdir -p "$B" "$OUTDIR"
RAW=$B/samples.csv
: > "$RAW"
LOG=$B/run.log
: > "$LOG"
T0=$(date +%s)
LOAD0=$(cut -d' ' -f1-3 /proc/loadavg)

say() { echo "bench: $*" | tee -a "$LOG" >&2; }
fail() {   # section why...: an X row for the report
  local sec=$1; shift
  echo "X,$sec,-,-,-,-,$(echo "$*" | tr ',\n' '; ')" >> "$RAW"
  say "FAILED $sec: $*"
}
# run a step: its stdout (rows) goes to the samples, stderr to the log
step() {
  local sec=$1; shift
  local t=$(date +%s)
  "$@" >> "$RAW" 2>> "$LOG" || fail "$sec" "exit $? from: $*"
  say "$sec done in $(( $(date +%s) - t )) s"
}

# --- dependencies (idempotent; nothing is downloaded except Debian and npm packages)
if [ "${BENCH_NO_DEPS:-0}" != 1 ]; then
  scripts/deps.sh bench >> "$LOG" 2>&1 || say "scripts/deps.sh bench failed (see $LOG); going on"
  if [ ! -d bench/node/node_modules/onnxruntime-node ]; then
    say "installing onnxruntime-node into bench/node (postinstall download skipped)"
    ONNXRUNTIME_NODE_INSTALL=skip npm install --prefix bench/node onnxruntime-node >> "$LOG" 2>&1 ||
      say "npm install onnxruntime-node failed (see $LOG)"
  fi
fi

# --- snapshot the zoo (models/ may be retrained or re-exported while this runs)
rm -rf $B/models && mkdir -p $B/models
cp models/*.onnx models/*.pt $B/models/ || fail models "cannot copy models/"
zoo=$($PY - $B/models "$MODELS" <<'EOF' 2>> "$LOG"
import hashlib, sys, onnx
d, names = sys.argv[1], sys.argv[2].split(",")
out = []
for n in names:
    p = f"{d}/{n}.onnx"
    meta = {x.key: x.value for x in onnx.load(p).metadata_props}
    sha = hashlib.sha256(open(p, "rb").read()).hexdigest()[:12]
    out.append(f"{n} (trained: {meta.get('fovea.zoo_trained', '?')}, onnx sha256 {sha})")
print("; ".join(out))
EOF
)

# --- build and prepare
say "building into $B"
gcc -O2 -Wall -Wextra -pthread bench/peak/peak.c -o $B/peak 2>> "$LOG" || fail peak "build failed"
gcc -O2 -Wall -Wextra -pthread bench/peers/xnn_conv.c -o $B/xnn_conv -lXNNPACK -lpthreadpool -lcpuinfo -lm \
  2>> "$LOG" || fail xnn "build failed (libxnnpack-dev libpthreadpool-dev libcpuinfo-dev installed?)"
$PY bench/peers/conv_shapes.py --height "$H" --width "$W" $(echo "$MODELS" | tr ',' '\n' | sed "s|.*|$B/models/&.onnx|") \
  > $B/convs.txt 2>> "$LOG" ||
  fail convs "conv_shapes.py failed"
say "preparing ORT inputs and QDQ models"
acts=$(echo "$ORT_VARIANTS" | tr ',' '\n' | sed -n 's/^qdq_//p' | paste -sd, -)
step ort-prep $PY bench/peers/ort_prep.py --out $B/ort --size "$SIZE" --models "$MODELS" --act "${acts:-s8}" \
  --models-dir $B/models

# --- the rounds; a round starts only if it should end within BENCH_BUDGET seconds of
# the start, judging by the longest round so far (the first always runs)
BUDGET=${BENCH_BUDGET:-600}
DONE=0
LONGEST=0
for r in $(seq 1 "$ROUNDS"); do
  now=$(( $(date +%s) - T0 ))
  if [ "$r" -gt 1 ] && [ $(( now + LONGEST )) -gt "$BUDGET" ]; then
    say "stopping after $DONE round(s): $now s so far, a round takes ~$LONGEST s, budget $BUDGET s"
    break
  fi
  TR=$(date +%s)
  say "round $r of $ROUNDS"
  [ -x $B/peak ] && step peak $B/peak --reps "$PEAK_REPS" --threads "$THREADS"
  if [ -x $B/xnn_conv ]; then
    step xnn-conv $B/xnn_conv --size "$SIZE" --single 16,32 --prec qs8,qc8,f32 --reps "$CONV_REPS" --threads "$THREADS"
    step xnn-conv $B/xnn_conv --size "$SIZE" --single 16 --prec f16 --reps 2 --threads "$THREADS"
    step xnn-layers $B/xnn_conv --layers $B/convs.txt --prec qc8,f32 --reps "$LAYER_REPS" --threads "$THREADS"
  fi
  if [ "$SPIN" = 0 ]; then export OMP_WAIT_POLICY=PASSIVE; else unset OMP_WAIT_POLICY; fi
  step torch $PY bench/peers/torch_bench.py --models "$MODELS" --size "$SIZE" --threads "$THREADS" \
    --reps "$TORCH_REPS" --warmup 1 --layout-cache $B/torch_layout.json --models-dir $B/models
  step ort node bench/peers/ort_bench.js --dir $B/ort --models "$MODELS" --variants "$ORT_VARIANTS" \
    --threads "$THREADS" --reps "$ORT_REPS" --warmup 1 --spin "$SPIN"
  if [ -f bench/fovea_bench.sh ]; then
    step fovea env BENCH_DIR=$B/ort BENCH_SIZE="$SIZE" BENCH_THREADS="$THREADS" BENCH_MODELS="$MODELS" \
      BENCH_REPS="$ORT_REPS" BENCH_ROUND="$r" BENCH_BOARD="$BOARD" sh bench/fovea_bench.sh
  fi
  DONE=$r
  tr=$(( $(date +%s) - TR ))
  [ "$tr" -gt "$LONGEST" ] && LONGEST=$tr
done

# --- Fovea's int8 convolution kernels per ISA tier, with the same run's peaks
KREPS=${BENCH_KERNEL_REPS:-5}
t=$(date +%s)
if bench/kernels/run.sh --int8 --no-ref --reps "$KREPS" --size "$SIZE" --shapes 16,32,8,3:16 \
    > "$OUTDIR/$DATE.kernels.md" 2>> "$LOG"; then
  say "kernels done in $(( $(date +%s) - t )) s: $OUTDIR/$DATE.kernels.md"
else
  fail kernels "bench/kernels/run.sh failed (see $LOG)"
fi

# --- Fovea's int8 max pooling per ISA tier (DeepFocus's 3x3 / 1 / pad 1, one channel)
t=$(date +%s)
if BENCH_PROG=pool_bench bench/kernels/run.sh --reps $((KREPS * 4 + 1)) --size "$SIZE" > "$OUTDIR/$DATE.pool.md" 2>> "$LOG"; then
  say "pool done in $(( $(date +%s) - t )) s: $OUTDIR/$DATE.pool.md"
else
  fail pool "BENCH_PROG=pool_bench bench/kernels/run.sh failed (see $LOG)"
fi

# --- report
ELAPSED=$(( $(date +%s) - T0 ))
LOAD1=$(cut -d' ' -f1-3 /proc/loadavg)
cpu=$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1)
flags=$(grep -m1 '^flags' /proc/cpuinfo | tr ' ' '\n' | grep -xE 'avx2|fma|avx512f|avx512bw|avx512vl|avx512_vnni|avx_vnni|avx512_bf16|f16c' | paste -sd' ' -)
board_cflags=$(sed -n 's/^BOARD_CFLAGS[[:space:]]*:=[[:space:]]*//p' "boards/$BOARD.mk" 2>/dev/null)
mem=$(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo)
gccv=$(gcc -dumpfullversion 2>/dev/null)
xnnv=$(dpkg-query -W -f='${Version}' libxnnpack0 2>/dev/null)
torchv=$($PY -c 'import torch; print(torch.__version__)' 2>/dev/null)
ortv=$(node -p 'require("./bench/node/node_modules/onnxruntime-node/package.json").version' 2>/dev/null)
nodev=$(node --version 2>/dev/null)
plan="Idle threads $( [ "$SPIN" = 0 ] && echo sleep \(OMP_WAIT_POLICY=PASSIVE, ORT allow_spinning=0\) || echo spin \(runtime defaults\)).  Rounds: $DONE of up to $ROUNDS (budget $BUDGET s); repeats per round: peak $PEAK_REPS, XNNPACK single conv $CONV_REPS (fp16 2), XNNPACK layers $LAYER_REPS, torch $TORCH_REPS, ORT $ORT_REPS, each after 1 warm-up run (few repeats at 720p to keep the run bounded)."
$PY - "$B/meta.json" <<EOF
import json, sys
json.dump({"date": "$DATE", "command": "bench/run.sh (make bench)${BENCH_ROUNDS:+, BENCH_ROUNDS=$ROUNDS}${BENCH_SIZE:+, BENCH_SIZE=$SIZE}${BENCH_BOARD:+, BENCH_BOARD=$BOARD}${BENCH_MODELS:+, BENCH_MODELS=$MODELS}",
           "machine": "$cpu, $(nproc) cores, $mem; $flags",
           "software": "gcc $gccv; XNNPACK (Debian libxnnpack0) $xnnv; PyTorch $torchv (Debian python3-torch); onnxruntime-node $ortv on node $nodev",
           "size": "$SIZE", "models": "$zoo", "board": "$BOARD", "board_cflags": "$board_cflags", "flags": "$flags", "plan": "$plan", "rounds": $DONE,
           "load_before": "$LOAD0", "load_after": "$LOAD1", "elapsed": "$((ELAPSED / 60)) min $((ELAPSED % 60)) s"},
          open(sys.argv[1], "w"))
EOF
STEM=$DATE; [ "$BOARD" != host ] && STEM=$DATE.$BOARD
cp "$RAW" "$OUTDIR/$STEM.samples.csv"
$PY bench/report.py --samples "$RAW" --convs $B/convs.txt --meta $B/meta.json \
  --md "$OUTDIR/$STEM.md" --csv "$OUTDIR/$STEM.csv" || { say "report failed"; exit 1; }
say "wrote $OUTDIR/$STEM.md, $OUTDIR/$STEM.csv, $OUTDIR/$STEM.samples.csv (log: $LOG); $ELAPSED s"
