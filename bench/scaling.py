#!/usr/bin/env python3
"""Time and peak memory of each solver against pixel count and against
frames per window, with fitted exponents (t ~ N^b by least squares in log-log),
and against sequence length at a fixed window (memory must stay flat).

    python3 bench/scaling.py BUILD_DIR OUT_DIR [--quick] [--repetitions N] [--solvers A,B]

Inputs are bench/make_synthetic sequences (colour, dx, dy, dt and variances;
zero motion, so dct's 3D solve applies to the temporal case too). Each point
is its own `tgpt reconstruct` process under /usr/bin/time: median wall time
of 3 runs and the peak RSS, with the peak per pixel and frame, and the
growth over what the process held when the plan was opened against the
window's memory estimate (tgpt reconstruct --json's "memory"). Pixel scaling: square frames 128^2 ... 2048^2
per frame and with --temporal on windows of 4 frames. Window scaling: 256^2,
one window of W = 1 ... 32 frames. ceres needs about 3.7 GB per megapixel
per frame, 4.6 GB per megapixel-frame with temporal terms, so its temporal
pixel series stops at 512^2 (4 frames of 1024^2 would need about 19 GB of
the 24 GB machine). Results in
OUT_DIR/scaling.json; bench/plots.py draws them. --solvers runs only the
named rows of SOLVERS (e.g. "default,irls default"), into a separate OUT_DIR.
"""
import json
import math
import os
import statistics
import subprocess
import sys

build, out = sys.argv[1], sys.argv[2]
quick = "--quick" in sys.argv
tgpt = os.path.join(build, "tgpt")
make = os.path.join(build, "bench", "make_synthetic")
os.makedirs(out, exist_ok=True)
# --repetitions 1 for the memory table alone (peak RSS does not need a
# median; the times are then single runs).
repetitions = int(sys.argv[sys.argv.index("--repetitions") + 1]) if "--repetitions" in sys.argv \
    else 1 if quick else 3
SIZES = [128, 256] if quick else [128, 256, 512, 1024, 2048]
WINDOWS = [1, 2, 4] if quick else [1, 2, 4, 8, 16, 32]
# (name, arguments, None or the largest frame size per frame and temporal)
SOLVERS = [
    ("dct", ["--solver", "dct"], None),
    ("cg dct", ["--solver", "cg"], None),
    ("cg jacobi", ["--solver", "cg", "--preconditioner", "jacobi"], None),
    ("cg multigrid", ["--solver", "cg", "--preconditioner", "multigrid"], None),
    ("irls default", ["--solver", "irls"], None),
    ("admm", ["--solver", "admm"], None),
    # no solver flags: the default configuration, which turns on temporal
    # terms itself (so its temporal series gets only --window and --step)
    ("default", [], None),
    ("ceres huber:0.1 cgnr", ["--solver", "ceres", "--loss", "huber:0.1"], (2048, 512)),
]


if "--solvers" in sys.argv:
    at = sys.argv.index("--solvers") + 1
    if at >= len(sys.argv):
        sys.exit("scaling.py: --solvers needs a list, e.g. --solvers 'default,irls default'")
    wanted = sys.argv[at].split(",")
    unknown = [w for w in wanted if w not in [s[0] for s in SOLVERS]]
    if unknown:
        sys.exit(f"scaling.py: unknown --solvers {unknown}; known: {[s[0] for s in SOLVERS]}")
    SOLVERS = [s for s in SOLVERS if s[0] in wanted]


def temporal_flags(name, window, step):
    """The flags of a temporal run: the default configuration chooses
    --temporal itself (given, it would not be the default)."""
    flags = ["--window", str(window), "--step", str(step)]
    return flags if name == "default" else ["--temporal"] + flags


def synthetic(size, frames):
    folder = os.path.join(out, f"synthetic-{size}-{frames}")
    if not os.path.exists(os.path.join(folder, f"noisy.{frames - 1:04d}.exr")):
        subprocess.run([make, folder, str(size), str(size), str(frames), "16"], check=True)
    return os.path.join(folder, "noisy.%04d.exr")


def run(inputs, frames, extra):
    """Median wall time, peak RSS (MB) and the JSON summary's memory."""
    walls, peak, memory = [], 0, {}
    summary = os.path.join(out, "scaling-summary.json")
    for _ in range(repetitions):
        cmd = ["/usr/bin/time", "-f", "TIME %e %M", tgpt, "reconstruct", "--in", inputs, "--frames",
               f"0-{frames - 1}", "--out", os.path.join(out, "scaling-out.%04d.exr"), "--quiet",
               "--json", summary] + extra
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            return None
        line = [l for l in p.stderr.splitlines() if l.startswith("TIME ")][-1].split()
        walls.append(float(line[1]))
        peak = max(peak, int(line[2]) / 1024)
        memory = json.load(open(summary))["memory"]
    return statistics.median(walls), peak, memory


