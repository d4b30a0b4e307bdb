#!/bin/sh
# Generated code before and after a refactor: compiles every zoo model
# (models/*.onnx) in fp32, fp16 and int8 for every board profile
# (boards/*.mk), tiled and --untiled, with two builds of fovea, and compares
# each output directory file by file.
#
#   scripts/check_generated_identical.sh [--runtime-copies] [--renames FILE] BASE_ROOT NEW_ROOT
#
# BASE_ROOT and NEW_ROOT are two source trees, each with its build/host/fovea
# (e.g. a `git archive main` extract, built, and this worktree).  Each fovea
# runs from its own root, so it reads its own boards/.  int8 needs a
# calibration: every model is calibrated by both builds on the fixtures
# (tests/data: denoise seq_09001, the focus views for deepfocus, the focal
# stack for multifocal; a model only the new tree has is skipped), the two .fvq
# must be identical, and both compiles use the base's.
#
# Strict (default): every generated file must be byte-identical.  With
# --runtime-copies, the files under DIR/fovea/ (verbatim copies of runtime/,
# include/fovea/ and codegen/templates/) are instead checked to be exactly
# their own tree's source, so a refactor that edits runtime sources on purpose
# still proves that the generator wrote the same model.c, model.h, weights.c,
# weights.h and Makefile; the runtime files that differ are listed.
# With --renames FILE (lines `OLD NEW`: a kernel function renamed on purpose,
# # comments allowed), the base's generated files have each whole word OLD
# replaced by NEW before the comparison, so a rename proves itself the only
# change; the configurations it was needed for are counted.
# FV_CHECK_SIZE (default 64x48) is the frame size; FV_CHECK_MODELS and
# FV_CHECK_BOARDS (names, space-separated) narrow the run, e.g. to split it
# over several processes.  Exit 0 when identical.
set -eu
copies=0 renames=
while [ $# -gt 2 ]; do
  case $1 in
  --runtime-copies) copies=1; shift ;;
  --renames) renames=$(cd "$(dirname "$2")" && pwd)/$(basename "$2"); shift 2 ;;
  *) break ;;
  esac
