// Google Benchmark suite for the reconstruction kernels and solvers at 720p.
//
//   build/bench/solver_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only
//
// Every solve benchmark reports its iterations and objective as counters, so
// a row of the output says both what a solver cost and what it reached.
#include <benchmark/benchmark.h>
#include <oneapi/tbb/parallel_for.h>

#include <cmath>
#include <opencv2/core.hpp>

#include "bench/synthetic.h"
#include "reconstruct/dct_solver.h"
#include "reconstruct/reconstruct_frame.h"

namespace tgpt::bench {
namespace {

constexpr int kWidth = 1280;
constexpr int kHeight = 720;

const ScreenedPoissonProblem& Problem(bool variance) {
  static const ScreenedPoissonProblem uniform = SyntheticProblem(kWidth, kHeight, 1, false);
  static const ScreenedPoissonProblem weighted = SyntheticProblem(kWidth, kHeight, 1, true);
  return variance ? weighted : uniform;
}

void BM_ApplyNormal(benchmark::State& state) {
  const ScreenedPoissonProblem& p = Problem(false);
  const PoissonOperator op(p);
  LeastSquaresSystem s;
  BuildSystem(p, 0, op, &s);
  std::vector<float> y(size_t(op.unknowns())), scratch(1);
  for (auto _ : state) {
    op.ApplyNormal(s.w2.data(), p.channels[0].color.data(), y.data(), scratch.data());
    benchmark::DoNotOptimize(y.data());
  }
  state.SetItemsProcessed(state.iterations() * op.unknowns());
}
BENCHMARK(BM_ApplyNormal)->Unit(benchmark::kMillisecond)->UseRealTime();

// One CG iteration on one channel (no preconditioner): the per-iteration cost.
void BM_CgIteration(benchmark::State& state) {
  const ScreenedPoissonProblem& p = Problem(false);
  const PoissonOperator op(p);
  LeastSquaresSystem s;
  BuildSystem(p, 0, op, &s);
  CgOptions o;
  o.preconditioner = static_cast<PreconditionerType>(state.range(0));
  o.max_iterations = 1;
  o.tolerance = 1e-12;
  CgSolver cg(o);
  benchmark::DoNotOptimize(cg.Compute(op, s).ok());
  std::vector<float> x = p.channels[0].color;
  for (auto _ : state) {
    SolverSummary summary = cg.Solve(s, x.data());
    benchmark::DoNotOptimize(summary.objective);
  }
  state.SetLabel(PreconditionerName(o.preconditioner));
}
BENCHMARK(BM_CgIteration)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void RunSolve(benchmark::State& state, const SolverOptions& options, bool variance) {
  const ScreenedPoissonProblem& p = Problem(variance);
  ReconstructResult r;
  for (auto _ : state) {
    Status s = SolveProblem(p, options, &r);
    if (!s.ok()) {
      state.SkipWithError(s.message().c_str());
      return;
    }
  }
  state.counters["iterations"] = r.summaries[0].iterations;
  state.counters["inner"] = r.summaries[0].inner_iterations;
  state.counters["objective"] = r.summaries[0].objective;
  state.counters["residual"] = r.summaries[0].final_residual;
  // One objective for every solver: the group L1 of the G-PT reference's L1
  // presets (irls' own presets minimise the per-channel L1 instead).
  const PoissonOperator op(p);
  std::vector<LeastSquaresSystem> systems(p.channels.size());
  for (size_t c = 0; c < systems.size(); ++c) BuildSystem(p, int(c), op, &systems[c]);
  state.counters["group_l1"] = GroupL1Objective(op, Views(systems), r.channels);
}

// The bare transform floor of an exact L2 solve: per channel (in parallel,
// as the solvers run them), the forward 2D DCT of a float plane, a division
// by the eigenvalues and the inverse DCT, with cv::dct on CV_32F (arg 0) or
// CV_64F (arg 1). Nothing else: no right-hand side, no residuals.
void BM_DctFloor(benchmark::State& state) {
  const ScreenedPoissonProblem& p = Problem(false);
  const int w = p.width, h = p.height;
  const int type = state.range(0) ? CV_64F : CV_32F;
  cv::Mat eigen(h, w, type);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const double e = 0.04 + (2 - 2 * std::cos(M_PI * u / w)) + (2 - 2 * std::cos(M_PI * v / h));
      if (type == CV_32F) {
        eigen.at<float>(v, u) = float(e);
      } else {
        eigen.at<double>(v, u) = e;
      }
    }
  }
  std::vector<cv::Mat> planes(p.channels.size());
  for (size_t c = 0; c < planes.size(); ++c) {
    cv::Mat(h, w, CV_32F, const_cast<float*>(p.channels[c].color.data()))
        .convertTo(planes[c], type);
  }
  for (auto _ : state) {
    tbb::parallel_for(size_t(0), planes.size(), [&](size_t c) {
      cv::Mat& m = planes[c];
      cv::dct(m, m);
      cv::divide(m, eigen, m);
      cv::dct(m, m, cv::DCT_INVERSE);
    });
    benchmark::DoNotOptimize(planes[0].data);
  }
  state.SetLabel(state.range(0) ? "double" : "float");
}
BENCHMARK(BM_DctFloor)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same floor with tgpt's own transform: DctSolver::ApplyInverse (float,
// in place, each 1D pass in parallel row blocks) per channel, in parallel.
// Why beside cv::dct's: three whole-plane cv::dct calls on two threads leave
// one thread idle for a third of the time, so the dct solver can beat that
// floor; this one is what its transforms cost, with the copy of the input
// and the division by the eigenvalues that any solve needs.
void BM_DctFloorRowBlocks(benchmark::State& state) {
  const ScreenedPoissonProblem& p = Problem(false);
  const PoissonOperator op(p);
  std::vector<DctSolver> dct(p.channels.size());
  std::vector<std::vector<float>> x(p.channels.size());
  for (size_t c = 0; c < dct.size(); ++c) {
    if (!dct[c].Compute(op, p.alpha * p.alpha, 1.0, 1.0).ok()) {
      state.SkipWithError("dct: Compute failed");
      return;
    }
    x[c] = p.channels[c].color;
  }
  for (auto _ : state) {
    tbb::parallel_for(size_t(0), dct.size(), [&](size_t c) {
      dct[c].ApplyInverse(p.channels[c].color.data(), x[c].data());
    });
    benchmark::DoNotOptimize(x[0].data());
  }
  state.SetLabel("float, row blocks");
}
BENCHMARK(BM_DctFloorRowBlocks)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_Dct(benchmark::State& state) {
  SolverOptions o;
  o.solver = "dct";
  RunSolve(state, o, false);
}
BENCHMARK(BM_Dct)->Unit(benchmark::kMillisecond)->UseRealTime();

