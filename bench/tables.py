#!/usr/bin/env python3
"""Markdown tables of bench/scene_bench.py's results.json, one per scene, as
docs/benchmarks.md shows them.

    python3 bench/tables.py OUT_DIR/results.json > tables.md
"""
import json
import sys

rows = json.load(open(sys.argv[1]))


def f(x, digits=3):
    if x is None or x == "":
        return "–"
    if isinstance(x, str):
        return x
    return f"{x:.{digits}g}"


for scene in dict.fromkeys(r["scene"] for r in rows):
    mine = [r for r in rows if r["scene"] == scene]
    ref = next((r for r in mine if r["method"] == "reference"), None)
    floor = next((r for r in mine if "relMSE_reference_floor" in r), {})
    print(f"### {scene}\n")
    if ref:
        print(f"Reference: pt at {ref['spp']} spp, {ref['render_s']:.0f} s of rendering. Its own noise "
              f"floors relMSE at about {f(floor.get('relMSE_reference_floor'))} and the flicker metric at "
              f"{f(floor.get('temporal_relMSE_reference_floor'))} (tgpt metrics' reference floor).\n")
    print("| method | spp | frames | total s | solve s (CPU s) | peak MB | iterations | relMSE | SSIM "
          "| flicker | tOF | pt at equal time: relMSE / flicker | irls default on the same frames: relMSE / flicker |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in mine:
        if r["method"] == "reference":
            continue
        if "error" in r:
            print(f"| {r['method']} | {r['spp']} | {r['frames']} | – | error: {r['error']} | | | | | | | | |")
            continue
        solve = ""
        if "solve_wall_s" in r:
            solve = f"{r['solve_wall_s']:.2f}" + (f" ({r['solve_cpu_s']:.2f})" if "solve_cpu_s" in r else "")
        eq = ""
        if "pt_equal_time_relMSE" in r:
            eq = f"{f(r['pt_equal_time_relMSE'])} / {f(r.get('pt_equal_time_flicker'))}"
        same = ""
        if "irls_default_same_frames_relMSE" in r:
            same = f"{f(r['irls_default_same_frames_relMSE'])} / {f(r.get('irls_default_same_frames_flicker'))}"
        print(f"| {r['method']} | {r['spp']} | {r.get('frames', '')} | {r['total_s']:.2f} | {solve} | "
              f"{f(r.get('peak_mb'), 4)} | {f(r.get('iterations'), 6)} | {f(r.get('relMSE'))} | "
              f"{f(r.get('SSIM'))} | {f(r.get('temporal_relMSE'))} | {f(r.get('tOF'))} | {eq} | {same} |")
    print()
