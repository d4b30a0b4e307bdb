#!/bin/sh
# The host cost model against the generated code's per-layer times (docs/profiling.md,
# "The cost model, checked").  For each model and precision: compile for board host at
# SIZE, build model_run_profile, time REPEAT frames of the fixture inputs (nearest-
# neighbour resized to SIZE; timing only), then `fovea budget --calibrate-host` per
# layer and host_tools/report/cost_check.py per layer class.
#
#   bench/cost_check.sh                                      5 models x int8,fp32 at 1280x720
#   COST_MODELS=rdae16 COST_PRECS=int8 COST_SIZE=640x384 bench/cost_check.sh
#   COST_MODELS=multifocal bench/cost_check.sh              (not in the default list)
#   COST_RECALIBRATE=1 bench/cost_check.sh                   also print the refitted host constant
#   COST_RECALIBRATE=write bench/cost_check.sh               and write it into codegen/board_cost.c
# Writes build/cost_check/<model>_<prec>_<size>.csv and build/cost_check/check.md.
# One thread, one process at a time; on a loaded machine read the medians, not a frame.
set -eu
cd "$(dirname "$0")/.."
FOVEA=${FOVEA_BIN:-build/host/fovea}; PY=/usr/bin/python3
SIZE=${COST_SIZE:-1280x720}; REPEAT=${COST_REPEAT:-3}
W=build/cost_check; mkdir -p $W
csvs=""
for model in $(echo "${COST_MODELS:-rdae8,rdae16,rdae32,unet16,deepfocus}" | tr , ' '); do
  onnx=models/$model.onnx
  case $model in
    deepfocus*) calib="tests/data/focus/view_0910[12]_f*.exr"; evalg="tests/data/focus/view_09103_f*.exr"; task=focus ;;
    # the one fixture stack (64x64) is both (a smoke model: timing only)
    multifocal*) calib="tests/data/display/stack_09201_f*.exr"; evalg=$calib; task=display ;;
    *) calib="tests/data/denoise/seq_0900[12]/*.exr"; evalg="tests/data/denoise/seq_09003/*.exr"; task=denoise ;;
  esac
  if [ ! -d $W/inputs_${task}_$SIZE ]; then
    $FOVEA run $onnx --precision fp32 --frames "$evalg" --out $W/run_$task --dump-inputs $W/inputs_$task >/dev/null
    $PY - $W/inputs_$task $W/inputs_${task}_$SIZE "$SIZE" <<'EOF'
import glob, os, sys
import numpy as np
src, dst, size = sys.argv[1], sys.argv[2], sys.argv[3]
w, h = map(int, size.split("x"))
for fr in sorted(glob.glob(os.path.join(src, "*")))[:2]:
    d = os.path.join(dst, os.path.basename(fr))
    os.makedirs(d, exist_ok=True)
    for npy in glob.glob(os.path.join(fr, "*.npy")):
        a = np.load(npy)
        if a.ndim >= 2 and a.shape[-2] > 1:
            yi = np.arange(h) * a.shape[-2] // h
            xi = np.arange(w) * a.shape[-1] // w
            a = np.ascontiguousarray(a[..., yi[:, None], xi[None, :]])
        np.save(os.path.join(d, os.path.basename(npy)), a.astype(np.float32))
EOF
  fi
  for prec in $(echo "${COST_PRECS:-int8,fp32}" | tr , ' '); do
    q=""
    if [ $prec = int8 ] || [ $prec = mixed ]; then
      [ -f $W/$model.fvq ] || $FOVEA calibrate $onnx --frames "$calib" -o $W/$model.fvq >&2
      q="--qparams $W/$model.fvq"
    fi
    gen=$W/gen_${model}_${prec}_$SIZE
    $FOVEA compile $onnx --precision $prec $q --board host --size $SIZE -o $gen >&2
    make -s -C $gen model_run_profile >&2
    trace=$W/${model}_${prec}_$SIZE.json
    $gen/model_run_profile --frames "$W/inputs_${task}_$SIZE/*" --out $W/out --repeat "$REPEAT" --profile $trace >&2
    $FOVEA budget $onnx --calibrate-host --trace $trace --frames-skip 1 --size $SIZE --precision $prec $q \
      --csv $W/${model}_${prec}_$SIZE.csv > $W/${model}_${prec}_$SIZE.calibrate.txt
    csvs="$csvs $W/${model}_${prec}_$SIZE.csv:$onnx"
  done
done
flags=""
case ${COST_RECALIBRATE:-0} in 1) flags=--recalibrate ;; write) flags="--recalibrate --write" ;; esac
# shellcheck disable=SC2086
$PY host_tools/report/cost_check.py $csvs --md $W/check.md $flags
