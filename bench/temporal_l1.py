#!/usr/bin/env python3
"""Temporal L1 with motion, faster: the solver issue's aim, measured.

    python3 bench/temporal_l1.py BUILD_DIR SCENES_DIR [--quick] [--admm] [--pdhg]

SCENES_DIR is the scene benchmark's output (bench/scene_bench.py), whose
cached gpt frames (SCENES_DIR/<scene>/gpt<spp>/, frames 0-5 at 256^2, one
window) and 512-spp references (ref/) are the inputs. Each configuration is
`tgpt reconstruct --temporal` on every scene and spp found there; the solve
time is the sum over windows of the solver's own `seconds` in --json (the
channels are solved together, so each channel reports the same), the median
of 3 runs taken round robin over the configurations. relMSE and flicker
(temporal relMSE) are `tgpt metrics` against the references, once: the
answer is deterministic.

The baseline is `T irls default` (tgpt's irls schedule, 20 reweightings);
the aim (issue 15) is a temporal L1 solve at <= 0.5 of its time with relMSE
and flicker no more than 5% worse. Rows say "met" when all three hold.
"""
import json
import os
import statistics
import subprocess
import sys

args = sys.argv[1:]
build, scenes_dir = args[0], args[1]
quick = "--quick" in args
tgpt = os.path.join(build, "tgpt")
out = os.path.join(scenes_dir, "temporal_l1")
os.makedirs(out, exist_ok=True)
repetitions = 1 if quick else 3
configs = [
    ("T irls default", ["--solver", "irls", "--temporal"]),
    ("T irls, 8 reweightings", ["--solver", "irls", "--temporal", "--max-iter", "8"]),
]
if "--admm" in args:
    configs.append(("T admm, 30 iterations", ["--solver", "admm", "--temporal", "--max-iter", "30"]))
if "--pdhg" in args:
    configs.append(("T pdhg", ["--solver", "pdhg", "--temporal"]))

inputs = []
for scene in sorted(os.listdir(scenes_dir)):
    for spp in [4] if quick else [2, 4, 8]:
        gpt = os.path.join(scenes_dir, scene, f"gpt{spp}")
        ref = os.path.join(scenes_dir, scene, "ref")
        if os.path.isdir(gpt) and os.path.isdir(ref):
            inputs.append((scene, spp, gpt, ref))
if quick:
    inputs = inputs[:1]
if not inputs:
    sys.exit(f"temporal_l1.py: no SCENE/gpt<spp> and SCENE/ref folders in {scenes_dir} "
             "(run bench/scene_bench.py first)")


def folder(scene, spp, label):
    return os.path.join(out, f"{scene}-gpt{spp}-{label.replace(' ', '_').replace(',', '')}")


def solve(gpt, target, flags):
    summary = os.path.join(target, "summary.json")
    subprocess.run([tgpt, "reconstruct", "--in", os.path.join(gpt, "f.%04d.exr"),
                    "--out", os.path.join(target, "f.%04d.exr"), "--json", summary, "--quiet"] + flags,
                   check=True, capture_output=True, text=True)
    with open(summary) as f:
        s = json.load(f)
    seconds = sum(max(c["seconds"] for c in w["channels"]) for w in s["windows"])
    return seconds, s["windows"][0]["channels"][0]["brief_report"]


def score(ref, target):
    result = subprocess.run([tgpt, "metrics", "--ref", os.path.join(ref, "f.%04d.exr"),
                             "--test", os.path.join(target, "f.%04d.exr"), "--json", "-", "--quiet"],
                            check=True, capture_output=True, text=True)
    m = json.loads(result.stdout)["mean"]
    return m["relMSE"], m["temporal_relMSE"]


rows = []
for scene, spp, gpt, ref in inputs:
    times = {label: [] for label, _ in configs}
    reports = {}
    for _ in range(repetitions):
        for label, flags in configs:
            target = folder(scene, spp, label)
            os.makedirs(target, exist_ok=True)
            seconds, reports[label] = solve(gpt, target, flags)
            times[label].append(seconds)
    base = None
    for label, _ in configs:
        rel, flicker = score(ref, folder(scene, spp, label))
        row = {"scene": scene, "spp": spp, "config": label, "solve_seconds": statistics.median(times[label]),
               "runs": times[label], "relMSE": rel, "flicker": flicker, "report": reports[label]}
        if base is None:
            base = row
        row["time_ratio"] = row["solve_seconds"] / base["solve_seconds"]
        row["relMSE_change"] = rel / base["relMSE"] - 1
        row["flicker_change"] = flicker / base["flicker"] - 1
        row["met"] = row is not base and row["time_ratio"] <= 0.5 and row["relMSE_change"] <= 0.05 \
            and row["flicker_change"] <= 0.05
        rows.append(row)
        print(f"{scene} gpt{spp} {label}: {row['solve_seconds']:.3f} s", file=sys.stderr, flush=True)

with open(os.path.join(out, "results.json"), "w") as f:
    json.dump(rows, f, indent=1)
print("| scene | spp | configuration | solve time (median) | × T irls default | relMSE | change | flicker | change | aim |")
print("|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    if r["config"] == configs[0][0]:
        ratio = rel_change = flicker_change = verdict = ""
    else:
        ratio = f"{r['time_ratio']:.2f}"
        rel_change = f"{100 * r['relMSE_change']:+.1f}%"
        flicker_change = f"{100 * r['flicker_change']:+.1f}%"
        verdict = "met" if r["met"] else "missed"
    print(f"| {r['scene']} | {r['spp']} | {r['config']} | {r['solve_seconds']:.2f} s | {ratio} | "
          f"{r['relMSE']:.5f} | {rel_change} | {r['flicker']:.4f} | {flicker_change} | {verdict} |")
