#!/usr/bin/env bash
# make bench: everything in docs/benchmarks.md, written to out/bench/.
# Google Benchmark kernels and solvers (medians of 3), the IRLS schedule
# sweep, the 720p solver table, the stability sweep, a solve-free L1 method's
# iteration count (about a minute), the renderer's cost, the
# scene benchmark (every solver against pt at equal time and denoisers) and
# the temporal L1 aim on its inputs (about 3 minutes), the
# scaling runs, and the figures (out/bench/figures/, copied to docs/img/).
# About 3.5 hours on 2 cores: the scene benchmark about 85 minutes (its
# renders, each timed 3 times, and the slow presets; 66 measured before the
# textured scene joined), the scaling runs
# about 60 (to 2048^2 and 32-frame windows), the 720p solver table about 25
# (one run each of L1L and L1Q at 8 minutes), the renderer's cost about 16
# in seconds and 25 in instructions (cachegrind, the measure that repeats on
# a shared VM);
# BENCH_QUICK=1 runs a small subset in a few minutes.
set -euo pipefail
build=${1:-build}
mkdir -p out/bench
"$build/bench/solver_bench" --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
  --benchmark_out=out/bench/solver_bench.json --benchmark_out_format=json | tee out/bench/solver_bench.txt
"$build/bench/irls_sweep" | tee out/bench/irls_sweep.txt
quick=${BENCH_QUICK:+--quick}
python3 bench/solver_table.py "$build" out/bench/table $quick | tee out/bench/solver_table.txt
"$build/bench/stability_sweep" | tee out/bench/stability.md
# matplotlib comes from Debian's python3-matplotlib: use Debian's python3.
py=python3
[ -x /usr/bin/python3 ] && py=/usr/bin/python3
# The PDHG iteration count of the L1 aim (numpy, through the Python module).
$py bench/l1_first_order.py "$build" out/bench/l1_first_order | tee out/bench/l1_first_order.txt
python3 bench/render_cost.py "$build" out/bench $quick | tee out/bench/render_cost.md
python3 bench/scene_bench.py "$build" out/bench/scenes $quick ${REF_FROM:+--ref-from "$REF_FROM"} | tee out/bench/scene_bench.txt
python3 bench/temporal_l1.py "$build" out/bench/scenes $quick | tee out/bench/temporal_l1.md
python3 bench/scaling.py "$build" out/bench/scaling $quick | tee out/bench/scaling.md
$py bench/plots.py out/bench/scenes out/bench/figures
$py bench/plots.py out/bench/scaling out/bench/figures
python3 bench/tables.py out/bench/scenes/results.json > out/bench/scene_tables.md
# Last, so that a run of this script without valgrind (make bench installs
# it) has done everything else.
python3 bench/render_cost.py "$build" out/bench/instructions --instructions $quick |
  tee out/bench/render_instructions.md
