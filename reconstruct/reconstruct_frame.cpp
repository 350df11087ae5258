#include "reconstruct/reconstruct_frame.h"

#include <oneapi/tbb/parallel_for.h>

namespace tgpt {

Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const SolverOptions& options,
                    ReconstructResult* result) {
  TGPT_RETURN_IF_ERROR(problem.Validate());
  std::unique_ptr<Solver> solver;
  TGPT_RETURN_IF_ERROR(Solver::Create(options, &solver));
  const PoissonOperator op(problem);
  const size_t channels = problem.channels.size();
  std::vector<LeastSquaresSystem> systems(channels);
  tbb::parallel_for(
      size_t(0), channels, [&](size_t c) { BuildSystem(problem, int(c), op, &systems[c]); });

  ReconstructResult r;
  r.terms = problem.terms;
  if (r.terms.empty()) {
    r.terms = {"data", "dx", "dy"};
    if (op.has_temporal()) r.terms.push_back("dt");
  }
  r.temporal_rows = op.valid_temporal_rows();
  r.moving_temporal_rows = op.moving_temporal_rows();
  r.channels.resize(channels);
  for (size_t c = 0; c < channels; ++c) r.channels[c] = problem.channels[c].color;

  TGPT_RETURN_IF_ERROR(solver->Compute(op, systems));
  r.summaries = solver->Solve(r.channels);
  for (const SolverSummary& s : r.summaries) {
    if (s.termination == Termination::kFailure) {
      return Errorf("{} failed: {}", s.solver, s.message);
    }
  }
  *result = std::move(r);
  return Status::Ok();
}

}  // namespace tgpt
