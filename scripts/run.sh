#!/usr/bin/env bash
# The main job: the whole pipeline on the shipped data set (data/logs), with progress.
#   1. xcv-identify         dynamics of the front from the excitation log -> out/dynamics.json
#   2. xcv-identify replay  the observer over the expert digs             -> out/forces.h5
#   3. xcv-train            trajectory model + expert force threshold      -> out/trajectory.json
#   4. xcv-export           one model file (JSON + constexpr C++ header)   -> out/model.json, .h
#   5. xcv-model shadow     the planner over the expert digs, not in control -> out/shadow_report.json
#   6. xcv-eval             closed loop in the simulator over the suite    -> out/eval_report.json
#   7. plots                out/training_demos.png, out/training_unseen.png, out/eval_*.png,
#                           out/shadow_force.png, out/shadow_paths.png
# Reports: out/identify_report.json, out/train_report.json, out/shadow_report.json,
# out/eval_report.json.
# The shipped model models/dx380lc.json is what this job writes to out/model.json
# (`scripts/run.sh --ship` copies it there). Extra arguments go to xcv-eval (e.g. --suite quick).
# XCV_BUILD_ROOT (default build/) and XCV_OUT (default out/) move the build tree and the outputs.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${XCV_BUILD_ROOT:-$root/build}/release
out=${XCV_OUT:-out}  # where the reports, the model and the plots go
cd "$root"
for a in "$@"; do
  if [[ $a == -h || $a == --help ]]; then  # the pipeline ran with the help thrown away
    sed -n '2,15p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
    echo
    echo "xcv-eval's options (they go to step 6; the job sets --model, -o and --traces):"
    "$build/tools/xcv-eval" --help 2> /dev/null ||
      echo "(build the tools first: bash scripts/run.sh)"
    exit 0
  fi
done
ship=0
if [[ "${1:-}" == "--ship" ]]; then
  ship=1
  shift
fi
# The coupling gains of the shipped model: the paper's c1 = 0.03 moves the tooth by millimetres
# in our units; 60 is the calibration of docs/evaluation.md (with the experts' bucket schedule
# that xcv-train learns by default; 10 was the calibration with the Sec. III-C rule).
c1=60
# The shipped observer: pressures as period means (exact zero-order hold) at 5 Hz, the most
# accurate replay against the simulator's truth (docs/identification.md). xcv-train carries the
# force traces' observer into the model, so the planner runs the observer F_th was learnt with.
observer=(--discretisation period_mean --bandwidth 5)

bash scripts/install-deps.sh
echo "== build ($build)"
mkdir -p "$build"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release > "$build/configure.log" 2>&1 ||
  { cat "$build/configure.log"; exit 1; }
cmake --build "$build" --target xcv-identify xcv-train xcv-export xcv-eval xcv-model -j "$(nproc)"
t="$build/tools"
# The xcv-eval arguments are parsed with the job's own before anything in $out is replaced (a
# bad one failed at step 6, after the model and the reports of steps 1-5 had been rewritten).
# What needs the model (the overrides' bounds, e.g. --c1 -5) is still checked at step 6.
if ! "$t/xcv-eval" --model "$out"/model.json -o "$out"/eval_report.json \
  --traces "$out"/eval_traces.h5 --list "$@" > /dev/null; then
  echo "run.sh: xcv-eval refused the arguments '$*' (nothing run; --ship goes first)" >&2
  exit 2
fi
mkdir -p "$out"

echo "== 1/7 identify the dynamics (data/logs/excitation.h5)"
"$t/xcv-identify" --logs data/logs/excitation.h5 -o "$out"/dynamics.json \
  --report "$out"/identify_report.json
echo "== 2/7 replay the observer over the expert digs"
"$t/xcv-identify" replay --dynamics "$out"/dynamics.json data/logs -o "$out"/forces.h5 "${observer[@]}"
echo "== 3/7 train the trajectory model and the force threshold"
"$t/xcv-train" data/logs --forces "$out"/forces.h5 --c1 "$c1" -o "$out"/trajectory.json \
  --report "$out"/train_report.json --training-set "$out"/training_set.h5
echo "== 4/7 export the model"
"$t/xcv-export" --trajectory "$out"/trajectory.json --dynamics "$out"/dynamics.json \
  -o "$out"/model.json --header "$out"/model.h
echo "== 5/7 the planner in shadow mode over the expert digs (sensor checks, force, step time)"
"$t/xcv-model" shadow "$out"/model.json data/logs -o "$out"/shadow_report.json \
  --traces "$out"/shadow_traces.h5
echo "== 6/7 evaluate in closed loop"
"$t/xcv-eval" --model "$out"/model.json -o "$out"/eval_report.json --traces "$out"/eval_traces.h5 "$@"
echo "== 7/7 plots"
/usr/bin/python3 scripts/plot_training.py "$out"/training_set.h5 -o "$out"
/usr/bin/python3 scripts/plot_eval.py "$out"/eval_traces.h5 -o "$out"/eval
/usr/bin/python3 scripts/plot_shadow.py "$out"/shadow_traces.h5 -o "$out"/shadow
if [[ $ship == 1 ]]; then
  # The header names itself in the loader's messages: its shipped name, not out/model.h (the
  # source line is the one ending in '// source'). Both files are replaced only if that worked.
  awk '/^    ".*",  \/\/ source$/ { print "    \"models/dx380lc.h\",  // source"; next } { print }' \
    "$out"/model.h > "$out"/dx380lc.h
  if [[ $(grep -c '^    "models/dx380lc.h",  // source$' "$out"/dx380lc.h) != 1 ]]; then
    echo "run.sh: $out/model.h: no single source line to rename; nothing shipped" >&2
    exit 1
  fi
  cp "$out"/model.json models/dx380lc.json
  mv "$out"/dx380lc.h models/dx380lc.h
  echo "shipped models/dx380lc.json and models/dx380lc.h"
fi
echo "== done: reports and plots in $out/"
