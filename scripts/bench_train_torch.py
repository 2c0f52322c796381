#!/usr/bin/python3
"""Time PyTorch training the xcv shaping MLP (3 -> 64 -> 16 -> 2, tanh) per epoch, on exactly
the problem bench/mlp_train_bench.cc gives the C++ trainer (xcv::offline::TrainMlp):

- data: 18 demos x 800 steps = 14,400 samples from the same formula (demo d: slope (0, 20.38,
  28.30 deg)[d % 3], depth 0.6 + 0.3 (d // 3), s_t = exp(-4.6 t / 799), smooth h plus a per-demo
  wiggle, weight (3.5 s)^2);
- the trainer's normalisation: inputs by their mean/std, targets by their weight-weighted
  mean/std, weights scaled to mean 1; loss = mean over samples and both outputs of
  w_i (y_ik - t_ik)^2 on the normalised targets;
- float64, Xavier-uniform weights and zero biases, torch.optim.Adam defaults (lr 1e-3, betas
  (0.9, 0.999), eps 1e-8), batch 256 from a fresh torch.randperm every epoch, last partial
  batch kept; no validation split, no early stopping.

An epoch is timed from the permutation to the last optimizer step (time.perf_counter, and
time.process_time: CPU time of all threads). Reported: the median epoch time over --epochs epochs, the last epoch's mean batch loss (weighted by batch
size, each taken before its step, as the C++ trainer's EpochStats::train_loss) and the loss of
the final weights on the whole data set. With --init xcv (the default) the initial weights are
the C++ trainer's for the same --seed (XavierInitMlp: std::mt19937_64 re-implemented here), and
with --shuffle xcv (the default) so are the mini-batches (the trainer's Fisher-Yates shuffles
from the same stream, drawn before the timed epochs), so both trainers do the same arithmetic
and their losses agree to rounding; --shuffle torch uses torch.randperm, --init torch
torch.nn.init.xavier_uniform_.
"""

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _xcv_py as xp  # noqa: E402

DEMOS = 18
STEPS = 800


def demo_data():
    """(X [N, 3], H [N, 2], W [N]) exactly as bench/mlp_train_bench.cc DemoData()."""
    slopes = (0.0, 20.38 * math.pi / 180.0, 28.30 * math.pi / 180.0)
    X, H, W = [], [], []
    t = np.arange(STEPS, dtype=np.float64)
    s = np.exp(-4.6 * t / (STEPS - 1))
    for d in range(DEMOS):
        slope = slopes[d % 3]
        depth = 0.6 + 0.3 * (d // 3)
        X.append(np.column_stack([s, np.full(STEPS, slope), np.full(STEPS, depth)]))
        h0 = 30.0 * np.sin(2.0 * math.pi * s) * (1.0 + slope) + 10.0 * depth * s \
            + 2.0 * np.sin(13.0 * s + 0.7 * d)
        h1 = -20.0 * np.cos(math.pi * s) * depth + 15.0 * slope * (1.0 - s) \
            + 2.0 * np.cos(11.0 * s + 1.3 * d)
        H.append(np.column_stack([h0, h1]))
        W.append((3.5 * s) ** 2)
    return np.vstack(X), np.vstack(H), np.concatenate(W)


def normalise(X, H, W):
    """The C++ trainer's normalisation (see libxcv/offline/include/xcv/offline/mlp_trainer.h)."""
    im = X.mean(axis=0)
    isd = X.std(axis=0)
    isd = np.where(isd < 1e-12 * np.maximum(1.0, np.abs(im)), 1.0, isd)
    om = (W[:, None] * H).sum(axis=0) / W.sum()
    osd = np.sqrt((W[:, None] * (H - om) ** 2).sum(axis=0) / W.sum())
    return (X - im) / isd, (H - om) / osd, W * (len(W) / W.sum())


class Mt19937_64:
    """std::mt19937_64 (C++11 [rand.predef]: the 10000th output for seed 5489 is
    9981545732273789042)."""
    N, M, MASK = 312, 156, (1 << 64) - 1

    def __init__(self, seed):
        self.mt = [seed & self.MASK]
        for i in range(1, self.N):
            prev = self.mt[-1]
            self.mt.append((6364136223846793005 * (prev ^ (prev >> 62)) + i) & self.MASK)
        self.index = self.N

    def __call__(self):
        if self.index >= self.N:
            mt = self.mt
            for i in range(self.N):
                y = (mt[i] & 0xFFFFFFFF80000000) | (mt[(i + 1) % self.N] & 0x7FFFFFFF)
                mt[i] = mt[(i + self.M) % self.N] ^ (y >> 1) ^ (0xB5026F5AA96619E9 if y & 1 else 0)
            self.index = 0
        y = self.mt[self.index]
        self.index += 1
        y ^= (y >> 29) & 0x5555555555555555
        y ^= (y << 17) & 0x71D67FFFEDA60000
        y ^= (y << 37) & 0xFFF7EEE000000000
        y ^= y >> 43
        return y & self.MASK


def xcv_xavier(torch, net, seed):
    """The C++ XavierInitMlp(seed): w = a (2u - 1), u = (r >> 11) 2^-53, w1, w2, w3 row by row.
    Returns the random stream, positioned where the C++ trainer starts its shuffles."""
    from torch import nn
    rng = Mt19937_64(seed)
    with torch.no_grad():
        for m in net:
            if isinstance(m, nn.Linear):
                out_f, in_f = m.weight.shape
                a = math.sqrt(6.0 / (in_f + out_f))
                w = [[a * (2.0 * ((rng() >> 11) * 2.0 ** -53) - 1.0) for _ in range(in_f)]
                     for _ in range(out_f)]
                m.weight.copy_(torch.tensor(w, dtype=torch.float64))
                m.bias.zero_()
    return rng


def xcv_permutations(rng, n, epochs):
    """The C++ trainer's per-epoch Fisher-Yates shuffles (j = Bounded(rng, i + 1): uniform in
    [0, i] by rejecting raw values below 2^64 mod (i + 1)), continuing the init's stream."""
    perms = []
    for _ in range(epochs):
        perm = list(range(n))
        for i in range(n - 1, 0, -1):
            m = i + 1
            threshold = (1 << 64) % m
            while True:
                r = rng()
                if r >= threshold:
                    break
            j = r % m
            perm[i], perm[j] = perm[j], perm[i]
        perms.append(perm)
    return perms


def train(torch, xn, tn, wn, epochs, batch, seed, init, shuffle):
    from torch import nn
    torch.manual_seed(seed)
    net = xp.build_torch_mlp("tanh", dtype=torch.float64)
    n = xn.shape[0]
    perms = None
    if init == "xcv":
        rng = xcv_xavier(torch, net, seed)
        if shuffle == "xcv":  # drawn before the timed epochs (pure Python is slow)
            perms = [torch.tensor(p, dtype=torch.int64) for p in xcv_permutations(rng, n, epochs)]
    else:
        for m in net:
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, betas=(0.9, 0.999), eps=1e-8)

    def full_loss():
        with torch.no_grad():
            return float((wn[:, None] * (net(xn) - tn) ** 2).mean())

    initial = full_loss()
    times, cpu_times, last_epoch_loss = [], [], float("nan")
    for epoch in range(epochs):
        t0 = time.perf_counter()
        c0 = time.process_time()
        perm = perms[epoch] if perms is not None else torch.randperm(n)
        loss_sum = 0.0
        for i in range(0, n, batch):
            idx = perm[i:i + batch]
            x, t, w = xn[idx], tn[idx], wn[idx]
            opt.zero_grad()
            loss = (w[:, None] * (net(x) - t) ** 2).mean()
            loss.backward()
            opt.step()
            loss_sum += loss.item() * len(idx)
        times.append(time.perf_counter() - t0)
        cpu_times.append(time.process_time() - c0)
        last_epoch_loss = loss_sum / n
    return times, cpu_times, initial, last_epoch_loss, full_loss()


