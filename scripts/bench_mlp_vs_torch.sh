#!/usr/bin/env bash
# One-sample forward of the shaping MLP: xcv (Eigen, Google Benchmark) against PyTorch 1.13
# (scripts/bench_mlp_torch.py), same weights (models/example_draft.json), measured side by side
# in alternating rounds in this one run. Prints the medians and the ratio.
# Usage: scripts/bench_mlp_vs_torch.sh [rounds]   (needs build/release from scripts/test.sh
# or scripts/run.sh; builds the benchmark target if missing)
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${XCV_BUILD_ROOT:-$root/build}/release
if [[ ${1:-} == -h || ${1:-} == --help ]]; then
  sed -n '2,6p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
  exit 0
fi
rounds=${1:-3}
[[ $rounds =~ ^[1-9][0-9]*$ ]] || { echo "$(basename "$0"): rounds must be a positive integer, got '$rounds' (--help)" >&2; exit 2; }
cmake --build "$build" --target xcv_runtime_bench > /dev/null
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for ((r = 1; r <= rounds; r++)); do
  "$build/bench/xcv_runtime_bench" --benchmark_filter='BM_MlpForward$' \
    --benchmark_repetitions=5 --benchmark_format=json > "$tmp/xcv_$r.json" 2> /dev/null
  OMP_NUM_THREADS=1 /usr/bin/python3 "$root/scripts/bench_mlp_torch.py" --runs 5 --json \
    --mlp-json "$root/models/example_draft.json" > "$tmp/torch_$r.json"
done
/usr/bin/python3 - "$tmp" "$rounds" <<'PY'
import json, statistics, sys
tmp, rounds = sys.argv[1], int(sys.argv[2])
xcv, torch64, torch64_jit, torch32 = [], [], [], []
for r in range(1, rounds + 1):
    b = json.load(open(f"{tmp}/xcv_{r}.json"))
    xcv += [x["real_time"] * {"ns": 1e-3, "us": 1.0}[x["time_unit"]]
            for x in b["benchmarks"] if x.get("run_type") == "iteration"]
    t = json.load(open(f"{tmp}/torch_{r}.json"))
    torch64.append(t["float64_us"]); torch32.append(t["float32_us"])
    torch64_jit.append(t.get("float64_jit_us", float("nan")))
mx = statistics.median(xcv)
print(f"MLP 3-64-16-2 tanh, one sample, single thread, {rounds} alternating rounds")
print(f"  xcv (Eigen, double)          median {mx:8.3f} us")
for name, v in (("torch float64 eager", torch64), ("torch float64 jit.trace", torch64_jit),
                ("torch float32 eager", torch32)):
    m = statistics.median(v)
    print(f"  {name:28s} median {m:8.3f} us   ratio torch/xcv {m / mx:6.1f}x")
PY
