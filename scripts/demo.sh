#!/bin/bash
# make demo: the pipeline end to end on a zoo denoiser and the committed fixture
# sequence (128x128, 8 frames, 1 spp input, 1024 spp reference).
# Stages that exist today: ONNX import and graph passes (fovea info), the float
# reference over an EXR sequence with recurrent state (fovea run), a classical
# baseline, and error against the converged reference (fovea compare).
set -euo pipefail
FOVEA=${1:-build/host/fovea}
MODEL=${DEMO_MODEL:-models/rdae16.onnx}
SEQ=${DEMO_SEQ:-tests/data/denoise/seq_09001}
OUT=build/demo
mkdir -p $OUT
name=$(basename "$MODEL" .onnx)

echo "== fovea info $MODEL (at 1280x720)"
$FOVEA info "$MODEL" --size 1280x720 | { head -3; tail -1; }

echo; echo "== fovea run $MODEL --precision fp32 on $SEQ"
$FOVEA run "$MODEL" --precision fp32 --frames "$SEQ/*.exr" --out $OUT/${name}_fp32

echo; echo "== classical baseline: edge-avoiding a-trous (Dammertz 2010)"
$FOVEA baseline atrous --frames "$SEQ/*.exr" --out $OUT/atrous >/dev/null

echo; echo "== error against the converged reference (mean over the sequence; last frame)"
printf '%-22s %10s %9s %8s %10s\n' method rmse psnr_db ssim temporal
report() {  # label, frames glob
  local out
  out=$($FOVEA compare --frames "$2" --reference "$SEQ/*.exr")
  echo "$out" | awk -v l="$1" '/^mean/ {printf "%-22s %10s %9s %8s %10s\n", l" (mean)", $(NF-3), $(NF-2), $(NF-1), $NF}'
  echo "$out" | grep -v '^mean' | tail -1 | awk -v l="$1" '{printf "%-22s %10s %9s %8s %10s\n", l" (last)", $(NF-3), $(NF-2), $(NF-1), $NF}'
}
report "1 spp input" "$SEQ/*.exr"
report "a-trous" "$OUT/atrous/*.exr"
report "$name fp32" "$OUT/${name}_fp32/*.exr"
echo; echo "denoised frames: $OUT/${name}_fp32/ (layer color.R/G/B)"
