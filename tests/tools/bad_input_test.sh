#!/usr/bin/env bash
# bad_input_test.sh <tools dir> <xcv source dir> <group>: the command-line tools on bad input.
# Every case must exit with the expected code (2 for a bad command line or option value, whoever
# refuses it; 1 for an error of the run, files included; 0 for --help; 3 for a shadow run in
# which no cycle reached Begin), print the expected
# message, which names the option, and leave every input as it was, no
# file written and no directory left. The library functions behind the checks are tested in tests/offline and
# tests/sim; this is the tools' wiring. Groups: eval rollout model identify train export sim.
set -u
tools=$1 src=$2 group=$3
work=$(mktemp -d "${TMPDIR:-/tmp}/xcv_bad_input_${group}.XXXXXX")
sums=$(mktemp)
good=$(mktemp -d)  # outputs of the few runs that must succeed, outside the work directory
trap 'rm -rf "$work" "$sums" "$good"' EXIT
cd "$work" || exit 1
failures=0

# expect CODE MESSAGE TOOL ARGS...: runs tools/TOOL ARGS in the work directory (at most 60 s:
# a check that did not stop the run fails by the time-out).
expect() {
  local code=$1 message=$2 tool=$3
  shift 3
  local out rc
  out=$(timeout 60 "$tools/$tool" "$@" 2>&1)
  rc=$?
  if [[ $rc -ne $code || $out != *"$message"* ]]; then
    printf 'FAIL: %s %s\n  exit %d (expected %d), wanted "%s" in:\n%s\n' "$tool" "$*" "$rc" \
      "$code" "$message" "$(head -5 <<< "$out")"
    failures=$((failures + 1))
  else
    printf 'ok: %s %s\n' "$tool" "$*"
  fi
}

mkdir logs
cp "$src/models/dx380lc.json" model.json
cp "$src/models/example_draft.json" draft.json
cp "$src/data/machine_dx380lc.json" machine.json
cp "$src/tests/export_header/dynamics.json" dynamics.json
cp "$src/data/logs/dig_flat_s1.h5" logs/
[[ $group == identify ]] && cp "$src/data/logs/excitation.h5" logs/
# Finite but absurd inputs (plausibility bounds), and a FIFO that must not block a reader.
sed 's/"com": \[1.05, 0.12\]/"com": [1e300, 0.12]/' machine.json > bad_com.json
sed 's/"main_relief_pressure": 34300000.0/"main_relief_pressure": 3.43e15/' machine.json \
  > bad_relief.json
sed 's/"boom": {"mass": 3750.0/"boom": {"mass": 1e300/' machine.json > bad_mass.json
sed 's/"boom.j": 201260.1975/"boom.j": 1e300/' dynamics.json > bad_dynamics.json
# The reference machine's name with a longer bucket: the shipped logs were not recorded on it.
sed -e 's/"length": 1.85,/"length": 1.95,/' -e 's/"tooth": \[1.85, 0.0\]/"tooth": [1.95, 0.0]/' \
  machine.json > long_bucket.json
long_bucket="machine_config: bucket.length: the log was recorded with 1.85, the machine config it is read with has 1.95"
[[ $group == model ]] && mkfifo fifo.json
# A copy of a log under another name (train), and an output path that is a device behind a link
# (identify: the rename replaced it with a regular file; as root, --report /dev/null replaced
# /dev/null).
[[ $group == train ]] && cp "$src/data/logs/dig_flat_s1.h5" copy_of_flat.h5
# An expert log under another terrain's name (eval).
if [[ $group == eval ]]; then
  mkdir wrong
  cp "$src/data/logs/dig_slope20_s1.h5" wrong/dig_flat_s1.h5
  mkdir only_flat  # the flat case's expert log, none for slope20
  cp "$src/data/logs/dig_flat_s1.h5" only_flat/
fi
[[ $group == identify ]] && ln -s /dev/null null.json
# The flat log with its pressures in bar and with its rates in deg/s (model: shadow mode ran
# both to "done"; identify: replay made a force trace of the rates).
if [[ $group == model || $group == identify ]]; then
  mkdir units
  /usr/bin/python3 - "$src/data/logs/dig_flat_s1.h5" <<'PY' || echo "FAIL: set-up of units/"
import math, shutil, sys
import h5py
for name, field, factor in (("bar", "cylinder_pressure", 1e-5),
                            ("degs", "joint_velocity", 180 / math.pi)):
    shutil.copy(sys.argv[1], f"units/{name}.h5")
    with h5py.File(f"units/{name}.h5", "r+") as f:
        for cycle in f["cycles"].values():
            cycle[field][...] = cycle[field][...] * factor
