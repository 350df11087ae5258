#!/usr/bin/env python3
"""How many iterations a solve-free L1 method needs: evidence for issue 15's
L1 aim (an L1 objective no higher than L1D's in <= 3x the dct time).

    python3 bench/l1_first_order.py BUILD_DIR [OUT_DIR]

A splitting method (admm) pays one exact L2 solve per iteration, about a dct
solve, so the 3x budget allows it about two iterations after its L2 start.
A primal-dual method (Chambolle & Pock 2011, PDHG) solves nothing: each
iteration applies the operator K and its adjoint once. This script counts
the PDHG iterations needed on the benchmark's 1280x720 frame, so that their
cost can be set against the budget without building a solver first.

The problem is the reference's group L1 over RGB (GroupL1Objective):

    min_x  sum_p ||alpha (x_p - c_p)||_2 + sum_p ||(dx x)_p - gx_p||_2
                                         + sum_p ||(dy x)_p - gy_p||_2

with uniform weights, alpha = 0.2 and forward differences inside the image,
on frame 0 of `make_synthetic OUT 1280 720 1` (the norms are over the three
channels of one row). The script checks that tgpt's dct answer is this
problem's L2 optimum (the gradient of its least squares vanishes), scores
L1D (`irls`, preset L1D) and admm at 5, 10 and 20 iterations by the same
objective, then runs over-relaxed, diagonally preconditioned PDHG (Pock &
Chambolle 2011, steps 1/sum|K_ij| along rows and columns; the dual steps
times s and the primal ones divided by s, relaxation rho) from the L2
answer, its dual started at the clipped scaled residual, and prints the
iteration at which its objective first falls to L1D's. numpy, float64:
slow, but it counts iterations, not milliseconds. Last, tgpt's own pdhg
(reconstruct/pdhg_solver.h, built from these counts) is scored by the
same objective.
"""
import os
import subprocess
import sys
import time

build = sys.argv[1]
out = sys.argv[2] if len(sys.argv) > 2 else "out/bench/l1_first_order"
sys.path.insert(0, os.path.join(build, "python"))
import numpy as np  # noqa: E402
import tgpt  # noqa: E402

os.makedirs(out, exist_ok=True)
frame_path = os.path.join(out, "noisy.0000.exr")
if not os.path.exists(frame_path):
    subprocess.run([os.path.join(build, "bench", "make_synthetic"), out, "1280", "720", "1"],
                   check=True)
frame = tgpt.read_frame(frame_path)
ALPHA = 0.2
c = np.stack([frame[ch] for ch in "RGB"]).astype(np.float64)
gx = np.stack([frame["dx." + ch] for ch in "RGB"]).astype(np.float64)[:, :, :-1]
gy = np.stack([frame["dy." + ch] for ch in "RGB"]).astype(np.float64)[:, :-1, :]
targets = (ALPHA * c, gx, gy)


def apply_k(x):
    return ALPHA * x, x[:, :, 1:] - x[:, :, :-1], x[:, 1:, :] - x[:, :-1, :]


def apply_kt(d, h, v):
    out = ALPHA * d
    out[:, :, 1:] += h
    out[:, :, :-1] -= h
    out[:, 1:, :] += v
    out[:, :-1, :] -= v
    return out


def residuals(x):
    return [k - b for k, b in zip(apply_k(x), targets)]


def objective(x):
    return sum(np.sqrt((r ** 2).sum(0)).sum() for r in residuals(x))


def solve(solver, **options):
    start = time.perf_counter()
    xs, _ = tgpt.solve([frame], solver=solver, **options)
    seconds = time.perf_counter() - start
    return np.stack([xs[0][ch] for ch in "RGB"]).astype(np.float64), seconds


x_l2, _ = solve("dct")
# The L2 optimum: K^T (K x - b) = 0. A wrong difference or boundary
# convention here would leave a gradient of the order of the data.
stationarity = np.abs(apply_kt(*residuals(x_l2))).max()
print(f"dct (L2): group L1 {objective(x_l2):.0f}; |K^T(Kx - b)|max {stationarity:.2g}")
if stationarity > 1e-3:
    sys.exit("l1_first_order: the dct answer is not this problem's L2 optimum")
x_l1d, _ = solve("irls", preset="L1D")
l1d = objective(x_l1d)
print(f"irls L1D: group L1 {l1d:.0f}")
for iterations in (5, 10, 20):
    x, _ = solve("admm", max_iter=iterations)
    print(f"admm, {iterations} iterations: group L1 {objective(x):.0f}")

