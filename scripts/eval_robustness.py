#!/usr/bin/python3
"""Closed-loop figures of one model against a slower or miscalibrated machine.

  scripts/eval_robustness.py [--model models/dx380lc.json] [--out out/robustness]
                             [--sweep command-delay=0,0.01,0.02,0.05] [--sweep valve-lag=...]
                             [--jobs 2] [--eval-arg=--tau=12 ...]

Each --sweep OPTION=V1,V2,... runs the default suite (xcv-eval) once per value with
`--OPTION V` (any xcv-eval option that takes a number: command-delay, valve-lag,
pressure-offset, angle-offset, pressure-noise, ...). Without --sweep: command-delay 0-0.05 s,
valve-lag 0.02-0.1 s, pressure-offset 0.1-1 MPa, angle-offset 0.002-0.02 rad, each beside the
baseline. --eval-arg adds an xcv-eval argument to every run, the baseline's too (e.g.
--eval-arg=--tau=12: the same sweeps for a slower dig). Prints per run the checks missed, the modulated peak / F_th of every clean case above
1.15 (and the highest clean one), the training terrains' fill and the payload weighing of the
clean cases (windows weighed, refused for a side force, median / worst error of the weighed); <out>/summary.json holds the same for a
plot script, <out>/<option>_<value>/eval_report.json the reports. Needs the tools built
(`bash scripts/run.sh` builds them). docs/evaluation.md, "Command delay", "Valve lag",
"Pressure sensor offsets" and "IMU angle offsets", quote these figures.
"""

import argparse
import concurrent.futures
import json
import os
import statistics
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _xcv_py import atomic_write_text, repo_root  # noqa: E402

DEFAULT_SWEEPS = ["command-delay=0.01,0.02,0.05", "valve-lag=0.02,0.05,0.1",
                  "pressure-offset=1e5,3e5,1e6", "angle-offset=0.002,0.005,0.01,0.02"]


def parse_sweep(text):
    option, sep, values = text.partition("=")
    if not sep or not option or not values:
        sys.exit(f"eval_robustness.py: --sweep: expected OPTION=V1,V2,..., got {text!r}")
    try:  # (as written, for xcv-eval: "--rounds 1", not "1.0"; as a number, for the summary)
        vals = [(v.strip(), float(v)) for v in values.split(",") if v.strip()]
    except ValueError:
        sys.exit(f"eval_robustness.py: --sweep {option}: not a list of numbers: {values!r}")
    if not vals:
        sys.exit(f"eval_robustness.py: --sweep {option}: no values")
    return option.lstrip("-"), vals


def evaluate(tools, model, out_dir, option, value, extra):
    """Runs the suite with --option value (none for the baseline; value = (text, number)) and
    the `extra` arguments; returns the report."""
    d = os.path.join(out_dir, "baseline" if option is None else f"{option}_{value[1]:g}")
    os.makedirs(d, exist_ok=True)
    report = os.path.join(d, "eval_report.json")
    cmd = [os.path.join(tools, "xcv-eval"), "--model", model, "-q", "-o", report] + extra
    if option is not None:
        cmd += [f"--{option}", value[0]]
    log = os.path.join(d, "eval.log")
    with open(log, "w") as f:
        p = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)
    if p.returncode != 0:
        sys.exit(f"eval_robustness.py: {' '.join(cmd)} failed (exit {p.returncode}); see {log}")
    with open(report) as f:
        return json.load(f)


