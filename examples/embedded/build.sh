#!/bin/sh
# Builds the embedded example with firmware flags, plus a check build in which EIGEN_NO_MALLOC's
# assertion is live (EIGEN_NO_DEBUG compiles it out of the first one). Usage, from any directory:
#   examples/embedded/build.sh [OUT_DIR]     (default: examples/embedded/out)
# OPT=-Os overrides the default -O2 (which is smaller here as well as faster, README.md); CXX overrides g++.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${1:-$HERE/out}
CXX=${CXX:-g++}
OPT=${OPT:--O2}
mkdir -p "$OUT"
FLAGS="-std=c++17 -fno-exceptions -fno-rtti -DEIGEN_NO_MALLOC -Wall -Wextra -I$HERE/../../include -I/usr/include/eigen3"
nice -n 10 $CXX $OPT $FLAGS -DEIGEN_NO_DEBUG -DNDEBUG "$HERE/main.cpp" -o "$OUT/embedded"
nice -n 10 $CXX $OPT $FLAGS "$HERE/main.cpp" -o "$OUT/embedded-check"
size "$OUT/embedded"
# Heap symbols the binary itself calls (empty: none). libc/libstdc++ internals are not listed.
nm -C -u "$OUT/embedded" | grep -E 'malloc|calloc|realloc|free|operator new|operator delete|__cxa_allocate' || echo "no heap symbols referenced by $OUT/embedded"