PY
  cp "$src/data/logs/excitation.h5" units/  # no dig cycle at all
fi
# Dynamics identified on the shipped machine (the file records it).
if [[ $group == identify ]]; then
  "$tools/xcv-identify" --logs logs/excitation.h5 --machine machine.json -q -o identified.json \
    --report '' || echo "FAIL: identification of the set-up"
fi
if [[ $group == sim ]]; then
  mkdir ds
  cp "$src/data/logs/dig_flat_s1.h5" ds/  # an older data set in the output directory
  mkdir ds2  # a log that a one-session set would leave beside its own
  cp "$src/data/logs/dig_flat_s1.h5" ds2/dig_flat_s2.h5
fi
find . -type f | sort | xargs md5sum > "$sums"
dirs_before=$(find . -type d | sort)

case $group in
  eval)
    run=(--suite quick --cases flat --rounds 1 -q)
    expect 1 "-o: model.json is an input (--model)" xcv-eval --model model.json -o model.json "${run[@]}"
    expect 1 "--traces: ./model.json is an input (--model)" xcv-eval --model model.json \
      -o new/r.json --traces ./model.json "${run[@]}"
    expect 1 "--traces: new/../new/x is the same file as -o" xcv-eval --model model.json -o new/x \
      --traces new/../new/x "${run[@]}"
    expect 1 "--traces: logs/dig_flat_s1.h5 is an input (--expert-terrains)" xcv-eval \
      --model model.json --expert-terrains logs -o new/r.json --traces logs/dig_flat_s1.h5 "${run[@]}"
    expect 1 'wrong/dig_flat_s1.h5: cycle slope20_s1_r1: terrain "slope20", not the case'"'"'s "flat"' \
      xcv-eval --model model.json --expert-terrains wrong -o new/r.json "${run[@]}"
    # Every case's expert log is read before the first case runs (the flat case ran, then
    # slope20's was missing): no case's progress line.
    expect 1 "--expert-terrains: only_flat/dig_slope20_s1.h5: cannot open" xcv-eval --model \
      model.json --expert-terrains only_flat -o new/r.json --suite quick --cases flat,slope20
    early=$(timeout 60 "$tools/xcv-eval" --model model.json --expert-terrains only_flat \
      -o new/r.json --suite quick --cases flat,slope20 2>&1)
    if [[ $early == *"[1/2]"* ]]; then
      printf 'FAIL: xcv-eval ran a case before it found the missing expert log:\n%s\n' "$early"
      failures=$((failures + 1))
    fi
    expect 1 "--expert-terrains: logs/dig_flat_s1.h5: not a directory" xcv-eval --model \
      model.json --expert-terrains logs/dig_flat_s1.h5 -o new/r.json "${run[@]}"
    expect 1 "--expert-terrains: not_found: nosuch: no such file or directory" xcv-eval \
      --model model.json --expert-terrains nosuch -o new/r.json "${run[@]}"  # an input: 1
    # Each message starts with the option and the value: "--c1: -60: dmp.c1: must be in [0, 1000]",
    # "--c1: nan is not a finite number".
    for bad in "--c1 -60" "--c1 nan" "--c1 inf" "--c2 nan" "--c2 -1" "--force-lead nan" \
      "--force-lead -1" "--force-lead-filter nan" "--force-lead-filter -1" "--force-blend nan" \
      "--modulation-onset nan" "--recovery-time -1" "--recovery-time nan" "--recovery-band nan" \
      "--min-cut-area nan" "--min-cut-area -1" "--bucket-rate -1" "--bucket-rate nan"; do
      read -r option value <<< "$bad"
      expect 2 "$option: $value" xcv-eval --model model.json -o new/r.json \
        "$option" "$value" "${run[@]}"
    done
    expect 2 "--bucket-rate: 1e+300: planner.max_bucket_rate: must be in [0, 10] rad/s" xcv-eval \
      --model model.json -o new/r.json --bucket-rate 1e300 "${run[@]}"
    for bad in 0.015 -0.01 0.21 nan x; do
      expect 2 "--command-delay: " xcv-eval --model model.json -o new/r.json \
        --command-delay "$bad" "${run[@]}"
    done
    expect 2 "--pressure-offset: -1 is not in [0, 1e+07]" xcv-eval --model model.json \
      -o new/r.json --pressure-offset -1 "${run[@]}"
    expect 2 "--output: empty output path" xcv-eval --model model.json -o '' "${run[@]}"
    # Plain decimal only (CLI11 read "010" as 8, "" as 0: --c1 "" switched the modulation off).
    expect 2 '--rounds: "010" is not a whole number' xcv-eval --model model.json -o new/r.json \
      --suite quick --cases flat --rounds 010 -q
    expect 2 "--c1:  is not a number" xcv-eval --model model.json -o new/r.json --c1 '' \
      "${run[@]}"
    expect 1 "file name too long (300 bytes, 255 at most)" xcv-eval --model model.json \
      -o "new/$(printf 'b%.0s' {1..295}).json" "${run[@]}"
    # Readable (CLI11's PositiveNumber printed the largest double in 309 digits).
    expect 2 "--pressure-noise: inf is not a finite number" xcv-eval --model model.json \
      -o new/r.json --pressure-noise inf "${run[@]}"
    expect 2 "--pressure-noise: 1e300 is not in [0, 1e+07]" xcv-eval --model model.json \
      -o new/r.json --pressure-noise 1e300 "${run[@]}"
    expect 2 "--angle-offset: 0.5 is not in [0, 0.1]" xcv-eval --model model.json \
      -o new/r.json --angle-offset 0.5 "${run[@]}"
    expect 2 "--valve-lag: 1.5 is not in [0, 1]" xcv-eval --model model.json -o new/r.json \
      --valve-lag 1.5 "${run[@]}"
    for bad in -1 61; do
      expect 2 "--hold: $bad is not in [0, 60]" xcv-eval --model model.json -o new/r.json \
        --hold "$bad" "${run[@]}"
    done
    # NaN passed CLI::Range (--valve-lag nan was refused after the run began, as
    # "valve_time_constant"): every bounded option refuses it while parsing.
    for option in --hold --valve-lag --angle-offset --rate-filter --min-cut-depth-factor; do
      expect 2 "$option: nan is not a finite number" xcv-eval --model model.json -o new/r.json \
        "$option" nan "${run[@]}"
    done
    expect 2 "--rate-filter: 60 is not in [0, 50]" xcv-eval --model model.json -o new/r.json \
      --rate-filter 60 "${run[@]}"
    expect 2 "--min-cut-depth-factor: 0.5 is not in [1, 100]" xcv-eval --model model.json \
      -o new/r.json --min-cut-depth-factor 0.5 "${run[@]}"
    expect 2 "--tare-return-error requires --tare" xcv-eval --model model.json -o new/r.json \
      --tare-return-error 0.01 "${run[@]}"
    expect 2 "--tare-return-error: 0.3 is not in [-0.2, 0.2]" xcv-eval --model model.json \
      -o new/r.json --tare --tare-return-error 0.3 "${run[@]}"
    expect 2 "--cases: empty case name" xcv-eval --model model.json -o new/r.json --cases , -q
    expect 2 "--cases: slope20 given twice" xcv-eval --model model.json -o new/r.json \
      --cases slope20,slope20 -q
    ;;
  rollout)
    expect 1 "-o: model.json is an input (-m)" xcv-rollout -m model.json -o model.json
    # A default path that is not there from the working directory says whose default it is.
    expect 1 "models/dx380lc.json is the default of --model, a path from the working directory" \
      xcv-rollout -o new/r.csv
    # "-o=x" is refused, not written to a file named "=x".
    expect 2 "-o=new/r.csv: write -o VALUE (a short option takes no '=')" xcv-rollout \
      -m model.json -o=new/r.csv
    expect 2 "--phi-start: nan is not a finite number" xcv-rollout -m model.json -o new/r.csv \
      --phi-start nan
    expect 2 "--slope: nan is not a finite number" xcv-rollout -m model.json -o new/r.csv \
      --slope nan
    expect 2 "--depth: inf is not a finite number" xcv-rollout -m model.json -o new/r.csv \
      --depth inf
    expect 2 "--slope: 1e300 is not in [-89, 89]" xcv-rollout -m model.json -o new/r.csv \
      --slope 1e300
    expect 2 "--phi-end: inf is not a finite number" xcv-rollout -m model.json -o new/r.csv \
      --phi-end inf
    expect 2 "--phi-start: 1e300 is not in [-720, 720]" xcv-rollout -m model.json -o new/r.csv \
      --phi-start 1e300
    expect 2 "--start: 1e300 is not in [-1000, 1000]" xcv-rollout -m model.json -o new/r.csv \
      --start 1e300,0
    expect 0 "model file (xcv-model v3; v2 files are read)" xcv-rollout --help
    # The bucket angle: the model's schedule unless a ramp's end is given.
    expect 0 "bucket angle: the model's bucket schedule (" xcv-rollout -m model.json \
      -o "$good/r.csv"
    expect 0 "bucket angle: ramp -100.0 -> -200.0 deg" xcv-rollout -m model.json \
      -o "$good/r.csv" --phi-start -100
    ;;
  model)
    # A misspelt subcommand is named, with the choices (it was "A subcommand is required").
    expect 2 "unknown subcommand frob (one of: check, build, shadow)" xcv-model frob model.json
    expect 1 "-o: draft.json is an input (--draft)" xcv-model build --draft draft.json \
      --machine machine.json -o draft.json
    expect 2 "--angle-rates excludes --rate-filter" xcv-model shadow model.json logs \
      --angle-rates --rate-filter 5 -o new/s.json -q
    # A new .h5 in the input log directory (the next run over it failed on it: not a log).
    expect 1 "--traces: logs/st.h5 is inside the log directory logs (logs)" xcv-model shadow \
      model.json logs -o new/s.json --traces logs/st.h5 -q
    expect 1 "-o: machine.json is an input (--machine)" xcv-model build --draft draft.json \
      --machine machine.json -o machine.json
    # Not a regular file: refused at once (a FIFO used to block, /dev/zero to fill the memory).
    expect 1 "/dev/null: not a regular file" xcv-model check /dev/null
    expect 1 "fifo.json: not a regular file" xcv-model check fifo.json
    expect 1 "logs: is a directory" xcv-model check logs
    expect 1 "/dev/null: not a regular file" xcv-model build --draft /dev/null \
      --machine machine.json -o new/m.json
    expect 1 "logs: is a directory" xcv-model build --draft draft.json --machine logs -o new/m.json
    # The machine's errors name the machine file, not the draft.
    expect 1 "bad_com.json: mass_priors.arm.com[0]: must be within +-100 m" xcv-model build \
      --draft draft.json --machine bad_com.json -o new/m.json
    expect 1 "bad_relief.json: hydraulics.main_relief_pressure: must be < 1e+08 Pa" xcv-model \
      build --draft draft.json --machine bad_relief.json -o new/m.json
    # Shadow mode: outputs that name an input, a log that is not one, a bad entry height.
    expect 1 "-o: model.json is an input (model)" xcv-model shadow model.json logs -o model.json
    expect 1 'no dig cycles (kind "dig") in the logs given (excitation.h5:excitation_1 (excitation), ' \
      xcv-model shadow model.json units/excitation.h5 -o new/r.json -q
    expect 1 "cylinder_pressure: the largest reading of the cycle, 3" xcv-model shadow model.json \
      units/bar.h5 -o new/r.json -q
    expect 1 "joint_velocity[:][0] (boom): the rates integrate to 57." xcv-model shadow \
      model.json units/degs.h5 -o new/r.json -q
    expect 1 "--traces: logs/dig_flat_s1.h5 is an input (logs)" xcv-model shadow model.json \
      logs -o new/r.json --traces logs/dig_flat_s1.h5
    expect 1 "machine.json: not an HDF5 file" xcv-model shadow model.json machine.json -o new/r.json
    expect 1 'draft.json: format: "xcv-model-draft" is not xcv-model' xcv-model shadow draft.json \
      logs -o new/r.json
    # --name= is the empty value (CLI11 took the next argument for it: -o was "--machine", and
    # machine.json an extra argument).
    expect 1 "empty output path" xcv-model build --draft draft.json --out= --machine machine.json
    # --list shows the cases --cases picks, with --rounds (it listed the whole suite).
    listed=$(timeout 60 "$tools/xcv-eval" --list --cases rock --rounds 2)
    if [[ $listed != "rock       2 rounds, loam soil: "* || $(wc -l <<< "$listed") -ne 1 ]]; then
      printf 'FAIL: xcv-eval --list --cases rock --rounds 2 printed:\n%s\n' "$listed"
      failures=$((failures + 1))
    fi
    expect 2 "--rounds: must be in [0, 9]" xcv-eval --model model.json -o new/r.json \
      --suite quick --cases flat -q --rounds 2147483647
    expect 2 "--entry-height: 2 is not in [-1, 1]" xcv-model shadow model.json logs \
      -o new/r.json --entry-height 2
    expect 2 "--rate-filter: -1 is not in [0, 50]" xcv-model shadow model.json logs \
      -o new/r.json --rate-filter -1
    # No cycle begins (the tooth is never 1 m below the scan): nothing shadowed, exit 3 (was 0).
    expect 3 "no dig cycle reached Begin" xcv-model shadow model.json logs -o '' --entry-height -1 -q
    ;;
  identify)
    id=(--logs logs/excitation.h5 --machine machine.json -q)
    expect 1 "-o: logs/excitation.h5 is an input (--logs)" xcv-identify "${id[@]}" \
      -o logs/excitation.h5 --report ''
    expect 1 "--report: logs/excitation.h5 is an input (--logs)" xcv-identify "${id[@]}" \
      -o new/d.json --report logs/excitation.h5
    expect 1 "-o: machine.json is an input (--machine)" xcv-identify "${id[@]}" -o machine.json \
      --report ''
    expect 1 "--report: new/x is the same file as -o" xcv-identify "${id[@]}" -o new/x \
      --report new/x
    expect 2 "no output path given" xcv-identify "${id[@]}" -o '' --report ''
    expect 1 "null.json: exists and is not a regular file (a character device)" xcv-identify \
      "${id[@]}" -o new/d.json --report null.json
    expect 1 "logs/excitation.h5: the same file as logs/excitation.h5" xcv-identify \
      --logs logs/excitation.h5 logs/excitation.h5 --machine machine.json -q -o new/d.json \
      --report ''
    expect 2 "--max-iterations: 0 is not > 0" xcv-identify "${id[@]}" -o new/d.json \
      --report '' --max-iterations 0
    expect 2 "--created: garbage is not a UTC time stamp" xcv-identify "${id[@]}" \
      -o new/d.json --report '' --created garbage
    expect 2 "--created: 2026-02-29T00:00:00Z is not a UTC time stamp" xcv-identify "${id[@]}" \
      -o new/d.json --report '' --created 2026-02-29T00:00:00Z
    expect 2 "--max-iterations: 010 is not a plain decimal number" xcv-identify "${id[@]}" \
      -o new/d.json --report '' --max-iterations 010
    expect 2 "--created: 2026-13-01T00:00:00Z is not a UTC time stamp" xcv-identify replay \
      --dynamics dynamics.json --machine machine.json logs/dig_flat_s1.h5 -o new/f.h5 -q \
      --created 2026-13-01T00:00:00Z
    expect 2 "--rate: 1e9 is not in [1, 1000]" xcv-identify "${id[@]}" -o new/d.json \
      --report '' --rate 1e9
    expect 2 "xcv-identify: error: --max-condition: must be in (1, 1e8]" xcv-identify \
      "${id[@]}" -o new/d.json --report '' --max-condition 0
    expect 2 "xcv-identify: error: --max-condition: must be in (1, 1e8]" xcv-identify \
      "${id[@]}" -o new/d.json --report '' --max-condition 1e300
    expect 2 "xcv-identify: error: --loss-scale: must be in (0, 1000]" xcv-identify \
      "${id[@]}" -o new/d.json --report '' --loss-scale 1e300
    expect 2 "--max-saturated: nan is not a finite number" xcv-identify "${id[@]}" \
      -o new/d.json --report '' --max-saturated nan
    expect 2 "--trim: 1e300 is not in [0, 3600]" xcv-identify "${id[@]}" -o new/d.json \
      --report '' --trim 1e300
    expect 2 "--bandwidth: 1e300 is not in [0.16, 159]" xcv-identify replay \
      --dynamics dynamics.json --machine machine.json logs/dig_flat_s1.h5 -o new/f.h5 -q \
      --bandwidth 1e300
    expect 2 "--cutoff: 1e-07 Hz must be in [0.01, sample_rate / 2 = 50 Hz)" xcv-identify \
      "${id[@]}" -o new/d.json --report '' --cutoff 1e-7
    expect 1 "-o: logs/dig_flat_s1.h5 is an input (logs)" xcv-identify replay \
      --dynamics dynamics.json --machine machine.json logs/dig_flat_s1.h5 -o logs/dig_flat_s1.h5 -q
    expect 1 "-o: dynamics.json is an input (--dynamics)" xcv-identify replay \
      --dynamics dynamics.json --machine machine.json logs/dig_flat_s1.h5 -o dynamics.json -q
    expect 1 "-o: logs/f.h5 is inside the log directory logs (logs)" xcv-identify replay \
      --dynamics dynamics.json --machine machine.json logs -o logs/f.h5 -q
    expect 1 "joint_velocity[:][0] (boom): the rates integrate to 57." xcv-identify replay \
      --dynamics dynamics.json --machine machine.json units/degs.h5 -o new/f.h5 -q
    # An unconverged refinement is written with a warning, even with -q (it was silent).
    expect 0 "warning: the Ceres refinement stopped with NO_CONVERGENCE" xcv-identify \
      "${id[@]}" -o "$good/d.json" --report '' --base-parameters --max-iterations 1
    # A dynamics file without a machine record is used, and the user told so.
    expect 0 "dynamics.json: records no machine (an older or hand-made file)" xcv-identify \
      replay --dynamics dynamics.json --machine machine.json logs/dig_flat_s1.h5 -o "$good/f.h5"
    # A directory for the dynamics file is named as one (it was "-o ... inside the log directory").
    expect 1 "logs: is a directory" xcv-identify replay --dynamics logs --machine machine.json \
      logs/dig_flat_s1.h5 -o logs/f.h5 -q
    expect 1 "bad_dynamics.json: parameters.boom.j: 1e+300 is not within +-1e+09" xcv-identify \
      replay --dynamics bad_dynamics.json --machine machine.json logs/dig_flat_s1.h5 \
      -o new/f.h5 -q
    expect 1 "logs/excitation.h5: $long_bucket" xcv-identify --logs logs/excitation.h5 \
      --machine long_bucket.json -q -o new/d.json --report ''
    expect 1 "logs/dig_flat_s1.h5: $long_bucket" xcv-identify replay --dynamics dynamics.json \
      --machine long_bucket.json logs/dig_flat_s1.h5 -o new/f.h5 -q
    expect 1 "identified.json: machine: bucket.length: identified on 1.85, machine" xcv-identify \
      replay --dynamics identified.json --machine long_bucket.json logs/dig_flat_s1.h5 \
      -o new/f.h5 -q
    ;;
  train)
    tr=(logs --machine machine.json -q)
    # Too few demos says how many the held-out cycles took.
    expect 1 "fewer than 2 demos to train on (3 usable dig cycles, 0 skipped, 2 of them held out" \
      xcv-train "${tr[@]}" -o new/t.json --holdout flat_s1_r1 flat_s1_r2
    expect 1 "-o: logs/dig_flat_s1.h5 is an input (logs)" xcv-train "${tr[@]}" \
      -o logs/dig_flat_s1.h5
    expect 1 "--training-set: logs/dig_flat_s1.h5 is an input (logs)" xcv-train "${tr[@]}" \
      -o new/t.json --report '' --training-set logs/dig_flat_s1.h5
    expect 1 "--report: logs/dig_flat_s1.h5 is an input (logs)" xcv-train "${tr[@]}" \
      -o new/t.json --training-set '' --report logs/dig_flat_s1.h5
    expect 1 "-o: machine.json is an input (--machine)" xcv-train "${tr[@]}" -o machine.json
    # Force traces that cannot be read fail before the training (they failed after its epochs:
    # these would take minutes, past the time-out).
    expect 1 "nosuch.h5: cannot open" xcv-train "${tr[@]}" -o new/t.json --forces nosuch.h5 \
      --epochs 100000 --patience 100000
    expect 1 "machine.json: not an HDF5 file" xcv-train "${tr[@]}" -o new/t.json \
      --forces machine.json --epochs 100000 --patience 100000
    expect 1 "--report: new/x is the same file as -o" xcv-train "${tr[@]}" -o new/x \
      --report new/x
    expect 2 "--no-holdout: conflicts with --holdout" xcv-train "${tr[@]}" -o new/t.json \
      --holdout flat_s1_r1 --no-holdout
    out=(-o new/t.json --report '' --training-set '')
    expect 1 '--holdout: no dig cycle "nosuch"' xcv-train "${tr[@]}" "${out[@]}" --holdout nosuch
    expect 1 '--validation: no dig cycle "nosuch"' xcv-train "${tr[@]}" "${out[@]}" \
      --validation nosuch
    expect 1 "--validation: dig_flat_s1.h5:flat_s1_r1 is held out (--holdout)" xcv-train \
      "${tr[@]}" "${out[@]}" --validation flat_s1_r1 --holdout flat_s1_r1
    expect 2 "--cutoff: must be in [0.01, sample_rate / 2) Hz" xcv-train "${tr[@]}" "${out[@]}" \
      --cutoff 1e-7
    expect 2 "--seed: 99999999999999999999999 is not a seed" xcv-train "${tr[@]}" \
      "${out[@]}" --seed 99999999999999999999999
    expect 2 "--seed: 010 is not a seed" xcv-train "${tr[@]}" "${out[@]}" --seed 010  # octal 8
    # The help's range is the one refused ("--lr FLOAT:[0, 1]" refused 0 after parsing).
    expect 2 "--lr: 0 is not in (0, 1]" xcv-train "${tr[@]}" "${out[@]}" --lr 0
    # The options' own checks name the option, not the field ("options:
    # trainer.adam.learning_rate: ..."), and exit 2 like CLI11's refusals.
    expect 2 "--lr: nan is not a finite number" xcv-train "${tr[@]}" "${out[@]}" --lr nan
    expect 2 "xcv-train: error: --epochs: 0 < 1" xcv-train "${tr[@]}" "${out[@]}" --epochs 0
    expect 2 "xcv-train: error: --tau: must be >= 1 s" xcv-train "${tr[@]}" "${out[@]}" --tau 0.5
    expect 2 "xcv-train: error: --c1: must be in [0, 1000]" xcv-train "${tr[@]}" "${out[@]}" \
      --c1 1e300
    expect 2 "--c2: nan is not a finite number" xcv-train "${tr[@]}" "${out[@]}" --c2 nan
    expect 2 '--epochs: "0x10" is not a whole number' xcv-train "${tr[@]}" "${out[@]}" \
      --epochs 0x10
    expect 2 "--lr: 10 is not in (0, 1]" xcv-train "${tr[@]}" "${out[@]}" --lr 10
    expect 2 "--output: empty output path" xcv-train "${tr[@]}" -o ''
    # A log given twice (its cycles trained on and held out at once) or a copy of one.
    expect 1 "logs/dig_flat_s1.h5: the same file as logs/dig_flat_s1.h5" xcv-train \
      "${tr[@]}" logs/dig_flat_s1.h5 "${out[@]}"
    expect 1 "copy_of_flat.h5: the same content as logs/dig_flat_s1.h5" xcv-train \
      "${tr[@]}" copy_of_flat.h5 "${out[@]}"
    expect 1 "logs/dig_flat_s1.h5: $long_bucket" xcv-train logs --machine long_bucket.json -q \
      "${out[@]}"
    ;;
  export)
    ex=(--trajectory model.json --dynamics dynamics.json)
    expect 1 "-o: model.json is an input (--trajectory)" xcv-export "${ex[@]}" -o model.json
    expect 2 "--created: garbage is not a UTC time stamp" xcv-export "${ex[@]}" -o new/m.json \
      --created garbage
    expect 2 "--created: 2026-1-01T00:00:00Z is not a UTC time stamp" xcv-model build \
      --draft draft.json --machine machine.json -o new/m.json --created 2026-1-01T00:00:00Z
    expect 2 "--created: now is not a UTC time stamp" xcv-train logs --machine machine.json -q \
      -o new/t.json --created now
    expect 1 "--header: dynamics.json is an input (--dynamics)" xcv-export "${ex[@]}" \
      -o new/m.json --header dynamics.json
    expect 1 "--header: new/m.json is the same file as -o" xcv-export "${ex[@]}" -o new/m.json \
      --header new/m.json
    expect 2 '--namespace: "int" is not a C++ namespace' xcv-export "${ex[@]}" -o new/m.json \
      --header new/m.h --namespace int
    expect 1 "bad_dynamics.json: parameters.boom.j: 1e+300 is not within +-1e+09" xcv-export \
      --trajectory model.json --dynamics bad_dynamics.json -o new/m.json
    expect 1 "/dev/null: not a regular file" xcv-export --trajectory model.json \
      --dynamics /dev/null -o new/m.json
    # A blind observer (every check passed it, the force limit could never act).
    expect 2 "--observer-bandwidth: 1e-9 is not in [0.16, 159] or 0" xcv-export "${ex[@]}" \
      -o new/m.json --observer-bandwidth 1e-9 --observer-discretisation period_mean
    expect 2 "--observer-bandwidth: 1e300 is not in [0.16, 159] or 0" xcv-export "${ex[@]}" \
      -o new/m.json --observer-bandwidth 1e300
    expect 2 "--namespace requires --header" xcv-export "${ex[@]}" -o new/m.json --namespace x
    expect 2 "--observer-discretisation: bogus not in {tustin,period_mean}" xcv-export \
      "${ex[@]}" -o new/m.json --observer-discretisation bogus
    expect 2 "--tau: 0.5 is not 0 (the model's) or >= 1 s" xcv-export "${ex[@]}" -o new/m.json \
      --tau 0.5
    ;;
  sim)
    sim=(xcv-sim --machine machine.json)
    expect 2 "--sessions: must be >= 1" "${sim[@]}" dataset -o ds --sessions 0
    expect 2 "--sessions: must be >= 1" "${sim[@]}" dataset -o ds --sessions -1
    expect 2 "--excitation-duration: nan is not a finite number" "${sim[@]}" dataset -o ds \
      --excitation-duration nan
    expect 2 "--excitation-duration: must be in" "${sim[@]}" dataset -o ds \
      --excitation-duration 1
    expect 2 '--cycles: "0x10" is not a whole number' "${sim[@]}" excitation --cycles 0x10 \
      -o new/e.h5
    expect 2 '--rock: "7, -1,0.3" is not X,Y,RADIUS' "${sim[@]}" dig --rock "7, -1,0.3" \
      -o new/d.h5
    expect 2 "--excitation-cycles: must be >= 1" "${sim[@]}" dataset -o ds --excitation-cycles 0
    expect 1 "ds2: holds logs this data set would not replace (dig_flat_s2.h5)" "${sim[@]}" \
      dataset -o ds2 --sessions 1
    expect 2 "--rounds: must be >= 1" "${sim[@]}" dig --rounds 0 -o new/d.h5
    expect 2 "--cycles: must be >= 1" "${sim[@]}" excitation --cycles 0 -o new/e.h5
    expect 2 "--seed: -1 is not a seed" "${sim[@]}" dig --seed -1 -o new/d.h5
    # Obstacles out of bounds, refused before the simulation (a 100 m pipe made the physics
    # unstable, a 5 m rock failed its own log's joint-limit check after the round).
    expect 2 '--pipe: "6.5,-1,100" is not X,Y,RADIUS [m]' "${sim[@]}" dig --pipe 6.5,-1,100 \
      -o new/d.h5
    expect 2 '--rock: "1e9,0,0.3" is not X,Y,RADIUS [m]' "${sim[@]}" dig --rock 1e9,0,0.3 \
      -o new/d.h5
    # --machine after the subcommand is the tool's option too (it was not expected there).
    expect 2 "--rounds: must be >= 1" xcv-sim dig --machine machine.json --rounds 0 -o new/d.h5
    # Counts that ran for hours before writing anything.
    # ... and counts and seeds whose cycles would share their noise (the derived seeds aliased:
    # operator 1's round 11 was operator 2's round 1; seeds from 1.8e15 wrapped).
    expect 2 "--sessions: must be <= 99" "${sim[@]}" dataset -o ds --sessions 100
    expect 2 "--rounds: must be <= 9" "${sim[@]}" dig --rounds 10 -o new/d.h5
    expect 2 "--rounds: must be <= 9" "${sim[@]}" dig --rounds 2147483647 -o new/d.h5
    expect 2 "--excitation-cycles: must be <= 99" "${sim[@]}" dataset -o ds \
      --excitation-cycles 100
    expect 2 "--cycles: must be <= 99" "${sim[@]}" excitation --cycles 100 -o new/e.h5
    expect 2 "--seed: must be <= 999999999999999" "${sim[@]}" dig --seed 1000000000000000 \
      -o new/d.h5
    expect 2 "--operator: 0 is not in [1, 99]" "${sim[@]}" dig --operator 0 -o new/d.h5
    expect 2 "--operator: -1 is not in [1, 99]" "${sim[@]}" dig --operator -1 -o new/d.h5
    # Degrees (--slope 89 was refused as "must be within +-1.2 rad"), and a bounded pit.
    expect 2 "--slope: 89 is not in [-68, 68]" "${sim[@]}" dig --slope 89 -o new/d.h5
    expect 2 "--pit: 1e300 is not in [0, 5]" "${sim[@]}" dig --pit 1e300 -o new/d.h5
    expect 1 "-o: machine.json is an input (--machine)" "${sim[@]}" dig -o machine.json
    expect 1 "bad_mass.json: mass_priors.boom.mass: must be < 1e+06 kg" xcv-sim \
      --machine bad_mass.json dig -o new/d.h5
    ;;
  *)
    echo "unknown group $group"
    exit 2
    ;;
