#!/bin/sh
# The emulated board's tests, run by /init inside the guest.  Each prints one
# "FVTEST name PASS" or "FVTEST name FAIL reasons" line on the console; logs,
# dumps and profiles go to /out (the host's 9p share) for the host-side checks
# (bit-exact replay, numpy reference) in tests/board/run.sh.
# Environment from /init: GPIOCHIP (/dev/gpiochipN), SIMDIR (its sysfs dir).
FB="fovea-board --model toy-box3"
GPIO=fovea-sim:fovea-marker   # chip by label, line by name
T=/sys/kernel/tracing
O=/out
why=

need() {  # DESCRIPTION COMMAND...: adds DESCRIPTION to the failure reasons unless COMMAND succeeds
  local desc=$1; shift
  "$@" || why="$why; $desc"
}
has() { grep -q -- "$2" "$1"; }
eq() { [ "$1" = "$2" ]; }
report() {
  if [ -z "$why" ]; then echo "FVTEST $1 PASS"; else echo "FVTEST $1 FAIL$why"; fi
  why=
}
wait_for() {  # FILE PATTERN SECONDS
  i=0
  while ! grep -q -- "$2" "$1" 2>/dev/null; do
    i=$((i + 1)); [ $i -gt $(($3 * 20)) ] && return 1
    usleep 50000
  done
}
marker() { cat $SIMDIR/sim_gpio3/value; }
frames() { grep -c '^frame ' "$1"; }
uptime_s() { cut -d' ' -f1 /proc/uptime; }
vctl() { v4l2ctl /dev/video0 "$@" || why="$why; cannot set control '$1'"; }

v4l2ctl /dev/video0 > $O/controls.txt 2>&1

# Capture with the marker on, frames and outputs dumped for the host's replay;
# the watcher follows the line's request (uAPI v2 line-info events) and gpiolib's
# trace of every value set.
capture() {  # NAME FORMAT FRAMES
  d=$O/$1; mkdir -p $d
  echo > $T/trace
  echo 1 > $T/events/gpio/gpio_value/enable
  gpiowatch watch $GPIOCHIP fovea-marker 60 > $d/watch.txt 2>&1 &
  w=$!
  wait_for $d/watch.txt "^watch line" 5
  t0=$(uptime_s)
  $FB --v4l2 /dev/video0 --format $2 --gpio $GPIO --frames $3 --profile $d/trace.json --out $d --dump-raw > $d/log.txt 2>&1
  rc=$?
  echo "FVTIME $1 $t0 $(uptime_s)"
  wait $w
  echo 0 > $T/events/gpio/gpio_value/enable
  gpiowatch trace $GPIOCHIP fovea-marker > $d/edges.txt 2>&1
  need "exit $rc, want 0: $(tail -1 $d/log.txt)" eq $rc 0
  need "$(frames $d/log.txt) frames, want $3" eq "$(frames $d/log.txt)" $3
  need "marker edges: $(cat $d/edges.txt)" has $d/edges.txt "rising $3 falling $3 final 0 "
  need "watcher saw no output request by fovea-board" has $d/watch.txt "event requested consumer 'fovea-board' output"
  need "watcher saw no release" has $d/watch.txt "event released"
  need "marker $(marker) after the run, want 0" eq "$(marker)" 0
  need "heap grew in the frame loop" has $d/log.txt "heap growth in the loop 0 bytes"
  report capture_$1
}
capture yuyv YUYV 8
capture nv12 NV12 3
capture rgb24 RGB24 3

# Start-up failures: a clear message and the documented exit code.
startup() {  # NAME EXPECTED_RC PATTERN ARGS...
  n=$1 want=$2 pat=$3; shift 3
  mkdir -p $O/$n
  $FB "$@" > $O/$n/log.txt 2>&1
  rc=$?
  need "exit $rc, want $want" eq $rc $want
  need "no message '$pat' in: $(tail -2 $O/$n/log.txt | tr '\n' ' ')" has $O/$n/log.txt "$pat"
  need "marker $(marker), want 0" eq "$(marker)" 0
  report $n
}
startup device_missing 3 "/dev/video9: cannot open: No such file or directory" --v4l2 /dev/video9 --frames 1
startup not_capture 3 "not a video capture device" --v4l2 /dev/video1 --frames 1
startup gpio_no_line 5 "no line named 'nosuch'" --v4l2 /dev/video0 --gpio fovea-sim:nosuch --frames 1
startup gpio_no_chip 5 "gpio chip 'nochip' not found" --v4l2 /dev/video0 --gpio nochip:3 --frames 1
startup gpio_offset_range 5 "no line 99 (the chip has 8 lines)" --v4l2 /dev/video0 --gpio fovea-sim:99 --frames 1

