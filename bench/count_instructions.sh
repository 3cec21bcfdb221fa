#!/bin/sh
# Instructions per filter update under callgrind: (Ir of N updates − Ir of 0 updates) / N, so the
# setup (simulation, attitude stream) cancels. Usage: bench/count_instructions.sh [BUILD] [N]
# Valgrind 3.19 cannot decode AVX-512: a -march=native build on such a CPU is reported as failed.
set -u
BUILD=${1:-build}
N=${2:-100000}
BIN="$BUILD/ironcal-bench"
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
ir() {  # total instructions of one --count-updates run, empty on failure
  valgrind --tool=callgrind --callgrind-out-file="$TMP/out" "$BIN" --count-updates "$1" "$2" >/dev/null 2>"$TMP/log" &&
    sed -n 's/.*Collected : \([0-9]*\).*/\1/p' "$TMP/log"
}
for name in kf12_double kf12_float kf12_dense_joseph_double kf12_dense_joseph_float \
            kf12_dense_symmetrised_double kf12_dense_symmetrised_float \
            ekf14_double ekf14_float ekf14_dense_joseph_double ekf14_dense_joseph_float \
            ekf14_dense_symmetrised_double ekf14_dense_symmetrised_float \
            ekf14_potter_sequential_double ekf14_potter_sequential_float \
            prototype_ekf14_pad16_double prototype_ekf14_pad16_float; do
  a=$(ir "$name" 0)
  b=$(ir "$name" "$N")
  if [ -z "$a" ] || [ -z "$b" ]; then
    echo "$name: valgrind failed:"; grep -m1 -i "unhandled\|error" "$TMP/log" || tail -3 "$TMP/log"
    exit 1
  fi
  echo "$name $(( (b - a) / N )) instructions/update"
done
