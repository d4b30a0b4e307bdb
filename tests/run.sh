#!/bin/bash
# Runs every suite and sums them.  Each suite prints cmocka's summary lines
# ("[  PASSED  ] N test(s)." / "[  FAILED  ] M test(s)" / "[  SKIPPED ] K test(s)");
# a suite that dies without printing them counts as one failure.  Skips are
# counted and listed ("K skipped: ...") just before the last line, which is
# "N passed, M failed".  Under CI=true a skip, a missing tool (qemu, a cross
# build) or a suite that did not build is a failure, named on one line.
#   tests/run.sh [SANITIZE]      env FV_TEST_JOBS=N (default nproc), FV_TEST_SUITES=REGEX
set -u
cd "$(dirname "$0")/.."
san=${1:-}
host=build/host${san:+-san}
log=build/test-logs; mkdir -p $log
total_pass=0; total_fail=0; total_skip=0; failed_suites=(); skipped=()
ci=${CI:-}

# Suites run FV_TEST_JOBS at a time (default: one per core), the slow ones
# first, each into its own log; the summary is then printed in this file's
# order, whatever order they finished in.
jobs=${FV_TEST_JOBS:-$(nproc)}
plan=()               # the report, in order: "suite NAME" or "do COMMAND"
declare -A suite_cmd  # NAME -> the command, quoted
slow_first=(py/test_codegen.py py/test_robustness.py board/emulated py/test_soak.py fuzz/short)  # shards included
declare -A shards=([py/test_codegen.py]=2)  # a suite longer than the rest together, split (fvtest FVTEST_SHARD)

run_suite() {  # name, command...: queued now, run below (FV_TEST_SUITES=REGEX: only those)
  local name=$1; shift
  [[ -n ${FV_TEST_SUITES:-} && ! $name =~ $FV_TEST_SUITES ]] && return
  suite_cmd[$name]=$(printf '%q ' "$@"); plan+=("suite $name")
}
later() { plan+=("do $*"); }  # a report line that needs the suites' logs

log_of() { echo "$log/${1//\//_}.log"; }

start_suite() {  # name: in the background, at most $jobs at once
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n; done
  local out; out=$(log_of "$1"); rm -f "$out.rc"
  ( eval "${suite_cmd[$1]}" >"$out" 2>&1; echo $? >"$out.rc" ) &
}

report_suite() {  # name: counts its log as cmocka prints them
  local name=$1 out p f k rc; out=$(log_of "$name"); rc=$(cat "$out.rc" 2>/dev/null || echo 1)
  p=$(grep -Eo '\[  PASSED  \] [0-9]+' "$out" | awk '{s+=$NF} END{print s+0}')
  f=$(grep -Eo '\[  FAILED  \] [0-9]+' "$out" | awk '{s+=$NF} END{print s+0}')
  k=$(grep -Eo '\[  SKIPPED \] [0-9]+ test' "$out" | awk '{s+=$(NF-1)} END{print s+0}')
  if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi
  if [ "$k" -gt 0 ]; then  # the skipped tests' names (cmocka lists each twice)
    while read -r w; do skipped+=("$name: $w"); done < <(grep -E '^\[  SKIPPED \] ' "$out" | grep -Ev '\] [0-9]+ test' |
                                                       sed 's/^\[  SKIPPED \] //' | sort -u)
    if [ "$ci" = true ]; then  # one line: the suite, the tests, the first reason it printed
      echo "$name: CI=true: $k skipped test(s) fail the run: $(grep -E '^\[  SKIPPED \] ' "$out" | grep -Ev '\] [0-9]+ test' |
        sed 's/^\[  SKIPPED \] //' | sort -u | tr '\n' ' ')$(grep -m1 -Eo 'skipped: .*' "$out" | sed 's/^/(/; s/$/)/')"
      f=$((f + k)); k=0
    fi
  fi
  total_pass=$((total_pass + p)); total_fail=$((total_fail + f)); total_skip=$((total_skip + k))
  printf '%-44s %4d passed %4d failed%s\n' "$name" "$p" "$f" "$([ "$k" -gt 0 ] && echo " $k skipped")"
  if [ "$f" -ne 0 ]; then failed_suites+=("$name"); grep -E 'FAILED|Error|error|ERROR' "$out" | head -20 | sed 's/^/    /'; fi
}

