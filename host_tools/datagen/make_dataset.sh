#!/bin/sh
# Regenerates the zoo's training and held-out data under data/ (git-ignored).
#
#   data/train/seq_<seed>/frame_000..007.exr   denoising, seeds 0..TRAIN-1, 512 spp references
#   data/eval/seq_<seed>/...                   held out, seeds 10000.., 1024 spp references
#   data/focus_train/view_<seed>_f<k>.exr      DeepFocus, seeds 0..FOCUS-1, 3 focus distances, TRAIN_SPP (512)
#   data/focus_eval/view_<seed>_f<k>.exr       held out, seeds 10000.., 1024 spp
#   data/stack_train/stack_<seed>_f<kk>.exr    multifocal focal stacks, seeds 0..STACKS-1,
#                                              STACK_K (22) distances over 0.1-2.2 D, TRAIN_SPP
#   data/stack_eval/stack_<seed>_f<kk>.exr     held out, seeds 10000.., 1024 spp
#   data/lf_train/lf_<seed>_center.exr, lf_<seed>_v<ii>_<jj>.exr
#                                              light fields, LF_N x LF_N (9 x 9) views, TRAIN_SPP
#   data/lf_eval/...                           held out, seeds 10000.., 1024 spp
#
# Usage: host_tools/datagen/make_dataset.sh [TRAIN [EVAL [FOCUS [FOCUS_EVAL
#                                           [STACKS [STACK_EVAL [LFS [LF_EVAL]]]]]]]]
#   defaults 40 6 30 6 12 3 6 2.  SIZE (default 128), EVAL_SIZE (held-out
#   denoising sequences, "W H", default SIZE), TRAIN_SPP (default 512) and
#   EVAL_SPP (default 1024) for the references, DISPLAY_SIZE (focal
#   stacks and light fields, default 256: at 128 px the eye's blur is under
#   1.5 px even at 2 D), STACK_K, LF_N, JOBS (parallel Blender processes,
#   default 1), THREADS (per process, default 2) and DATA (default data) come
#   from the environment.  Finished items (meta.json / view json present) are
#   skipped, so an interrupted run resumes.  Roughly 45 s per training
#   sequence and 20 s per focus view at 128x128 on 2 cores; the 1024 spp eval
#   items take about 4x as long.  The focal-stack and light-field modes have
#   run only at 64-96 px (docs/dataset.md, "Status"), never at full size.  Estimates
#   from the focus figure (a 5-render focus item in ~20 s, so ~4 s a render
#   at 128 px, ~16 s at 256 px): a stack is STACK_K + 2 = 24 renders, ~7 min;
#   a light field LF_N^2 + 1 = 82 renders, ~25 min; eval items ~4x.  The
#   defaults add roughly 6-8 hours on 2 cores (not measured).
set -eu
cd "$(dirname "$0")/../.."
TRAIN=${1:-40}; EVAL=${2:-6}; FOCUS=${3:-30}; FOCUS_EVAL=${4:-6}
STACKS=${5:-12}; STACK_EVAL=${6:-3}; LFS=${7:-6}; LF_EVAL=${8:-2}
SIZE=${SIZE:-128}; EVAL_SIZE=${EVAL_SIZE:-$SIZE}; JOBS=${JOBS:-1}; THREADS=${THREADS:-2}; DATA=${DATA:-data}
TRAIN_SPP=${TRAIN_SPP:-512}; EVAL_SPP=${EVAL_SPP:-1024}
DISPLAY_SIZE=${DISPLAY_SIZE:-256}; STACK_K=${STACK_K:-22}; LF_N=${LF_N:-9}
command -v blender >/dev/null || { echo "make_dataset: blender missing; run scripts/deps.sh dataset" >&2; exit 1; }
mkdir -p "$DATA/logs"

# the file an item writes last: its presence means the item is done
done_file() {  # mode seed out
  local s5; s5=$(printf %05d "$2")
  case $1 in
    denoise) echo "$3/seq_$s5/meta.json" ;;
    focus) echo "$3/view_$s5.json" ;;
    focalstack) echo "$3/stack_$s5.json" ;;
    lightfield) echo "$3/lf_$s5.json" ;;
  esac
}

# one item: mode seed out spp
item() {
  mode=$1 seed=$2 out=$3 spp=$4
  s5=$(printf %05d "$seed")
  size=$SIZE
  case $mode in focalstack|lightfield) size=$DISPLAY_SIZE ;; esac
  case $mode:$seed in denoise:1????) size=$EVAL_SIZE ;; esac  # held out: any size
  marker=$(done_file "$mode" "$seed" "$out")
  [ -f "$marker" ] && return 0
  log=$DATA/logs/${mode}_$(basename "$out")_$s5.log
  if nice -n 10 blender -b --factory-startup --python host_tools/datagen/render.py -- \
      "$mode" --seed "$seed" --out "$out" --size $size --ref-spp "$spp" --threads $THREADS \
      --focus-count 3 --stack-count $STACK_K --views $LF_N >"$log" 2>&1 && [ -f "$marker" ]; then
    echo "$clear_line""done $mode $out $s5"
  else
    echo "$clear_line""FAILED $mode $out $s5 (see $log)" >&2
    return 1
  fi
  echo x >>"$DATA/logs/.rendered"
}

