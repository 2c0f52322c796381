#!/usr/bin/python3
"""Write a demo trajectory-model draft (models/example_draft.json) until the real trainer exists.

models/example.json (xcv-model v3) is then built from the draft by `xcv-model build`, which adds
the machine config, the paper's flat-ground force threshold 1.5e5 N (the draft has none; a
"force_threshold" object in the draft would be used instead), dynamics from the machine config's
mass priors (DynamicsParamsFromPriors: NOT identified, no friction; the model's provenance says
so), default observer and planner settings, provenance and test vectors. Either run

  build/release/tools/xcv-model build --draft models/example_draft.json \
      --machine data/machine_dx380lc.json -o models/example.json

or pass --xcv-model build/release/tools/xcv-model to this script to do it after the fit
(--skip-fit rebuilds the model from the existing draft without PyTorch).

HONESTY NOTE: the draft is fitted to an analytic synthetic dig family defined in this script,
not to expert data. It exists so the runtime's rollout demo can draw a plausible dig.

Synthetic dig family, task parameters T = (slope [rad], depth [m]), frame O (x forward from the
machine, y up, ground y = 0 near the machine):
  terrain    y = tan(slope) * max(0, x - X_TOE)            (flat for slope = 0)
  start      p0(T) on that surface, x0 = 8.25 + 1.2*slope + 0.35*depth  (about 8.4 .. 9.4 m)
  dig curve  q(u) = p0 + DRAG*a(u)*d_par + depth*b(u)*(0, -1),   u = t / 8 s
             d_par: along the surface toward the machine,
             b: penetration (vertical depth below the surface), quintic smoothstep reaching
                full depth at u = 0.25,
             a: drag progress, smoothstep over u in [0, 0.72] (so the entry is diagonal)
  lift/curl  p(u) = (1 - w) q + w g + CURL * w (1 - w) * n_out(slope),  w: smoothstep u in
             [0.45, 1]; g = GOAL (pre-swing pose above ground, closer to the machine).
Every piece is a quintic smoothstep (C2, zero velocity and acceleration at both ends), so p is
C2 with p'(0) = p'(8 s) = 0 and p(8 s) = g. Derivatives are analytic (value, d/dt, d2/dt2 jets).

DMP conventions (the C++ runtime implements the same):
  e1 = (g - y0)/D, D = |g - y0|, e2 = e1 rotated +90 deg, y_l = [e1 e2]^T (y - y0), g_l = (D, 0)
  tau ds/dt = -alpha_s s, s(0) = 1
  tau dz/dt = alpha_y (beta_y (g_l - y_l) - z) + f,  tau dy_l/dt = z,  f = h(s, T) * D * s
  targets:  f_target = tau^2 y_l'' - alpha_y (beta_y (g_l - y_l) - tau y_l'),
            h_target = f_target / (D s); the MLP is trained on the f-space error
            mean (D s (h_pred - h_target))^2.
Rollout check (numpy, dt = 0.01, 800 steps, libxcv's scheme): h held over each step and
  evaluated at the mid-step phase s_k exp(-alpha_s dt / (2 tau)); the linear spring-damper
  advanced exactly (matrix exponential), s_{k+1} = s_k exp(-alpha_s dt / tau).
"""

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _xcv_py as xp  # noqa: E402

# DMP constants
TAU = 8.0
DT = 0.01
STEPS = 800
ALPHA_Y = 25.0
BETA_Y = ALPHA_Y / 4.0
ALPHA_S = 4.0

# synthetic dig family
GOAL = np.array([5.0, 2.5])
X_TOE = 5.5          # [m] where a slope starts to rise away from the machine
DRAG = 2.6           # [m] drag length along the surface
CURL = 0.9           # [m] outward bulge of the lift/curl arc
TRAIN_SLOPES = (0.0, 0.2, 0.35, 0.5)
TRAIN_DEPTHS = (0.5, 1.0, 1.5)


# ---------------------------------------------------------------------------------------------
# jets: (value, first derivative, second derivative) with respect to u = t / TAU