missing() {  # name, what: a suite that cannot run here; a failure under CI=true
  if [ "$ci" = true ]; then
    echo "$1: CI=true: $2"; total_fail=$((total_fail + 1)); failed_suites+=("$1")
  else
    echo "$1: skipped: $2"; total_skip=$((total_skip + 1)); skipped+=("$1: $2")
  fi
}

export FOVEA_BIN=$PWD/$host/fovea FOVEA_BUILD=$PWD/$host
# the suites' own make calls build with one job each: the suites run side by side
unset MAKEFLAGS MFLAGS MAKELEVEL
for t in $host/tests/test_*; do
  [ -x "$t" ] && run_suite "host/${t##*/}" "$t"
done
# which kernel ISAs ran here, and the documented tiers this CPU cannot run (tests/runtime/test_isa.c)
later "grep -h '^isa: ' $log/host_test_isa.log 2>/dev/null"
if [ -z "$san" ]; then
  # the AVX2 tier on every x86 host (boards/host-avx2.mk, built by make test)
  if [ "$(uname -m)" = x86_64 ]; then
    ls build/host-avx2/tests/test_* >/dev/null 2>&1 || later missing host-avx2 "'build/host-avx2/tests not built (make BOARD=host-avx2 runtime-tests-build)'"
    for t in build/host-avx2/tests/test_*; do
      [ -x "$t" ] && run_suite "host-avx2/${t##*/}" "$t"
    done
    later "grep -h '^isa: ukernels\|^isa: convolutions' $log/host-avx2_test_isa.log 2>/dev/null | sed 's/^isa: /isa (host-avx2 build): /'"
  fi
  for board in a76 a53 armv7; do
    qemu=$(sed -n 's/^BOARD_QEMU *:= *//p' boards/$board.mk)
    case $board in armv7) sysroot=/usr/arm-linux-gnueabihf ;; *) sysroot=/usr/aarch64-linux-gnu ;; esac
    if ! command -v "${qemu%% *}" >/dev/null 2>&1; then later missing "$board" "'${qemu%% *} is not installed (scripts/deps.sh core)'"; continue; fi
    ls build/$board/tests/test_* >/dev/null 2>&1 || later missing "$board" "'build/$board/tests not built (make test cross-builds them)'"
    for t in build/$board/tests/test_*; do
      [ -x "$t" ] && run_suite "$board/${t##*/}" $qemu -L $sysroot "$t"
    done
  done
fi
[ -z "$san" ] && run_suite board/emulated tests/board/run.sh
for t in tests/py/test_*.py; do
  [ -f "$t" ] || continue
  n=${shards[py/${t##*/}]:-1}
  if [ "$n" -eq 1 ]; then run_suite "py/${t##*/}" /usr/bin/python3 "$t" ${san:+--sanitize}; continue; fi
  for k in $(seq "$n"); do
    run_suite "py/${t##*/}[$k/$n]" env FVTEST_SHARD=$k/$n /usr/bin/python3 "$t" ${san:+--sanitize}
  done
done
# libFuzzer (clang, ASan+UBSan of their own, so not again under SANITIZE): seeds,
# every committed regression input, a brief deterministic run per target
[ -z "$san" ] && run_suite fuzz/short scripts/fuzz.sh --short

queued_suites() { local item; for item in "${plan[@]}"; do [[ $item == suite\ * ]] && echo "${item#suite }"; done; }
for slow in "${slow_first[@]}"; do  # NAME or its shards NAME[k/n]
  for name in $(queued_suites); do [ "${name%%\[*}" = "$slow" ] && start_suite "$name"; done
done
for name in $(queued_suites); do
  [[ " ${slow_first[*]} " == *" ${name%%\[*} "* ]] || start_suite "$name"
done
wait
for item in "${plan[@]}"; do
  case $item in
    suite\ *) report_suite "${item#suite }" ;;
    do\ *) eval "${item#do }" ;;
  esac
done
[ ${#failed_suites[@]} -gt 0 ] && echo "failed suites: ${failed_suites[*]} (logs in $log/)"
if [ "$total_skip" -gt 0 ]; then
  printf '%d skipped: ' "$total_skip"; printf '%s; ' "${skipped[@]}" | sed 's/; $//'; echo
fi
echo "$total_pass passed, $total_fail failed"
[ "$total_fail" -eq 0 ]
