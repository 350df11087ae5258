// What every solver reports: the Ceres Solver::Summary pattern.
#pragma once

#include <string>

namespace tgpt {

/// How a solve ended.
enum class Termination {
  kNotRun,         // Solve() was not called
  kConverged,      // the stopping criterion was met
  kMaxIterations,  // stopped at the iteration limit before converging
  kFailure,        // a numerical failure (breakdown, non-finite values); see message
};

/// The name of a termination type ("converged", ...).
const char* TerminationName(Termination t);

/// What a solve did.
struct SolverSummary {
  std::string solver;  // "dct", "cg", "irls", "ceres"
  Termination termination = Termination::kNotRun;
  // Iterations of the solver's main loop (CG iterations, IRLS outer iterations,
  // Ceres iterations); 0 for the direct dct solve.
  int iterations = -1;
  // Total inner iterations (IRLS: CG iterations over all outer iterations).
  int inner_iterations = 0;
  // Relative residual ||rhs - N x|| / ||rhs|| of the normal equations N x = rhs,
  // before and after (the quantity the CG tolerance bounds).
  double initial_residual = -1;
  double final_residual = -1;
  // The objective the solver minimises at the result: the weighted L2 energy
  // for dct and cg, the per-channel L1 (or Lp) energy for tgpt's irls presets,
  // the group L1 sum_i ||e_i||_2 for the reference's irls presets and admm,
  // Ceres' cost for ceres.
  double objective = -1;
  // The objective at the starting point (irls, admm and ceres); -1 when not computed.
  double initial_objective = -1;
  // admm: the final primal residual ||v - z|| and dual residual
  // ||rho A^T W (z - z_prev)||, each divided by its stopping bound (both
  // <= 1 when converged); -1 for the other solvers.
  double primal_residual = -1;
  double dual_residual = -1;
  double seconds = -1;
  std::string message = "Solve was not called.";
  // Ceres' FullReport(), for the JSON summary; empty for other solvers.
  std::string full_report;

  /// One line: solver, termination, iterations, residuals, objective, time.
  std::string BriefReport() const;
};

}  // namespace tgpt
