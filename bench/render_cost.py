#!/usr/bin/env python3
"""The renderer's speed: paths per second of pt and gpt, and the cost of one
gpt sample in pt samples, on the shipped scenes.

    python3 bench/render_cost.py BUILD_DIR OUT_DIR [--quick] [--instructions] [--repetitions N]

Each configuration renders frames 5 and 6 as one `tgpt render` process
and times frame 6 (which has a next frame for dt), as a frame of a
sequence is rendered: after its predecessor (with --dt replay that call
traced frame 6's replays, and frame 6's call traces frame 7's;
render/path_tracer.h). The
time is the frame's render time from --json (BVH builds, the motion pass
and tracing; not the EXR write), the median of --repetitions runs (5 by
default, 1 with --quick) taken round robin. The cost of a sample is marginal: the time difference
between two spp levels divided by the spp difference, so the per-frame
fixed cost (the next frame's BVH build, the motion rays) is left out; the whole-frame
ratio at the demo's 4 gpt spp is reported beside it.

A second table pairs the runs: each repetition's eight renders follow one
another, all within about a minute, so its own ratio (its gpt marginal over its
pt marginal) shares that minute's machine speed, and the table gives the
median of those ratios with their range. `--dt replay` and `--no-dt` trace
the same paths per sample (to 0.02 pt samples in instructions), so the gap
between their two ratios gauges the run's noise; the JSON keeps every run's
seconds.

With --instructions it counts instructions instead of seconds: each
configuration renders at 64x64 on one thread under valgrind's cachegrind
(no cache simulation). Frame 6 within a run is the count of a run of frames
5-6 less that of a run of frame 5 alone (so the first frame's extra work
under --dt replay, which traces its own samples that a predecessor would
have shared, stays out, as in the timing), and the cost of a sample is its
marginal count from 4 to 12 spp (frame 6's EXR write is in the count, a
small part). One run each: with one thread the count does not depend on
the machine's load. --quick counts pt and gpt on the Cornell box.
On a shared VM, whose speed drifts by 10-25% within minutes, this is the
measure that repeats; it is a proxy, since an instruction of Embree's packet
kernels and one of the shading code do not take the same time.
"""
import json
import os
import re
import shutil
import statistics
import subprocess
import sys

build, out = sys.argv[1], sys.argv[2]
quick = "--quick" in sys.argv
instructions = "--instructions" in sys.argv
tgpt = os.path.join(build, "tgpt")
os.makedirs(out, exist_ok=True)
scenes = ["cornell", "mirror_glass_pan", "thin_bars", "indirect_room", "textured"]
if quick:
    scenes = scenes[:1]
repetitions = 1 if quick else 5
if "--repetitions" in sys.argv:
    at = sys.argv.index("--repetitions") + 1
    if at >= len(sys.argv) or not sys.argv[at].isdigit() or int(sys.argv[at]) < 1:
        sys.exit("render_cost: --repetitions needs a count >= 1")
    repetitions = int(sys.argv[at])
# (label, mode arguments, low spp, high spp)
configs = [
    ("pt", ["--mode", "pt"], 8, 88),
    ("gpt", ["--mode", "gpt"], 4, 44),
    ("gpt --dt replay", ["--mode", "gpt", "--dt", "replay"], 4, 44),
    ("gpt --no-dt", ["--mode", "gpt", "--no-dt"], 4, 44),
]


def render_once(scene, args, spp):
    # --aux-spp 0: the feature layers' own camera samples are a cost per
    # pixel, not per sample, and would be traced at the low spp only.
    result = subprocess.run(
        [tgpt, "render", f"data/scenes/{scene}.json", "--frames", "5-6", "--spp", str(spp),
         "--aux-spp", "0", "--out", os.path.join(out, "render_cost.%04d.exr"), "--quiet",
         "--json", "-"] + args,
        check=True, capture_output=True, text=True)
    return json.loads(result.stdout)["frames"][1]


def pixels(scene):
    with open(f"data/scenes/{scene}.json") as f:
        s = json.load(f)
    return s["width"] * s["height"]


def instructions_once(scene, args, spp, frames):
    # One thread: with two, the count would include TBB's waiting.
    result = subprocess.run(
        ["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null",
         tgpt, "render", f"data/scenes/{scene}.json", "--frames", frames, "--spp", str(spp),
         "--width", "64", "--height", "64", "--threads", "1", "--aux-spp", "0",
         "--out", os.path.join(out, "render_cost.%04d.exr"), "--quiet"] + args,
        check=True, capture_output=True, text=True)
    match = re.search(r"I\s+refs:\s+([\d,]+)", result.stderr)
    if not match:
        sys.exit(f"render_cost: cachegrind printed no instruction count for {scene} {args}")
    return int(match.group(1).replace(",", ""))


