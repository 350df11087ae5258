#!/usr/bin/env python3
"""The solver table of docs/benchmarks.md: time, peak memory, and the relMSE
each solver reaches against the L1L answer, on a synthetic 1280x720 frame.

    python3 bench/solver_table.py BUILD_DIR OUT_DIR [--quick]

Each configuration runs as its own `tgpt reconstruct` process under
/usr/bin/time, so peak memory (max RSS) is per solver. Process times
(including reading and writing the EXRs) are medians of 3 runs, except
for L1L and L1Q, which take about 8 minutes a run and run once (the table
takes about 25 minutes). Solver-only times and
ratios come from bench/solver_bench (Google Benchmark), measured in-process.
"""
import json
import os
import statistics
import subprocess
import sys

build, out = sys.argv[1], sys.argv[2]
quick = "--quick" in sys.argv
tgpt = os.path.join(build, "tgpt")
os.makedirs(out, exist_ok=True)
subprocess.run([os.path.join(build, "bench", "make_synthetic"), out, "1280", "720", "1", "16"], check=True)
noisy = os.path.join(out, "noisy.%04d.exr")

configs = [
    ("dct", ["--solver", "dct"], 3),
    ("cg none", ["--solver", "cg", "--preconditioner", "none"], 3),
    ("cg jacobi", ["--solver", "cg", "--preconditioner", "jacobi"], 3),
    ("cg dct", ["--solver", "cg", "--preconditioner", "dct"], 3),
    ("cg multigrid", ["--solver", "cg", "--preconditioner", "multigrid"], 3),
    ("cg jacobi, variance", ["--solver", "cg", "--preconditioner", "jacobi", "--weights", "variance"], 3),
    ("cg multigrid, variance", ["--solver", "cg", "--preconditioner", "multigrid", "--weights", "variance"], 3),
    ("irls default", ["--solver", "irls"], 3),
    ("irls L1D", ["--solver", "irls", "--preset", "L1D"], 3),
    ("irls converged", ["--solver", "irls", "--preset", "converged"], 3),
    ("irls L1L", ["--solver", "irls", "--preset", "L1L"], 1),
    ("irls L1Q", ["--solver", "irls", "--preset", "L1Q"], 1),
    ("irls L2D", ["--solver", "irls", "--preset", "L2D"], 3),
    ("irls L2Q", ["--solver", "irls", "--preset", "L2Q"], 3),
    ("admm, 20 iterations", ["--solver", "admm", "--max-iter", "20"], 3),
    ("admm default", ["--solver", "admm"], 3),
    ("pdhg default", ["--solver", "pdhg"], 3),
    ("pdhg, 33 iterations", ["--solver", "pdhg", "--max-iter", "33", "--tol", "0"], 3),
    ("ceres huber:0.1 cgnr", ["--solver", "ceres", "--loss", "huber:0.1"], 3),
]
# The answer every row is scored against: L1L (8 minutes a run), or in the
# quick mode tgpt's converged preset.
reference_name = "irls converged" if quick else "irls L1L"
if quick:
    configs = [(n, a, 1) for n, a, _ in configs if n in ("dct", "irls default", reference_name)]

rows = {}
for name, args, repeats in configs:
    tag = name.replace(" ", "_").replace(",", "").replace(":", "")
    times, rss = [], 0
    for _ in range(repeats):
        cmd = ["/usr/bin/time", "-f", "%e %M", tgpt, "reconstruct", "--in", noisy,
               "--out", os.path.join(out, tag + ".%04d.exr"), "--json", os.path.join(out, tag + ".json"),
               "--quiet"] + args
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f"{name}: {p.stderr.strip()}")
        seconds, kb = p.stderr.strip().splitlines()[-1].split()
        times.append(float(seconds))
        rss = max(rss, int(kb))
    summary = json.load(open(os.path.join(out, tag + ".json")))
    channel = summary["windows"][0]["channels"][0]
    rows[name] = {"tag": tag, "seconds": statistics.median(times), "runs": repeats, "peak_mb": rss / 1024,
                  "iterations": channel["iterations"], "inner": channel["inner_iterations"],
                  "objective": channel["objective"]}
    print(f"{name}: {rows[name]['seconds']:.2f} s, {rows[name]['peak_mb']:.0f} MB", flush=True)

reference = rows[reference_name]["tag"]
for name, row in rows.items():
    m = subprocess.run([tgpt, "metrics", "--ref", os.path.join(out, reference + ".%04d.exr"),
                        "--test", os.path.join(out, row["tag"] + ".%04d.exr"), "--json", "-", "--quiet"],
                       capture_output=True, text=True, check=True)
    row["relmse_vs_reference"] = json.loads(m.stdout[m.stdout.index("{"):])["mean"]["relMSE"]

# dct's process time is mostly reading and writing the frame: the time above
# it is what a solver adds to a per-frame CLI run.
base = rows["dct"]["seconds"]
lines = ["| solver | runs | process time (s, median) | above dct (s) | peak memory (MB) | iterations (inner) "
         f"| relMSE vs {reference_name.split()[1]} |",
         "|---|---|---|---|---|---|---|"]
for name, r in rows.items():
    lines.append(f"| {name} | {r['runs']} | {r['seconds']:.2f} | {r['seconds'] - base:.2f} | {r['peak_mb']:.0f} | "
                 f"{r['iterations']} ({r['inner']}) | {r['relmse_vs_reference']:.3g} |")
table = "\n".join(lines) + "\n"
open(os.path.join(out, "solver_table.md"), "w").write(table)
json.dump(rows, open(os.path.join(out, "solver_table.json"), "w"), indent=2)
print(table)
