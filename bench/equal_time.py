#!/usr/bin/env python3
"""The equal-time verdict of bench/scene_bench.py's results: each gpt
configuration against pt, pt + bilateral and pt + non-local means, each
interpolated (log-log in total time, as scene_bench.py does for pt) at the
configuration's total time.

    python3 bench/equal_time.py OUT_DIR/results.json [--methods "gpt+default,gpt+T irls default"]

Prints a Markdown table per method: scene, spp, total time, the method's
relMSE and flicker, each baseline's at the same time, and the ratio of the
best baseline's relMSE to the method's (above 1: the method wins). A time
outside a baseline's measured curve is extrapolated from its two nearest
points and marked with a *.
"""
import json
import math
import sys

rows = json.load(open(sys.argv[1]))
methods = (sys.argv[sys.argv.index("--methods") + 1].split(",") if "--methods" in sys.argv
           else ["gpt+default"])
BASELINES = ["pt", "pt+bilateral", "pt+nlm"]


def at(scene, method, seconds, key):
    """(value, extrapolated) of `method`'s `key` at `seconds` on its curve."""
    curve = sorted((r["total_s"], r[key]) for r in rows
                   if r["scene"] == scene and r["method"] == method and key in r and r.get(key) is not None)
    if not curve:
        return None, False
    xs = [math.log(t) for t, _ in curve]
    ys = [math.log(max(v, 1e-30)) for _, v in curve]
    x = math.log(seconds)
    if len(xs) == 1:
        return math.exp(ys[0]), True
    outside = x < xs[0] or x > xs[-1]
    j = 0 if x <= xs[0] else len(xs) - 2 if x >= xs[-1] else max(i for i in range(len(xs) - 1) if xs[i] <= x)
    t = (x - xs[j]) / (xs[j + 1] - xs[j])
    return math.exp(ys[j] + t * (ys[j + 1] - ys[j])), outside


def f(v, extrapolated=False):
    return "–" if v is None else f"{v:.3g}{'*' if extrapolated else ''}"


for method in methods:
    print(f"#### {method} against the primal baselines at equal total time\n")
    print("| scene | spp | total s | relMSE | flicker | " +
          " | ".join(f"{b}: relMSE / flicker" for b in BASELINES) +
          " | best baseline relMSE ÷ method's | pt relMSE ÷ method's |")
    print("|---|---|---|---|---|" + "---|" * len(BASELINES) + "---|---|")
    for r in rows:
        if r["method"] != method or "total_s" not in r or "relMSE" not in r:
            continue
        cells, best = [], None
        pt = None
        for b in BASELINES:
            rel, e1 = at(r["scene"], b, r["total_s"], "relMSE")
            fl, e2 = at(r["scene"], b, r["total_s"], "temporal_relMSE")
            cells.append(f"{f(rel, e1)} / {f(fl, e2)}")
            if rel is not None:
                best = rel if best is None else min(best, rel)
            if b == "pt":
                pt = rel
        print(f"| {r['scene']} | {r['spp']} | {r['total_s']:.2f} | {f(r['relMSE'])} | "
              f"{f(r.get('temporal_relMSE'))} | " + " | ".join(cells) +
              f" | {f(best / r['relMSE'] if best else None)} | {f(pt / r['relMSE'] if pt else None)} |")
    print()
