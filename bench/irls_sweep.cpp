// Sweeps IRLS schedules on the synthetic 720p frame and prints, for each,
// the L1 objective reached and the wall time, beside dct and the L1D preset
// measured in the same run. This is how the "default" preset was chosen.
//
//   build/bench/irls_sweep [--quick]
#include <algorithm>
#include <cstdio>
#include <cstring>

#include "bench/synthetic.h"
#include "io/stopwatch.h"
#include "reconstruct/reconstruct_frame.h"

namespace tgpt::bench {

double Seconds(const ScreenedPoissonProblem& p, const SolverOptions& o, double* objective) {
  ReconstructResult r;
  const Stopwatch start;
  Status s = SolveProblem(p, o, &r);
  const double t = start.Seconds();
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    return -1;
  }
  *objective = r.summaries[0].objective;
  return t;
}

int Main(bool quick) {
  const ScreenedPoissonProblem p = SyntheticProblem(1280, 720, 1, false);
  SolverOptions dct;
  dct.solver = "dct";
  double obj = 0;
  // Median of 3, after a warm-up run.
  Seconds(p, dct, &obj);
  std::vector<double> dct_times;
  for (int i = 0; i < 3; ++i) dct_times.push_back(Seconds(p, dct, &obj));
  std::sort(dct_times.begin(), dct_times.end());
  const double t_dct = dct_times[1];
  std::printf("%-40s %10s %12s %8s\n", "schedule", "seconds", "L1 objective", "x dct");
  std::printf("%-40s %10.3f %12s %8.2f\n", "dct (L2)", t_dct, "-", 1.0);
  SolverOptions l1d;
  l1d.solver = "irls";
  IrlsPreset("L1D", &l1d.irls);
  const double t_l1d = Seconds(p, l1d, &obj);
  std::printf("%-40s %10.3f %12.1f %8.2f\n", "L1D (20 x 50, none)", t_l1d, obj, t_l1d / t_dct);
  SolverOptions def;
  def.solver = "irls";
  IrlsPreset("default", &def.irls);
  const double t_def = Seconds(p, def, &obj);
  std::printf("%-40s %10.3f %12.1f %8.2f\n", "default preset", t_def, obj, t_def / t_dct);
  if (quick) return 0;
  struct Schedule {
    PreconditionerType pc;
    int outer, inner;
  };
  const std::vector<Schedule> schedules = {{PreconditionerType::kJacobi, 16, 10},
                                           {PreconditionerType::kJacobi, 20, 8},
                                           {PreconditionerType::kJacobi, 25, 6},
                                           {PreconditionerType::kJacobi, 20, 10},
                                           {PreconditionerType::kMultigrid, 10, 3},
                                           {PreconditionerType::kMultigrid, 15, 2},
                                           {PreconditionerType::kMultigrid, 20, 2},
                                           {PreconditionerType::kMultigrid, 12, 3},
                                           {PreconditionerType::kMultigrid, 20, 1},
                                           {PreconditionerType::kMultigrid, 30, 1}};
  for (const Schedule& sc : schedules) {
    for (double decay : {0.5, 0.6}) {
      SolverOptions o;
      o.solver = "irls";
      o.irls.preconditioner = sc.pc;
      o.irls.outer_iterations = sc.outer;
      o.irls.inner_iterations = sc.inner;
      o.irls.reg_decay = decay;
      const double t = Seconds(p, o, &obj);
      const std::string name = fmt::format(
          "{} {} x {}, reg 0.05 {}^k", PreconditionerName(sc.pc), sc.outer, sc.inner, decay);
      std::printf("%-40s %10.3f %12.1f %8.2f\n", name.c_str(), t, obj, t / t_dct);
    }
  }
  return 0;
}

}  // namespace tgpt::bench

int main(int argc, char** argv) {
  return tgpt::bench::Main(argc > 1 && std::strcmp(argv[1], "--quick") == 0);
}
