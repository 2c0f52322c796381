#!/usr/bin/python3
"""Plots of the closed-loop evaluation (xcv-eval --traces, docs/evaluation.md).

  scripts/plot_eval.py out/eval_traces.h5 [-o out/eval] [--cases flat,slope20]

For every case it writes
  <out>_<case>_rounds.png  consecutive rounds over the terrain (paper Fig. 10 / 12): terrain before
                           each round and after the last, commanded and actual tooth paths, for
                           the nominal and the modulated run side by side;
  <out>_<case>_force.png   force traces nominal vs modulated with the threshold F_th (paper
                           Fig. 11 / 13): true force (solid), observed F_xcv (dashed), per round;
                           on the right axis the bucket angle phi (thin), which with the experts'
                           bucket schedule or the Sec. III-C rule shapes the force
                           (docs/bucket_angle.md).
Files are written atomically.
"""

import argparse
import os
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _xcv_py import open_traces, save_figure  # noqa: E402

MODES = ("nominal", "modulated")


def rounds_of(group):
    names = [k for k in group.keys() if k.startswith("round_")]
    return sorted(names, key=lambda k: int(k.split("_")[1]))


def plot_rounds(name, case, path):
    fig, axes = plt.subplots(1, 2, figsize=(15.5, 5), sharey=True)
    for ax, mode in zip(axes, MODES):
        if mode not in case:
            continue
        g = case[mode]
        rounds = rounds_of(g)
        cmap = plt.get_cmap("viridis")
        for i, rn in enumerate(rounds):
            r = g[rn]
            c = cmap(i / max(1, len(rounds) - 1) * 0.85)
            x = r["profile_x"][:]
            ax.plot(x, r["profile_before"][:], color=c, lw=1.0, alpha=0.8,
                    label=f"terrain before {rn.replace('_', ' ')}")
            if "profile_scanned" in r:  # what the planner saw (the scan's shadows run along rays)
                ax.plot(x, r["profile_scanned"][:], color=c, lw=0.8, ls=":",
                        label=f"scanned before {rn.replace('_', ' ')}")
            if "target" in r and r["target"].shape[0] > 0:
                tg = r["target"][:]
                to = r["tooth"][:]
                ax.plot(tg[:, 0], tg[:, 1], color=c, ls="--", lw=1.0)
                ax.plot(to[:, 0], to[:, 1], color=c, lw=2.0,
                        label=f"{rn.replace('_', ' ')} tooth (dashed: command)")
            if i == len(rounds) - 1:
                ax.plot(x, r["profile_after"][:], color="k", lw=1.2, label="terrain after")
        ax.set_title(f"{name}: {mode}")
        ax.set_xlabel("x [m]")
        ax.set_xlim(3.5, 11.0)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y [m]")
    # Beside the panels: inside, it hid the tooth's descent at the start.
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    save_figure(fig, path)


def plot_force(name, case, path):
    nrounds = max(len(rounds_of(case[m])) for m in MODES if m in case)
    fig, axes = plt.subplots(nrounds, 1, figsize=(13.5, 2.8 * nrounds), squeeze=False)
    colors = {"nominal": "tab:red", "modulated": "tab:blue"}
    for k in range(nrounds):
        ax = axes[k][0]
        ax_phi = ax.twinx()
        t, th = [], []
        for mode in MODES:
            if mode not in case:
                continue
            rn = f"round_{k + 1}"
            if rn not in case[mode] or "time" not in case[mode][rn]:
                continue
            r = case[mode][rn]
            t = r["time"][:]
            ax.plot(t, r["f_true"][:], color=colors[mode], lw=1.4,
                    label=f"{mode}: true (peak {r.attrs['peak_true']:.2f})")
            ax.plot(t, r["f_observed"][:], color=colors[mode], lw=1.0, ls="--",
                    label=f"{mode}: observed F_xcv")
            if mode == "modulated" and "f_modulation" in r:
                ax.plot(t, r["f_modulation"][:], color=colors[mode], lw=0.7, ls=":",
                        label=f"{mode}: F_xcv with the force lead (eq. 12's input)")
            if "phi" in r:
                ax_phi.plot(t, np.degrees(r["phi"][:]), color=colors[mode], lw=0.6, alpha=0.5)
            th = r["f_threshold"][:]
        if len(t) and len(th):
            ax.plot(t, th, color="k", lw=1.0, ls=":", label="F_th")
            onset = float(case["modulated"].attrs.get("modulation_onset", 1.0)) \
                if "modulated" in case else 1.0
            if onset < 1.0:
                ax.plot(t, onset * th, color="0.5", lw=0.8, ls=":",
                        label=f"modulation onset ({onset:.2f} F_th)")
        ax.set_ylabel("|F| / 1e5 N")
        ax_phi.set_ylabel("bucket angle phi [deg] (thin)")
        ax.set_title(f"{name} round {k + 1}")
        ax.grid(alpha=0.3)
        # Beside the plot, right of the bucket angle's axis: inside, it hid the plunge's peaks.
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.09, 1.0), borderaxespad=0.0)
    axes[-1][0].set_xlabel("t since Begin [s]")
    fig.tight_layout()
    fig.subplots_adjust(right=0.70)
    save_figure(fig, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("traces", help="HDF5 file from xcv-eval --traces")
    ap.add_argument("-o", "--out", default="out/eval", help="prefix of the PNG files")
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all)")
    args = ap.parse_args()
    with open_traces(args.traces, "xcv-eval-traces", "plot_eval.py") as f:
        cases = f["cases"]
        wanted = [c for c in args.cases.split(",") if c] or list(cases.keys())
        missing = [c for c in wanted if c not in cases]  # before any plot is written
        if missing:
            sys.exit(f"plot_eval.py: {args.traces}: no case {missing[0]!r} (cases: "
                     f"{', '.join(cases.keys())})")
        for name in wanted:
            plot_rounds(name, cases[name], f"{args.out}_{name}_rounds.png")
            plot_force(name, cases[name], f"{args.out}_{name}_force.png")


if __name__ == "__main__":
    main()