# The marker line already requested by another process.
mkdir -p $O/gpio_busy
gpiowatch hold $GPIOCHIP fovea-marker holder 60 > $O/gpio_busy/holder.txt 2>&1 &
h=$!
wait_for $O/gpio_busy/holder.txt "^holding" 5
startup gpio_busy 5 "line busy: already requested by 'holder'" --v4l2 /dev/video0 --gpio $GPIO --frames 1
kill $h; wait $h

# Format refused: S_FMT while another process streams from the device.
mkdir -p $O/format_busy
$FB --v4l2 /dev/video0 > $O/format_busy/holder.txt 2>&1 &
h=$!
wait_for $O/format_busy/holder.txt "^frame 1 " 30
startup format_busy 3 "format refused: VIDIOC_S_FMT YUYV 320x180: Device or resource busy" --v4l2 /dev/video0 --frames 1
kill -TERM $h; wait $h; hrc=$?
need "streaming holder: exit $hrc after SIGTERM, want 6" eq $hrc 6
need "holder did not report the signal" has $O/format_busy/holder.txt "stopped by signal after"
report sigterm_clean_stop

# Capture timeout: vivid drops every buffer; one reopen, then exit 4 with the marker low.
vctl "Percentage of Dropped Buffers" 100
startup capture_timeout 4 "capture timeout: no frame within 300 ms" --v4l2 /dev/video0 --gpio $GPIO --frames 3 --timeout-ms 300 --retries 1
vctl "Percentage of Dropped Buffers" 0
need "no give-up message" has $O/capture_timeout/log.txt "giving up after timeout: 1 reopen without a frame"
report capture_timeout_gives_up

# Buffer set-up refused by the driver at start-up: exit 3 (no retry before the first frame).
vctl "Inject VIDIOC_REQBUFS Error" 1
startup reqbufs_refused 3 "VIDIOC_REQBUFS 4 mmap buffers" --v4l2 /dev/video0 --frames 1
vctl "Inject VIDIOC_STREAMON Error" 1
startup streamon_refused 3 "VIDIOC_STREAMON" --v4l2 /dev/video0 --frames 1

# Runtime faults injected from a second process while fovea-board streams: it
# must recover (reopen or skip) and still deliver every frame.
recover() {  # NAME FRAMES WHEN_FRAME PATTERN1 PATTERN2 ACTION...
  n=$1 nf=$2 at=$3 p1=$4 p2=$5; shift 5
  d=$O/$n; mkdir -p $d
  $FB --v4l2 /dev/video0 --gpio $GPIO --frames $nf --timeout-ms 500 --retries 5 --out $d > $d/log.txt 2>&1 &
  p=$!
  wait_for $d/log.txt "^frame $at " 30 || why="$why; never reached frame $at"
  "$@"
  wait $p; rc=$?
  need "exit $rc, want 0: $(grep fovea-board: $d/log.txt | tail -1)" eq $rc 0
  need "$(frames $d/log.txt) frames, want $nf" eq "$(frames $d/log.txt)" $nf
  need "no '$p1'" has $d/log.txt "$p1"
  need "no '$p2'" has $d/log.txt "$p2"
  need "marker $(marker), want 0" eq "$(marker)" 0
  report $n
}
recover corrupt_frame_skipped 10 2 "flagged corrupt by the driver, skipped (dropped)" " 1 dropped" \
  vctl "Inject V4L2_BUF_FLAG_ERROR" 1
recover stream_error_reopens 10 2 "streaming error" "reopened /dev/video0 after stream" \
  vctl "Inject Fatal Streaming Error" 1
recover disconnect_reopens 12 3 "device gone" "reopened /dev/video0 after gone" \
  vctl "Disconnect" 1
timeout_then_frames() { vctl "Percentage of Dropped Buffers" 100; sleep 1; vctl "Percentage of Dropped Buffers" 0; }
recover timeout_reopens 6 1 "capture timeout" "reopened /dev/video0 after timeout" timeout_then_frames

# After all that the device and the line are usable as at start.
capture after_faults YUYV 2
echo "FVTEST-END"
