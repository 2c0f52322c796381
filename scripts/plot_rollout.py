#!/usr/bin/python3
"""Plot a rollout CSV written by the xcv C++ rollout demo as a PNG.

Input: a header line, then one row per step. Columns are looked up by name; extra columns are
ignored and lines starting with '#' are skipped. Used if present (SI units, angles in rad):
  step, t, s, px, py, phi, theta_boom, theta_arm, theta_bucket, len_boom, len_arm, len_bucket,
  p2x, p2y, p3x, p3y   (arm and bucket pivot positions, frame O)
t, px and py are required.

Output: left, the bucket-tip path in x-y (equal axes) with start and end/goal markers and, if the
pivot columns are there, the linkage polyline P1 (--boom-pivot) -> P2 -> P3 -> tip at
--instants instants; right, joint angles [deg] and cylinder lengths [m] against time.
"""

import argparse
import csv
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _xcv_py as xp  # noqa: E402

ANGLES = (("theta_boom", "boom"), ("theta_arm", "arm"), ("theta_bucket", "bucket"),
          ("phi", "phi (bucket angle)"))
LENGTHS = (("len_boom", "boom cyl."), ("len_arm", "arm cyl."), ("len_bucket", "bucket cyl."))


class CsvError(Exception):
    pass


TEXT_COLUMNS = {"ik_status"}  # per-step status words written by xcv-rollout


def read_rollout(path):
    """{column name: float array}; raises CsvError naming the file, line and column."""
    try:
        f = open(path, newline="")
    except OSError as e:
        raise CsvError("%s: cannot open: %s" % (path, e.strerror))
    with f:
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(f))
                if r and not r[0].lstrip().startswith("#") and any(c.strip() for c in r)]
    if not rows:
        raise CsvError("%s: no header line" % path)
    hdr_line, header = rows[0]
    names = [h.strip() for h in header]
    for req in ("t", "px", "py"):
        if req not in names:
            raise CsvError("%s:%d: header has no '%s' column (columns: %s)"
                           % (path, hdr_line, req, ", ".join(names)))
    if len(rows) < 2:
        raise CsvError("%s: header but no data rows" % path)
    cols = {n: [] for n in names if n}
    for line, r in rows[1:]:
        if len(r) < len(names):
            raise CsvError("%s:%d: %d fields, header has %d" % (path, line, len(r), len(names)))
        for n, v in zip(names, r):
            if not n:
                continue
            if n in TEXT_COLUMNS:
                cols[n].append(v.strip())
                continue
            try:
                cols[n].append(float(v))
            except ValueError:
                raise CsvError("%s:%d: column '%s': not a number: %r" % (path, line, n, v))
    return {n: np.asarray(v) for n, v in cols.items()}


def parse_xy(text):
    try:
        x, y = (float(v) for v in text.split(","))
        return x, y
    except ValueError:
        raise argparse.ArgumentTypeError("expected X,Y (two numbers), got %r" % text)


def main():
    ap = argparse.ArgumentParser(
        description="Draw the bucket-tip path, linkage and joint/cylinder histories of an xcv "
                    "rollout CSV into a PNG.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("csv", help="rollout CSV (header: step,t,s,px,py,phi,theta_boom,...)")
    ap.add_argument("-o", "--output", help="PNG to write (default: CSV path with .png)")
    ap.add_argument("--title", help="figure title (default: the CSV file name)")
    ap.add_argument("--boom-pivot", type=parse_xy, default=(0.45, 2.05), metavar="X,Y",
                    help="boom foot pivot P1 in frame O [m]")
    ap.add_argument("--goal", type=parse_xy, metavar="X,Y",
                    help="planned goal to mark (default: mark the last tip position as end)")
    ap.add_argument("--instants", type=int, default=6,
                    help="number of instants at which the linkage is drawn")
    ap.add_argument("--dpi", type=int, default=110)
    args = ap.parse_args()

    try:
        d = read_rollout(args.csv)
    except CsvError as e:
        sys.exit("plot_rollout: %s" % e)
    out = args.output or os.path.splitext(args.csv)[0] + ".png"

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, px, py = d["t"], d["px"], d["py"]
    n = len(t)
    fig = plt.figure(figsize=(13, 6.5))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1.0])
    ax = fig.add_subplot(gs[:, 0])
    ax.axhline(0.0, color="#8a6d3b", lw=0.8, alpha=0.6)
    ax.plot(px, py, color="C0", lw=2, label="bucket tip")

    have_links = all(k in d for k in ("p2x", "p2y", "p3x", "p3y"))
    if have_links and args.instants > 0:
        idx = np.unique(np.linspace(0, n - 1, max(args.instants, 1)).round().astype(int))
        cmap = plt.get_cmap("plasma")
        p1 = (d["p1x"][0], d["p1y"][0]) if "p1x" in d and "p1y" in d else args.boom_pivot
        for j, k in enumerate(idx):
            c = cmap(0.85 * j / max(1, len(idx) - 1))
            xs = [p1[0], d["p2x"][k], d["p3x"][k], px[k]]
            ys = [p1[1], d["p2y"][k], d["p3y"][k], py[k]]
            ax.plot(xs, ys, "-o", color=c, lw=1.5, ms=3.5, alpha=0.85,
                    label="t = %.2f s" % t[k])
        ax.plot(*p1, "ks", ms=7, label="boom pivot P1")
    if "ik_status" in d:
        bad = np.array([v != "ok" for v in d["ik_status"]])
        if bad.any():
            ax.plot(px[bad], py[bad], "x", color="red", ms=5,
                    label="not reachable (%d)" % int(bad.sum()), zorder=4)
    ax.plot(px[0], py[0], "o", color="gold", mec="k", ms=11, label="start", zorder=5)
    if args.goal:
        ax.plot(*args.goal, "*", color="crimson", ms=15, label="goal", zorder=5)
        ax.plot(px[-1], py[-1], "x", color="k", ms=8, label="end", zorder=5)
    else:
        ax.plot(px[-1], py[-1], "*", color="crimson", ms=15, label="end", zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title("tip path" + ("" if have_links else " (no p2x/p2y/p3x/p3y: linkage not drawn)"),
                 fontsize=10)

    ax1 = fig.add_subplot(gs[0, 1])
    drawn = 0
    for k, label in ANGLES:
        if k in d:
            ax1.plot(t, np.degrees(d[k]), "--" if k == "phi" else "-", label=label)
            drawn += 1
    ax1.set_ylabel("angle [deg]")
    ax1.set_title("joint angles" if drawn else "joint angles (no columns)", fontsize=10)
    ax1.grid(alpha=0.3)
    if drawn:
        ax1.legend(fontsize=8)

    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    drawn = 0
    for k, label in LENGTHS:
        if k in d:
            ax2.plot(t, d[k], label=label)
            drawn += 1
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("length [m]")
    ax2.set_title("cylinder lengths" if drawn else "cylinder lengths (no columns)", fontsize=10)
    ax2.grid(alpha=0.3)
    if drawn:
        ax2.legend(fontsize=8)

    fig.suptitle(args.title or os.path.basename(args.csv), fontsize=11)
    fig.tight_layout()
    xp.save_figure(fig, out, dpi=args.dpi,
                   note=" (%d rows, %s)" % (n, "with linkage" if have_links else "no linkage columns"))


if __name__ == "__main__":
    main()