def instruction_table():
    if shutil.which("valgrind") is None:
        sys.exit("render_cost: --instructions needs valgrind (apt-get install valgrind)")
    rows = []
    low, high = 4, 12
    counted = configs[:2] if quick else configs
    for scene in scenes:
        per_sample = {}
        for label, args, _, _ in counted:
            counts = [instructions_once(scene, args, spp, "5-6") -
                      instructions_once(scene, args, spp, "5") for spp in (low, high)]
            per_sample[label] = (counts[1] - counts[0]) / (high - low)
            rows.append({"scene": scene, "config": label, "spp_low": low,
                         "instructions_low": counts[0], "spp_high": high,
                         "instructions_high": counts[1],
                         "instructions_per_sample": per_sample[label]})
        for row in rows:
            if row["scene"] == scene:
                row["pt_samples_per_sample"] = row["instructions_per_sample"] / per_sample["pt"]
    with open(os.path.join(out, "render_instructions.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print("| scene | render | instructions per sample (frame 6 at 64x64) | pt samples per sample |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['config']} | {r['instructions_per_sample'] / 1e6:.1f} M | "
              f"{r['pt_samples_per_sample']:.2f} |")


if instructions:
    instruction_table()
    sys.exit(0)

rows = []
for scene in scenes:
    # Round robin over the runs, so that a drift in the machine's speed (it is
    # shared) falls on every configuration alike; medians over repetitions.
    runs = {}
    for _ in range(repetitions):
        for label, args, low, high in configs:
            for spp in (low, high):
                runs.setdefault((label, spp), []).append(render_once(scene, args, spp))
    per_sample = {}
    for label, args, low, high in configs:
        t_low = statistics.median(f["seconds"] for f in runs[(label, low)])
        t_high = statistics.median(f["seconds"] for f in runs[(label, high)])
        paths, rays_low, rays_high = (runs[(label, high)][0]["paths"], runs[(label, low)][0]["rays"],
                                      runs[(label, high)][0]["rays"])
        marginal = (t_high - t_low) / (high - low)
        lows = [f["seconds"] for f in runs[(label, low)]]
        highs = [f["seconds"] for f in runs[(label, high)]]
        rays_per_sample = (rays_high - rays_low) / (high - low) / pixels(scene)
        per_sample[label] = (marginal, rays_per_sample)
        rows.append({"scene": scene, "config": label, "spp_low": low, "seconds_low": t_low,
                     "spp_high": high, "seconds_high": t_high, "paths_high": paths,
                     "paths_per_second_high": paths / t_high, "seconds_per_sample": marginal,
                     "rays_per_second_high": rays_high / t_high, "rays_per_pixel_sample": rays_per_sample,
                     "seconds_low_runs": lows, "seconds_high_runs": highs})
    for row in rows:
        if row["scene"] == scene:
            row["pt_samples_per_sample"] = row["seconds_per_sample"] / per_sample["pt"][0]
            pt_row = next(r for r in rows if r["scene"] == scene and r["config"] == "pt")
            paired = [((h - l) / (row["spp_high"] - row["spp_low"])) /
                      ((ph - pl) / (pt_row["spp_high"] - pt_row["spp_low"]))
                      for l, h, pl, ph in zip(row["seconds_low_runs"], row["seconds_high_runs"],
                                              pt_row["seconds_low_runs"], pt_row["seconds_high_runs"])]
            row["pt_samples_per_sample_paired"] = statistics.median(paired)
            row["pt_samples_per_sample_paired_runs"] = paired
            row["pt_rays_per_ray"] = row["rays_per_pixel_sample"] / per_sample["pt"][1]
            pt_per_sample_whole = pt_row["seconds_high"] / pt_row["spp_high"]
            row["pt_samples_per_sample_whole_frame"] = (
                row["seconds_low"] / row["spp_low"] / pt_per_sample_whole)

with open(os.path.join(out, "render_cost.json"), "w") as f:
    json.dump(rows, f, indent=1)
print("| scene | render | s/frame at high spp | paths/s | rays/s | marginal s/sample | rays per pixel sample "
      "| pt samples per sample: time | : rays | whole frame at low spp |")
print("|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r['scene']} | {r['config']} ({r['spp_high']} spp) | {r['seconds_high']:.2f} | "
          f"{r['paths_per_second_high'] / 1e6:.2f} M | {r['rays_per_second_high'] / 1e6:.2f} M | "
          f"{r['seconds_per_sample'] * 1e3:.1f} ms | {r['rays_per_pixel_sample']:.2f} | "
          f"{r['pt_samples_per_sample']:.2f} | {r['pt_rays_per_ray']:.2f} | {r['pt_samples_per_sample_whole_frame']:.2f} |")

print()
print("Paired: the median over repetitions of each repetition's own ratio, [its range]; "
      "the last column is the gap between `--dt replay` and `--no-dt`, which trace the same paths.")
print()
labels = [c[0] for c in configs if c[0] != "pt"]
print("| scene | " + " | ".join(labels) + " | replay vs no-dt |")
print("|---|" + "---|" * len(labels) + "---|")
for scene in scenes:
    by = {r["config"]: r for r in rows if r["scene"] == scene}
    cells = [f"{by[l]['pt_samples_per_sample_paired']:.2f} "
             f"[{min(by[l]['pt_samples_per_sample_paired_runs']):.2f}–"
             f"{max(by[l]['pt_samples_per_sample_paired_runs']):.2f}]" for l in labels]
    gap = (by["gpt --dt replay"]["pt_samples_per_sample_paired"] /
           by["gpt --no-dt"]["pt_samples_per_sample_paired"] - 1)
    print(f"| {scene} | " + " | ".join(cells) + f" | {gap * 100:+.1f}% |")
