#!/bin/bash
# Issue 14's measure on held-out sequences: per sequence, the mean over the last
# 3 frames of the tone-mapped RMSE (x/(1+x))^(1/2.2), from fovea compare's
# per-frame PSNR (peak 1: rmse = 10^(-psnr/20)), for the baselines and each model.
#   bench/heldout_denoise.sh FOVEA 'SEQ_DIRS' LABEL=MODEL.onnx[:PRECISION[:QPARAMS.fvq]] ...
# e.g. bench/heldout_denoise.sh build/host/fovea '/work/data/eval/seq_*' \
#        rdae16=models/rdae16.onnx:int8:rdae16.fvq
# Prints a markdown table: one row per method, one column per sequence, and the mean.
set -euo pipefail
FOVEA=$1; SEQS=$2; shift 2
T=$(mktemp -d); trap 'rm -rf "$T"' EXIT
last3() {  # out_glob seq_dir -> mean tone-mapped RMSE of the last 3 frames
  "$FOVEA" compare --frames "$1" --reference "$2/frame_*.exr" --csv "$T/c.csv" >/dev/null
  tail -n +2 "$T/c.csv" | grep -v '^mean' | tail -3 | awk -F, '{s += 10 ^ (-$4 / 20)} END {printf "%.4f", s / NR}'
}
dirs=($SEQS)
header="| method |"; rule="|---|"
for d in "${dirs[@]}"; do header+=" $(basename "$d") |"; rule+="---|"; done
echo "$header mean |"; echo "$rule---|"
row() {  # label, then per sequence the output glob maker
  local label=$1 sum=0 line="| $1 |" v
  for d in "${dirs[@]}"; do
    v=$("$2" "$d"); line+=" $v |"; sum=$(awk -v a="$sum" -v b="$v" 'BEGIN {print a + b}')
  done
  echo "$line $(awk -v s="$sum" -v n=${#dirs[@]} 'BEGIN {printf "%.4f", s / n}') |"
}
input_of() { last3 "$1/frame_*.exr" "$1"; }
baseline_of() { rm -rf "$T/b"; "$FOVEA" baseline "$METHOD" --frames "$1/frame_*.exr" --out "$T/b" >/dev/null; last3 "$T/b/*.exr" "$1"; }
model_of() {
  rm -rf "$T/m"
  "$FOVEA" run "$MODEL" --precision "$PREC" ${QP:+--qparams "$QP"} --frames "$1/frame_*.exr" --out "$T/m" >/dev/null
  last3 "$T/m/*.exr" "$1"
}
row "1 spp input" input_of
for METHOD in atrous svgf; do row "$METHOD" baseline_of; done
for spec in "$@"; do
  label=${spec%%=*}; IFS=: read -r MODEL PREC QP <<<"${spec#*=}"; PREC=${PREC:-fp32}
  row "$label ${PREC}" model_of
done
