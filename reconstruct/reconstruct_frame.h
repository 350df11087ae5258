// Solve a ScreenedPoissonProblem with any registered solver (reconstruct/solver.h).
//
// Builds the operator and each channel's system, creates the solver by name,
// and solves from the colour C. The result does not depend on the thread count.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "reconstruct/feature_regression.h"
#include "reconstruct/problem.h"
#include "reconstruct/solver.h"

namespace tgpt {

struct ReconstructResult {
  // One vector of K W H values per channel, frame-major.
  std::vector<std::vector<float>> channels;
  // One summary per channel (irls: the shared solve, repeated per channel).
  std::vector<SolverSummary> summaries;
  // The terms the problem had: "data", "dx", "dy", and "dt" with temporal terms.
  std::vector<std::string> terms;
  // Temporal rows used, and those of them that are motion compensated.
  int64_t temporal_rows = 0;
  int64_t moving_temporal_rows = 0;
  // The channels were solved one after another to stay within
  // SolverOptions::memory_limit.
  bool channels_in_sequence = false;
  // With feature guidance (SequenceOptions::features): what the regression
  // of the answer on the aux features did; "features" is then in `terms`.
  std::optional<RegressionSummary> regression;
};

/// The size of a problem, for memory estimates before it exists.
struct ProblemSize {
  int64_t pixels = 0;  // per frame
  int frames = 1;
  int channels = 3;
  bool temporal = false;

  int64_t unknowns() const { return pixels * frames; }
  int64_t temporal_rows() const { return temporal ? pixels * (frames - 1) : 0; }
  int64_t residuals() const { return 3 * unknowns() + temporal_rows(); }
};

/// About the memory SolveProblemReleasing allocates for a problem of
/// `size`, beyond the problem's own planes, in bytes, with `resident` bytes
/// held when it starts (which, with options.memory_limit, decides whether
/// the channels are solved at once or one after another):
///   systems   8 (b, w2) x residuals x (channels, or 1 in turn when the
///             solver's channels are independent)
///   op        temporal rows x 28 (the compact block and its transpose)
///             + 4 per unknown
///   answer    4 x unknowns x channels
///   scratch   4 x SolverInfo::shared_scratch_rows x residuals, and the
///             per-channel scratch (channel_scratch_floats per unknown,
///             channel_scratch_rows per row) for each channel or for one.
/// Checked against measured peaks in docs/benchmarks.md.
struct SolveMemory {
  int64_t systems = 0, op = 0, answer = 0, scratch = 0;
  bool in_sequence = false;

  int64_t total() const { return systems + op + answer + scratch; }
};
SolveMemory EstimateSolveMemory(const SolverOptions& options,
                                const ProblemSize& size,
                                int64_t resident);

/// Solves `problem` with options.solver. The starting point is the colour C
/// (irls starts from its own L2 answer). A solver that fails returns an error
/// naming it.
Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const SolverOptions& options,
                    ReconstructResult* result);

/// As SolveProblem, but each channel's gradient, temporal and weight planes
/// (and the problem's motion) are released once the solve has what it
/// needs from them, which is most of the problem's memory; so are the
/// colour planes, unless `keep_colour` (feature guidance reads them after).
Status SolveProblemReleasing(ScreenedPoissonProblem* problem,
                             const SolverOptions& options,
                             ReconstructResult* result,
                             bool keep_colour = false);

}  // namespace tgpt
