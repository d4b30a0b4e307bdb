#!/bin/sh
# Retrains every zoo model with the settings the committed models were trained
# with (docs/zoo.md), logging under ${LOG:-/tmp/fovea_zoo_logs}, then prints the
# evaluation.  Needs data/train and data/focus_train (host_tools/datagen/make_dataset.sh).
# About 70 minutes of wall time on the shared 2-core machine; one thread each,
# because 2 threads on an oversubscribed 2-core box ran about 20x slower.
set -eu
cd "$(dirname "$0")/../.."
LOG=${LOG:-/tmp/fovea_zoo_logs}; mkdir -p "$LOG"
T="nice -n 10 /usr/bin/python3 host_tools/zoo/train.py"
$T rdae8  --minutes 8  --log "$LOG/rdae8.json"  > "$LOG/rdae8.log" 2>&1
$T rdae16 --minutes 12 --log "$LOG/rdae16.json" > "$LOG/rdae16.log" 2>&1
$T unet16 --minutes 10 --log "$LOG/unet16.json" > "$LOG/unet16.log" 2>&1
$T rdae32 --minutes 14 --crop 48 --log "$LOG/rdae32.json" > "$LOG/rdae32.log" 2>&1
$T deepfocus --minutes 25 --crop 128 --batch 4 --lr 5e-4 --warmup 200 --loss-space tm --log "$LOG/deepfocus.json" > "$LOG/deepfocus.log" 2>&1
# the multifocal smoke model: the committed fixture stack only (docs/zoo.md)
$T multifocal --data tests/data/display --minutes 3 --batch 2 \
  --note "smoke model: trained on the committed fixture stack 09201 only, to prove the loop; no quality claim" \
  --log "$LOG/multifocal.json" > "$LOG/multifocal.log" 2>&1
# the light-field smoke model: the committed fixture light field only (docs/zoo.md)
$T lightfield --data tests/data/display --minutes 4 --batch 2 --crop 48 \
  --note "smoke model: 4 min on the one 3x3 fixture light field (tests/data/display/lf_09202), its validation the same file; no quality claim" \
  --log "$LOG/lightfield.json" > "$LOG/lightfield.log" 2>&1
nice -n 10 /usr/bin/python3 host_tools/zoo/evaluate.py --json models/eval.json
