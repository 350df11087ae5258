#!/usr/bin/env python3
"""The speed-accuracy trade on the shipped scenes: every solver and preset,
per frame and temporal, against path tracing at equal time and against
primal-domain denoisers.

    python3 bench/scene_bench.py BUILD_DIR OUT_DIR [--quick] [--scenes a,b]
                                 [--frames 0-7] [--slow-frames 2] [--ref-spp 512]
                                 [--ref-from DIR] [--retime] [--configs a,b]

Inputs, rendered and cached under OUT_DIR/<scene>/ (delete to redo); the
timed ones (gpt, pt) render 3 times and keep the median render time:
  ref/    pt at --ref-spp (seed 4): the reference, rendered once; its render
          time is logged.
          --ref-from DIR reuses DIR/<scene>/ref/f.%04d.exr when present (the
          acceptance script's 512-spp references, same seed and settings).
  gpt<N>/ gpt at N spp (seed 1) for N in GPT_SPP.
  pt<N>/  pt at N spp (seed 3) for N in PT_SPP: the equal-time curve.
Every configuration then runs as its own process under /usr/bin/time
(median wall time of 3 runs, CPU time user+sys, peak RSS), and `tgpt
metrics` scores it against the reference (relMSE, SSIM, flicker = temporal
relMSE, tOF). Slow configurations (irls L1Q and L1L, ceres) run on the first
--slow-frames frames only (2 by default: one frame pair for the flicker metric,
and a two-frame window for the temporal ceres solve), marked in the table,
with the default irls's scores on the same frames beside them. Results: OUT_DIR/results.csv
and results.json; bench/plots.py draws them.

--configs runs only the named solver configurations (as the table names
them, e.g. "default,T irls default"); the pt curve, the denoisers and the
reference always run.

--retime re-renders the cached gpt and pt inputs (3 times each, with the
present build) and updates the render and total times in an existing
results.json, without running the solvers again. It is for a renderer change
that leaves the frames byte-identical, and it stops, naming the folder, if
a frame changed.

The total time of a method is its render time plus its reconstruction (or
filter) time; "pt at equal time" interpolates pt's relMSE and flicker on
the pt curve (log-log in spp) at that total time.
"""
import csv
import hashlib
import json
import math
import os
import statistics
import subprocess
import sys
import time

args = sys.argv[1:]
build, out = args[0], args[1]


def option(name, default):
    return args[args.index(name) + 1] if name in args else default


quick = "--quick" in args
tgpt = os.path.join(build, "tgpt")
denoise = os.path.join(build, "bench", "denoise")
scenes = option("--scenes", "cornell,mirror_glass_pan,thin_bars,indirect_room,textured").split(",")
frames = option("--frames", "0-3" if quick else "0-5")
first, last = (int(x) for x in frames.split("-"))
n_frames = last - first + 1
slow_frames = f"{first}-{min(last, first + int(option('--slow-frames', '2')) - 1)}"
ref_spp = int(option("--ref-spp", "64" if quick else "512"))
ref_from = option("--ref-from", None)
GPT_SPP = [4] if quick else [2, 4, 8]
PT_SPP = [4, 16] if quick else [4, 8, 16, 32, 64]
FULL_SPP = 4  # every configuration runs on the gpt frames at this spp; the others get FAST
repetitions = 1 if quick else 3

# (name, arguments of tgpt reconstruct, slow)
CONFIGS = [
    ("dct", ["--solver", "dct"], False),
    ("cg none", ["--solver", "cg", "--preconditioner", "none"], False),
    ("cg jacobi", ["--solver", "cg", "--preconditioner", "jacobi"], False),
    ("cg dct", ["--solver", "cg", "--preconditioner", "dct"], False),
    ("cg multigrid", ["--solver", "cg", "--preconditioner", "multigrid"], False),
    ("irls default", ["--solver", "irls"], False),
    ("irls L1D", ["--solver", "irls", "--preset", "L1D"], False),
    ("irls converged", ["--solver", "irls", "--preset", "converged"], False),
    ("irls L1L", ["--solver", "irls", "--preset", "L1L"], True),
    ("irls L1Q", ["--solver", "irls", "--preset", "L1Q"], True),
]
for loss in ["huber:0.1", "cauchy:0.1", "soft_l1:0.1"]:
    for linear in ["cgnr", "sparse_normal_cholesky"]:
        CONFIGS.append((f"ceres {loss} {linear}", ["--solver", "ceres", "--loss", loss, "--linear-solver", linear], True))
