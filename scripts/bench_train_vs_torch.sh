#!/usr/bin/env bash
# Per-epoch training time of the shaping MLP: xcv (xcv::offline::TrainMlp, Google Benchmark
# bench/mlp_train_bench.cc) against PyTorch 1.13 (scripts/bench_train_torch.py) on the same
# problem: 14,400 samples (18 demos x 800 steps), 3-64-16-2 tanh, float64, batch 256, Adam
# defaults, the same number of epochs, the same initial weights and the same mini-batch order
# (the C++ trainer's shuffles, re-drawn in Python). Measured side by side in alternating rounds
# of this one run; prints the medians, the ratios and both trainers' losses after the last epoch.
# Usage: scripts/bench_train_vs_torch.sh [rounds] [epochs]   (defaults 3 and 20)
# The build directory is $XCV_BUILD_DIR, else ${XCV_BUILD_ROOT:-build}/release (as made by
# scripts/test.sh or scripts/run.sh); the benchmark target is built if missing.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${XCV_BUILD_DIR:-${XCV_BUILD_ROOT:-$root/build}/release}
if [[ ${1:-} == -h || ${1:-} == --help ]]; then
  sed -n '2,10p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
  exit 0
fi
rounds=${1:-3}
epochs=${2:-20}
for n in "$rounds" "$epochs"; do
  [[ $n =~ ^[1-9][0-9]*$ ]] || { echo "$(basename "$0"): rounds and epochs must be positive integers, got '$n' (--help)" >&2; exit 2; }
done
threads_all=$(nproc)
cmake --build "$build" --target xcv_mlp_train_bench > /dev/null
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for ((r = 1; r <= rounds; r++)); do
  "$build/bench/xcv_mlp_train_bench" --benchmark_filter="BM_TrainEpochs/kernel:[0-9]+/epochs:$epochs/" \
    --benchmark_format=json > "$tmp/xcv_$r.json" 2> /dev/null
  /usr/bin/python3 "$root/scripts/bench_train_torch.py" --json --epochs "$epochs" --threads 1 \
    > "$tmp/torch1_$r.json"
  /usr/bin/python3 "$root/scripts/bench_train_torch.py" --json --epochs "$epochs" --threads 0 \
    > "$tmp/torchdef_$r.json"
  if ((threads_all > 1)); then
    /usr/bin/python3 "$root/scripts/bench_train_torch.py" --json --epochs "$epochs" \
      --threads "$threads_all" > "$tmp/torchall_$r.json"
  fi
done
/usr/bin/python3 - "$tmp" "$rounds" "$epochs" <<'PY'
import glob, json, statistics, sys
tmp, rounds, epochs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
xcv = {}
for r in range(1, rounds + 1):
    for b in json.load(open(f"{tmp}/xcv_{r}.json"))["benchmarks"]:
        if b.get("error_occurred"):
            continue
        ms = b["real_time"] * {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
        e = xcv.setdefault(b["label"], {"ms": [], "min": [], "cpu": [], "last": [],
                                        "final": [], "initial": []})
        e["ms"].append(ms)
        e["min"].append(b["min_epoch_ms"])
        e["cpu"].append(b["median_epoch_cpu_ms"])
        e["last"].append(b["last_epoch_loss"])
        e["final"].append(b["final_loss"])
        e["initial"].append(b["initial_loss"])
torch = {}
for tag in ("torch1", "torchdef", "torchall"):
    runs = [json.load(open(f)) for f in sorted(glob.glob(f"{tmp}/{tag}_*.json"))]
    if runs:
        torch[tag] = runs
print(f"MLP 3-64-16-2 tanh training, 14,400 samples, batch 256, Adam, float64, {epochs} epochs, "
      f"{rounds} alternating rounds; median per-epoch time over rounds")
print("  ms/epoch: median over rounds of each run's median epoch (wall); min: fastest epoch seen;")
print("  cpu: median epoch CPU time (all threads), robust when other jobs share the cores")
print(f"  {'trainer':28s} {'ms/epoch':>8s} {'min':>6s} {'cpu':>6s} {'t1/this':>8s} "
      f"{'t1cpu/this':>10s} {'loss: start':>11s} {'last epoch':>10s} {'final':>8s}")
t1 = statistics.median(r["median_epoch_ms"] for r in torch["torch1"])
t1cpu = statistics.median(r["median_epoch_cpu_ms"] for r in torch["torch1"])


def row(name, med, mn, cpu, initial, last, final):
    print(f"  {name:28s} {med:8.2f} {mn:6.2f} {cpu:6.2f} {t1 / med:7.1f}x {t1cpu / cpu:9.1f}x "
          f"{initial:11.4g} {last:10.4g} {final:8.4g}")


for label, e in xcv.items():
    row(f"xcv ({label})", statistics.median(e["ms"]), min(e["min"]),
        statistics.median(e["cpu"]), statistics.median(e["initial"]),
        statistics.median(e["last"]), statistics.median(e["final"]))
names = {"torch1": "torch 1 thread", "torchdef": "torch default threads",
         "torchall": "torch all cores"}
for tag, runs in torch.items():
    row(f"{names[tag]} ({runs[0]['threads']})",
        statistics.median(r["median_epoch_ms"] for r in runs),
        min(r["min_epoch_ms"] for r in runs),
        statistics.median(r["median_epoch_cpu_ms"] for r in runs),
        statistics.median(r["initial_loss"] for r in runs),
        statistics.median(r["last_epoch_loss"] for r in runs),
        statistics.median(r["final_loss"] for r in runs))
best = min(statistics.median(e["ms"]) for e in xcv.values())
fastest_torch = min(statistics.median(r["median_epoch_ms"] for r in runs) for runs in torch.values())
print(f"  fastest xcv vs fastest torch: {fastest_torch / best:.1f}x")
# Same initial weights and the same mini-batch order (bench_train_torch.py --shuffle xcv): the
# final losses must agree to rounding; a gap here means the trainers are not doing the same work.
torch_final = statistics.median(r["final_loss"] for r in torch["torch1"])
for label, e in xcv.items():
    xf = statistics.median(e["final"])
    print(f"  final loss xcv ({label}) {xf:.12g} vs torch {torch_final:.12g}: relative difference "
          f"{abs(xf - torch_final) / torch_final:.1e}")
PY
