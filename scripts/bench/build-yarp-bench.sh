#!/usr/bin/env bash
# Builds the YARP-to-YARP image latency baseline for `iolite bench yarp`:
# yarp_image_sender and yarp_image_receiver, against the YARP install in YARP_PREFIX
# (include/ and lib/ holding libYARP_os/sig/dev/init; works with 3.12 and 4.0).
# The binaries get an rpath to YARP_PREFIX/lib, so they run without LD_LIBRARY_PATH.
#
# usage: scripts/bench/build-yarp-bench.sh YARP_PREFIX OUT_DIR   (CXX overrides g++)
set -euo pipefail

if [ $# -ne 2 ]; then
    echo "usage: $0 YARP_PREFIX OUT_DIR" >&2
    exit 1
fi
prefix=$1
out=$2
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
cxx=${CXX:-g++}

if ! command -v "$cxx" >/dev/null 2>&1; then
    echo "error: C++ compiler '$cxx' not found (install g++ or set CXX)" >&2
    exit 1
fi
if [ ! -d "$prefix" ]; then
    echo "error: YARP prefix '$prefix' does not exist" >&2
    exit 1
fi
prefix=$(cd "$prefix" && pwd)
if [ ! -f "$prefix/include/yarp/os/Network.h" ]; then
    echo "error: '$prefix' has no include/yarp/os/Network.h (not a YARP install?)" >&2
    exit 1
fi
for lib in YARP_os YARP_sig YARP_dev YARP_init; do
    if ! ls "$prefix/lib/lib$lib".so* >/dev/null 2>&1; then
        echo "error: '$prefix/lib' has no lib$lib.so (not a YARP install?)" >&2
        exit 1
    fi
done

mkdir -p "$out"
for prog in yarp_image_sender yarp_image_receiver; do
    "$cxx" -O2 -std=c++17 -Wall -Wextra -pthread \
        "$here/$prog.cpp" -o "$out/$prog" \
        -isystem "$prefix/include" -L"$prefix/lib" -Wl,-rpath,"$prefix/lib" \
        -lYARP_dev -lYARP_sig -lYARP_os -lYARP_init
    echo "built $out/$prog"
done
