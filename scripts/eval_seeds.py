#!/usr/bin/python3
"""Closed-loop figures over several network seeds: how much of a difference is the seed.

  scripts/eval_seeds.py [--seeds 1,2,3] [--c1 60] [--out out/seeds] [--train-arg=--x ...]
                        [--eval-arg=--bucket-rule ...]

For every seed it trains the trajectory model on data/logs with the main job's force traces
(xcv-train --forces out/forces.h5 --seed S), exports it with the main job's dynamics
(out/dynamics.json) and runs the default suite (xcv-eval). Run `bash scripts/run.sh` first: it
builds the tools (build/release) and writes those two inputs. It then prints, per case, the
modulated peak / F_th, the excess ratio and the mean fill as median [min, max] over the seeds,
and the missed targets per seed; <out>/summary.json holds the same numbers for a plot script
(an infinite excess ratio, no modulated excess, is inf in the table and null in the file, as in
the eval reports; a median over seeds counts it). Every output goes to <out>/seed<S>/ (--out
from the current directory); the tools run from the repository's root.
The single-seed suite moves by 0.1-0.9 F_th per case with the seed (docs/evaluation.md): compare
planner changes on these medians, not on one network.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _xcv_py import atomic_write_text, repo_root  # noqa: E402


def run(cmd, log, cwd):
    with open(log, "w") as f:
        p = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=cwd)
    if p.returncode != 0:
        sys.exit(f"eval_seeds.py: {' '.join(cmd)} failed (exit {p.returncode}); see {log}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--seeds", default="1,2,3", help="comma-separated network seeds")
    ap.add_argument("--c1", default="60", help="coupling gain of the models (the main job's)")
    ap.add_argument("--out", default="out/seeds", help="directory for models, reports, logs")
    ap.add_argument("--train-arg", action="append", default=[],
                    help="extra xcv-train argument (repeat; e.g. --train-arg=--bucket-knots=0)")
    ap.add_argument("--eval-arg", action="append", default=[],
                    help="extra xcv-eval argument (repeat; e.g. --eval-arg=--bucket-rule)")
    args = ap.parse_args()
    root = repo_root()
    tools = os.path.join(os.environ.get("XCV_BUILD_ROOT", os.path.join(root, "build")),
                         "release", "tools")
    out = os.path.join(root, os.environ.get("XCV_OUT", "out"))  # as scripts/run.sh, from the root
    forces = os.path.join(out, "forces.h5")
    dynamics = os.path.join(out, "dynamics.json")
    for need in (os.path.join(tools, "xcv-train"), forces, dynamics):
        if not os.path.exists(need):
            sys.exit(f"eval_seeds.py: {need} is missing: run `bash scripts/run.sh` first")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        sys.exit(f"eval_seeds.py: --seeds: not a list of integers: {args.seeds!r}")
    if not seeds:
        sys.exit("eval_seeds.py: --seeds: empty")
    # --out from the caller's directory; the tools run from the root, where their defaults
    # (the machine config, data/logs) are.
    args.out = os.path.abspath(args.out)
    os.makedirs(args.out, exist_ok=True)

    reports = {}
    for seed in seeds:
        d = os.path.join(args.out, f"seed{seed}")
        os.makedirs(d, exist_ok=True)
        print(f"== seed {seed}: train, export, evaluate ({d})", flush=True)
        traj, model, report = (os.path.join(d, n) for n in
                               ("trajectory.json", "model.json", "eval_report.json"))
        # Every output in the seed's directory (the training set went to out/training_set.h5,
        # replacing the main job's).
        run([os.path.join(tools, "xcv-train"), os.path.join(root, "data", "logs"), "--forces",
             forces, "--c1", args.c1, "--seed", str(seed), "-o", traj, "--report",
             os.path.join(d, "train_report.json"), "--training-set",
             os.path.join(d, "training_set.h5")] + args.train_arg,
            os.path.join(d, "train.log"), root)
        run([os.path.join(tools, "xcv-export"), "--trajectory", traj, "--dynamics", dynamics,
             "-o", model], os.path.join(d, "export.log"), root)
        run([os.path.join(tools, "xcv-eval"), "--model", model, "-q", "-o", report]
            + args.eval_arg, os.path.join(d, "eval.log"), root)
        with open(report) as f:
            reports[seed] = json.load(f)

    def per_case(seed):
        out = {}
        for c in reports[seed]["cases"]:
            m = c["modulated"]
            # The report writes an infinite ratio (no modulated excess) as null.
            ratio = c["excess_ratio"]
            out[c["name"]] = {"peak_ratio": m["peak_ratio"],
                              "excess_ratio": math.inf if ratio is None else ratio,
                              "fill": m["mean_fill"]}
        return out

    cases = {s: per_case(s) for s in seeds}
    names = list(cases[seeds[0]].keys())
    summary = {"format": "xcv-eval-seeds", "version": 1, "seeds": seeds, "c1": args.c1,
               "train_args": args.train_arg, "eval_args": args.eval_arg, "cases": {},
               "missed": {}}

    def stat(vals):  # inf counts (no modulated excess: the best seeds), as in the reports
        vals = [v for v in vals if v is not None]  # a non-finite peak or fill (none so far)
        if not vals:
            return None
        return {"median": statistics.median(vals), "min": min(vals), "max": max(vals)}

    def as_json(row):  # inf as null, the eval report's convention (JSON has no inf)
        return {k: (None if v is None else
                    {q: (None if math.isinf(x) else x) for q, x in v.items()})
                for k, v in row.items()}

    print(f"\nmodulated, median [min, max] over seeds {args.seeds}")
    print(f"{'case':9s} {'peak / F_th':>22s} {'excess ratio':>22s} {'fill [%]':>20s}")
    for name in names:
        row = {k: stat([cases[s][name][k] for s in seeds if name in cases[s]])
               for k in ("peak_ratio", "excess_ratio", "fill")}
        summary["cases"][name] = as_json(row)

        def fmt(r, scale=1.0, digits=2):
            if r is None:
                return "-"
            return (f"{r['median'] * scale:.{digits}f} [{r['min'] * scale:.{digits}f}, "
                    f"{r['max'] * scale:.{digits}f}]")

        print(f"{name:9s} {fmt(row['peak_ratio']):>22s} {fmt(row['excess_ratio']):>22s} "
              f"{fmt(row['fill'], 100.0, 0):>20s}")
    for s in seeds:
        t = reports[s].get("targets", [])
        missed = [f"{k['case']} {k['target']}" for k in t if not k.get("pass", True)]
        summary["missed"][str(s)] = missed
        print(f"seed {s}: {len(missed)} of {len(t)} checks missed")
    path = os.path.join(args.out, "summary.json")
    atomic_write_text(path, json.dumps(summary, indent=1) + "\n")
    print("wrote", path)


if __name__ == "__main__":
    main()