done
[ $# -eq 2 ] || { echo "usage: $0 [--runtime-copies] [--renames FILE] BASE_ROOT NEW_ROOT" >&2; exit 2; }
[ -z "$renames" ] || [ -r "$renames" ] || { echo "$renames: cannot read" >&2; exit 2; }
base=$(cd "$1" && pwd) new=$(cd "$2" && pwd)
for r in "$base" "$new"; do
  [ -x "$r/build/host/fovea" ] || { echo "$r/build/host/fovea: not built" >&2; exit 2; }
done
size=${FV_CHECK_SIZE:-64x48}
work=$(mktemp -d "${TMPDIR:-/tmp}/fv_identical.XXXXXX")
trap 'rm -rf "$work"' EXIT
boards=${FV_CHECK_BOARDS:-$(cd "$new/boards" && ls *.mk | sed 's/\.mk$//')}
models=${FV_CHECK_MODELS:-$(cd "$new/models" && ls *.onnx | sed 's/\.onnx$//')}

# the sed script of --renames: s/\<OLD\>/NEW/g per line
rename_script=
if [ -n "$renames" ]; then
  rename_script=$(grep -v '^ *#' "$renames" | awk 'NF == 2 { printf "s/\\<%s\\>/%s/g;", $1, $2 }')
fi
# applies it to the generated files of $1 (not the runtime copies); 0 when one changed
apply_renames() {
  changed=1
  for f in $(cd "$1" && find . -path ./fovea -prune -o -type f -print); do
    sed "$rename_script" "$1/$f" >"$1/$f.renamed"
    if cmp -s "$1/$f" "$1/$f.renamed"; then rm -f "$1/$f.renamed"; else mv "$1/$f.renamed" "$1/$f"; changed=0; fi
  done
  return $changed
}

# sha256 per file, relative paths, sorted: one manifest per output directory
manifest() { (cd "$1" && find . -type f | LC_ALL=C sort | xargs sha256sum); }

# the source a file under DIR/fovea/ was copied from (codegen/emit_files.c)
source_of() {
  case "$1" in
  include/*) echo "$1" ;;
  templates/*) echo "codegen/$1" ;;
  *) echo "runtime/$1" ;;
  esac
}

# 0 when every file under $1/fovea is its tree's ($2) source, byte for byte
copies_verbatim() {
  (cd "$1/fovea" && find . -type f | sed 's|^\./||') | while read -r f; do
    cmp -s "$1/fovea/$f" "$2/$(source_of "$f")" || { echo "  $1/fovea/$f is not $2/$(source_of "$f")"; exit 1; }
  done
}

fail=0 n=0 nrenamed=0
for m in $models; do
  if [ ! -f "$base/models/$m.onnx" ]; then echo "new   $m: not in the base tree, nothing to compare"; continue; fi
  case $m in
  deepfocus) frames="$new/tests/data/focus/view_0910*_f*.exr" ;;
  multifocal) frames="$new/tests/data/display/stack_09201_f*.exr" ;;
  lightfield) frames="$new/tests/data/display/lf_09202_center.exr" ;;
  *) frames="$new/tests/data/denoise/seq_09001/*.exr" ;;
  esac
  for side in base new; do
    eval root=\$$side
    (cd "$root" && build/host/fovea calibrate "models/$m.onnx" --frames "$frames" -o "$work/$m.$side.fvq" >/dev/null)
  done
  if ! cmp -s "$work/$m.base.fvq" "$work/$m.new.fvq"; then echo "DIFF calibrate $m: the .fvq files differ"; fail=1; fi
  for b in $boards; do
    for p in fp32 fp16 int8; do
      for t in tiled untiled; do
        cfg="$m $p $b $t"
        for side in base new; do
          eval root=\$$side
          out="$work/$side"
          rm -rf "$out"
          set -- --precision "$p" --board "$b" --size "$size" -o "$out"
          [ "$p" = int8 ] && set -- "$@" --qparams "$work/$m.base.fvq"
          [ "$t" = untiled ] && set -- "$@" --untiled
          if ! (cd "$root" && build/host/fovea compile "models/$m.onnx" "$@" >"$work/$side.log" 2>&1); then
            echo "  $side: $(tail -1 "$work/$side.log")" >"$work/$side.err"
          else
            rm -f "$work/$side.err"
          fi
        done
        n=$((n + 1))
        if [ -f "$work/base.err" ] || [ -f "$work/new.err" ]; then
          # both failing the same way is identical behaviour too
          if [ -f "$work/base.err" ] && [ -f "$work/new.err" ] && cmp -s "$work/base.err" "$work/new.err"; then
            echo "same  $cfg (both refuse:$(cat "$work/new.err"))"; continue
          fi
          echo "DIFF  $cfg: one build fails"; cat "$work"/*.err 2>/dev/null; fail=1; continue
        fi
        renamed=
        if [ -n "$rename_script" ] && apply_renames "$work/base"; then renamed=" (after --renames)"; nrenamed=$((nrenamed + 1)); fi
        if [ $copies = 0 ]; then
          manifest "$work/base" >"$work/base.sum"; manifest "$work/new" >"$work/new.sum"
        else
          copies_verbatim "$work/base" "$base" || fail=1
          copies_verbatim "$work/new" "$new" || fail=1
          # the copies' names and contents go to a side list; the rest must match
          manifest "$work/base" | grep -v ' \./fovea/' >"$work/base.sum" || true
          manifest "$work/new" | grep -v ' \./fovea/' >"$work/new.sum" || true
          manifest "$work/base" | grep ' \./fovea/' >"$work/base.copies" || true
          manifest "$work/new" | grep ' \./fovea/' >"$work/new.copies" || true
          diff "$work/base.copies" "$work/new.copies" | sed -n 's/^[<>] [0-9a-f]* *\.\///p' >>"$work/runtime_diffs" || true
        fi
        if cmp -s "$work/base.sum" "$work/new.sum"; then
          echo "same  $cfg $(cat "$work/new.sum" | sha256sum | cut -c1-16)$renamed"
        else
          echo "DIFF  $cfg:"; diff "$work/base.sum" "$work/new.sum" | sed -n 's/^[<>] [0-9a-f]* *\.\//    /p' | sort -u
          fail=1
        fi
      done
    done
  done
done
if [ $copies = 1 ] && [ -s "$work/runtime_diffs" ]; then
  echo "runtime copies that differ between the trees (each verbatim from its own tree):"
  sort -u "$work/runtime_diffs" | sed 's/^/    /'
fi
[ -z "$rename_script" ] || echo "--renames changed the base's generated files in $nrenamed configurations"
echo "$n configurations, $( [ $fail = 0 ] && echo identical || echo 'NOT identical')"
exit $fail
