// Matrix-free preconditioned conjugate gradient for the weighted L2 problem.
//
// Solves the normal equations N x = rhs, N = A^T diag(w2) A, of a
// LeastSquaresSystem on a PoissonOperator. Vectors are stored as float and
// every inner product is accumulated in double, in a fixed order (the result
// does not depend on the thread count). All scratch vectors are allocated in
// Compute(), never inside the iteration loop.
#pragma once

#include <string>
#include <vector>

#include "reconstruct/dct_solver.h"
#include "reconstruct/multigrid.h"
#include "reconstruct/poisson_operator.h"
#include "reconstruct/solver_types.h"

namespace tgpt {

/// The preconditioner M of the conjugate gradient.
enum class Preconditioner {
  kNone,       // M = I
  kJacobi,     // M = diag(N)
  kDct,        // M = the uniform-weight N with each block's mean weight, solved exactly by DCT
  kMultigrid,  // M^{-1} = one V(2,2) cycle of Galerkin aggregation multigrid
               // (reconstruct/multigrid.h)
};

const char* PreconditionerName(Preconditioner p);
/// Parses "none", "jacobi", "dct" or "multigrid".
bool ParsePreconditioner(const std::string& name, Preconditioner* p);

struct CgOptions {
  // Stop when ||rhs - N x|| / ||rhs|| falls below this (relative residual of
  // the normal equations, L2 norm). 1e-4 is visually exact on rendered frames.
  double tolerance = 1e-4;
  // Iteration limit; reaching it is reported as kMaxIterations.
  int max_iterations = 1000;
  // The DCT preconditioner wins on the uniform and variance-weighted problems
  // of the benchmarks (docs/benchmarks.md).
  Preconditioner preconditioner = Preconditioner::kDct;
  // Start from the x passed to Solve (warm start) instead of from 0.
  bool warm_start = true;
  // Compute SolverSummary::objective (one extra pass over the residuals).
  // IRLS turns it off for its inner solves, which it scores itself.
  bool compute_objective = true;

  bool IsValid(std::string* error) const;
};

/// Preconditioned CG on one channel's system.
class CgSolver {
 public:
  explicit CgSolver(const CgOptions& options = CgOptions()) : options_(options) {}

  /// Sets up for `system` on `op`: scratch vectors and the preconditioner.
  /// Call again after the weights change (IRLS); buffers are reused.
  Status Compute(const PoissonOperator& op, const LeastSquaresSystem& system);

  /// Solves for `x` (its input is the warm start when options.warm_start).
  SolverSummary Solve(const LeastSquaresSystem& system, float* x);

  const CgOptions& options() const { return options_; }
  CgOptions& mutable_options() { return options_; }

 private:
  void Precondition(const float* r, float* z);
  double TrueResidual(const LeastSquaresSystem& system, const float* x, double rhs_norm);
  // Sets the weighted mean of x to the data's, per independent frame.
  bool CorrectLevel(const LeastSquaresSystem& system, float* x);

  CgOptions options_;
  const PoissonOperator* op_ = nullptr;
  DctSolver dct_;
  MultigridPreconditioner multigrid_;
  std::vector<float> rhs_, r_, z_, p_, q_, inv_diag_, scratch_, residuals_;
};

}  // namespace tgpt
