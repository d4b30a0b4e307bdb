#!/bin/bash
# make report: every zoo model x precision timed on this machine, costed on every
# board, and scored against the converged reference; classical baselines
# alongside (docs/report.md).
#   scripts/report.sh                  everything (about 10-15 minutes on 2 busy cores)
#   REPORT_MODELS=rdae8,deepfocus REPORT_NO_720P=1 scripts/report.sh    a quick run
#   scripts/report.sh --tables         only rewrite report.md/csv and the PNGs from results.json
# Outputs in build/report/: report.md, report.csv, pareto.png, crops_*.png,
# results.json, log.txt, work/.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=/usr/bin/python3
export FOVEA_BIN=${FOVEA_BIN:-$PWD/build/host/fovea}
if [ ! -x "$FOVEA_BIN" ]; then
  echo "report: $FOVEA_BIN: not built (run make)" >&2
  exit 1
fi
mkdir -p "${REPORT_OUT:-build/report}"
start=$(date +%s)
if [ "${1:-}" != "--tables" ]; then
  $PY host_tools/report/run_report.py
fi
$PY host_tools/report/tables.py >/dev/null
$PY host_tools/report/plot.py
$PY host_tools/report/crops.py
out=${REPORT_OUT:-build/report}
echo "report: $out/report.md, $out/report.csv, $out/pareto.png, $out/crops_*.png ($(( $(date +%s) - start )) s)"
