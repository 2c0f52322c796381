#!/usr/bin/python3
"""Plot the training set written by xcv-train (HDF5 "xcv-training-set" v1) as two PNGs.

  <out>/training_demos.png    like Fig. 5 of the paper: per terrain (columns) and round (rows),
                              the expert tooth path (dig phase, time-normalised), the warped
                              demo, the model's reproduction from the expert's start and the
                              plan from the start-point model p0(T), over the scanned profile.
  <out>/training_unseen.png   like Fig. 6: planned paths for task parameters on a grid over and
                              between the trained ones (colour: slope, line style: depth).

Usage: scripts/plot_training.py [out/training_set.h5] [-o out]
"""

import argparse
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _xcv_py as xp  # noqa: E402


def attr(obj, name):
    v = obj.attrs[name]
    return v.decode() if isinstance(v, bytes) else v


def load(path):
    with xp.open_traces(path, "xcv-training-set", "plot_training.py") as f:
        goal = f["goal"][()].reshape(-1)
        demos = []
        for key in f["demos"]:
            g = f["demos"][key]
            d = {k: attr(g, k) for k in ("cycle", "terrain", "round", "role", "slope", "depth",
                                          "rms_tip_error")}
            for k in ("tip", "warped", "reproduced", "planned", "profile_x", "profile_y"):
                if k in g:
                    d[k] = g[k][()]
            demos.append(d)
        unseen = [{"slope": attr(f["unseen"][k], "slope"), "depth": attr(f["unseen"][k], "depth"),
                   "planned": f["unseen"][k]["planned"][()]} for k in f.get("unseen", {})]
    return goal, demos, unseen


def plot_demos(goal, demos, path):
    terrains = sorted({d["terrain"] for d in demos})
    rows = max(1, max(sum(1 for d in demos if d["terrain"] == t) for t in terrains))
    fig, axes = plt.subplots(rows, len(terrains), figsize=(4.6 * len(terrains), 2.6 * rows),
                             squeeze=False, sharex=True, sharey=True)
    for c, terrain in enumerate(terrains):
        mine = [d for d in demos if d["terrain"] == terrain]
        for r in range(rows):
            ax = axes[r][c]
            if r >= len(mine):
                ax.axis("off")
                continue
            d = mine[r]
            ax.plot(d["profile_x"], d["profile_y"], color="0.6", lw=1, label="scan profile")
            ax.plot(d["tip"][:, 0], d["tip"][:, 1], "k-", lw=2, label="expert")
            ax.plot(d["warped"][:, 0], d["warped"][:, 1], "k:", lw=1, label="warped demo")
            ax.plot(d["reproduced"][:, 0], d["reproduced"][:, 1], "C3--", lw=1.5,
                    label="model, expert start")
            if "planned" in d:
                ax.plot(d["planned"][:, 0], d["planned"][:, 1], "C0-.", lw=1,
                        label="model, start p0(T)")
            ax.plot(goal[0], goal[1], "k*", ms=9)
            ax.set_title(f"{d['cycle']} ({d['role']})\nslope {math.degrees(d['slope']):.1f} deg, "
                         f"depth {d['depth']:.2f} m, RMS {d['rms_tip_error']:.3f} m", fontsize=8)
            ax.set_aspect("equal", adjustable="box")
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower left")
    for ax in axes[-1]:
        ax.set_xlabel("x [m]")
    for row in axes:
        row[0].set_ylabel("y [m]")
    fig.suptitle("Expert demos vs reproduced trajectories (dig phase, frame O)")
    fig.tight_layout()
    xp.save_figure(fig, path)


def plot_unseen(goal, demos, unseen, path):
    fig, ax = plt.subplots(figsize=(8, 5))
    slopes = sorted({u["slope"] for u in unseen})
    depths = sorted({u["depth"] for u in unseen})
    cmap = plt.get_cmap("viridis")
    styles = ["-", "--", ":"]
    for u in unseen:
        i = slopes.index(u["slope"])
        j = depths.index(u["depth"])
        p = u["planned"]
        ax.plot(p[:, 0], p[:, 1], styles[j % 3], color=cmap(i / max(1, len(slopes) - 1)), lw=1.3,
                label=f"{math.degrees(u['slope']):.1f} deg, {u['depth']:.2f} m")
    for d in demos:
        ax.plot(d["tip"][:, 0], d["tip"][:, 1], color="0.75", lw=0.8, zorder=0)
    ax.plot(goal[0], goal[1], "k*", ms=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3, title="slope, depth", title_fontsize=7)
    ax.set_title("Planned trajectories over the task range (grey: expert demos)")
    fig.tight_layout()
    xp.save_figure(fig, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("training_set", nargs="?", default="out/training_set.h5")
    ap.add_argument("-o", "--out", default="out", help="directory for the PNGs")
    a = ap.parse_args()
    if not os.path.exists(a.training_set):
        sys.exit(f"{a.training_set}: no such file (run xcv-train first)")
    goal, demos, unseen = load(a.training_set)
    os.makedirs(a.out, exist_ok=True)
    plot_demos(goal, demos, os.path.join(a.out, "training_demos.png"))
    plot_unseen(goal, demos, unseen, os.path.join(a.out, "training_unseen.png"))


if __name__ == "__main__":
    main()