def smoothstep_jet(u, u0, u1):
    """Quintic smoothstep of (u - u0)/(u1 - u0), clamped; returns (v, dv/du, d2v/du2)."""
    L = u1 - u0
    x = np.clip((u - u0) / L, 0.0, 1.0)
    v = x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)
    d1 = 30.0 * x * x * (1.0 - x) ** 2 / L
    d2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (L * L)
    return v, d1, d2


def terrain_y(x, slope):
    return math.tan(slope) * np.maximum(0.0, np.asarray(x, dtype=float) - X_TOE)


def start_point(slope, depth):
    x0 = 8.25 + 1.2 * slope + 0.35 * depth
    return np.array([x0, float(terrain_y(x0, slope))])


def synthetic_dig(slope, depth, t):
    """Position, velocity and acceleration [N, 2] in frame O at times t [N] (s)."""
    u = np.asarray(t, dtype=float) / TAU
    p0 = start_point(slope, depth)
    d_par = np.array([-math.cos(slope), -math.sin(slope)])   # toward the machine, on surface
    n_in = np.array([0.0, -1.0])                               # penetrate straight down
    n_out = np.array([0.6, 0.8])                               # bulge of the lift arc
    b = smoothstep_jet(u, 0.0, 0.25)
    a = smoothstep_jet(u, 0.0, 0.72)
    w = smoothstep_jet(u, 0.45, 1.0)
    q = [p0[None, :] * (i == 0) + DRAG * a[i][:, None] * d_par + depth * b[i][:, None] * n_in
         for i in range(3)]
    # r = w (1 - w): value, first and second derivative
    r = (w[0] * (1 - w[0]), w[1] * (1 - 2 * w[0]), w[2] * (1 - 2 * w[0]) - 2 * w[1] ** 2)
    W = [wi[:, None] for wi in w]
    R = [ri[:, None] for ri in r]
    g = GOAL[None, :]
    p = (1 - W[0]) * q[0] + W[0] * g + CURL * R[0] * n_out
    dp = (1 - W[0]) * q[1] + W[1] * (g - q[0]) + CURL * R[1] * n_out
    ddp = (1 - W[0]) * q[2] - 2 * W[1] * q[1] + W[2] * (g - q[0]) + CURL * R[2] * n_out
    return p, dp / TAU, ddp / TAU ** 2


# ---------------------------------------------------------------------------------------------
# DMP


def dmp_frame(y0, g):
    d = g - y0
    D = float(np.hypot(d[0], d[1]))
    e1 = d / D
    e2 = np.array([-e1[1], e1[0]])
    return D, np.vstack([e1, e2])  # rows: e1, e2 -> y_l = E (y - y0)


def phase(t):
    return np.exp(-ALPHA_S * np.asarray(t) / TAU)


def shaping_targets(slope, depth, t):
    """(s [N], h_target [N, 2], D, E, p0, curve positions [N, 2])."""
    p, v, acc = synthetic_dig(slope, depth, t)
    p0 = p[0]
    D, E = dmp_frame(p0, GOAL)
    yl = (p - p0) @ E.T
    vl = v @ E.T
    al = acc @ E.T
    gl = np.array([D, 0.0])
    f = TAU ** 2 * al - ALPHA_Y * (BETA_Y * (gl - yl) - TAU * vl)
    s = phase(t)
    h = f / (D * s)[:, None]
    return s, h, D, E, p0, p


def dmp_discretisation(dt=DT):
    """Exact step of the linear part (same scheme as libxcv's Dmp2): x+ = phi x + gamma u."""
    a = np.array([[0.0, 1.0], [-ALPHA_Y * BETA_Y, -ALPHA_Y]]) / TAU
    phi, term = np.eye(2), np.eye(2)
    for k in range(1, 40):  # |a dt| is about 0.2: the series is exact to rounding
        term = term @ (a * dt) / k
        phi = phi + term
    gamma = np.linalg.solve(a, phi - np.eye(2))
    return phi, gamma


