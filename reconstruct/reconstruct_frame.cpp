#include "reconstruct/reconstruct_frame.h"

#include <oneapi/tbb/parallel_for.h>

#include "io/memory.h"

namespace tgpt {
namespace {

// Frees a vector's memory (clear() keeps it).
void Release(std::vector<float>* v) { std::vector<float>().swap(*v); }

void ReleaseTerms(ChannelTerms* c) {
  for (std::vector<float>* v : {&c->gx, &c->gy, &c->dt, &c->w_color, &c->w_gx, &c->w_gy, &c->w_dt})
    Release(v);
}

// SolveProblem's body; `release` (may be null) is the problem to release
// planes of, the same object as `problem`.
Status Solve(const ScreenedPoissonProblem& problem,
             const SolverOptions& options,
             ScreenedPoissonProblem* release,
             ReconstructResult* result) {
  TGPT_RETURN_IF_ERROR(problem.Validate());
  std::unique_ptr<Solver> solver;
  TGPT_RETURN_IF_ERROR(Solver::Create(options, &solver));
  const PoissonOperator op(problem);
  const size_t channels = problem.channels.size();
  if (release) {  // the operator has the motion
    Release(&release->dt_valid);
    Release(&release->forward_u);
    Release(&release->forward_v);
  }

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

  const SolverInfo& info = *FindSolver(options.solver);
  // One channel's system and scratch.
  const int64_t channel_bytes =
      4 * (2 * op.residuals() + int64_t(info.channel_scratch_floats) * op.unknowns());
  r.channels_in_sequence =
      info.independent_channels && channels > 1 && options.memory_limit > 0 &&
      ResidentBytes() + int64_t(channels) * channel_bytes > options.memory_limit;
  if (r.channels_in_sequence) {
    // One channel at a time: its system and the solver's scratch exist for
    // its own solve only (a third of the memory of all three at once). cg
    // and dct parallelise within a channel, so they are 10-25% slower this
    // way (1280x720 x 10 frames, 2 cores); ceres runs each channel on one
    // thread, so it is up to 3 times slower.
    for (size_t c = 0; c < channels; ++c) {
      std::vector<LeastSquaresSystem> system(1);
      BuildSystem(problem, int(c), op, &system[0]);
      if (release) ReleaseTerms(&release->channels[c]);
      TGPT_RETURN_IF_ERROR(solver->Compute(op, system));
      std::vector<SolverSummary> s = solver->Solve(std::span(&r.channels[c], 1));
      r.summaries.push_back(std::move(s.at(0)));
    }
  } else {
    std::vector<LeastSquaresSystem> systems(channels);
    tbb::parallel_for(
        size_t(0), channels, [&](size_t c) { BuildSystem(problem, int(c), op, &systems[c]); });
    if (release) {
      for (ChannelTerms& c : release->channels) ReleaseTerms(&c);
    }
    TGPT_RETURN_IF_ERROR(solver->Compute(op, systems));
    r.summaries = solver->Solve(r.channels);
  }
  for (const SolverSummary& s : r.summaries) {
    if (s.termination == Termination::kFailure) {
      return Errorf("{} failed: {}", s.solver, s.message);
    }
  }
  *result = std::move(r);
  return Status::Ok();
}

}  // namespace

Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const SolverOptions& options,
                    ReconstructResult* result) {
  return Solve(problem, options, nullptr, result);
}

Status SolveProblemReleasing(ScreenedPoissonProblem* problem,
                             const SolverOptions& options,
                             ReconstructResult* result) {
  return Solve(*problem, options, problem, result);
}

}  // namespace tgpt
