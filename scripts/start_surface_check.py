#!/usr/bin/python3
"""Would a start-point model on the scanned surface beat the affine p0(T)? (docs/training.md)

Reads the training set that xcv-train writes (HDF5 "xcv-training-set" v1) and prints, per demo
and per role:
  - y0 - s(x0): the expert's start height against the trench profile s at the expert's start x
    (linear between bins, the end bins' heights beyond the ends, as the segmentation uses it);
  - the start error |p0 - tip(0)| of three start models, all fitted on the train and validation
    demos like FitStartModel (least squares in (1, slope, depth), ridge 1e-6 on slope and depth):
      affine    p0 = C (1, slope, depth)                          (what xcv-train ships)
      surface   x = C[0] (1, slope, depth), y = s(x) + o (1, slope, depth), o fitted on the
                residual y0 - s(x)
      project   the affine p0 moved to the nearest point of the profile polyline
  - the local gradient of the profile at the expert's start, which turns an x error into a y error
    on the surface model.
The affine column reproduces the report's start_error_m.

Usage: scripts/start_surface_check.py [out/training_set.h5]
"""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _xcv_py import open_traces  # noqa: E402

RIDGE = 1e-6


def load(path):
    demos = []
    with open_traces(path, "xcv-training-set", "start_surface_check.py") as f:
        for key in sorted(f["demos"].keys(), key=int):
            g = f["demos"][key]
            role = g.attrs["role"]
            role = role.decode() if isinstance(role, bytes) else str(role)
            demos.append({
                "role": role,
                "a": np.array([1.0, float(g.attrs["slope"]), float(g.attrs["depth"])]),
                "p": g["tip"][0, :].astype(float),
                "px": g["profile_x"][()].ravel(),
                "py": g["profile_y"][()].ravel(),
            })
    return demos


def fit(demos, targets):
    a = np.array([d["a"] for d in demos])
    return np.linalg.solve(a.T @ a + np.diag([0.0, RIDGE, RIDGE]), a.T @ np.asarray(targets))


def surface(d, x):
    return float(np.interp(x, d["px"], d["py"]))


def project(d, p):
    best, best_dist = None, np.inf
    for i in range(len(d["px"]) - 1):
        a = np.array([d["px"][i], d["py"][i]])
        b = np.array([d["px"][i + 1], d["py"][i + 1]])
        u = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0.0, 1.0)
        q = a + u * (b - a)
        if np.linalg.norm(q - p) < best_dist:
            best, best_dist = q, np.linalg.norm(q - p)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("training_set", nargs="?", default="out/training_set.h5")
    args = ap.parse_args()
    if not os.path.isfile(args.training_set):
        sys.exit(f"start_surface_check.py: {args.training_set}: no such file (run xcv-train "
                 "first)")
    demos = load(args.training_set)
    fitted = [d for d in demos if d["role"] != "held_out"]
    c = fit(fitted, [d["p"] for d in fitted])
    for d in demos:
        d["affine"] = d["a"] @ c
    o = fit(fitted, [d["p"][1] - surface(d, d["affine"][0]) for d in fitted])
    print("demo role        x0 [m]  y0-s(x0)  ds/dx   dx aff   dy aff  dy surf  "
          "|e| aff  surf  proj")
    for i, d in enumerate(demos):
        x0, y0 = d["p"]
        aff = d["affine"]
        surf = np.array([aff[0], surface(d, aff[0]) + d["a"] @ o])
        proj = project(d, aff)
        grad = (surface(d, x0 + 0.1) - surface(d, x0 - 0.1)) / 0.2
        d["on_surface"] = y0 - surface(d, x0)
        d["errors"] = [np.linalg.norm(m - d["p"]) for m in (aff, surf, proj)]
        d["dy"] = [aff[1] - y0, surf[1] - y0]
        print(f"{i:4d} {d['role']:10s} {x0:7.3f} {d['on_surface']:+8.4f} {grad:+6.2f} "
              f"{aff[0] - x0:+8.3f} {d['dy'][0]:+8.3f} {d['dy'][1]:+8.3f} "
              f"{d['errors'][0]:8.3f} {d['errors'][1]:5.3f} {d['errors'][2]:5.3f}")
    on = np.array([d["on_surface"] for d in demos])
    print(f"\ny0 - s(x0) over all {len(demos)} demos: RMS {np.sqrt(np.mean(on ** 2)):.4f} m, "
          f"max {np.max(np.abs(on)):.4f} m")
    print(f"surface offset o = {np.round(o, 4)} (1, slope, depth) [m]")
    print("role        n   mean start error affine / surface / project [m]   RMS y error affine / "
          "surface [m]")
    for role in ("train", "validation", "held_out"):
        sel = [d for d in demos if d["role"] == role]
        if not sel:
            continue
        e = np.mean([d["errors"] for d in sel], axis=0)
        dy = np.sqrt(np.mean([np.square(d["dy"]) for d in sel], axis=0))
        print(f"{role:10s} {len(sel):2d}   {e[0]:.4f} / {e[1]:.4f} / {e[2]:.4f}"
              f"                         {dy[0]:.4f} / {dy[1]:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
