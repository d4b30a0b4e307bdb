#!/bin/bash
# make demo: the pipeline end to end on a zoo denoiser and the committed fixture
# frames (128x128, 1 spp input, 1024 spp reference): calibrate on two
# sequences, compile to int8 C, build it, run it on the third sequence, check
# it bit-exact against the integer reference, and report speed and error
# against the float reference and the converged reference.
set -euo pipefail
FOVEA=${1:-build/host/fovea}
MODEL=${DEMO_MODEL:-models/rdae16.onnx}
DATA=tests/data/denoise
EVAL=$DATA/seq_09003
OUT=build/demo
name=$(basename "$MODEL" .onnx)
rm -rf $OUT && mkdir -p $OUT

echo "== 1. the model: fovea info $MODEL (at 1280x720)"
$FOVEA info "$MODEL" --size 1280x720 | grep -E "^total:|^receptive|<- color:"

echo; echo "== 2. calibrate on seq_09001 + seq_09002 (16 frames), percentile ranges"
$FOVEA calibrate "$MODEL" --frames "$DATA/seq_0900[12]/*.exr" -o $OUT/$name.fvq

echo; echo "== 3. generate int8 C for the host and build it"
$FOVEA compile "$MODEL" --precision int8 --qparams $OUT/$name.fvq --board host --size 128x128 -o $OUT/${name}_int8
make -s -C $OUT/${name}_int8 model_run

echo; echo "== 4. the evaluation sequence seq_09003 through the float and integer references"
$FOVEA run "$MODEL" --precision fp32 --frames "$EVAL/*.exr" --out $OUT/fp32
$FOVEA run "$MODEL" --precision int8 --qparams $OUT/$name.fvq --frames "$EVAL/*.exr" --out $OUT/int8 --dump-inputs $OUT/frames
$FOVEA run "$MODEL" --precision int8 --qparams $OUT/$name.fvq --frames "$OUT/frames/*" --out $OUT/int8_ref_npy >/dev/null

echo; echo "== 5. the generated code on the same frames, recurrent state carried"
$OUT/${name}_int8/model_run --frames "$OUT/frames/*" --out $OUT/int8_gen
same=0; total=0
for f in $OUT/int8_gen/*/color_out.npy; do
  total=$((total + 1))
  cmp -s "$f" "$OUT/int8_ref_npy/${f#$OUT/int8_gen/}" && same=$((same + 1))
done
echo "bit-exact with the integer reference: $same of $total frames"
[ "$same" -eq "$total" ] || { echo "demo: generated code differs from the integer reference" >&2; exit 1; }

echo; echo "== 6. classical baseline: edge-avoiding a-trous (Dammertz 2010)"
$FOVEA baseline atrous --frames "$EVAL/*.exr" --out $OUT/atrous >/dev/null

echo; echo "== 7. error (mean over the 8 frames of seq_09003)"
printf '%-34s %10s %9s %8s %10s\n' "" rmse psnr_db ssim temporal
mean_of() { $FOVEA compare --frames "$1" --reference "$2" ${3:+--ref-layer $3} | awk '/^mean/ {print $(NF-3), $(NF-2), $(NF-1), $NF}'; }
row() { printf '%-34s %10s %9s %8s %10s\n' "$1" $2; }
atrous=$(mean_of "$OUT/atrous/*.exr" "$EVAL/*.exr")
int8=$(mean_of "$OUT/int8/*.exr" "$EVAL/*.exr")
row "1 spp input vs converged"  "$(mean_of "$EVAL/*.exr" "$EVAL/*.exr")"
row "a-trous vs converged"      "$atrous"
row "$name fp32 vs converged"   "$(mean_of "$OUT/fp32/*.exr" "$EVAL/*.exr")"
row "$name int8 vs converged"   "$int8"
row "$name int8 vs fp32"        "$(mean_of "$OUT/int8/*.exr" "$OUT/fp32/*.exr" color)"
# the verdict, whichever way it goes: the network's int8 against the classical filter
echo "$atrous $int8" | awk -v n="$name" '{
  d = $6 - $2; r = 100 * ($5 - $1) / $1
  printf "\n%s int8 %s a-trous on seq_09003: %+.2f dB PSNR, %+.1f%% RMSE\n", n, (d > 0 ? "beats" : "loses to"), d, r }'

last=$(ls $EVAL/*.exr | tail -1); base=$(basename "$last")
/usr/bin/python3 scripts/demo_strip.py $OUT/strip.png "1 spp=$last" "a-trous=$OUT/atrous/$base" \
  "$name fp32=$OUT/fp32/$base" "$name int8=$OUT/int8/$base" "converged=$last:reference"
echo; echo "denoised frames (int8, EXR layer color): $OUT/int8/   strip: $OUT/strip.png"
