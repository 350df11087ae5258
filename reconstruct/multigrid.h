// Geometric multigrid preconditioner for the weighted screened Poisson operator.
//
// Each level is a 5-point operator (N u)_i = d_i u_i + sum_j e_ij (u_i - u_j)
// on a grid. The finest level is the spatial part of A^T W A (temporal rows
// enter as extra diagonal weight, frames are stacked vertically with no edges
// between them). Coarser levels aggregate 2 x 2 cells with piecewise-constant
// prolongation P and the Galerkin operator P^T N P, which for this stencil is
// again a 5-point operator: coarse d is the sum of the fine d in the
// aggregate, and a coarse edge weight is the sum of the fine edges that cross
// between two aggregates. This keeps strongly varying IRLS and variance
// weights. One application is a V(2,2) cycle with red-black Gauss-Seidel
// (red-black before, black-red after), so the preconditioner is symmetric
// and positive definite, as CG needs.
#pragma once

#include <vector>

#include "reconstruct/poisson_operator.h"

namespace tgpt {

class MultigridPreconditioner {
 public:
  /// Builds the levels for squared weights `w2` on `op`. Reuses buffers when
  /// called again with the same operator (IRLS reweights).
  void Compute(const PoissonOperator& op, const float* w2);
  /// z = M^{-1} r: one V-cycle from zero.
  void Apply(const float* r, float* z);

 private:
  struct Level {
    int w = 0, h = 0;
    std::vector<float> d, ex, ey;  // diagonal part, edge to the right, edge below
    std::vector<float> u, f, res;
  };
  // Compute's steps: the levels' sizes and zeroed buffers (their capacity
  // reused), the finest level's weights from the operator, and one Galerkin
  // 2 x 2 step.
  void AllocateLevels(int w, int h);
  void FillFinest(const PoissonOperator& op, const float* w2);
  static void Coarsen(const Level& f, Level* coarse);
  void Smooth(Level& l, int color_first, int sweeps);
  void Cycle(int level);

  std::vector<Level> levels_;
};

}  // namespace tgpt