def main():
    ap = argparse.ArgumentParser(
        description="Median PyTorch time per training epoch of the xcv 3-64-16-2 tanh MLP "
                    "(14,400 samples, batch 256, Adam, float64), as bench/mlp_train_bench.cc.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--epochs", type=int, default=20, help="epochs to train (and time)")
    ap.add_argument("--batch-size", type=int, default=256, help="samples per Adam step")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch.set_num_threads; 0 keeps torch's default")
    ap.add_argument("--seed", type=int, default=1,
                    help="seed of the initial weights and of torch's permutations")
    ap.add_argument("--init", choices=["xcv", "torch"], default="xcv",
                    help="initial weights: the C++ trainer's XavierInitMlp(seed), or "
                         "torch.nn.init.xavier_uniform_")
    ap.add_argument("--shuffle", choices=["xcv", "torch"], default="xcv",
                    help="mini-batch order: the C++ trainer's shuffles for the same --seed "
                         "(needs --init xcv; then both trainers see the same batches and their "
                         "losses must agree to rounding), or torch.randperm")
    ap.add_argument("--json", action="store_true",
                    help="print one JSON object (and nothing else) on stdout")
    args = ap.parse_args()
    if args.epochs < 1 or args.batch_size < 1 or args.threads < 0:
        ap.error("--epochs and --batch-size must be >= 1, --threads >= 0")

    xp.tune_malloc()
    import torch
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    X, H, W = demo_data()
    xn, tn, wn = (torch.from_numpy(np.ascontiguousarray(a)) for a in normalise(X, H, W))
    if args.shuffle == "xcv" and args.init != "xcv":
        ap.error("--shuffle xcv needs --init xcv (the shuffles continue the init's stream)")
    times, cpu_times, initial, last_epoch_loss, final = train(
        torch, xn, tn, wn, args.epochs, args.batch_size, args.seed, args.init, args.shuffle)
    res = {"torch_version": torch.__version__, "threads": torch.get_num_threads(),
           "samples": int(xn.shape[0]), "batch_size": args.batch_size, "epochs": args.epochs,
           "init": args.init, "shuffle": args.shuffle, "seed": args.seed,
           "cpu": platform.processor() or platform.machine(),
           "median_epoch_ms": 1e3 * statistics.median(times),
           "min_epoch_ms": 1e3 * min(times),
           "median_epoch_cpu_ms": 1e3 * statistics.median(cpu_times), "initial_loss": initial,
           "last_epoch_loss": last_epoch_loss, "final_loss": final}
    if args.json:
        print(json.dumps(res))
    else:
        print("PyTorch %s, %d thread(s), %d samples, batch %d, %d epochs: median %.2f ms/epoch "
              "(min %.2f, CPU %.2f); loss %.4g -> last epoch %.4g, final %.4g"
              % (res["torch_version"], res["threads"], res["samples"], args.batch_size,
                 args.epochs, res["median_epoch_ms"], res["min_epoch_ms"],
                 res["median_epoch_cpu_ms"], initial, last_epoch_loss, final))


if __name__ == "__main__":
    main()
