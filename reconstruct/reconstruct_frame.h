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

/// Solves `problem` with options.solver. The starting point is the colour C
/// (irls starts from its own L2 answer). A solver that fails returns an error
/// naming it.
Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const SolverOptions& options,
                    ReconstructResult* result);

/// As SolveProblem, but each channel's gradient, temporal and weight planes
/// (and the problem's motion) are released once the solve has what it
/// needs from them, which is most of the problem's memory; the colour planes
/// stay (feature guidance reads them after).
Status SolveProblemReleasing(ScreenedPoissonProblem* problem,
                             const SolverOptions& options,
                             ReconstructResult* result);

}  // namespace tgpt
