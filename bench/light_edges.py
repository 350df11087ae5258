#!/usr/bin/env python3
"""The very-direct split on the Cornell box: reconstruction error at the
light's edges with directly seen light left out of the gradients and the
solve (`tgpt render --very-direct`), and with it sampled and solved with the
rest (the default).

    /usr/bin/python3 bench/light_edges.py BUILD_DIR OUT_DIR [--quick]

Renders frames 0-5 of data/scenes/cornell.json in gpt mode at 4 spp both
ways (same seed: the colour layers are identical, only the gradients
differ) and a 256-spp pt reference, reconstructs both, and scores relMSE (tgpt's definition: (x - r)^2 / (r^2 + 0.01), mean
over pixels and channels) over the whole frame and over the edge band: the
pixels within 2 px of a pixel whose reference `emitted` differs from a
4-neighbour's. Images are read through `oiiotool --dumpdata` (9 digits),
with numpy from Debian's python3-numpy: run it with /usr/bin/python3.
"""
import json
import os
import subprocess
import sys

import numpy as np

build, out = sys.argv[1], sys.argv[2]
quick = "--quick" in sys.argv
tgpt = os.path.join(build, "tgpt")
scene = "data/scenes/cornell.json"
frames = "0-1" if quick else "0-5"
ref_spp = 32 if quick else 256
os.makedirs(out, exist_ok=True)


def run(*args):
    subprocess.run([str(a) for a in args], check=True)


def read(path, channels):
    """Channels of an EXR as an H x W x C float array (oiiotool --dumpdata)."""
    tmp = os.path.join(out, "tmp.exr")
    run("oiiotool", path, "--ch", channels, "-o", tmp)
    text = subprocess.run(["oiiotool", "--dumpdata", tmp], check=True, capture_output=True,
                          text=True).stdout
    pixels = {}
    for line in text.splitlines():
        line = line.strip()
        if not line.startswith("Pixel ("):
            continue
        where, values = line[len("Pixel ("):].split("):")
        x, y = map(int, where.split(","))
        pixels[(y, x)] = [float(v) for v in values.split()]
    h = max(k[0] for k in pixels) + 1
    w = max(k[1] for k in pixels) + 1
    image = np.zeros((h, w, len(next(iter(pixels.values())))))
    for (y, x), v in pixels.items():
        image[y, x] = v
    return image


def frame_list(spec):
    a, b = map(int, spec.split("-"))
    return list(range(a, b + 1))


for split in (True, False):
    folder = f"{out}/gpt" + ("_very_direct" if split else "")
    os.makedirs(folder, exist_ok=True)
    run(tgpt, "render", scene, "--frames", frames, "--mode", "gpt", "--spp", 4, "--seed", 1,
        "--out", f"{folder}/f.%04d.exr", *(["--very-direct"] if split else []), "--quiet")
os.makedirs(f"{out}/ref", exist_ok=True)
run(tgpt, "render", scene, "--frames", frames, "--spp", ref_spp, "--seed", 4,
    "--out", f"{out}/ref/f.%04d.exr", "--quiet")

configs = [
    ("irls", ["--solver", "irls"]),
    ("T irls", ["--solver", "irls", "--temporal"]),
    ("cg variance", ["--solver", "cg", "--weights", "variance"]),
    ("T cg variance", ["--solver", "cg", "--weights", "variance", "--temporal"]),
]
rows = []
for name, args in configs:
    for split in (True, False):
        tag = name.replace(" ", "_") + ("_very_direct" if split else "")
        os.makedirs(f"{out}/{tag}", exist_ok=True)
        gpt = f"{out}/gpt" + ("_very_direct" if split else "")
        run(tgpt, "reconstruct", "--in", f"{gpt}/f.%04d.exr", "--out",
            f"{out}/{tag}/f.%04d.exr", *args, "--quiet")
        whole, band = [], []
        for k in frame_list(frames):
            ref = read(f"{out}/ref/f.{k:04d}.exr", "R,G,B").astype(np.float64)
            e = read(f"{out}/ref/f.{k:04d}.exr", "emitted.R,emitted.G,emitted.B").sum(axis=2)
            test = read(f"{out}/{tag}/f.{k:04d}.exr", "R,G,B").astype(np.float64)
            rel = ((test - ref) ** 2 / (ref ** 2 + 0.01)).mean(axis=2)
            edge = np.zeros(e.shape, bool)
            edge[:, 1:] |= e[:, 1:] != e[:, :-1]
            edge[:, :-1] |= e[:, 1:] != e[:, :-1]
            edge[1:, :] |= e[1:, :] != e[:-1, :]
            edge[:-1, :] |= e[1:, :] != e[:-1, :]
            for _ in range(2):
                grown = edge.copy()
                grown[1:, :] |= edge[:-1, :]
                grown[:-1, :] |= edge[1:, :]
                grown[:, 1:] |= edge[:, :-1]
                grown[:, :-1] |= edge[:, 1:]
                edge = grown
            whole.append(rel.mean())
            band.append(rel[edge].mean())
        rows.append({"config": name, "very_direct": split, "relMSE": float(np.mean(whole)),
                     "relMSE_edge_band": float(np.mean(band)), "band_pixels": int(edge.sum())})
        print(f"{name:14s} very_direct={str(split):5s} relMSE {rows[-1]['relMSE']:.4g}  "
              f"edge band {rows[-1]['relMSE_edge_band']:.4g} ({rows[-1]['band_pixels']} px)")
os.remove(os.path.join(out, "tmp.exr"))
json.dump({"scene": scene, "frames": frames, "gpt_spp": 4, "ref_spp": ref_spp,
           "rows": rows},
          open(f"{out}/light_edges.json", "w"), indent=2)
