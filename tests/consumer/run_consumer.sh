#!/usr/bin/env bash
# run_consumer.sh <mode> <xcv source dir> <xcv build dir> <work dir> [extra cmake args]
# mode "package": installs the xcv build into <work>/prefix and builds the consumer with
# find_package(xcv); mode "subdirectory": builds the consumer with add_subdirectory of the
# runtime sources. Then runs the consumer on the example model and on the shipped one.
# Mode "header": add_subdirectory of a runtime without its file functions
# (XCV_RUNTIME_FILE_IO=OFF), checks that the library calls none of the POSIX file functions,
# and runs consumer_header on the shipped model's constexpr header (models/dx380lc.h).
set -euo pipefail
mode=$1 src=$2 build=$3 work=$4
shift 4
rm -rf "$work"
mkdir -p "$work"
args=(-G Ninja -DCMAKE_BUILD_TYPE=Release -DXCV_CONSUMER_MODE="$mode")
if [[ $mode == package ]]; then
  cmake --install "$build" --prefix "$work/prefix" > "$work/install.log"
  args+=(-DCMAKE_PREFIX_PATH="$work/prefix")
elif [[ $mode == header ]]; then
  args=(-G Ninja -DCMAKE_BUILD_TYPE=Release -DXCV_CONSUMER_MODE=subdirectory
        -DXCV_RUNTIME_DIR="$src/libxcv/runtime" -DXCV_RUNTIME_FILE_IO=OFF
        -DXCV_CONSUMER_HEADER_DIR="$src/models")
else
  args+=(-DXCV_RUNTIME_DIR="$src/libxcv/runtime")
fi
cmake -S "$src/tests/consumer/project" -B "$work/build" "${args[@]}" "$@" > "$work/configure.log"
cmake --build "$work/build" > "$work/build.log"
if [[ $mode == header ]]; then
  lib=$(find "$work/build" -name libxcv.a | head -n 1)
  [[ -f $lib ]] || { echo "run_consumer.sh: no libxcv.a under $work/build" >&2; exit 1; }
  undefined=$(nm -u "$lib" | awk '{print $2}')
  [[ -n $undefined ]] || { echo "run_consumer.sh: nm lists nothing for $lib" >&2; exit 1; }
  posix=$(grep -E '^(open|open64|openat|close|read|write|fsync|fdatasync|rename|remove|unlink|getpid|fopen|fopen64|fclose|fread|fwrite|fileno|(__)?(f|l)?x?stat(64)?)$' \
    <<< "$undefined" | sort -u || true)
  if [[ -n $posix ]]; then
    echo "run_consumer.sh: $lib without file functions still calls:" $posix >&2
    exit 1
  fi
  echo "consumer_header: $lib calls no POSIX file function"
  "$work/build/consumer_header"
else
  "$work/build/consumer" "$src/models/example.json"
  "$work/build/consumer" "$src/models/dx380lc.json"
fi
