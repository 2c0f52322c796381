#!/usr/bin/python3
"""Numeric check of the excavator front geometry in a machine config (default:
data/machine_dx380lc.json). An implementation independent of the C++ runtime (numpy, angle
form of the linkage equations instead of the vector form), used to choose and review the
geometry. Prints the working range (reach at ground level, dig depth, dump height), cylinder
lengths and stroke ratios over the joint limits, the bucket four-bar's travel and transmission
angles, moment arms and the digging forces at main relief pressure, and exits non-zero if a
design rule fails.

  /usr/bin/python3 scripts/design_geometry.py [config.json] [--plot front.png]

Conventions (docs/machine_config.md): frame O at the floor centre, x forward, y up; absolute
link angles from +x toward +y; rel = (th1, th2 - th1, th3 - th2); link frames at the proximal
pivot with x toward the next pivot.
"""

import argparse
import json
import math
import os
import sys

import numpy as np

STROKE_MARGIN = 0.010  # [m] stroke end beyond the joint limit (cushion), the file's convention


def rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"design_geometry.py: {path}: {e}")


class Front:
    def __init__(self, cfg):
        self.cfg = cfg
        self.p1 = np.array(cfg["boom"]["foot_pivot"], float)
        self.l1 = cfg["boom"]["length"]
        self.l2 = cfg["arm"]["length"]
        self.l3 = cfg["bucket"]["length"]
        lim = cfg["joint_limits"]
        self.lim = [(lim[k]["min"], lim[k]["max"]) for k in ("boom", "arm", "bucket")]

    # --- link chain -------------------------------------------------------------------------
    def points(self, rel):
        th1 = rel[0]
        th2 = th1 + rel[1]
        th3 = th2 + rel[2]
        p2 = self.p1 + self.l1 * np.array([math.cos(th1), math.sin(th1)])
        p3 = p2 + self.l2 * np.array([math.cos(th2), math.sin(th2)])
        tip = p3 + self.l3 * np.array([math.cos(th3), math.sin(th3)])
        return p2, p3, tip, (th1, th2, th3)

    # --- cylinders: law of cosines in the joint's triangle ----------------------------------
    @staticmethod
    def triangle_length(u, v0, rel):
        """|R(rel) v0 - u| by the law of cosines on the included angle."""
        du, dv = np.hypot(*u), np.hypot(*v0)
        delta = rel + math.atan2(v0[1], v0[0]) - math.atan2(u[1], u[0])
        return math.sqrt(du * du + dv * dv - 2 * du * dv * math.cos(delta)), delta

    def boom_length(self, rel1):
        c = self.cfg["boom_cylinder"]
        return self.triangle_length(np.array(c["base"]) - self.p1, np.array(c["rod_end"]), rel1)

    def arm_length(self, rel2):
        c = self.cfg["arm_cylinder"]
        return self.triangle_length(np.array(c["base"]) - np.array([self.l1, 0.0]),
                                    np.array(c["rod_end"]), rel2)

    def linkage(self, rel3):
        """K, H in the arm frame (origin P2) from the guide link angle (angle form)."""
        bl = self.cfg["bucket_linkage"]
        g = np.array(bl["guide_pivot"], float)
        lg, lp = bl["guide_length"], bl["push_length"]
        h = np.array([self.l2, 0.0]) + rot(rel3) @ np.array(bl["push_pin"], float)
        gh = h - g
        e = np.hypot(*gh)
        cos_a = (lg * lg + e * e - lp * lp) / (2 * lg * e)  # angle at G between GH and GK
        if abs(cos_a) > 1:
            return None, h
        a = bl["branch"] * math.acos(cos_a)
        k = g + lg * np.array([math.cos(math.atan2(gh[1], gh[0]) + a),
                               math.sin(math.atan2(gh[1], gh[0]) + a)])
        return k, h

    def bucket_length(self, rel3):
        k, _ = self.linkage(rel3)
        if k is None:
            return float("nan")
        return float(np.hypot(*(k - np.array(self.cfg["bucket_cylinder"]["base"]))))