def summarise(report):
    peaks, fills, errors = {}, {}, []
    weighed = refused = windows = 0
    for c in report["cases"]:
        m = c["modulated"]
        if c["clean"]:
            peaks[c["name"]] = m["peak_ratio"]
            for mode in ("nominal", "modulated"):
                for r in c[mode]["rounds"]:
                    if not r.get("begun", True):
                        continue
                    windows += 1
                    if r.get("payload_ready"):
                        weighed += 1
                        errors.append(abs(r["payload_weighed"] - r["payload_true"]))
                    elif r.get("payload_contact"):
                        refused += 1
        if c["training_like"]:
            fills[c["name"]] = m["mean_fill"]
    missed = [f"{k['case']} {k['target']}" for k in report.get("targets", [])
              if not k.get("pass", True)]
    return {"missed": missed, "checks": len(report.get("targets", [])), "clean_peaks": peaks,
            "training_fill": fills,
            "payload": {"windows": windows, "weighed": weighed, "refused_side_force": refused,
                        "median_error_kg": statistics.median(errors) if errors else None,
                        "worst_error_kg": max(errors) if errors else None}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--model", default="models/dx380lc.json", help="model file to evaluate")
    ap.add_argument("--out", default="out/robustness", help="directory for reports and logs")
    ap.add_argument("--sweep", action="append", default=[],
                    help="OPTION=V1,V2,...: an xcv-eval option and its values (repeat)")
    ap.add_argument("--eval-arg", action="append", default=[],
                    help="extra xcv-eval argument for every run (repeat; e.g. --eval-arg=--tau=12)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="suites run at once (each is single-threaded)")
    args = ap.parse_args()
    root = repo_root()
    tools = os.path.join(os.environ.get("XCV_BUILD_ROOT", os.path.join(root, "build")),
                         "release", "tools")
    if not os.path.exists(os.path.join(tools, "xcv-eval")):
        sys.exit(f"eval_robustness.py: {tools}/xcv-eval is missing: run `bash scripts/run.sh` "
                 "first")
    if not os.path.isfile(args.model):
        sys.exit(f"eval_robustness.py: --model: {args.model}: no such file")
    if args.jobs < 1:
        sys.exit("eval_robustness.py: --jobs: must be >= 1")
    runs = [(None, None)]
    for text in args.sweep or DEFAULT_SWEEPS:
        option, vals = parse_sweep(text)
        runs += [(option, v) for v in vals]
    os.makedirs(args.out, exist_ok=True)
    print(f"eval_robustness.py: {len(runs)} suites of {args.model}, {args.jobs} at a time",
          flush=True)
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(evaluate, tools, args.model, args.out, o, v, args.eval_arg)
                   for o, v in runs]
        reports = [f.result() for f in futures]

    summary = {"format": "xcv-eval-robustness", "version": 1, "model": args.model,
               "eval_args": args.eval_arg, "runs": []}
    print(f"\n{'run':24s} {'missed':>7s}  {'clean peaks > 1.15 (highest)':40s} "
          f"{'fill (training)':18s} payload: weighed / refused / median, worst err [kg]")
    for (option, value), report in zip(runs, reports):
        s = summarise(report)
        s.update({"option": option, "value": None if value is None else value[1]})
        summary["runs"].append(s)
        name = "baseline" if option is None else f"{option} {value[1]:g}"
        over = [f"{n} {p:.2f}" for n, p in s["clean_peaks"].items() if p > 1.15]
        top = max(s["clean_peaks"].items(), key=lambda kv: kv[1], default=None)
        peaks = ", ".join(over) if over else "none"
        if top is not None:
            peaks += f" ({top[0]} {top[1]:.2f})"
        fill = " / ".join(f"{100 * f:.0f}" for f in s["training_fill"].values())
        p = s["payload"]
        err = ("-" if p["median_error_kg"] is None
               else f"{p['median_error_kg']:.0f}, {p['worst_error_kg']:.0f}")
        print(f"{name:24s} {len(s['missed']):3d}/{s['checks']:<3d}  {peaks:40s} {fill:18s} "
              f"{p['weighed']} / {p['refused_side_force']} of {p['windows']} / {err}")
    path = os.path.join(args.out, "summary.json")
    atomic_write_text(path, json.dumps(summary, indent=1) + "\n")
    print("wrote", path)


if __name__ == "__main__":
    main()
