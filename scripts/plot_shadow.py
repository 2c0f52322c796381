#!/usr/bin/python3
"""Plots of the planner in shadow mode (xcv-model shadow --traces, docs/shadow_mode.md).

  scripts/plot_shadow.py out/shadow_traces.h5 [-o out/shadow]

Writes
  <out>_force.png  F_xcv / F_th(T) of every dig against the time since Begin, with F_th and the
                   retreat level (retreat_factor x F_th): how close the machine's own digs come
                   to a retreat, and where a dig ended early (a cross: fault or retreat);
  <out>_paths.png  per dig, from Begin (a dot) on: the expert's tooth (solid, as logged), the
                   planner's nominal plan on this scan (dotted: how it would have dug this
                   ground unmodulated) and its modulated target (dashed: the planner is not in
                   control, so the modulation reacts to the expert's force on the expert's path
                   and the target parts from both).
Files are written atomically.
"""

import argparse
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _xcv_py import open_traces, save_figure  # noqa: E402


def text(value):
    return value.decode() if isinstance(value, bytes) else str(value)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("traces", help="HDF5 file from xcv-model shadow --traces")
    ap.add_argument("-o", "--out", default="out/shadow", help="prefix of the PNG files")
    args = ap.parse_args()
    with open_traces(args.traces, "xcv-shadow-traces", "plot_shadow.py") as f:
        retreat = float(f.attrs["retreat_factor"])
        digs = [f["cycles"][k] for k in sorted(f["cycles"].keys()) if "time" in f["cycles"][k]]
        if not digs:
            sys.exit(f"plot_shadow.py: {args.traces}: no dig was begun")
        terrains = sorted({text(g.attrs["terrain"]) for g in digs})
        cmap = plt.get_cmap("tab10")
        color = {t: cmap(i % 10) for i, t in enumerate(terrains)}

        fig, ax = plt.subplots(figsize=(10, 5))
        labelled = set()
        for g in digs:
            t = g["time"][:]
            fth = float(g.attrs["f_threshold"])
            terrain = text(g.attrs["terrain"])
            ratio = g["f_xcv"][:] / fth if fth > 0 else g["f_xcv"][:]
            ax.plot(t - t[0], ratio, color=color[terrain], lw=0.8, alpha=0.8,
                    label=None if terrain in labelled else terrain)
            labelled.add(terrain)
            if text(g.attrs["end_state"]) in ("fault", "retreat"):
                ax.plot(t[-1] - t[0], ratio[-1], "x", color=color[terrain], ms=8)
        ax.axhline(1.0, color="k", ls=":", lw=1.0, label="F_th(T)")
        ax.axhline(retreat, color="tab:red", ls="--", lw=1.0,
                   label=f"retreat level ({retreat:g} F_th)")
        ax.set_xlabel("t since Begin [s]")
        ax.set_ylabel("F_xcv / F_th(T)")
        ax.set_title(f"{len(digs)} digs in shadow mode: the planner's observer on the logged "
                     "samples")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        save_figure(fig, f"{args.out}_force.png")

        cols = min(6, len(digs))
        rows = math.ceil(len(digs) / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.4 * rows), squeeze=False,
                                 sharex=True, sharey=True)
        for ax in axes.flat[len(digs):]:
            ax.set_visible(False)
        for ax, g in zip(axes.flat, digs):
            terrain = text(g.attrs["terrain"])
            tooth = g["tooth_measured"][:]
            target = g["tip_target"][:]
            plan = g["plan"][:]
            ax.plot(tooth[:, 0], tooth[:, 1], color=color[terrain], lw=1.4)
            ax.plot(plan[:, 0], plan[:, 1], color="k", lw=0.9, ls=":")
            ax.plot(target[:, 0], target[:, 1], color=color[terrain], lw=0.8, ls="--", alpha=0.7)
            ax.plot(tooth[0, 0], tooth[0, 1], "o", color="k", ms=3)
            ax.set_title(text(g.attrs["name"]).split(":")[-1], fontsize=8)
            ax.set_aspect("equal", adjustable="box")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
        fig.suptitle("from Begin (dot): the expert's tooth (solid), the planner's nominal plan "
                     "(black, dotted), its modulated target (dashed); frame O [m]", fontsize=9)
        fig.tight_layout()
        save_figure(fig, f"{args.out}_paths.png")


if __name__ == "__main__":
    main()