esac

# Every tool of the group: an unknown option is a bad command line (2, whatever CLI11's own
# code), --help exits 0.
case $group in
  eval) group_tools=(xcv-eval) ;;
  rollout) group_tools=(xcv-rollout) ;;
  model) group_tools=(xcv-model) ;;
  identify) group_tools=(xcv-identify) ;;
  train) group_tools=(xcv-train) ;;
  export) group_tools=(xcv-export) ;;
  sim) group_tools=(xcv-sim) ;;
esac
for tool in "${group_tools[@]}"; do
  expect 2 "Run with --help for more information" "$tool" --no-such-option
  expect 0 "Usage:" "$tool" --help
done

# The inputs as they were, and no file written.
if ! md5sum --quiet -c "$sums"; then
  echo "FAIL: an input was changed"
  failures=$((failures + 1))
fi
if [[ $(find . -type f | sort | xargs md5sum) != "$(cat "$sums")" ]]; then
  echo "FAIL: files were written:"
  find . -type f | sort
  failures=$((failures + 1))
fi
# Nor directories: a failed run removes the empty ones it created for its outputs (it left
# new/, new/a ... standing).
if [[ $(find . -type d | sort) != "$dirs_before" ]]; then
  echo "FAIL: directories were left:"
  diff <(echo "$dirs_before") <(find . -type d | sort)
  failures=$((failures + 1))
fi
echo "$failures failure(s)"
[[ $failures -eq 0 ]]
