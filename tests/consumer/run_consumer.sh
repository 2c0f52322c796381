#!/usr/bin/env bash
# run_consumer.sh <mode> <xcv source dir> <xcv build dir> <work dir> [extra cmake args]
# mode "package": installs the xcv build into <work>/prefix and builds the consumer with
# find_package(xcv); mode "subdirectory": builds the consumer with add_subdirectory of the
# runtime sources. Then runs the consumer on the example model and on the shipped one.
set -euo pipefail
mode=$1 src=$2 build=$3 work=$4
shift 4
rm -rf "$work"
mkdir -p "$work"
args=(-G Ninja -DCMAKE_BUILD_TYPE=Release -DXCV_CONSUMER_MODE="$mode")
if [[ $mode == package ]]; then
  cmake --install "$build" --prefix "$work/prefix" > "$work/install.log"
  args+=(-DCMAKE_PREFIX_PATH="$work/prefix")
else
  args+=(-DXCV_RUNTIME_DIR="$src/libxcv/runtime")
fi
cmake -S "$src/tests/consumer/project" -B "$work/build" "${args[@]}" "$@" > "$work/configure.log"
cmake --build "$work/build" > "$work/build.log"
"$work/build/consumer" "$src/models/example.json"
"$work/build/consumer" "$src/models/dx380lc.json"
