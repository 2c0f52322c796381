#!/usr/bin/env bash
# Builds and runs the whole xcv test suite on a fresh machine. Installs the system dependencies
# first (scripts/install-deps.sh), then runs two configurations:
#   release   Release, -Werror: every test (unit, golden, and the consumer builds, one of which
#             adds the runtime alone as a firmware tree would, with -fno-exceptions -Werror),
#             benchmarks built, then the main job (scripts/run.sh --suite quick) on that tree
#   sanitize  AddressSanitizer + UndefinedBehaviorSanitizer (with float-cast-overflow, which
#             GCC's "undefined" leaves out: a NaN or huge double converted to an int) and with
#             assertions on (no NDEBUG: Eigen checks indices and empty reductions): every unit
#             test. -O1 -g1: line tables are enough for the reports; -O1 builds in 60 % of -O2's
#             time and the tests run about twice as long, a net gain of about 5 minutes on 2 cores.
# Build trees go to $XCV_BUILD_ROOT (default: build/ in the repo). Ends with one summary line
# "test: N passed, N failed".
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_root=${XCV_BUILD_ROOT:-$root/build}
jobs=${XCV_JOBS:-$(nproc)}

bash "$root/scripts/install-deps.sh"

passed=0
failed=0
run_ctest() {  # run_ctest <name> <build dir> [ctest args...]
  local name=$1 dir=$2
  shift 2
  echo "== $name: ctest"
  local log="$dir/ctest.log" rc=0
  ctest --test-dir "$dir" --output-on-failure -j "$jobs" "$@" 2>&1 | tee "$log" || rc=$?
  local line
  line=$(grep -E 'tests passed, [0-9]+ tests? failed out of [0-9]+' "$log" | tail -n 1 || true)
  if [[ $line =~ ([0-9]+)\ tests?\ failed\ out\ of\ ([0-9]+) ]]; then
    failed=$((failed + BASH_REMATCH[1]))
    passed=$((passed + BASH_REMATCH[2] - BASH_REMATCH[1]))
  else
    echo "test: $name: no ctest summary (rc=$rc)" >&2
    failed=$((failed + 1))
  fi
}

configure_build() {  # configure_build <name> <source dir> <build dir> [cmake args...]
  local name=$1 src=$2 dir=$3
  shift 3
  echo "== $name: configure and build"
  cmake -S "$src" -B "$dir" -G Ninja "$@"
  cmake --build "$dir" -j "$jobs"
}

configure_build release "$root" "$build_root/release" \
  -DCMAKE_BUILD_TYPE=Release -DXCV_WERROR=ON
run_ctest release "$build_root/release"

# The README's first command on the release tree just built (no rebuild: the same build type, the
# cache keeps -Werror), with the quick suite, its outputs in the build tree, not in out/.
echo "== main job: scripts/run.sh --suite quick"
if XCV_BUILD_ROOT="$build_root" XCV_OUT="$build_root/main-job" bash "$root/scripts/run.sh" \
     --suite quick && [[ -s "$build_root/main-job/eval_report.json" ]] &&
     [[ -s "$build_root/main-job/shadow_report.json" ]]; then
  passed=$((passed + 1))
else
  echo "test: main job failed" >&2
  failed=$((failed + 1))
fi

configure_build sanitize "$root" "$build_root/sanitize" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DXCV_SANITIZE=address,undefined,float-cast-overflow \
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" \
  -DXCV_BUILD_BENCHMARKS=OFF -DXCV_BUILD_TOOLS=OFF -DXCV_WERROR=ON
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
  run_ctest sanitize "$build_root/sanitize" -LE consumer

echo "test: $passed passed, $failed failed"
[[ $failed -eq 0 ]]
