#!/bin/bash
# Runs every suite and sums them.  Each suite prints cmocka's summary lines
# ("[  PASSED  ] N test(s)." / "[  FAILED  ] M test(s)"); a suite that dies
# without printing them counts as one failure.  Last line: "N passed, M failed".
#   tests/run.sh [SANITIZE]
set -u
cd "$(dirname "$0")/.."
san=${1:-}
host=build/host${san:+-san}
log=build/test-logs; mkdir -p $log
total_pass=0; total_fail=0; failed_suites=()

run_suite() {  # name, command...
  local name=$1; shift
  local out=$log/${name//\//_}.log
  "$@" >"$out" 2>&1; local rc=$?
  local p f
  p=$(grep -Eo '\[  PASSED  \] [0-9]+' "$out" | awk '{s+=$NF} END{print s+0}')
  f=$(grep -Eo '\[  FAILED  \] [0-9]+' "$out" | awk '{s+=$NF} END{print s+0}')
  if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi
  total_pass=$((total_pass + p)); total_fail=$((total_fail + f))
  printf '%-44s %4d passed %4d failed\n' "$name" "$p" "$f"
  if [ "$f" -ne 0 ]; then failed_suites+=("$name"); grep -E 'FAILED|Error|error|ERROR' "$out" | head -20 | sed 's/^/    /'; fi
}

export FOVEA_BIN=$PWD/$host/fovea FOVEA_BUILD=$PWD/$host
for t in $host/tests/test_*; do
  [ -x "$t" ] && run_suite "host/${t##*/}" "$t"
done
if [ -z "$san" ]; then
  for board in a76 a53 armv7; do
    qemu=$(sed -n 's/^BOARD_QEMU *:= *//p' boards/$board.mk)
    case $board in armv7) sysroot=/usr/arm-linux-gnueabihf ;; *) sysroot=/usr/aarch64-linux-gnu ;; esac
    for t in build/$board/tests/test_*; do
      [ -x "$t" ] && run_suite "$board/${t##*/}" $qemu -L $sysroot "$t"
    done
  done
fi
[ -z "$san" ] && run_suite board/emulated tests/board/run.sh
for t in tests/py/test_*.py; do
  [ -f "$t" ] && run_suite "py/${t##*/}" /usr/bin/python3 "$t" ${san:+--sanitize}
done
# libFuzzer (clang, ASan+UBSan of their own, so not again under SANITIZE): seeds,
# every committed regression input, a brief deterministic run per target
[ -z "$san" ] && run_suite fuzz/short scripts/fuzz.sh --short
[ ${#failed_suites[@]} -gt 0 ] && echo "failed suites: ${failed_suites[*]} (logs in $log/)"
echo "$total_pass passed, $total_fail failed"
[ "$total_fail" -eq 0 ]