# The default configuration (no solver flags: irls with --temporal and
# --features where the frames have the layers) and feature guidance per frame
# and on the L2 temporal solve.
CONFIGS += [
    ("default", [], False),
    ("irls features", ["--solver", "irls", "--features"], False),
    ("T cg features", ["--solver", "cg", "--temporal", "--features"], False),
]
TEMPORAL = [
    ("T cg multigrid", ["--solver", "cg", "--preconditioner", "multigrid", "--temporal"], False),
    ("T irls default", ["--solver", "irls", "--temporal"], False),
    ("T irls L1D", ["--solver", "irls", "--preset", "L1D", "--temporal"], False),
    ("T ceres huber:0.1 cgnr", ["--solver", "ceres", "--loss", "huber:0.1", "--linear-solver", "cgnr", "--temporal"], True),
]
CONFIGS += TEMPORAL
FAST = ["dct", "cg multigrid", "irls default", "T irls default", "default"]
if quick:
    CONFIGS = [c for c in CONFIGS if c[0] in FAST + ["ceres huber:0.1 cgnr"]]
if "--configs" in args:
    chosen = option("--configs", "").split(",")
    unknown = [c for c in chosen if c not in [name for name, _, _ in CONFIGS]]
    if unknown:
        sys.exit(f"--configs: unknown {', '.join(unknown)}")
    CONFIGS = [c for c in CONFIGS if c[0] in chosen]


def log(*a):
    print(*a, flush=True)


def timed(cmd):
    """Runs cmd under /usr/bin/time: (wall seconds, cpu seconds, peak MB, stdout)."""
    p = subprocess.run(["/usr/bin/time", "-f", "TIME %e %U %S %M"] + cmd, capture_output=True, text=True)
    if p.returncode != 0:
        return None, p.stderr.strip().splitlines()[-2:] if p.stderr else ["failed"]
    line = [l for l in p.stderr.splitlines() if l.startswith("TIME ")][-1].split()
    return (float(line[1]), float(line[2]) + float(line[3]), int(line[4]) / 1024, p.stdout), None


def frame_digests(path):
    return {f: hashlib.sha256(open(os.path.join(path, f), "rb").read()).hexdigest()
            for f in sorted(os.listdir(path)) if f.endswith(".exr")}


def render(scene, folder, mode, spp, seed, runs=1, force=False):
    """Renders frames into OUT/<scene>/<folder>/ unless cached (or `force`);
    returns the render seconds, the median of `runs` renders (the frames are
    byte-identical every time, so each run rewrites the same files)."""
    path = os.path.join(out, scene, folder)
    summary = os.path.join(path, "render.json")
    cached = json.load(open(summary)) if os.path.exists(summary) else None
    if force or cached is None or len(cached.get("render_runs", [None])) < runs:
        os.makedirs(path, exist_ok=True)
        seconds = []
        for _ in range(runs):
            subprocess.run([tgpt, "render", f"data/scenes/{scene}.json", "--frames", frames, "--mode", mode,
                            "--spp", str(spp), "--seed", str(seed), "--out", os.path.join(path, "f.%04d.exr"),
                            "--json", summary, "--quiet"], check=True)
            seconds.append(json.load(open(summary))["render_seconds"])
        cached = json.load(open(summary))
        cached["render_runs"] = seconds
        cached["render_seconds"] = statistics.median(seconds)
        json.dump(cached, open(summary, "w"), indent=1)
    return cached["render_seconds"]


def metrics(scene, test, frame_list):
    m = subprocess.run([tgpt, "metrics", "--ref", os.path.join(out, scene, "ref", "f.%04d.exr"),
                        "--test", test, "--frames", frame_list, "--json", "-", "--quiet"],
                       capture_output=True, text=True, check=True)
    return json.loads(m.stdout[m.stdout.index("{"):])["mean"]


def iterations(summary_path):
    try:
        s = json.load(open(summary_path))
        return sum(c.get("iterations", 0) for w in s.get("windows", []) for c in w.get("channels", []))
    except (OSError, ValueError):
        return ""


def pt_at(scene, seconds, key):
    """pt's metric at equal total time: log-log interpolation on the pt curve."""
    curve = sorted((r["total_s"], r[key]) for r in rows if r["scene"] == scene and r["method"] == "pt")
    if not curve or seconds <= 0:
        return None
    xs = [math.log(t) for t, _ in curve]
    ys = [math.log(max(v, 1e-30)) for _, v in curve]
    x = math.log(seconds)
    if x <= xs[0]:
        j = 0
    elif x >= xs[-1]:
        j = len(xs) - 2
    else:
        j = max(i for i in range(len(xs) - 1) if xs[i] <= x)
    if len(xs) == 1:
        return math.exp(ys[0])
    t = (x - xs[j]) / (xs[j + 1] - xs[j])
    return math.exp(ys[j] + t * (ys[j + 1] - ys[j]))