# Column sums of |K| (alpha plus one per difference touching the pixel) and
# row sums (alpha for a data row, 2 for a difference).
column = np.full_like(c, ALPHA)
column[:, :, 1:] += 1
column[:, :, :-1] += 1
column[:, 1:, :] += 1
column[:, :-1, :] += 1
tau = 1 / column
sigma = (1 / ALPHA, 0.5, 0.5)


def project(y):  # onto the unit ball of each row's RGB triple
    return y / np.maximum(np.sqrt((y ** 2).sum(0, keepdims=True)), 1)


for scale, rho in [(30, 1.0), (10, 1.8), (30, 1.8), (100, 1.8)]:
    x = x_l2.copy()
    y = [project(30 * r) for r in residuals(x_l2)]
    passed, trace = None, []
    for it in range(1, 81):
        x_new = x - tau / scale * apply_kt(*y)
        x_bar = 2 * x_new - x
        y_new = [project(yy + s * scale * (k - b))
                 for yy, s, k, b in zip(y, sigma, apply_k(x_bar), targets)]
        x = (1 - rho) * x + rho * x_new
        y = [(1 - rho) * a + rho * b for a, b in zip(y, y_new)]
        value = objective(x)
        if passed is None and value <= l1d:
            passed = it
        if it in (2, 4, 8, 16, 32, 48, 64, 80):
            trace.append(f"{it}: {value:.0f}")
    print(f"pdhg s={scale} rho={rho}: reaches L1D's objective at iteration "
          f"{passed if passed else '> 80'}; " + ", ".join(trace), flush=True)

# tgpt's pdhg (reconstruct/pdhg_solver.h: on this frame the plane path, which
# dualises the gradient rows only and takes the data term's exact prox;
# s = 1 / the rms residual norm, dual start r / ||r||, relaxation 1.8), by
# the same objective: at fixed iteration counts, and with its default
# stopping rule.
for iterations in (20, 30, 33):
    x, seconds = solve("pdhg", max_iter=iterations, tol=0)
    print(f"tgpt pdhg, {iterations} iterations: group L1 {objective(x):.0f}")
x, _ = solve("pdhg")
print(f"tgpt pdhg default: group L1 {objective(x):.0f}")

# Rendered frames: the L1 answer is much farther from the L2 one (fireflies),
# so every L1 method needs more iterations. Frame 3 of each acceptance scene
# at 4 gpt spp without dt (as scripts/demo.sh renders them, 256^2), scored as
# above: L1D, admm, and the fewest pdhg iterations whose answer reaches
# L1D's objective (a scan in steps of 10, then of 1 below the first ten
# that reaches it; PDHG's objective is not monotone, so an earlier count
# outside that last ten could reach it too).
print("\n| rendered frame | L2 | L1D | admm 20 / 50 iterations | pdhg iterations to L1D | pdhg default (iterations) |")
print("|---|---|---|---|---|---|")
for scene in ("cornell", "indirect_room", "mirror_glass_pan", "thin_bars"):
    path = os.path.join(out, f"{scene}.0003.exr")
    if not os.path.exists(path):
        subprocess.run([os.path.join(build, "tgpt"), "render", f"data/scenes/{scene}.json", "--frames", "3",
                        "--mode", "gpt", "--spp", "4", "--seed", "1", "--no-dt", "--quiet",
                        "--out", os.path.join(out, f"{scene}.%04d.exr")], check=True)
    frame = {k: v for k, v in tgpt.read_frame(path).items()
             if k in ("R", "G", "B") or k[:3] in ("dx.", "dy.")}
    c = np.stack([frame[ch] for ch in "RGB"]).astype(np.float64)
    targets = (ALPHA * c, np.stack([frame["dx." + ch] for ch in "RGB"]).astype(np.float64)[:, :, :-1],
               np.stack([frame["dy." + ch] for ch in "RGB"]).astype(np.float64)[:, :-1, :])
    l2, l1d = objective(solve("dct")[0]), objective(solve("irls", preset="L1D")[0])
    admm = [objective(solve("admm", max_iter=n)[0]) for n in (20, 50)]

    def reaches(n):
        return objective(solve("pdhg", max_iter=n, tol=0)[0]) <= l1d

    coarse = next((n for n in range(10, 1001, 10) if reaches(n)), None)
    fewest = next(n for n in range(coarse - 9, coarse + 1) if reaches(n)) if coarse else "> 1000"
    x, summary = tgpt.solve([frame], solver="pdhg")
    default = objective(np.stack([x[0][ch] for ch in "RGB"]).astype(np.float64))
    print(f"| {scene} | {l2:.1f} | {l1d:.1f} | {admm[0]:.1f} / {admm[1]:.1f} | {fewest} "
          f"| {default:.1f} ({summary['channels'][0]['iterations']}) |", flush=True)
