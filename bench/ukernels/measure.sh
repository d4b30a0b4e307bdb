#!/bin/bash
# Before/after profile of generated int8 code, interleaved on the same machine state:
# ROUNDS x (base, new) per model, pinned to CPU 1, the 3 frames x REPEAT each.
#   WORK=/tmp/fovea-ukernels bench/ukernels/measure.sh
# WORK holds base_<model>/ and new_<model>/ (fovea compile ... -o, then make model_run_profile
# in each, from the two trees compared) and frames_<model>/ (bench/ukernels/make_frames.py).
# Results: WORK/meas/<base|new>_<model>_<round>.{json,csv,prof}; summarize.py WORK/meas.
set -eu
W=${WORK:-/tmp/fovea-ukernels}
F=${FOVEA:-$(cd "$(dirname "$0")/../.." && pwd)/build/host/fovea}
ROUNDS=${ROUNDS:-5}; REPEAT=${REPEAT:-3}
cd "$W"
mkdir -p meas
uptime > meas/load_start.txt
for r in $(seq 1 "$ROUNDS"); do
  for m in rdae16 deepfocus; do
    for v in base new; do
      taskset -c 1 ${v}_$m/model_run_profile --frames "frames_$m/*" --out meas/out_${v}_$m --repeat "$REPEAT" \
        --profile meas/${v}_${m}_$r.json > meas/${v}_${m}_$r.log 2>&1
      "$F" profile meas/${v}_${m}_$r.json --frames-skip 1 --csv meas/${v}_${m}_$r.csv > meas/${v}_${m}_$r.prof 2>&1
      uptime >> meas/load.txt
    done
  done
done
uptime > meas/load_end.txt
