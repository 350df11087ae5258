#!/usr/bin/env python3
"""Per-task cost of a farm run, and a projection to a 3840x2160, 1000-frame
sequence (docs/scale.md).

    python3 bench/farm_cost.py BUILD_DIR OUT_DIR [--quick]

Runs the tasks `tgpt farm` submits, one at a time on this machine, as their
own processes under /usr/bin/time -f '%e %M' (wall seconds, peak RSS): a
render task of one frame (gpt, 4 spp, with dt), a reconstruction window of
10 frames (irls default, --temporal, the default window) and the blend of
that window's frames, on the Cornell box at two sizes. It writes
farm_cost.json with the measurements per pixel (and per pixel and frame for
the window) and the disk traffic of each task (bytes read and written, from
the files' sizes), and the projection, which scales those linearly with the
pixel count: the renderer's cost per pixel, and every solver's, is linear
(docs/benchmarks.md's scaling runs).
"""
import json
import math
import os
import subprocess
import sys

build, out = sys.argv[1], sys.argv[2]
quick = "--quick" in sys.argv
tgpt = os.path.abspath(os.path.join(build, "tgpt"))
sizes = [(64, 48)] if quick else [(128, 96), (256, 192)]
window, spp = 10, 4
os.makedirs(out, exist_ok=True)


def timed(*args):
    """Runs a command under /usr/bin/time; returns (seconds, peak RSS bytes)."""
    r = subprocess.run(["/usr/bin/time", "-f", "%e %M", *map(str, args)], check=True,
                       capture_output=True, text=True)
    seconds, kb = r.stderr.strip().splitlines()[-1].split()
    return float(seconds), int(kb) * 1024


def size_of(paths):
    return sum(os.path.getsize(p) for p in paths)


rows = []
for w, h in sizes:
    folder = os.path.join(out, f"{w}x{h}")
    os.makedirs(os.path.join(folder, "frames"), exist_ok=True)
    scene = os.path.join(folder, "scene.json")
    text = open("data/scenes/cornell.json").read().replace('"width": 256, "height": 256',
                                                          f'"width": {w}, "height": {h}')
    open(scene, "w").write(text)
    frames = [os.path.join(folder, "frames", f"f.{k:04d}.exr") for k in range(window)]
    render = [timed(tgpt, "render", scene, "--frames", k, "--mode", "gpt", "--spp", spp,
                    "--out", os.path.join(folder, "frames", "f.%04d.exr"), "--quiet")
              for k in range(window)]
    parts = os.path.join(folder, "parts")
    common = ["reconstruct", "--in", os.path.join(folder, "frames", "f.%04d.exr"), "--out",
              os.path.join(folder, "rec", "f.%04d.exr"), "--solver", "irls", "--temporal",
              "--parts", parts, "--quiet"]
    os.makedirs(os.path.join(folder, "rec"), exist_ok=True)
    solve = timed(tgpt, *common, "--solve-window", 0)
    blend = timed(tgpt, *common, "--blend")
    outputs = [os.path.join(folder, "rec", f"f.{k:04d}.exr") for k in range(window)]
    pixels = w * h
    render_s = sorted(s for s, _ in render)[len(render) // 2]
    render_rss = max(m for _, m in render)
    rows.append({
        "width": w, "height": h, "pixels": pixels, "spp": spp, "window": window,
        "render_seconds_per_frame": render_s, "render_peak_rss": render_rss,
        "render_bytes_written_per_frame": size_of(frames) / window,
        "window_seconds": solve[0], "window_peak_rss": solve[1],
        "window_bytes_read": size_of(frames), "window_bytes_written": size_of([os.path.join(parts, "window.0000.exr")]),
        "blend_seconds": blend[0], "blend_peak_rss": blend[1],
        "blend_bytes_read": size_of(frames) + size_of([os.path.join(parts, "window.0000.exr")]),
        "blend_bytes_written": size_of(outputs),
    })
    r = rows[-1]
    print(f"{w}x{h}: render {render_s:.2f} s/frame ({render_rss / 2**20:.0f} MB), window {solve[0]:.2f} s "
          f"({solve[1] / 2**20:.0f} MB), blend {blend[0]:.2f} s ({blend[1] / 2**20:.0f} MB)")

# Projection from the larger size, linear in pixels; the fixed per-process
# part is measured by the two sizes' difference where there are two.
big = rows[-1]
target_pixels, target_frames = 3840 * 2160, 1000
scale = target_pixels / big["pixels"]
if len(rows) > 1:
    small = rows[0]
    def per_pixel(key):  # marginal cost per pixel
        return (big[key] - small[key]) / (big["pixels"] - small["pixels"])
else:
    def per_pixel(key):
        return big[key] / big["pixels"]
windows = 1 + math.ceil((target_frames - window) / 5)
render_task = per_pixel("render_seconds_per_frame") * target_pixels
window_task = per_pixel("window_seconds") * target_pixels
blend_task = per_pixel("blend_seconds") * target_pixels
projection = {
    "frames": target_frames, "width": 3840, "height": 2160, "spp": spp, "windows": windows,
    "render_seconds_per_frame": render_task,
    "window_seconds": window_task,
    "blend_seconds_per_window_of_frames": blend_task,
    "core_hours": (render_task * target_frames + window_task * windows + blend_task * target_frames / window)
                  * 2 / 3600,  # each task used both cores of this machine
    "render_bytes_per_frame": big["render_bytes_written_per_frame"] * scale,
    "window_peak_rss": per_pixel("window_peak_rss") * target_pixels,
    "render_peak_rss": per_pixel("render_peak_rss") * target_pixels,
}
blend_total = blend_task * target_frames / window  # one blend job blends every frame
projection["blend_seconds_total"] = blend_total
for nodes in (1, 10, 100):
    # Nodes of this machine's kind (2 cores) each run one task at a time; the
    # blend is one job and starts when every window has finished.
    parallel = render_task * target_frames + window_task * windows
    projection[f"wall_hours_{nodes}_nodes"] = (max(parallel / nodes, render_task + window_task)
                                               + blend_total) / 3600
json.dump({"machine": "2-vCPU VM", "rows": rows, "projection": projection},
          open(os.path.join(out, "farm_cost.json"), "w"), indent=2)
print(json.dumps(projection, indent=2))
