#!/usr/bin/python3
"""Soil-force chatter figures (docs/soil_model.md, "Chatter").

  scripts/soil_chatter.py --logs data/logs/dig_*.h5     # period-to-period jumps of truth/soil_force
  scripts/soil_chatter.py SUBSTEPS.csv ...              # per-substep CSV of bench/soil_chatter_diag

Per cycle / round, over the periods with |F| > half the peak: RMS and max of |F_k - F_k-1|, the
RMS residual against a 9-period moving average (force and direction), and for the substep CSV
also the RMS period-to-period change of the boom and arm cylinder forces (the machine's own
oscillation) and of the penetration term.
"""
import argparse
import os
import sys

import numpy as np


def figures(fx, fy):
    mag = np.hypot(fx, fy)
    sel = mag > 0.5 * mag.max()
    s2 = sel[1:] & sel[:-1]
    jump = np.hypot(np.diff(fx), np.diff(fy))[s2]
    ker = np.ones(9) / 9
    fxs, fys = np.convolve(fx, ker, "same"), np.convolve(fy, ker, "same")
    da = (np.degrees(np.arctan2(fy, fx) - np.arctan2(fys, fxs)) + 180) % 360 - 180
    res = np.sqrt(((fx - fxs)[sel] ** 2 + (fy - fys)[sel] ** 2).mean())
    return (np.sqrt((jump ** 2).mean()) / 1e3, jump.max() / 1e3, res / 1e3,
            np.sqrt((da[sel] ** 2).mean()), mag.max() / 1e3, sel, s2)


def logs(paths):
    import h5py
    for p in paths:
        with h5py.File(p, "r") as f:
            for cid, c in f["cycles"].items():
                if "truth" not in c or "soil_force" not in c["truth"]:
                    continue
                F = c["truth/soil_force"][()]
                j, jm, r, a, pk, _, _ = figures(F[:, 0], F[:, 1])
                print(f"{cid:15s} peak {pk:6.1f} kN  jump rms {j:5.1f} max {jm:6.1f} kN  "
                      f"residual {r:5.1f} kN {a:5.1f} deg")


def substeps(paths):
    for p in paths:
        d = np.genfromtxt(p, delimiter=",", names=True)
        n = int(round(0.01 / np.median(np.diff(d["t"][d["round"] == d["round"][0]]))))
        for rnd in np.unique(d["round"]):
            e = d[d["round"] == rnd]
            e = e[: len(e) // n * n]
            P = lambda c: e[c].reshape(-1, n).mean(1)
            j, jm, r, a, pk, sel, s2 = figures(P("fx"), P("fy"))
            dj = lambda x: np.sqrt((np.diff(x)[s2] ** 2).mean()) / 1e3
            print(f"{p} r{int(rnd)}: peak {pk:6.1f} kN  jump rms {j:5.1f} max {jm:6.1f} kN  "
                  f"residual {r:5.1f} kN {a:5.1f} deg | period jumps: penetration "
                  f"{dj(P('pen_y')):5.1f} kN, boom cyl {dj(P('cyl_boom')):6.0f} kN, arm cyl "
                  f"{dj(P('cyl_arm')):5.0f} kN | mean v_y {P('vy')[sel].mean():+.3f} m/s, "
                  f"penetration on {100 * (e['pen_y'] > 0).reshape(-1, n)[sel].mean():3.0f} % "
                  "of substeps")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 epilog=__doc__.split("\n\n", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv", nargs="*", help="per-substep CSV files of bench/soil_chatter_diag")
    ap.add_argument("--logs", nargs="+", metavar="LOG", help="xcv-log files (truth/soil_force)")
    args = ap.parse_args()
    if not args.logs and not args.csv:
        ap.error("give --logs LOG ... or CSV files")
    for p in (args.logs or []) + args.csv:
        if not os.path.isfile(p):
            sys.exit(f"soil_chatter.py: {p}: no such file")
    try:
        if args.logs:
            logs(args.logs)
        substeps(args.csv)
    except (OSError, ValueError, KeyError) as e:
        sys.exit(f"soil_chatter.py: {e}")


if __name__ == "__main__":
    main()