def angle_between(a, b):
    c = np.dot(a, b) / (np.hypot(*a) * np.hypot(*b))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("config", nargs="?", default=os.path.join(root, "data", "machine_dx380lc.json"))
    ap.add_argument("--plot", help="write a sketch of the front at a few poses (PNG)")
    args = ap.parse_args()
    if args.plot and not os.path.isdir(os.path.dirname(os.path.abspath(args.plot))):
        ap.error(f"--plot: {args.plot}: no such directory")  # before the rules, not after
    cfg = load(args.config)
    f = Front(cfg)
    ok = True

    def rule(cond, text):
        nonlocal ok
        print(("  ok   " if cond else "  FAIL ") + text)
        ok = ok and bool(cond)

    deg = math.degrees
    print("joint limits (relative) [deg]: " + ", ".join(
        "%s %.1f..%.1f (%.1f)" % (n, deg(a), deg(b), deg(b - a))
        for n, (a, b) in zip(("boom", "arm", "bucket"), f.lim)))

    # --- working range by brute force ---------------------------------------------------------
    n = 181
    g = [np.linspace(a, b, n) for a, b in f.lim]
    # Reach at ground level: for each (rel2, rel3), solve th1 with tip y = 0 exactly.
    best_reach = -1.0
    for r2 in g[1]:
        for r3 in g[2]:
            v = np.array([f.l1, 0.0]) + f.l2 * np.array([math.cos(r2), math.sin(r2)]) + \
                f.l3 * np.array([math.cos(r2 + r3), math.sin(r2 + r3)])
            rv, av = np.hypot(*v), math.atan2(v[1], v[0])
            s = -f.p1[1] / rv
            if abs(s) > 1:
                continue
            th1 = math.asin(s) - av  # forward solution (cos > 0)
            if f.lim[0][0] <= th1 <= f.lim[0][1]:
                best_reach = max(best_reach, f.p1[0] + rv * math.cos(th1 + av))
    r1, r2, r3 = np.meshgrid(*g, indexing="ij")
    th1, th2 = r1, r1 + r2
    th3 = th2 + r3
    x = f.p1[0] + f.l1 * np.cos(th1) + f.l2 * np.cos(th2) + f.l3 * np.cos(th3)
    y = f.p1[1] + f.l1 * np.sin(th1) + f.l2 * np.sin(th2) + f.l3 * np.sin(th3)
    depth = -y.min()
    max_reach = x.max()
    height = y.max()
    print("working range (brute force, %d^3 grid):" % n)
    print("  max reach at ground level  %.3f m" % best_reach)
    print("  max digging depth          %.3f m" % depth)
    print("  max horizontal reach       %.3f m" % max_reach)
    print("  max tooth height           %.3f m" % height)
    rule(abs(best_reach - 11.1) / 11.1 < 0.10, "reach at ground within 10% of 11.1 m")
    rule(abs(depth - 7.3) / 7.3 < 0.10, "dig depth within 10% of 7.3 m")

    # --- cylinders --------------------------------------------------------------------------
    p = cfg["hydraulics"]["main_relief_pressure"]
    print("cylinders (lengths over the joint range; stroke from the file):")
    cyl_fns = [("boom", f.boom_length), ("arm", f.arm_length),
               ("bucket", lambda r: (f.bucket_length(r), None))]
    for i, (name, fn) in enumerate(cyl_fns):
        c = cfg[name + "_cylinder"]
        rr = np.linspace(*f.lim[i], 2001)
        L = np.array([fn(r)[0] for r in rr])
        m = np.gradient(L, rr)
        a_head = c["count"] * math.pi / 4 * c["bore"] ** 2
        lo, hi = L.min(), L.max()
        print("  %-6s %d x bore %.0f rod %.0f mm: L %.4f..%.4f m over limits, stroke file "
              "%.3f..%.3f m (ratio %.3f, stroke %.3f m), suggested %.3f..%.3f" % (
                  name, c["count"], c["bore"] * 1e3, c["rod"] * 1e3, lo, hi, c["min_length"],
                  c["max_length"], c["max_length"] / c["min_length"],
                  c["max_length"] - c["min_length"], lo - STROKE_MARGIN, hi + STROKE_MARGIN))
        print("         moment arm %.3f..%.3f m/rad, head force at relief %.0f kN" % (
            m.min(), m.max(), a_head * p / 1e3))
        rule(np.all(np.isfinite(L)), name + ": length defined over the whole range")
        rule(lo >= c["min_length"] - 1e-3 and hi <= c["max_length"] + 1e-3,
             name + ": stays within the stroke")
        rule(np.all(m > 1e-3) or np.all(m < -1e-3), name + ": strictly monotonic")
        rule(1.45 <= c["max_length"] / c["min_length"] <= 1.75, name + ": stroke ratio 1.45..1.75")

    # --- bucket four-bar ----------------------------------------------------------------------
    bl = cfg["bucket_linkage"]
    rr = np.linspace(*f.lim[2], 2001)
    mu, drive = [], []
    for r in rr:
        k, h = f.linkage(r)
        gp = np.array(bl["guide_pivot"])
        mu.append(angle_between(gp - k, h - k))
        drive.append(angle_between(np.array(cfg["bucket_cylinder"]["base"]) - k, gp - k))
    print("bucket four-bar: travel %.1f deg; transmission angle (guide/push at K) %.1f..%.1f deg;"
          " cylinder/guide angle %.1f..%.1f deg" % (deg(f.lim[2][1] - f.lim[2][0]), min(mu),
                                                  max(mu), min(drive), max(drive)))
    rule(min(mu) > 20 and max(mu) < 160, "four-bar transmission angle within 20..160 deg")

    # --- digging forces (ISO 6015 style, at the tooth) ------------------------------------------
    def tooth_force(cyl, moment_arm, radius):
        a = cyl["count"] * math.pi / 4 * cyl["bore"] ** 2
        return a * p * abs(moment_arm) / radius

    rr = np.linspace(*f.lim[2], 2001)
    mb = np.abs(np.gradient([f.bucket_length(r) for r in rr], rr)).max()
    rr = np.linspace(*f.lim[1], 2001)
    ma = np.abs(np.gradient([f.arm_length(r)[0] for r in rr], rr)).max()
    fb = tooth_force(cfg["bucket_cylinder"], mb, f.l3)
    fa = tooth_force(cfg["arm_cylinder"], ma, f.l2 + f.l3)
    print("digging force at main relief (max moment arm): bucket %.0f kN, arm %.0f kN" % (
        fb / 1e3, fa / 1e3))
    rule(150e3 < fb < 300e3 and 120e3 < fa < 250e3, "digging forces in a 38 t machine's range")

    # --- static holding: boom at horizontal with rated payload ---------------------------------
    mp = cfg["mass_priors"]
    grav = 9.81
    p2, p3, tip, (t1, t2, t3) = f.points((0.0, f.lim[1][1], 0.0))
    com_b = f.p1 + rot(t1) @ np.array(mp["boom"]["com"])
    com_a = p2 + rot(t2) @ np.array(mp["arm"]["com"])
    com_k = p3 + rot(t3) @ np.array(mp["bucket"]["com"])
    moment = grav * (mp["boom"]["mass"] * (com_b[0] - f.p1[0]) + mp["arm"]["mass"] *
                     (com_a[0] - f.p1[0]) + (mp["bucket"]["mass"]) * (com_k[0] - f.p1[0]) +
                     cfg["bucket"]["rated_payload"] * (com_k[0] - f.p1[0]))
    bc = cfg["boom_cylinder"]
    mboom = (f.boom_length(1e-6)[0] - f.boom_length(-1e-6)[0]) / 2e-6
    cap = bc["count"] * math.pi / 4 * bc["bore"] ** 2 * p * mboom
    print("boom at horizontal, arm out, rated payload: gravity moment %.0f kN m, boom cylinders "
          "at relief %.0f kN m" % (moment / 1e3, cap / 1e3))
    rule(cap > 1.2 * moment, "boom lifts the stretched front with rated payload (20% margin)")

    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(10, 7))
        poses = [(0.0, -0.8, -0.6), (f.lim[0][0], -0.80, -0.3), (0.6, f.lim[1][0], f.lim[2][0]),
                 (0.3, f.lim[1][1], f.lim[2][1])]
        for rel in poses:
            p2, p3, tip, th = f.points(rel)
            k, h = f.linkage(rel[2])
            to_o = lambda v: p2 + rot(th[1]) @ v
            ax.plot(*np.array([f.p1, p2, p3, tip]).T, "k-o", ms=3)
            ax.plot(*np.array([to_o(np.array(bl["guide_pivot"])), to_o(k), to_o(h)]).T, "b-")
            ax.plot(*np.array([to_o(np.array(cfg["bucket_cylinder"]["base"])), to_o(k)]).T, "r-")
            ax.plot(*np.array([cfg["boom_cylinder"]["base"],
                               f.p1 + rot(th[0]) @ np.array(cfg["boom_cylinder"]["rod_end"])]).T,
                    "r-")
            ax.plot(*np.array([f.p1 + rot(th[0]) @ np.array(cfg["arm_cylinder"]["base"]),
                               p2 + rot(th[1]) @ np.array(cfg["arm_cylinder"]["rod_end"])]).T,
                    "r-")
        ax.axhline(0, color="0.6")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(cfg["name"])
        fig.savefig(args.plot, dpi=100)
        print("wrote " + args.plot)

    print("all design rules hold" if ok else "SOME DESIGN RULES FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
