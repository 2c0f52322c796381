#!/usr/bin/python3
"""Plot one cycle of an xcv-log v1 file (docs/log_schema.md) to PNG: the bucket-tooth path in
the digging plane over the LiDAR scan (points with |z| < 0.8 m) and the true terrain profile,
joint angles, cylinder pressures, and the soil force (ground truth, if present).

The tooth path is computed from the logged joint angles with the machine config's link lengths
(forward kinematics, as in libxcv): the config the log records (root attribute machine_config),
or --machine for a log without one; a --machine that differs from the recorded one (its name,
or a number but the mass priors, beyond 1e-9 relative) is refused, as the C++ log reader
refuses it. -o's directory is created if missing.

Usage: plot_log.py LOG.h5 [--cycle ID] [-o out.png] [--machine data/machine_dx380lc.json]
"""
import argparse
import json
import os
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _xcv_py import save_figure  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHANNELS = ["boom head", "boom rod", "arm head", "arm rod", "bucket head", "bucket rod"]


def tooth_path(theta, machine):
    p1 = np.array(machine["boom"]["foot_pivot"])
    l1, l2, l3 = machine["boom"]["length"], machine["arm"]["length"], machine["bucket"]["length"]
    c, s = np.cos(theta), np.sin(theta)
    x = p1[0] + l1 * c[:, 0] + l2 * c[:, 1] + l3 * c[:, 2]
    y = p1[1] + l1 * s[:, 0] + l2 * s[:, 1] + l3 * s[:, 2]
    return x, y


GEOMETRY = [("boom", "foot_pivot"), ("boom", "length"), ("arm", "length"), ("bucket", "length")]


def geometry(machine, source):
    """The fields the tooth path uses; exits naming `source` if it is not a machine config."""
    try:
        return {"%s.%s" % k: machine[k[0]][k[1]] for k in GEOMETRY}
    except (KeyError, TypeError) as e:
        sys.exit("plot_log: %s: not a machine config (no %s)" % (source, e))


def numbers(value, path=""):
    """Every number of a machine config by field path, without mass_priors and sources (what
    the C++ log reader compares, CheckRecordedMachine)."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if k not in ("mass_priors", "sources"):
                out.update(numbers(v, path + "." + k if path else k))
        return out
    if isinstance(value, list):
        out = {}
        for i, v in enumerate(value):
            out.update(numbers(v, "%s[%d]" % (path, i)))
        return out
    return {path: value} if isinstance(value, (int, float)) else {}


def first_difference(recorded, machine):
    """As CheckRecordedMachine: the name, then each number within 1e-9 relative."""
    if recorded.get("name") != machine.get("name"):
        return "name", recorded.get("name"), machine.get("name")
    a, b = numbers(recorded), numbers(machine)
    for k in a:
        if k not in b or abs(a[k] - b[k]) > 1e-9 * max(abs(a[k]), abs(b[k])):
            return k, a[k], b.get(k)
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("log")
    ap.add_argument("--cycle", help="cycle id (default: the first)")
    ap.add_argument("-o", "--out", help="PNG to write (default: LOG_<cycle>.png)")
    ap.add_argument("--machine", help="machine config (JSON) for a log that records none "
                    "(default then: data/machine_dx380lc.json)")
    args = ap.parse_args()
    try:
        f = h5py.File(args.log, "r")
    except OSError as e:
        sys.exit("plot_log: %s: %s" % (args.log, e))
    with f:
        if f.attrs.get("schema") not in ("xcv-log", b"xcv-log"):
            sys.exit("plot_log: %s: not an xcv-log file" % args.log)
        recorded = f.attrs.get("machine_config")
        if isinstance(recorded, bytes):
            recorded = recorded.decode()
        try:
            recorded = json.loads(recorded) if recorded is not None else None
        except ValueError as e:
            sys.exit("plot_log: %s: machine_config: %s" % (args.log, e))
        machine_path = args.machine or (None if recorded is not None else
                                        os.path.join(ROOT, "data", "machine_dx380lc.json"))
        machine = recorded
        if machine_path is not None:
            try:
                with open(machine_path) as m:
                    machine = json.load(m)
            except (OSError, ValueError) as e:
                sys.exit("plot_log: %s: %s" % (machine_path, e))
        geometry(machine, machine_path or args.log + ": machine_config")
        if recorded is not None and machine_path is not None:
            d = first_difference(recorded, machine)
            if d is not None:
                sys.exit("plot_log: %s: machine_config: %s: the log was recorded with "
                         "%s, %s has %s" % (args.log, d[0], d[1], machine_path, d[2]))
        ids = list(f["cycles"].keys())
        cid = args.cycle or ids[0]
        if cid not in f["cycles"]:
            sys.exit("plot_log: %s: no cycle %r (cycles: %s)" % (args.log, cid, ", ".join(ids)))
        g = f["cycles"][cid]
        t = g["time"][:]
        th = g["joint_angle"][:]
        pr = g["cylinder_pressure"][:]
        scan = g["terrain_scan"][:] if "terrain_scan" in g else None
        truth = g["truth"] if "truth" in g else None
        force = truth["soil_force"][:] if truth is not None and "soil_force" in truth else None
        prof = ((truth["terrain_profile_x"][:], truth["terrain_profile_y"][:])
                if truth is not None and "terrain_profile_x" in truth else None)
        mass = truth["bucket_soil_mass"][:] if truth is not None and "bucket_soil_mass" in truth else None
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in g.attrs.items()}

    x, y = tooth_path(th, machine)
    fig = plt.figure(figsize=(14, 8))
    ax = fig.add_subplot(1, 2, 1)
    if scan is not None and len(scan):
        sel = np.abs(scan[:, 2]) < 0.8
        ax.plot(scan[sel, 0], scan[sel, 1], ".", ms=1.5, color="0.6", label="LiDAR scan, |z| < 0.8 m")
    if prof is not None:
        ax.plot(prof[0], prof[1], "-", color="saddlebrown", lw=1, label="true profile before")
    ax.plot(x, y, "-", color="C0", lw=2, label="tooth (FK of logged angles)")
    ax.plot(x[0], y[0], "o", color="gold", mec="k", ms=10, label="start")
    ax.set_xlim(2, 12)
    ax.set_ylim(-3, 6)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("%s: %s, round %s, %s" % (cid, attrs.get("terrain"), attrs.get("round"),
                                          attrs.get("operator")))
    ax2 = fig.add_subplot(3, 2, 2)
    for j, n in enumerate(["boom", "arm", "bucket"]):
        ax2.plot(t, np.degrees(th[:, j]), label=n)
    ax2.set_ylabel("joint angle [deg]")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    ax3 = fig.add_subplot(3, 2, 4, sharex=ax2)
    for c in range(6):
        ax3.plot(t, pr[:, c] / 1e6, lw=1, label=CHANNELS[c])
    ax3.set_ylabel("pressure [MPa]")
    ax3.legend(fontsize=7, ncol=3)
    ax3.grid(alpha=0.3)
    ax4 = fig.add_subplot(3, 2, 6, sharex=ax2)
    if force is not None:
        ax4.plot(t, np.hypot(force[:, 0], force[:, 1]) / 1e5, label="|F| / 1e5 N (truth)")
    if mass is not None:
        ax4.plot(t, mass / 1e3, label="soil in bucket [t]")
    ax4.set_xlabel("t [s]")
    ax4.legend(fontsize=8)
    ax4.grid(alpha=0.3)
    out = args.out or os.path.splitext(args.log)[0] + "_" + cid + ".png"
    fig.tight_layout()
    save_figure(fig, out, dpi=90)


if __name__ == "__main__":
    main()