// Args: preconditioner, variance weights.
void BM_Cg(benchmark::State& state) {
  SolverOptions o;
  o.solver = "cg";
  o.cg.preconditioner = static_cast<PreconditionerType>(state.range(0));
  o.cg.tolerance = 1e-4;
  o.cg.max_iterations = 5000;
  state.SetLabel(fmt::format(
      "{} {}", PreconditionerName(o.cg.preconditioner), state.range(1) ? "variance" : "uniform"));
  RunSolve(state, o, state.range(1) != 0);
}
BENCHMARK(BM_Cg)
    ->ArgsProduct({{0, 1, 2, 3}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

void BM_Irls(benchmark::State& state, const char* preset) {
  SolverOptions o;
  o.solver = "irls";
  IrlsPreset(preset, &o.irls);
  RunSolve(state, o, false);
}
BENCHMARK_CAPTURE(BM_Irls, default, "default")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);
BENCHMARK_CAPTURE(BM_Irls, L1D, "L1D")->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
// Args: variance weights; an iteration cap (0: run to the default tolerance),
// for the objective-against-time trade.
void BM_Admm(benchmark::State& state) {
  SolverOptions o;
  o.solver = "admm";
  if (state.range(1) > 0) o.admm.max_iterations = int(state.range(1));
  state.SetLabel(fmt::format(
      "{}{}",
      state.range(0) ? "variance" : "uniform",
      state.range(1) > 0 ? fmt::format(", at most {} iterations", state.range(1)) : std::string()));
  RunSolve(state, o, state.range(0) != 0);
}
BENCHMARK(BM_Admm)
    ->Args({0, 0})
    ->Args({0, 5})
    ->Args({0, 10})
    ->Args({0, 20})
    ->Args({1, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

// Args: variance weights; iterations (tolerance 0: exactly that many, for
// the objective-against-time trade; 0 runs to the default tolerance); the
// step balance in tenths (0: the default). 33 iterations at the default are
// the fewest that reach L1D's objective on this frame (docs/benchmarks.md).
void BM_Pdhg(benchmark::State& state) {
  SolverOptions o;
  o.solver = "pdhg";
  if (state.range(1) > 0) {
    o.pdhg.max_iterations = int(state.range(1));
    o.pdhg.tolerance = 0;
  }
  if (state.range(2) > 0) o.pdhg.step_balance = double(state.range(2)) / 10;
  state.SetLabel(fmt::format(
      "{}{}, balance {}",
      state.range(0) ? "variance" : "uniform",
      state.range(1) > 0 ? fmt::format(", {} iterations", state.range(1)) : std::string(),
      o.pdhg.step_balance));
  RunSolve(state, o, state.range(0) != 0);
}
BENCHMARK(BM_Pdhg)
    ->Args({0, 0, 0})
    ->Args({0, 10, 0})
    ->Args({0, 20, 0})
    ->Args({0, 33, 0})
    ->Args({1, 0, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

BENCHMARK_CAPTURE(BM_Irls, converged, "converged")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

// One IRLS reweighting pass over the three channels (residuals, shared
// weights, reweighted systems): the per-outer-iteration cost besides cg.
void BM_IrlsReweight(benchmark::State& state) {
  const ScreenedPoissonProblem& p = Problem(false);
  const PoissonOperator op(p);
  std::vector<LeastSquaresSystem> systems(p.channels.size());
  std::vector<std::vector<float>> x;
  for (size_t c = 0; c < p.channels.size(); ++c) {
    BuildSystem(p, int(c), op, &systems[c]);
    x.push_back(p.channels[c].color);
  }
  IrlsSolver irls;
  if (!irls.Compute(op, Views(systems)).ok()) {
    state.SkipWithError("irls: Compute failed");
    return;
  }
  for (auto _ : state) benchmark::DoNotOptimize(irls.Reweight(x, 0.05));
  state.SetItemsProcessed(state.iterations() * op.unknowns() * int64_t(p.channels.size()));
}
BENCHMARK(BM_IrlsReweight)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace tgpt::bench

BENCHMARK_MAIN();