# On a terminal only (logs stay clean): items rendered of those to do, the
# rate and the time left, redrawn every 2 s until the lanes are done.
clear_line=""
progress() {  # todo
  local todo=$1 t0 n el left
  t0=$(date +%s)
  while sleep 2; do
    n=$(cat "$DATA/logs/.rendered" 2>/dev/null | wc -l); el=$(( $(date +%s) - t0 ))
    if [ "$n" -gt 0 ]; then left=$(( (todo - n) * el / n )); left="$((left / 3600))h$(printf %02d $((left / 60 % 60))) left"
    else left="--"; fi
    printf '\rmake_dataset: %d/%d items rendered, %.2f/min, %s\033[K' "$n" "$todo" \
      "$(awk -v n="$n" -v t="$el" 'BEGIN{print (t > 0 ? 60 * n / t : 0)}')" "$left" >&2
  done
}

list() {  # emits "mode seed out spp" lines
  i=0; while [ $i -lt "$TRAIN" ]; do echo "denoise $i $DATA/train $TRAIN_SPP"; i=$((i + 1)); done
  i=0; while [ $i -lt "$EVAL" ]; do echo "denoise $((10000 + i)) $DATA/eval $EVAL_SPP"; i=$((i + 1)); done
  i=0; while [ $i -lt "$FOCUS" ]; do echo "focus $i $DATA/focus_train $TRAIN_SPP"; i=$((i + 1)); done
  i=0; while [ $i -lt "$FOCUS_EVAL" ]; do echo "focus $((10000 + i)) $DATA/focus_eval $EVAL_SPP"; i=$((i + 1)); done
  i=0; while [ $i -lt "$STACKS" ]; do echo "focalstack $i $DATA/stack_train $TRAIN_SPP"; i=$((i + 1)); done
  i=0; while [ $i -lt "$STACK_EVAL" ]; do echo "focalstack $((10000 + i)) $DATA/stack_eval $EVAL_SPP"; i=$((i + 1)); done
  i=0; while [ $i -lt "$LFS" ]; do echo "lightfield $i $DATA/lf_train $TRAIN_SPP"; i=$((i + 1)); done
  i=0; while [ $i -lt "$LF_EVAL" ]; do echo "lightfield $((10000 + i)) $DATA/lf_eval $EVAL_SPP"; i=$((i + 1)); done
}

rm -f "$DATA/logs/.failed" "$DATA/logs/.rendered"
bar=""
if [ -t 2 ]; then
  todo=$(list | while read -r m s o p; do [ -f "$(done_file "$m" "$s" "$o")" ] || echo x; done | wc -l)
  clear_line=$(printf '\r\033[K'); progress "$todo" & bar=$!
fi
lane=0; lanes=""
while [ $lane -lt "$JOBS" ]; do     # JOBS lanes, item n goes to lane n mod JOBS
  ( list | awk -v j="$JOBS" -v l=$lane 'NR % j == l' | while read -r m s o p; do
      item "$m" "$s" "$o" "$p" || echo x >>"$DATA/logs/.failed"
    done ) &
  lanes="$lanes $!"; lane=$((lane + 1))
done
wait $lanes
[ -n "$bar" ] && { kill "$bar"; printf '\r\033[K' >&2; }
if [ -f "$DATA/logs/.failed" ]; then
  fail=$(wc -l <"$DATA/logs/.failed"); rm -f "$DATA/logs/.failed"
  echo "make_dataset: $fail item(s) failed" >&2; exit 1
fi
echo "make_dataset: $(ls -d $DATA/train/seq_* 2>/dev/null | wc -l) train, $(ls -d $DATA/eval/seq_* 2>/dev/null | wc -l) eval sequences," \
     "$(ls $DATA/focus_train/view_*_f*.exr 2>/dev/null | wc -l) + $(ls $DATA/focus_eval/view_*_f*.exr 2>/dev/null | wc -l) focus files," \
     "$(ls $DATA/stack_train/stack_*.json $DATA/stack_eval/stack_*.json 2>/dev/null | wc -l) focal stacks," \
     "$(ls $DATA/lf_train/lf_*.json $DATA/lf_eval/lf_*.json 2>/dev/null | wc -l) light fields"
