#include "reconstruct/reconstruct_frame.h"

#include <oneapi/tbb/parallel_for.h>

#include "io/memory.h"

namespace tgpt {
namespace {

// Frees a vector's memory (clear() keeps it).
void Release(std::vector<float>* v) { std::vector<float>().swap(*v); }

void ReleaseTerms(ChannelTerms* c, bool keep_colour) {
  for (std::vector<float>* v : {&c->gx, &c->gy, &c->dt, &c->w_color, &c->w_gx, &c->w_gy, &c->w_dt})
    Release(v);
  if (!keep_colour) Release(&c->color);
}

// One channel's solver scratch (irls: its cg and reweighted w2).
int64_t ScratchBytes(const SolverInfo& info, const ProblemSize& size) {
  return 4 * (int64_t(info.channel_scratch_rows) * size.residuals() +
              int64_t(info.channel_scratch_floats) * size.unknowns() +
              int64_t(info.channel_scratch_frame_floats) * size.pixels);
}

// What solving the channels one after another saves per channel: its
// scratch, and the system of an independent channel (built just before its
// solve).
int64_t ChannelBytes(const SolverInfo& info, const ProblemSize& size) {
  return ScratchBytes(info, size) + (info.independent_channels ? 8 * size.residuals() : 0);
}

// Above this many unknowns, a solver that runs each channel on every thread
// solves the channels one after another even when all would fit: on 2 cores
// at 1280x720 x 10 frames (9.2M unknowns) that takes about the same time
// (cg 27 s against 31 at once, irls 67.8 against 66.2) with a third of the
// scratch, while
// a single 720p frame (0.9M) is faster at once (irls L1D 7.6 s against 9.3:
// its short passes wait less on each other's barriers).
constexpr int64_t kChannelsInTurnUnknowns = int64_t(1) << 21;

// The channels go one after another when all at once would pass the limit,
// or when the problem is large and each channel's solve is parallel.
bool ChannelsInSequence(const SolverOptions& options, const ProblemSize& size, int64_t resident) {
  const SolverInfo& info = *FindSolver(options.solver);
  if (!info.channels_in_turn || size.channels < 2) return false;
  const bool fit =
      options.memory_limit <= 0 ||
      resident + int64_t(size.channels) * ChannelBytes(info, size) <= options.memory_limit;
  return !fit || (info.parallel_within_channel && size.unknowns() > kChannelsInTurnUnknowns);
}

// SolveProblem's body; `release` (may be null) is the problem to release
// planes of, the same object as `problem`, its colour too unless
// `keep_colour`.
Status Solve(const ScreenedPoissonProblem& problem,
             const SolverOptions& options,
             ScreenedPoissonProblem* release,
             bool keep_colour,
             ReconstructResult* result) {
  TGPT_RETURN_IF_ERROR(problem.Validate());
  TGPT_RETURN_IF_ERROR(options.Validate());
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
  const ProblemSize size{op.pixels_per_frame(), op.frames(), int(channels), op.has_temporal()};
  r.channels_in_sequence = ChannelsInSequence(options, size, ResidentBytes());
  std::unique_ptr<Solver> solver;
  SolverOptions chosen = options;
  chosen.irls.channels_at_once = !r.channels_in_sequence;
  TGPT_RETURN_IF_ERROR(Solver::Create(chosen, &solver));
  if (r.channels_in_sequence && info.independent_channels) {
    // One channel at a time: its system and the solver's scratch exist for
    // its own solve only (a third of the memory of all three at once). cg
    // and dct parallelise within a channel, so they are 10-25% slower this
    // way (1280x720 x 10 frames, 2 cores); ceres runs each channel on one
    // thread, so it is up to 3 times slower.
    for (size_t c = 0; c < channels; ++c) {
      std::vector<LeastSquaresSystem> system(1);
      BuildSystem(problem, int(c), op, &system[0]);
      if (release) ReleaseTerms(&release->channels[c], keep_colour);
      TGPT_RETURN_IF_ERROR(solver->Compute(op, system));
      std::vector<SolverSummary> s = solver->Solve(std::span(&r.channels[c], 1));
      r.summaries.push_back(std::move(s.at(0)));
    }
  } else {
    std::vector<LeastSquaresSystem> systems(channels);
    tbb::parallel_for(
        size_t(0), channels, [&](size_t c) { BuildSystem(problem, int(c), op, &systems[c]); });
    if (release) {
      for (ChannelTerms& c : release->channels) ReleaseTerms(&c, keep_colour);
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

SolveMemory EstimateSolveMemory(const SolverOptions& options,
                                const ProblemSize& size,
                                int64_t resident) {
  const SolverInfo& info = *FindSolver(options.solver);
  SolveMemory m;
  m.in_sequence = ChannelsInSequence(options, size, resident);
  const int64_t channels = size.channels;
  const int64_t rows = size.residuals(), n = size.unknowns();
  m.systems = 8 * rows * (m.in_sequence && info.independent_channels ? 1 : channels);
  m.op = size.temporal ? 28 * size.temporal_rows() + 4 * n : 0;
  m.answer = 4 * n * channels;
  m.scratch = 4 * int64_t(info.shared_scratch_rows) * rows +
              (m.in_sequence ? 1 : channels) * ScratchBytes(info, size);
  return m;
}

Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const SolverOptions& options,
                    ReconstructResult* result) {
  return Solve(problem, options, nullptr, true, result);
}

Status SolveProblemReleasing(ScreenedPoissonProblem* problem,
                             const SolverOptions& options,
                             ReconstructResult* result,
                             bool keep_colour) {
  return Solve(*problem, options, problem, keep_colour, result);
}

}  // namespace tgpt
