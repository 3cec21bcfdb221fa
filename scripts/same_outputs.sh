#!/bin/bash
# Checks that two ironcal binaries give the same calibrations: runs both on simulated logs (the
# procedure, all four methods; a flight DataFlash log with battery current; a 114 000-sample log
# that takes the coarse phase), the shipped BROAD excerpt and, where ../shared/data exists, the
# BROAD trials and the messy logs, then compares the JSON and stderr (log paths aside).
# Usage: scripts/same_outputs.sh OLD_BINARY NEW_BINARY [WORK_DIR]   (exit 1 on a difference)
set -u
OLD=$1; NEW=$2; WORK=${3:-$(mktemp -d)}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SHARED=$ROOT/../shared/data
run_set() {  # BINARY OUT
  B=$1; O=$2; mkdir -p "$O"
  "$B" simulate --seed 1 --heading0 37 -o "$O/sim1.csv" --truth "$O/t1.json" >/dev/null 2>&1
  "$B" simulate --seed 2 --rate 1500 -o "$O/long.csv" --truth "$O/tl.json" >/dev/null 2>&1
  "$B" simulate --profile flight --format bin --current-coupling 0.002,-0.001,0.003 --seed 1 -o "$O/flight.bin" \
    --truth "$O/ft.json" >/dev/null 2>&1
  for m in refined ekf14 kf12 ellipsoid; do "$B" calibrate "$O/sim1.csv" --method $m -o "$O/c_sim1_$m.json" 2>"$O/e_sim1_$m.txt" >/dev/null; done
  "$B" calibrate "$O/long.csv" -o "$O/c_long.json" 2>"$O/e_long.txt" >/dev/null
  "$B" calibrate "$O/flight.bin" --forward +x -o "$O/c_flight.json" 2>"$O/e_flight.txt" >/dev/null
  "$B" calibrate "$ROOT/tests/data/broad01_excerpt.csv" -o "$O/c_excerpt.json" 2>"$O/e_excerpt.txt" >/dev/null
  for f in "$SHARED"/broad/*.csv "$SHARED"/messy/*.csv; do
    [ -f "$f" ] || continue
    n=$(basename "$f" .csv)
    "$B" calibrate "$f" -o "$O/c_$n.json" 2>"$O/e_$n.txt" >/dev/null; echo $? > "$O/rc_$n"
  done
}
run_set "$OLD" "$WORK/old"
run_set "$NEW" "$WORK/new"
status=0
for f in "$WORK"/old/c_* "$WORK"/old/e_* "$WORK"/old/rc_*; do
  n=$(basename "$f")
  if ! diff <(sed "s|$WORK/old/||g" "$f" 2>/dev/null) <(sed "s|$WORK/new/||g" "$WORK/new/$n" 2>/dev/null) >/dev/null; then
    echo "differs: $n"; status=1
  fi
done
[ $status = 0 ] && echo "same outputs ($(ls "$WORK"/old/c_* | wc -l) calibrations)"
exit $status