def point(key, value, r, pixel_frames):
    """One result: time, peak, and bytes per pixel and frame of the window."""
    seconds, peak, memory = r
    growth = memory["peak_resident_bytes"] - memory["resident_at_open_bytes"]
    return {key: value, "seconds": seconds, "peak_mb": peak,
            "peak_bytes_per_pixel_frame": peak * 2**20 / pixel_frames,
            "growth_bytes_per_pixel_frame": growth / pixel_frames,
            "estimate_bytes_per_pixel_frame": memory["window_estimate_bytes"] / pixel_frames}


def fit(points):
    """Exponent b of y ~ x^b by least squares on log-log points."""
    pts = [(math.log(x), math.log(y)) for x, y in points if y > 0]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx if sxx > 0 else None


results = {"pixels": [], "window": [], "sequence": []}
for name, args, limit in SOLVERS:
    for temporal in [False, True]:
        label = ("T " if temporal else "") + name
        series = []
        for size in SIZES:
            if limit and size > limit[temporal]:
                continue
            frames = 4 if temporal else 1
            extra = args + (temporal_flags(name, 4, 4) if temporal else [])
            r = run(synthetic(size, frames), frames, extra)
            if r:
                series.append(point("pixels", size * size, r, size * size * frames))
                print(f"{label} {size}^2: {r[0]:.2f} s, {r[1]:.0f} MB, "
                      f"{series[-1]['peak_bytes_per_pixel_frame']:.0f} B per pixel and frame", flush=True)
        results["pixels"].append({"solver": label, "points": series,
                                  "time_exponent": fit([(p["pixels"], p["seconds"]) for p in series]),
                                  "memory_exponent": fit([(p["pixels"], p["peak_mb"]) for p in series])})
for name, args, limit in SOLVERS:
    label = "T " + name
    series = []
    for w in WINDOWS:
        r = run(synthetic(256, max(WINDOWS)), w, args + temporal_flags(name, w, w))
        if r:
            series.append(point("frames", w, r, 256 * 256 * w))
            print(f"{label} window {w}: {r[0]:.2f} s, {r[1]:.0f} MB", flush=True)
    results["window"].append({"solver": label, "points": series,
                              "time_exponent": fit([(p["frames"], p["seconds"]) for p in series]),
                              "memory_exponent": fit([(p["frames"], p["peak_mb"]) for p in series])})
# Sliding windows: peak memory must follow the window (10 frames, step 5),
# not the sequence length.
SEQUENCES = [10, 20] if quick else [10, 20, 40]
for name, args, _ in [s for s in SOLVERS if s[0] == "cg jacobi"]:
    series = []
    for n in SEQUENCES:
        r = run(synthetic(256, max(SEQUENCES)), n, args + ["--temporal", "--window", "10", "--step", "5"])
        if r:
            series.append(point("frames", n, r, 256 * 256 * 10))
            print(f"T {name} sequence of {n}: {r[0]:.2f} s, {r[1]:.0f} MB", flush=True)
    results["sequence"].append({"solver": "T " + name, "points": series,
                                "time_exponent": fit([(p["frames"], p["seconds"]) for p in series]),
                                "memory_exponent": fit([(p["frames"], p["peak_mb"]) for p in series])})
json.dump(results, open(os.path.join(out, "scaling.json"), "w"), indent=1)
print("| scaling | solver | time exponent | memory exponent |")
print("|---|---|---|---|")
for kind in ["pixels", "window", "sequence"]:
    for s in results[kind]:
        te = f"{s['time_exponent']:.2f}" if s["time_exponent"] is not None else "-"
        me = f"{s['memory_exponent']:.2f}" if s["memory_exponent"] is not None else "-"
        print(f"| {kind} | {s['solver']} | {te} | {me} |")
# The largest point of each pixel series: bytes per pixel and frame of its
# window (peak RSS; growth over the process at open; the estimate).
print()
print("| solver | largest frames | peak B per pixel·frame | growth | estimate |")
print("|---|---|---|---|---|")
for s in results["pixels"]:
    if s["points"]:
        p = s["points"][-1]
        side = int(math.sqrt(p["pixels"]))
        print(f"| {s['solver']} | {side}^2 | {p['peak_bytes_per_pixel_frame']:.0f} | "
              f"{p['growth_bytes_per_pixel_frame']:.0f} | {p['estimate_bytes_per_pixel_frame']:.0f} |")