def dmp_rollout(h_fn, p0, g, steps=STEPS, dt=DT):
    """Rollout with libxcv's scheme: h, held over each step, is evaluated at the phase of the
    step's middle and the linear spring-damper is advanced exactly. h_fn(k, s) -> h [2].
    Returns positions [steps+1, 2] in O."""
    D, E = dmp_frame(p0, g)
    gl = np.array([D, 0.0])
    phi, gamma = dmp_discretisation(dt)
    y = np.zeros(2)
    z = np.zeros(2)
    s = 1.0
    decay = math.exp(-ALPHA_S * dt / TAU)
    mid = math.exp(-0.5 * ALPHA_S * dt / TAU)
    out = np.empty((steps + 1, 2))
    out[0] = p0
    for k in range(steps):
        s_mid = s * mid
        f = h_fn(k, s_mid) * D * s_mid
        for axis in range(2):
            u = np.array([0.0, (ALPHA_Y * BETA_Y * gl[axis] + f[axis]) / TAU])
            nxt = phi @ np.array([y[axis], z[axis]]) + gamma @ u
            y[axis], z[axis] = nxt
        s *= decay
        out[k + 1] = p0 + E.T @ y
    return out


# ---------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(
        description="Fit the 3-64-16-2 tanh MLP of a DMP trajectory model to an analytic "
                    "synthetic dig family (NOT expert data) and write a model draft for the "
                    "runtime's rollout demo.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("-o", "--output", default=xp.repo_path("models", "example_draft.json"),
                    help="draft JSON to write")
    ap.add_argument("--plot", metavar="PATH",
                    help="also save a PNG of synthetic curves vs. numpy DMP rollouts")
    ap.add_argument("--iterations", type=int, default=4000, help="Adam iterations (full batch)")
    ap.add_argument("--lr", type=float, default=3e-3, help="initial Adam learning rate "
                    "(cosine-decayed to 1%% of it)")
    ap.add_argument("--train-stride", type=int, default=2,
                    help="use every N-th time step of each task for training (the rollout "
                         "check always uses all 801); 2 keeps tensors small enough to be fast")
    ap.add_argument("--xcv-model", metavar="BIN",
                    help="xcv-model binary: after writing the draft, build the model file from it")
    ap.add_argument("--model-output", default=xp.repo_path("models", "example.json"),
                    help="model file that --xcv-model writes")
    ap.add_argument("--machine", default=xp.repo_path("data", "machine_dx380lc.json"),
                    help="machine config for --xcv-model")
    ap.add_argument("--skip-fit", action="store_true",
                    help="do not fit; only build the model from the existing draft (--xcv-model)")
    ap.add_argument("--seed", type=int, default=7, help="torch seed")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (1 keeps the result bit-reproducible)")
    args = ap.parse_args()
    if args.iterations < 1:
        ap.error("--iterations: must be >= 1")
    if args.skip_fit:
        if not args.xcv_model:
            ap.error("--skip-fit needs --xcv-model")
        build_model(args)
        return

    xp.tune_malloc()
    import torch
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    t_start = time.time()

    t = np.arange(STEPS + 1) * DT
    tasks = [(sl, d) for sl in TRAIN_SLOPES for d in TRAIN_DEPTHS]
    X, H, WGT, per = [], [], [], []
    for sl, d in tasks:
        s, h, D, E, p0, p = shaping_targets(sl, d, t)
        X.append(np.column_stack([s, np.full_like(s, sl), np.full_like(s, d)]))
        H.append(h)
        WGT.append(D * s)
        per.append({"slope": sl, "depth": d, "p0": p0, "D": D, "curve": p, "h": h})
    if args.train_stride < 1:
        ap.error("--train-stride must be >= 1")
    X = np.vstack([x[::args.train_stride] for x in X])
    H = np.vstack([h[::args.train_stride] for h in H])
    WGT = np.concatenate([w[::args.train_stride] for w in WGT])

    in_mean, in_std = X.mean(axis=0), X.std(axis=0)
    out_mean, out_std = H.mean(axis=0), H.std(axis=0)

    net = xp.build_torch_mlp("tanh", dtype=torch.float64)
    Xn = torch.from_numpy((X - in_mean) / in_std)
    Ht = torch.from_numpy(H)
    Wt = torch.from_numpy(WGT)[:, None]
    om, osd = torch.from_numpy(out_mean), torch.from_numpy(out_std)
    f_scale = float(np.mean((WGT[:, None] * H) ** 2))  # loss normaliser (mean f^2)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, args.iterations),
                                                       eta_min=args.lr * 0.01)
    loss_v = float("nan")
    for it in range(args.iterations):
        opt.zero_grad()
        hp = net(Xn) * osd + om
        loss = torch.mean((Wt * (hp - Ht)) ** 2) / f_scale
        loss.backward()
        opt.step()
        sched.step()
        loss_v = float(loss)
        if it % 1000 == 0 or it + 1 == args.iterations:
            print("  iter %5d  relative f-space MSE %.3e" % (it, loss_v))
    train_s = time.time() - t_start

    mlp = xp.mlp_to_dict(net, "tanh", in_mean, in_std, out_mean, out_std)
    xp.validate_mlp_dict(mlp)

    # rollout check, with the MLP as written (numpy forward) and with the exact targets
    report = []
    for P in per:
        def h_mlp(k, s, P=P):  # the network at the mid-step phase, as the runtime evaluates it
            return xp.mlp_forward_numpy(mlp, np.array([[s, P["slope"], P["depth"]]]))[0]
        roll = dmp_rollout(h_mlp, P["p0"], GOAL)
        roll_exact = dmp_rollout(lambda k, s, P=P: 0.5 * (P["h"][k] + P["h"][k + 1]), P["p0"], GOAL)
        err = np.linalg.norm(roll - P["curve"], axis=1)
        err_exact = np.linalg.norm(roll_exact - P["curve"], axis=1)
        P["rollout"] = roll
        report.append({"slope": P["slope"], "depth": P["depth"],
                       "rms_m": float(np.sqrt(np.mean(err ** 2))),
                       "max_m": float(err.max()),
                       "end_error_m": float(err[-1]),
                       "rms_exact_targets_m": float(np.sqrt(np.mean(err_exact ** 2)))})

    P0 = np.array([P["p0"] for P in per])
    A = np.column_stack([np.ones(len(tasks)), [sl for sl, _ in tasks], [d for _, d in tasks]])
    coef, *_ = np.linalg.lstsq(A, P0, rcond=None)   # [3, 2]
    start_res = np.linalg.norm(A @ coef - P0, axis=1)
    radius = float(np.mean(np.linalg.norm(P0 - GOAL, axis=1)))

    draft = {
        "format": "xcv-model-draft",
        "description": (
            "DEMO ONLY. Fitted to an analytic synthetic dig family defined in "
            "scripts/make_example_model.py (terrain y = tan(slope)*max(0, x - %.1f) in frame O; "
            "start on the surface at x0 = 8.25 + 1.2*slope + 0.35*depth; penetrate `depth` "
            "below the surface by 25%% of the time, drag %.1f m toward the machine along the "
            "surface, curl/lift to the common goal), NOT to expert data. It lets the runtime's "
            "rollout demo draw a plausible dig; it says nothing about how an expert digs."
            % (X_TOE, DRAG)),
        "generator": "scripts/make_example_model.py, torch %s, seed %d, %d Adam iterations, "
                     "%d training samples" % (torch.__version__, args.seed, args.iterations,
                                              len(X)),
        "dmp": {"tau": TAU, "dt": DT, "steps": STEPS, "alpha_y": ALPHA_Y, "beta_y": BETA_Y,
                "alpha_s": ALPHA_S},
        "goal": {"position": GOAL.tolist(), "radius": radius},
        "task_range": {"slope": [min(TRAIN_SLOPES), max(TRAIN_SLOPES)],
                       "depth": [min(TRAIN_DEPTHS), max(TRAIN_DEPTHS)]},
        "start_model": {
            "description": "p0 = c0 + c_slope*slope + c_depth*depth",
            "coefficients": coef.T.tolist(),
            "rms_residual_m": float(np.sqrt(np.mean(start_res ** 2))),
        },
        "mlp": mlp,
        "fit_report": {
            "integrator": "libxcv Dmp2 scheme, dt = 0.01: h(s_mid, T) held over the step, "
                          "linear part advanced exactly by its matrix exponential",
            "what": "position error of the numpy DMP rollout (MLP as written here) vs. the "
                    "synthetic curve at t_k = k*dt, k = 0..800, per training task; "
                    "rms_exact_targets_m is the same rollout driven by the exact h_target "
                    "(integration error floor)",
            "final_relative_f_mse": loss_v,
            "per_task": report,
            "rms_all_m": float(np.sqrt(np.mean([r["rms_m"] ** 2 for r in report]))),
        },
    }
    nbytes = xp.write_json(args.output, draft)
    print("trained in %.1f s; per-task RMS rollout error [m]:" % train_s)
    for r in report:
        print("  slope %.2f rad  depth %.1f m : rms %.4f  max %.4f  end %.4f  (exact-target "
              "floor %.4f)" % (r["slope"], r["depth"], r["rms_m"], r["max_m"],
                               r["end_error_m"], r["rms_exact_targets_m"]))
    print("start model residual rms %.4f m, goal radius %.3f m"
          % (draft["start_model"]["rms_residual_m"], radius))
    print("wrote %s (%d bytes)" % (xp.rel_to_root(args.output), nbytes))

    if args.plot:
        save_plot(args.plot, per, mlp, t)
        print("wrote %s" % xp.rel_to_root(args.plot))
    if args.xcv_model:
        build_model(args)


