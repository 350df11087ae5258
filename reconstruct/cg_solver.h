// Matrix-free preconditioned conjugate gradient for the weighted L2 problem.
//
// Solves the normal equations N x = rhs, N = A^T diag(w2) A, of a
// LeastSquaresSystem on a PoissonOperator. Vectors are stored as float and
// every inner product is accumulated in double, in a fixed order (the result
// does not depend on the thread count). All scratch vectors are allocated in
// Compute(), never inside the iteration loop.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "reconstruct/poisson_operator.h"
#include "reconstruct/preconditioner.h"
#include "reconstruct/solver_types.h"

namespace tgpt {

struct CgOptions {
  // Stop when ||rhs - N x|| / ||rhs|| falls below this (relative residual of
  // the normal equations, L2 norm). 1e-4 is visually exact on rendered frames.
  double tolerance = 1e-4;
  // Iteration limit; reaching it is reported as kMaxIterations.
  int max_iterations = 1000;
  // The DCT preconditioner wins on the uniform and variance-weighted problems
  // of the benchmarks (docs/benchmarks.md).
  PreconditionerType preconditioner = PreconditionerType::kDct;
  // Start from the x passed to Solve (warm start) instead of from 0.
  bool warm_start = true;
  // Compute SolverSummary::objective (one extra pass over the residuals).
  // IRLS turns it off for its inner solves, which it scores itself.
  bool compute_objective = true;
  // Set the weighted mean of x to the data's after the iterations (per
  // independent frame; see Solve). The G-PT reference's presets run plain CG
  // and turn it off.
  bool correct_level = true;

  /// An error names the option at fault.
  Status Validate() const;
  /// Every option that changes the answer, as " name=value" pairs whose
  /// names start with `prefix` (SequenceOptions::Fingerprint).
  std::string Fingerprint(std::string_view prefix) const;
};

/// The cg of another solver's inner L2 solves (admm's x-update, pdhg's
/// start): multigrid, relative residual 1e-4, at most `max_iterations`, no
/// objective (the outer solver scores its own).
inline CgOptions InnerCgOptions(int max_iterations) {
  CgOptions o;
  o.tolerance = 1e-4;
  o.max_iterations = max_iterations;
  o.preconditioner = PreconditionerType::kMultigrid;
  o.compute_objective = false;
  return o;
}

/// Preconditioned CG on one channel's system.
class CgSolver {
 public:
  explicit CgSolver(const CgOptions& options = CgOptions()) : options_(options) {}
  CgSolver(CgSolver&&) = default;
  CgSolver& operator=(CgSolver&&) = default;

  /// Sets up for `system` on `op`: scratch vectors and the preconditioner.
  /// Call again after the weights change (IRLS); buffers are reused.
  Status Compute(const PoissonOperator& op, SystemView system);

  /// Solves for `x` (its input is the warm start when options.warm_start).
  SolverSummary Solve(SystemView system, float* x);

 private:
  double TrueResidual(SystemView system, const float* x, double rhs_norm);
  // CG from the residual in r_ (the start, or a restart from the true
  // residual, *rel on entry): iterations, added to *iterations, until the
  // recursive residual *rel = ||r|| / rhs_norm reaches the tolerance, the
  // count reaches options_.max_iterations, or r^T z is 0 (x exact). False
  // when it broke down, p^T N p (in *pq) not positive and finite or r^T z
  // not finite, while *rel was above the tolerance.
  bool Iterate(
      SystemView system, float* x, double rhs_norm, double* rel, int* iterations, double* pq);
  // At most 1 + 4 passes of Iterate, each claim of convergence checked
  // against the true residual: float storage lets the recursive residual
  // drift from it, so where they disagree CG restarts from the true one
  // (residual replacement). On entry r_ = rhs - N x and *rel = ||r_|| /
  // rhs_norm, as TrueResidual leaves them. On return *rel is the true
  // residual where the last pass claimed convergence (within the
  // tolerance, or above it once the restarts are spent: the float floor),
  // else the recursive one (at the iteration limit). False, with *pq, as
  // Iterate.
  bool IterateWithRestarts(
      SystemView system, float* x, double rhs_norm, double* rel, int* iterations, double* pq);
  // Sets the weighted mean of x to the data's, per independent frame.
  bool CorrectLevel(SystemView system, float* x);

  CgOptions options_;
  const PoissonOperator* op_ = nullptr;
  std::unique_ptr<Preconditioner> preconditioner_;
  std::vector<float> rhs_, r_, z_, p_, q_, scratch_, residuals_;
};

}  // namespace tgpt
