#include "reconstruct/reconstruct_frame.h"

#include <oneapi/tbb/parallel_for.h>

#include "reconstruct/dct_solver.h"

namespace tgpt {

const char* SolverName(SolverKind kind) {
  switch (kind) {
    case SolverKind::kDct:
      return "dct";
    case SolverKind::kCg:
      return "cg";
    case SolverKind::kIrls:
      return "irls";
    case SolverKind::kCeres:
      return "ceres";
  }
  return "unknown";
}

bool ParseSolverKind(const std::string& name, SolverKind* kind) {
  for (SolverKind k : {SolverKind::kDct, SolverKind::kCg, SolverKind::kIrls, SolverKind::kCeres}) {
    if (name == SolverName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

namespace {

// The L2 answer of one channel: exact dct for uniform weights, else cg.
Status SolveL2(const PoissonOperator& op,
               const LeastSquaresSystem& system,
               const CgOptions& cg_options,
               float* x,
               SolverSummary* summary) {
  double d = 0, gx = 0, gy = 0, gt = 0;
  if (UniformWeights(op, system, &d, &gx, &gy, &gt)) {
    DctSolver dct;
    TGPT_RETURN_IF_ERROR(dct.Compute(op, system));
    *summary = dct.Solve(system, x);
    return Status::Ok();
  }
  CgSolver cg(cg_options);
  TGPT_RETURN_IF_ERROR(cg.Compute(op, system));
  *summary = cg.Solve(system, x);
  return Status::Ok();
}

}  // namespace

Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const ReconstructOptions& options,
                    ReconstructResult* result) {
  TGPT_RETURN_IF_ERROR(problem.Validate());
  const PoissonOperator op(problem);
  const size_t channels = problem.channels.size();
  std::vector<LeastSquaresSystem> systems(channels);
  tbb::parallel_for(
      size_t(0), channels, [&](size_t c) { BuildSystem(problem, int(c), op, &systems[c]); });

  ReconstructResult r;
  r.terms = {"data", "dx", "dy"};
  if (op.has_temporal()) r.terms.push_back("dt");
  r.temporal_rows = op.valid_temporal_rows();
  r.moving_temporal_rows = op.moving_temporal_rows();
  r.channels.resize(channels);
  for (size_t c = 0; c < channels; ++c) r.channels[c] = problem.channels[c].color;
  r.summaries.resize(channels);
  std::vector<Status> statuses(channels);

  switch (options.solver) {
    case SolverKind::kDct:
      tbb::parallel_for(size_t(0), channels, [&](size_t c) {
        DctSolver dct;
        statuses[c] = dct.Compute(op, systems[c]);
        if (statuses[c].ok()) r.summaries[c] = dct.Solve(systems[c], r.channels[c].data());
      });
      break;
    case SolverKind::kCg:
      tbb::parallel_for(size_t(0), channels, [&](size_t c) {
        CgSolver cg(options.cg);
        statuses[c] = cg.Compute(op, systems[c]);
        if (statuses[c].ok()) r.summaries[c] = cg.Solve(systems[c], r.channels[c].data());
      });
      break;
    case SolverKind::kCeres:
      tbb::parallel_for(size_t(0), channels, [&](size_t c) {
        CeresSolver ceres(options.ceres);
        statuses[c] = ceres.Compute(op, systems[c]);
        if (statuses[c].ok()) r.summaries[c] = ceres.Solve(r.channels[c].data());
      });
      break;
    case SolverKind::kIrls: {
      std::vector<SolverSummary> l2(channels);
      CgOptions l2_options = options.cg;
      l2_options.preconditioner = Preconditioner::kDct;
      tbb::parallel_for(size_t(0), channels, [&](size_t c) {
        statuses[c] = SolveL2(op, systems[c], l2_options, r.channels[c].data(), &l2[c]);
      });
      for (const Status& s : statuses) TGPT_RETURN_IF_ERROR(s);
      IrlsSolver irls(options.irls);
      TGPT_RETURN_IF_ERROR(irls.Compute(op, systems));
      SolverSummary summary = irls.Solve(&r.channels);
      double l2_seconds = 0;
      for (const SolverSummary& s : l2) l2_seconds = std::max(l2_seconds, s.seconds);
      summary.seconds += l2_seconds;
      summary.message += fmt::format(" Started from the L2 answer ({}).", l2[0].solver);
      for (size_t c = 0; c < channels; ++c) r.summaries[c] = summary;
      break;
    }
  }
  for (const Status& s : statuses) TGPT_RETURN_IF_ERROR(s);
  for (const SolverSummary& s : r.summaries) {
    if (s.termination == Termination::kFailure) {
      return Errorf("{} failed: {}", s.solver, s.message);
    }
  }
  *result = std::move(r);
  return Status::Ok();
}

}  // namespace tgpt
