// L1 and Lp reconstruction by iteratively reweighted least squares (IRLS).
//
// Minimises sum_i sum_c |e_ic|^p, e_ic = sqrt(w2_i) ((A x_c)_i - b_ic), for p
// in [1, 2], by repeated weighted L2 solves. The IRLS weight of row i is
//   u_i = (m_i^2 + reg_k^2)^((p - 2) / 2),  m_i^2 = mean_c e_ic^2,
// shared across the colour channels as in the G-PT reference implementation,
// with reg_k = reg_initial * reg_decay^k. The reg term keeps u finite where a
// residual is exactly 0. Each inner solve is a warm-started cg.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "reconstruct/cg_solver.h"

namespace tgpt {

struct IrlsOptions {
  // The norm's exponent: 1 is L1, 2 is L2.
  double p = 1.0;
  // Outer (reweighting) iterations.
  int outer_iterations = 20;
  // CG iterations per outer iteration, and their tolerance.
  int inner_iterations = 8;
  double inner_tolerance = 1e-6;
  // reg_k = reg_initial * reg_decay^k, in units of the weighted residual.
  double reg_initial = 0.05;
  double reg_decay = 0.6;
  // Stop early when the relative change of the objective between outer
  // iterations falls below this; 0 disables (run all outer iterations).
  double objective_tolerance = 0;
  PreconditionerType preconditioner = PreconditionerType::kJacobi;

  /// An error names the option at fault.
  Status Validate() const;
};

/// The named presets: "default" (tgpt's L1 method, Jacobi-preconditioned),
/// the G-PT reference presets "L1D" (20 x 50, reg 0.05 0.5^k), "L1Q"
/// (64 x 1000, reg 1.0 0.7^k) and "L1L" (7 outer, inner to 1e-20, reg 1e-4
/// 0.1^k), and "converged" (stops on a 1e-4 relative change of the objective).
bool IrlsPreset(const std::string& name, IrlsOptions* options);

/// The names IrlsPreset accepts.
std::vector<std::string> IrlsPresetNames();

/// IRLS over all channels of a problem (the weights are shared across them).
class IrlsSolver {
 public:
  explicit IrlsSolver(const IrlsOptions& options = IrlsOptions()) : options_(options) {}

  /// Sets up for `systems` (one per channel) on `op`. The systems' squared
  /// weights are the base weights; Solve reweights copies of them.
  Status Compute(const PoissonOperator& op, std::span<const LeastSquaresSystem> systems);

  /// Solves; `x` holds one vector per channel and is the starting point.
  SolverSummary Solve(std::span<std::vector<float>> x);

  const IrlsOptions& options() const { return options_; }

  /// One reweighting pass at `x` with regulariser reg (the residuals of all
  /// channels, the shared weights, the reweighted systems); returns the Lp
  /// objective at x. Solve calls it once per outer iteration; it is public
  /// for the benchmarks. Needs Compute first.
  double Reweight(std::span<const std::vector<float>> x, double reg);

 private:
  IrlsOptions options_;
  const PoissonOperator* op_ = nullptr;
  std::span<const LeastSquaresSystem> base_;
  std::vector<LeastSquaresSystem> weighted_;
  std::vector<CgSolver> cg_;
  std::vector<std::vector<float>> residuals_;
  std::vector<float> group_;  // m_i^2
};

}  // namespace tgpt
