#!/usr/bin/env bash
# make bench: the solver benchmarks (medians of 3 repetitions) and the IRLS
# schedule sweep, written to out/bench/.
set -euo pipefail
build=${1:-build}
mkdir -p out/bench
"$build/bench/solver_bench" --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
  --benchmark_out=out/bench/solver_bench.json --benchmark_out_format=json | tee out/bench/solver_bench.txt
"$build/bench/irls_sweep" | tee out/bench/irls_sweep.txt
python3 bench/solver_table.py "$build" out/bench/table | tee out/bench/solver_table.txt
"$build/bench/stability_sweep" | tee out/bench/stability.md
