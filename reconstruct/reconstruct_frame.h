// One entry point for every solver: solve a ScreenedPoissonProblem.
//
// Channels run in parallel (oneTBB); irls solves them together because its
// weights are shared across RGB. The result does not depend on the thread count.
#pragma once

#include <string>
#include <vector>

#include "reconstruct/ceres_solver.h"
#include "reconstruct/cg_solver.h"
#include "reconstruct/irls_solver.h"
#include "reconstruct/problem.h"

namespace tgpt {

enum class SolverKind { kDct, kCg, kIrls, kCeres };

const char* SolverName(SolverKind kind);
bool ParseSolverKind(const std::string& name, SolverKind* kind);

struct ReconstructOptions {
  SolverKind solver = SolverKind::kCg;
  CgOptions cg;
  IrlsOptions irls;
  CeresOptions ceres;
};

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
};

/// Solves `problem` with the chosen solver. The starting point is the colour
/// C for cg and ceres, and the L2 answer (dct when the weights are uniform,
/// cg otherwise) for irls. A solver that fails returns an error naming it.
Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const ReconstructOptions& options,
                    ReconstructResult* result);

}  // namespace tgpt
