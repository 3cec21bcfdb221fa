#!/bin/sh
# Instructions per update of each filter under callgrind: the instructions executed inside the
# out-of-line wrapper (--toggle-collect, inclusive of Eigen and libm calls) over the number of
# calls the example reports. Usage: examples/embedded/measure.sh [BINARY]
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
BIN=${1:-$HERE/out/embedded}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
"$BIN" > "$TMP/stdout" || true
updates() { sed -n "s/^updates:.* $1 \([0-9]*\).*/\1/p" "$TMP/stdout"; }
for f in kf12 ekf14 strapdown; do
  n=$(updates "$f")
  valgrind --tool=callgrind --toggle-collect="embedded_${f}_update" --callgrind-out-file="$TMP/cg" \
    "$BIN" >/dev/null 2>"$TMP/log" || true
  ir=$(sed -n 's/.*Collected : \([0-9]*\).*/\1/p' "$TMP/log")
  echo "$f: $ir instructions / $n updates = $(( ir / n )) per update"
done