def fraction(frame_list):
    """The share of the sequence's frames that `frame_list` ("a-b") covers."""
    a, b = (int(x) for x in frame_list.split("-"))
    return (b - a + 1) / n_frames


def total_time(method, frame_list, render_s, solve_s=0.0):
    """A method's total time: pt's filters and the deflicker row add to the
    whole render, the solvers to the render of the frames they solved."""
    share = 1 if method.startswith("pt") or method.endswith("+deflicker") else fraction(frame_list)
    return render_s * share + solve_s


def write_results():
    """Equal-time columns, then results.csv and results.json (after every scene, so a
    stopped run keeps the scenes it finished)."""
    for r in rows:
        if r["method"].startswith("gpt+") and "total_s" in r:
            # equal time for the same frames: scale the pt curve's per-sequence time
            frac = fraction(r["frames"])
            r["pt_equal_time_relMSE"] = pt_at(r["scene"], r["total_s"] / frac, "relMSE")
            if "temporal_relMSE" in r:
                r["pt_equal_time_flicker"] = pt_at(r["scene"], r["total_s"] / frac, "temporal_relMSE")

    json.dump(rows, open(os.path.join(out, "results.json"), "w"), indent=1)
    keys = ["scene", "method", "spp", "frames", "render_s", "solve_wall_s", "solve_cpu_s", "total_s", "peak_mb",
            "iterations", "relMSE", "SSIM", "temporal_relMSE", "tOF", "relMSE_reference_floor",
            "temporal_relMSE_reference_floor", "pt_equal_time_relMSE", "pt_equal_time_flicker",
            "irls_default_same_frames_relMSE", "irls_default_same_frames_flicker", "error"]
    with open(os.path.join(out, "results.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    log(f"wrote {out}/results.csv and results.json ({len(rows)} rows)")


def retime():
    """--retime: new render times for the cached inputs, the scores kept."""
    rows.extend(json.load(open(os.path.join(out, "results.json"))))
    for scene in scenes:
        log(f"== {scene}")
        seconds = {}
        for mode, seed, levels in [("pt", 3, PT_SPP), ("gpt", 1, GPT_SPP)]:
            for spp in levels:
                folder = f"{mode}{spp}"
                before = frame_digests(os.path.join(out, scene, folder))
                seconds[folder] = render(scene, folder, mode, spp, seed, repetitions, force=True)
                if frame_digests(os.path.join(out, scene, folder)) != before:
                    sys.exit(f"{out}/{scene}/{folder}: the frames changed; run the whole benchmark again")
                log(f"{mode} {spp} spp: {seconds[folder]:.1f} s")
        for r in rows:
            if r["scene"] != scene or r["method"] == "reference":
                continue
            mode = "pt" if r["method"].startswith("pt") else "gpt"
            r["render_s"] = seconds[f"{mode}{r['spp']}"]
            if "total_s" not in r:
                continue
            r["total_s"] = total_time(r["method"], r["frames"], r["render_s"], r.get("solve_wall_s", 0))
    write_results()


rows = []
if "--retime" in args:
    retime()
    sys.exit(0)
for scene in scenes:
    log(f"== {scene}")
    ref_dir = os.path.join(out, scene, "ref")
    reused = ref_from and all(os.path.exists(os.path.join(ref_from, scene, "ref", f"f.{k:04d}.exr"))
                              for k in range(first, last + 1))
    if reused and not os.path.exists(os.path.join(ref_dir, "render.json")):
        os.makedirs(ref_dir, exist_ok=True)
        for k in range(first, last + 1):
            dst = os.path.join(ref_dir, f"f.{k:04d}.exr")
            if not os.path.exists(dst):
                os.link(os.path.join(ref_from, scene, "ref", f"f.{k:04d}.exr"), dst)
        src = json.load(open(os.path.join(ref_from, scene, "render-ref.json")))
        seconds = sum(f["seconds"] for f in src["frames"] if first <= f["frame"] <= last)
        json.dump({"render_seconds": seconds, "spp": src["spp"], "reused_from": ref_from},
                  open(os.path.join(ref_dir, "render.json"), "w"))
    ref_seconds = render(scene, "ref", "pt", ref_spp, 4)
    spp_used = json.load(open(os.path.join(ref_dir, "render.json"))).get("spp", ref_spp)
    log(f"reference: {spp_used} spp, {ref_seconds:.1f} s for {n_frames} frames")
    rows.append({"scene": scene, "method": "reference", "spp": spp_used, "render_s": ref_seconds})
    # The pt curve, and the denoisers on it.
    for spp in PT_SPP:
        seconds = render(scene, f"pt{spp}", "pt", spp, 3, repetitions)
        test = os.path.join(out, scene, f"pt{spp}", "f.%04d.exr")
        rows.append({"scene": scene, "method": "pt", "spp": spp, "render_s": seconds,
                     "total_s": total_time("pt", frames, seconds), "frames": frames, **metrics(scene, test, frames)})
        for method in ["nlm", "bilateral", "deflicker"]:
            folder = os.path.join(out, scene, f"pt{spp}-{method}")
            os.makedirs(folder, exist_ok=True)
            walls = []
            for _ in range(repetitions):
                result, error = timed([denoise, method, test, os.path.join(folder, "f.%04d.exr"), frames])
                if result is None:
                    sys.exit(f"{scene} pt{spp} {method}: {error}")
                walls.append(json.loads(result[3])["filter_seconds"])
            filt = statistics.median(walls)
            rows.append({"scene": scene, "method": f"pt+{method}", "spp": spp, "render_s": seconds,
                         "solve_wall_s": filt, "total_s": total_time("pt+" + method, frames, seconds, filt), "frames": frames,
                         **metrics(scene, os.path.join(folder, "f.%04d.exr"), frames)})
        log(f"pt {spp} spp: {seconds:.1f} s")
    # gpt and the solvers.
    for spp in GPT_SPP:
        seconds = render(scene, f"gpt{spp}", "gpt", spp, 1, repetitions)
        log(f"gpt {spp} spp: {seconds:.1f} s")
        inputs = os.path.join(out, scene, f"gpt{spp}", "f.%04d.exr")
        for name, cmd, slow in CONFIGS:
            if spp != FULL_SPP and name not in FAST:
                continue
            frame_list = slow_frames if slow else frames
            tag = name.replace(" ", "_").replace(":", "")
            folder = os.path.join(out, scene, f"gpt{spp}-{tag}")
            os.makedirs(folder, exist_ok=True)
            runs, error = [], None
            for _ in range(repetitions):
                result, error = timed([tgpt, "reconstruct", "--in", inputs, "--frames", frame_list,
                                       "--out", os.path.join(folder, "f.%04d.exr"),
                                       "--json", os.path.join(folder, "summary.json"), "--quiet"] + cmd)
                if result is None:
                    break
                runs.append(result)
            row = {"scene": scene, "method": f"gpt+{name}", "spp": spp, "render_s": seconds, "frames": frame_list}
            if not runs:
                row["error"] = " ".join(error)
                log(f"  {name}: error: {row['error']}")
                rows.append(row)
                continue
            wall = statistics.median(r[0] for r in runs)
            row.update({"solve_wall_s": wall, "solve_cpu_s": statistics.median(r[1] for r in runs),
                        "peak_mb": max(r[2] for r in runs), "iterations": iterations(os.path.join(folder, "summary.json")),
                        # the render time of the frames solved, plus the solve
                        "total_s": total_time(f"gpt+{name}", frame_list, seconds, wall),
                        **metrics(scene, os.path.join(folder, "f.%04d.exr"), frame_list)})
            if slow:
                # The per-frame default on the same frames, for comparison.
                same = metrics(scene, os.path.join(out, scene, f"gpt{spp}-irls_default", "f.%04d.exr"), frame_list)
                row["irls_default_same_frames_relMSE"] = same["relMSE"]
                row["irls_default_same_frames_flicker"] = same.get("temporal_relMSE")
            if name == "irls default" and not slow:
                # ffmpeg's deflicker on the per-frame G-PT output: the naive
                # temporal post-process against the temporal solve.
                folder_d = folder + "-deflicker"
                os.makedirs(folder_d, exist_ok=True)
                walls = []
                for _ in range(repetitions):
                    result, error = timed([denoise, "deflicker", os.path.join(folder, "f.%04d.exr"),
                                           os.path.join(folder_d, "f.%04d.exr"), frame_list])
                    if result is None:
                        sys.exit(f"{scene} deflicker: {error}")
                    walls.append(json.loads(result[3])["filter_seconds"])
                filt = statistics.median(walls)
                rows.append({"scene": scene, "method": "gpt+irls default+deflicker", "spp": spp,
                             "render_s": seconds, "frames": frame_list, "solve_wall_s": wall + filt,
                             "total_s": total_time("gpt+irls default+deflicker", frame_list, seconds, wall + filt),
                             **metrics(scene, os.path.join(folder_d, "f.%04d.exr"), frame_list)})
            log(f"  {name}: {wall:.2f} s, relMSE {row['relMSE']:.4g}, flicker {row.get('temporal_relMSE', float('nan')):.4g}")
            rows.append(row)
    write_results()
