// L1 reconstruction by the alternating direction method of multipliers (ADMM).
//
// Minimises the group L1 norm of the weighted residuals, the G-PT
// reference's L1 objective (reconstruct/irls_solver.h):
//
//   sum_i ||v_i||_2,   v_ic = w_i ((A x_c)_i - b_ic),   w_i = sqrt(w2_i),
//
// over the rows i (data, dx, dy, dt) with the Euclidean norm over the colour
// channels c, by splitting v = z (Boyd et al. 2011, section 6.1 and 3.4, in
// scaled form with over-relaxation alpha):
//
//   x <- argmin ||W (A x - b) - z + u||^2       (per channel: the L2 problem
//                                                with targets b + (z - u) / w)
//   h <- alpha W (A x - b) + (1 - alpha) z
//   z <- shrink(h + u, 1 / rho),  shrink(g, k) = max(0, 1 - k / ||g||) g  (per row)
//   u <- u + h - z
//
// The x-update's normal matrix A^T W^2 A never changes, unlike IRLS's: with
// uniform weights (and static temporal rows) it is one exact DCT solve
// (reconstruct/dct_solver.h), otherwise a warm-started cg whose
// preconditioner (multigrid by default) is built once. It starts from the
// exact L2 answer with z = W (A x - b), u = 0 and rho = 1 / mean_i ||z_i||,
// balances rho against the residuals (x2 or /2 when one, relative to its
// stopping bound, exceeds the other tenfold; Boyd et al. 3.4.1 compare them
// unscaled, which depends on the data's scale), and stops when both the primal residual
// r = v - z and the dual residual s = rho A^T W (z - z_prev) meet Boyd's
// bounds (3.3.1):
//
//   ||r|| <= sqrt(m C) eps_abs + eps_rel max(||v||, ||z||),
//   ||s|| <= sqrt(n C) eps_abs + eps_rel ||rho A^T W z||,
//
// with m rows, n unknowns per channel and C channels. Boyd's dual bound
// scales with ||A^T W y|| (y = rho u, the dual variable), which vanishes at
// this problem's optimum (x has no objective of its own, so A^T W y = 0
// there): the relative part would never be met, so the z side's scale
// stands in for it. SolverSummary reports
// the final primal and dual residuals (relative to their bounds' eps_rel
// terms) and the group L1 objective.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "io/status.h"
#include "reconstruct/cg_solver.h"

namespace tgpt {

struct AdmmOptions {
  // ADMM iterations (each one x-update per channel).
  int max_iterations = 200;
  // Boyd's stopping tolerances: absolute, in weighted residual units per
  // row (0 by default, so that the answer scales with the data), and relative.
  double abs_tolerance = 0;
  double rel_tolerance = 1e-3;
  // Over-relaxation alpha in [1, 2); 1.6 is in Boyd's recommended 1.5-1.8.
  double relaxation = 1.6;
  // Initial penalty; 0 chooses 1 / mean_i ||W (A x - b)_i|| at the L2 start.
  double rho = 0;
  // Rescale rho when the primal and dual residuals differ tenfold.
  bool residual_balancing = true;
  // The x-update when the weights vary or temporal rows move: cg on the
  // fixed matrix, warm-started from the previous iterate.
  CgOptions x_update = InnerCgOptions(100);

  /// An error names the option at fault.
  Status Validate() const;
  /// Every option that changes the answer, as " name=value" pairs whose
  /// names start with `prefix` (SequenceOptions::Fingerprint).
  std::string Fingerprint(std::string_view prefix) const;
};

}  // namespace tgpt
