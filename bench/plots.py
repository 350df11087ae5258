#!/usr/bin/env python3
"""The figures of docs/benchmarks.md, from bench/scene_bench.py's results.json
and bench/scaling.py's scaling.json.

    python3 bench/plots.py OUT_DIR FIGURE_DIR

Writes FIGURE_DIR/pareto.png (relMSE against total time, one panel per
scene, with the Pareto front), FIGURE_DIR/flicker.png (the flicker metric
against total time) and FIGURE_DIR/scaling.png (time and peak memory against
pixels and against frames per window, log-log).
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

out, figures = sys.argv[1], sys.argv[2]
os.makedirs(figures, exist_ok=True)


def family(method):
    if method == "pt":
        return "pt", "k"
    if method.startswith("pt+"):
        return method, {"pt+nlm": "tab:brown", "pt+bilateral": "tab:olive", "pt+deflicker": "tab:gray"}[method]
    name = method[4:]
    if name.endswith("+deflicker"):
        return "irls + ffmpeg deflicker", "tab:gray"
    if name == "default":
        return "tgpt default", "tab:orange"
    if name.startswith("T "):
        return "temporal", "tab:red"
    families = {"dct": ("dct", "tab:blue"), "cg": ("cg", "tab:cyan"), "irls": ("irls", "tab:green"),
                "ceres": ("ceres", "tab:purple"), "admm": ("admm", "tab:pink")}
    # A configuration this table does not know yet is drawn, not dropped.
    return families.get(name.split()[0], (name, "tab:gray"))


def pareto(points):
    front, best = [], float("inf")
    for t, v in sorted(points):
        if v < best:
            front.append((t, v))
            best = v
    return front


def time_plot(rows, key, ylabel, filename):
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    cols = 2
    fig, axes = plt.subplots((len(scenes) + 1) // cols, cols, figsize=(12, 4.5 * ((len(scenes) + 1) // cols)),
                             squeeze=False)
    def count(r):
        a, b = (int(x) for x in r.get("frames", "0-0").split("-"))
        return b - a + 1

    for ax, scene in zip(axes.flat, scenes):
        mine = [dict(r) for r in rows if r["scene"] == scene and r.get(key) is not None and "total_s" in r]
        # Rows run on fewer frames (the slow configurations) are drawn at the
        # time they would take for the whole sequence, hollow.
        full = max(count(r) for r in mine) if mine else 1
        for r in mine:
            r["partial"] = count(r) < full
            r["total_s"] = r["total_s"] * full / count(r)
        seen = set()
        for method in ["pt", "pt+nlm", "pt+bilateral", "pt+deflicker"]:
            curve = sorted((r["total_s"], r[key]) for r in mine if r["method"] == method)
            if curve:
                label, color = family(method)
                ax.plot(*zip(*curve), "-o", color=color, ms=3, label=label)
        for r in mine:
            if not r["method"].startswith("gpt+"):
                continue
            label, color = family(r["method"])
            marker = {2: "v", 4: "o", 8: "^"}.get(r["spp"], "s")
            ax.plot(r["total_s"], r[key], marker, color=color, ms=5,
                    mfc="none" if r["partial"] else color,
                    label=None if label in seen else label + " (gpt)")
            seen.add(label)
        front = pareto([(r["total_s"], r[key]) for r in mine])
        if front:
            ax.plot(*zip(*front), ":", color="0.4", lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(scene)
        ax.set_xlabel("total time, render + reconstruction or filter (s, 256x256 frames)")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(scenes):]:
        ax.axis("off")
    fig.suptitle("gpt markers: down = 2 spp, circle = 4 spp, up = 8 spp; hollow = run on frames 0-1 only, time scaled to 6 frames")
    fig.tight_layout()
    fig.savefig(os.path.join(figures, filename), dpi=90)
    plt.close(fig)


results = os.path.join(out, "results.json")
if os.path.exists(results):
    rows = json.load(open(results))
    time_plot(rows, "relMSE", "relMSE (lower is better)", "pareto.png")
    time_plot(rows, "temporal_relMSE", "flicker: temporal relMSE (lower is better)", "flicker.png")

scaling = os.path.join(out, "scaling.json")
if os.path.exists(scaling):
    s = json.load(open(scaling))
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    for col, (kind, xkey, xlabel) in enumerate([("pixels", "pixels", "pixels"),
                                                ("window", "frames", "frames per window (256x256)")]):
        for series in s[kind]:
            pts = series["points"]
            if not pts:
                continue
            xs = [p[xkey] for p in pts]
            for row, (ykey, exp) in enumerate([("seconds", "time_exponent"), ("peak_mb", "memory_exponent")]):
                e = series[exp]
                label = series["solver"] + (f" (b = {e:.2f})" if e is not None else "")
                axes[row][col].plot(xs, [p[ykey] for p in pts], "-o", ms=3, label=label)
        for row, ylabel in enumerate(["wall time (s, median of 3)", "peak memory (MB)"]):
            ax = axes[row][col]
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle("scaling: y ~ x^b fitted by least squares in log-log")
    fig.tight_layout()
    fig.savefig(os.path.join(figures, "scaling.png"), dpi=90)
    plt.close(fig)
