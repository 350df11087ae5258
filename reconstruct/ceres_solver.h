// Robust nonlinear least squares with Ceres Solver.
//
// Each residual row of the operator (one pixel's data, dx, dy or dt term)
// becomes a one-dimensional Ceres residual block with its own loss, so a
// robust loss acts per pixel and per term:
//   minimise 1/2 sum_i rho(s_i^2),  s_i = sqrt(w2_i) ((A x)_i - b_i).
// Parameter blocks are single pixels, which keeps the Jacobian as sparse as
// A itself. Memory grows linearly with the pixel count; docs/reconstruction.md
// gives the cost at 512 x 512. Each channel is a separate Ceres problem.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "reconstruct/poisson_operator.h"
#include "reconstruct/solver_types.h"

namespace tgpt {

/// The loss rho applied to every squared residual (Ceres' loss functions).
enum class CeresLoss { kSquared, kHuber, kCauchy, kSoftL1, kArctan, kTukey };

/// Ceres' linear solvers that suit this problem.
enum class CeresLinearSolver { kCgnr, kSparseNormalCholesky };

struct CeresOptions {
  CeresLoss loss = CeresLoss::kHuber;
  // The loss' scale a: residuals beyond about a count as outliers (radiance units).
  double loss_scale = 0.1;
  CeresLinearSolver linear_solver = CeresLinearSolver::kCgnr;
  // Ceres' defaults, except max_iterations (Levenberg-Marquardt steps).
  int max_iterations = 50;
  double function_tolerance = 1e-6;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;

  /// An error names the option at fault.
  Status Validate() const;
  /// Every option that changes the answer, as " name=value" pairs whose
  /// names start with `prefix` (SequenceOptions::Fingerprint).
  std::string Fingerprint(std::string_view prefix) const;
};

/// Parses "huber:0.1", "cauchy", "squared", ... into loss and scale.
Status ParseCeresLoss(const std::string& text, CeresOptions* options);
bool ParseCeresLinearSolver(const std::string& name, CeresLinearSolver* solver);
const char* CeresLossName(CeresLoss loss);
const char* CeresLinearSolverName(CeresLinearSolver solver);

/// Solves one channel's system with Ceres, starting from `x`.
class CeresSolver {
 public:
  explicit CeresSolver(const CeresOptions& options = CeresOptions()) : options_(options) {}

  /// Checks the options and keeps `op`; Ceres' problem is built by Solve.
  Status Compute(const PoissonOperator& op, SystemView system);
  /// Solves `system` starting from `x`.
  SolverSummary Solve(SystemView system, float* x);

 private:
  CeresOptions options_;
  const PoissonOperator* op_ = nullptr;
};

}  // namespace tgpt