def build_model(args):
    """Runs `xcv-model build` on the draft (model file xcv-model v3, prior dynamics)."""
    import subprocess
    cmd = [args.xcv_model, "build", "--draft", args.output, "--machine", args.machine,
           "-o", args.model_output]
    print("running: %s" % " ".join(cmd))
    subprocess.run(cmd, check=True)


def save_plot(path, per, mlp, t):
    import io
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(14, 7.5))
    gs = fig.add_gridspec(2, 3, width_ratios=[1.35, 1.35, 1.0])
    slopes = sorted({P["slope"] for P in per})
    cmap = plt.get_cmap("viridis")
    axes = [fig.add_subplot(gs[i // 2, i % 2]) for i in range(4)]
    for ax, sl in zip(axes, slopes):
        xs = np.linspace(0.0, 11.0, 200)
        ax.fill_between(xs, terrain_y(xs, sl), -2.5, color="#d9c9a3", alpha=0.5, lw=0)
        ax.plot(xs, terrain_y(xs, sl), color="#8a6d3b", lw=1)
        for P in per:
            if P["slope"] != sl:
                continue
            c = cmap(P["depth"] / 1.8)
            ax.plot(P["curve"][:, 0], P["curve"][:, 1], color=c, lw=2.5, alpha=0.45)
            ax.plot(P["rollout"][:, 0], P["rollout"][:, 1], "--", color=c, lw=1.2,
                    label="depth %.1f m" % P["depth"])
            ax.plot(*P["p0"], "o", color=c, ms=5)
        ax.plot(*GOAL, "*", color="crimson", ms=12)
        ax.set_title("slope %.2f rad (%.1f deg)" % (sl, math.degrees(sl)), fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(3.5, 10.5)
        ax.set_ylim(-2.2, 3.6)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[2].set_xlabel("x [m]")
    axes[3].set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    axes[2].set_ylabel("y [m]")
    for j, comp in enumerate(("h_1 (along start->goal)", "h_2 (perpendicular)")):
        ax = fig.add_subplot(gs[j, 2])
        for P in per:
            if P["depth"] != 1.0:
                continue
            c = cmap(P["slope"] / 0.6)
            s = phase(t)
            xin = np.column_stack([s, np.full(len(t), P["slope"]), np.full(len(t), 1.0)])
            ax.plot(t, P["h"][:, j], color=c, lw=2.5, alpha=0.45)
            ax.plot(t, xp.mlp_forward_numpy(mlp, xin)[:, j], "--", color=c, lw=1,
                    label="slope %.2f" % P["slope"])
        ax.set_title("%s, depth 1.0 m: target (thick) vs MLP" % comp, fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("xcv example draft: synthetic dig family (thick) vs DMP+MLP rollout (dashed) "
                 "- synthetic, not expert data", fontsize=11)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    xp.atomic_write_bytes(path, buf.getvalue())


if __name__ == "__main__":
    main()
