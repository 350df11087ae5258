// L1 reconstruction by the primal-dual hybrid gradient method (PDHG;
// Chambolle & Pock 2011, with the diagonal steps of Pock & Chambolle 2011).
//
// Minimises admm's objective (reconstruct/admm_solver.h), the group L1 norm
// of the weighted residuals,
//
//   sum_i ||(K x - W b)_i||_2,   K = W A,  W = diag(sqrt(w2)),
//
// with the norm over the colour channels of row i. An iteration solves
// nothing: it applies K and K^T once (admm pays an exact L2 solve per
// iteration). The two paths split the objective differently.
//
// The operator path (varying weights, temporal rows) takes every row into
// the saddle point form max_{||y_i|| <= 1} <y, K x - W b>:
//
//   x' = x - T K^T y
//   y' = proj(y + S (K (2 x' - x) - W b)),  proj(g)_i = g_i / max(1, ||g_i||)
//   x <- x + rho (x' - x),  y <- y + rho (y' - y)   (over-relaxation, rho in (0, 2))
//
// with the steps of Pock & Chambolle's lemma 2 (alpha = 1), balanced by s:
//
//   S_i = s / (max_c w_ic sum_j |A_ij|),   T_jc = 1 / (s sum_i w_ic |A_ij|).
//
// One step per row for all channels, so that proj stays the projection onto
// the unit ball; the largest weight keeps ||S^1/2 K T^1/2|| <= 1 and so the
// convergence (their lemma 2).
//
// The plane path (uniform weights: alpha on the data rows, 1 on the
// gradient rows; no temporal rows) dualises the dx and dy rows only, K_g x =
// grad x against the targets G. The data term alpha sum_p ||x_p - C_p||
// stays in the primal, where its proximal step is a shrink toward C per
// pixel p (Chambolle & Pock 2011, section 6.2.2, TV-L1):
//
//   v = x - T K_g^T y,   x'_p = v_p - min(1, alpha T_p / ||v_p - C_p||) (v_p - C_p)
//   y' = proj(y + S (K_g (2 x' - x) - G)),   relaxed as above,
//
// with S = s / 2 and T_p = 1 / (s n_p) for the n_p gradient rows through p.
// Why: the exact step takes fewer iterations than a dual for the data rows
// (docs/benchmarks.md), and an iteration keeps two duals per pixel, not three.
//
// Both paths start from the exact L2 answer (dct for uniform weights, cg
// otherwise), with y_i = r_i / ||r_i|| (0 where r_i = 0) for the start's
// residuals r = K x - W b on the dualised rows, and s = step_balance / m,
//
//   m^2 = sum_i ||r_i||^2 / sum_i (max_c w_ic)^2,
//
// the root mean square norm of r in b's units (on the plane path, whose
// gradient rows have w = 1, the plain one). Both make the iteration
// equivariant under a scale of the data (x and b in the same units, y in
// none) and invariant under one of the weights, as its minimiser is.
//
// Every check_interval iterations the objective is computed; the solve stops
// (converged) when it fell, by at most tolerance times itself, since the
// last check (a rise is not convergence), and otherwise ends after
// max_iterations (kMaxIterations). On the plane path each frame is solved on
// its own (its own m, s and checks).
//
// The plane path runs straight on the planes C, G_x, G_y, several
// iterations per pass over the rows (internal::PdhgKernel); the operator
// path applies K and K^T through PoissonOperator, once per iteration and
// channel.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "io/status.h"
#include "reconstruct/cg_solver.h"

namespace tgpt {

struct PdhgOptions {
  // PDHG iterations (each one K and one K^T per channel). Rendered frames
  // need 70-150 to reach L1D's objective, the synthetic benchmark frame 33
  // (docs/benchmarks.md).
  int max_iterations = 500;
  // Converged when the objective fell by at most this fraction of itself
  // over the last check_interval iterations; 0 runs max_iterations.
  double tolerance = 1e-4;
  int check_interval = 10;
  // Over-relaxation rho in (0, 2); 1.8 took the fewest iterations to L1D's
  // objective on the 720p synthetic frames of docs/benchmarks.md.
  double relaxation = 1.8;
  // s times m, the L2 start's root mean square residual norm (above). 1
  // needs at most 1.06 times the fewest iterations of 0.7, 1 and 1.3 to
  // L1D's objective on four rendered frames and two synthetic ones, and
  // ties with 0.5 on the synthetic frame with variance weights
  // (docs/benchmarks.md).
  double step_balance = 1.0;
  // The L2 start when the weights vary or temporal rows move.
  CgOptions l2_start = InnerCgOptions(200);

  /// An error names the option at fault.
  Status Validate() const;
  /// Every option that changes the answer, as " name=value" pairs whose
  /// names start with `prefix` (SequenceOptions::Fingerprint).
  std::string Fingerprint(std::string_view prefix) const;
};

namespace internal {

/// The most channels the plane path's kernel takes (a row's group norm is
/// kept on the stack).
inline constexpr int kPdhgMaxChannels = 8;

/// One frame's planes for the plane path (uniform weights, no temporal
/// rows), width x height, row-major, one of each per channel: the targets
/// C, G_x, G_y (read), the iterate x, the extrapolated 2 x' - x, and the
/// duals of the dx and dy rows (read and written). The dual of a row
/// that does not exist (dx in the last column, dy in the last row) must be
/// 0 and stays 0.
struct PdhgPlanes {
  int width = 0, height = 0, channels = 0;
  float alpha = 0.2f;
  const float* color[kPdhgMaxChannels] = {};
  const float* gx[kPdhgMaxChannels] = {};
  const float* gy[kPdhgMaxChannels] = {};
  float* x[kPdhgMaxChannels] = {};
  float* xb[kPdhgMaxChannels] = {};
  float* yh[kPdhgMaxChannels] = {};
  float* yv[kPdhgMaxChannels] = {};
};

/// The plane path's PDHG iterations on PdhgPlanes (pdhg_solver.h; no data
/// term with alpha = 0). Why in sweeps: an iteration of x depends on y one
/// row up and y on x one row down, so up to `sweep` iterations go over the
/// rows together, each lagging the previous one by a row, while the rows
/// are in cache (an iteration reads and writes about 110 MB at 720p RGB:
/// memory bound, one at a time). `bands` bands of rows run in parallel, each with sweep + 2
/// rows of its neighbours' that it iterates on a private copy. Every row's
/// arithmetic is the same in every schedule: the result does not depend on
/// sweep or bands, bit for bit, nor on xb's contents before the first
/// iteration. The planes must outlive the kernel.
class PdhgKernel {
 public:
  /// Sets up the bands (allocates; Iterate does not).
  PdhgKernel(const PdhgPlanes& planes, int sweep, int bands);
  ~PdhgKernel();
  PdhgKernel(const PdhgKernel&) = delete;
  PdhgKernel& operator=(const PdhgKernel&) = delete;

  /// `iterations` iterations with balance s and relaxation rho.
  void Iterate(float s, float rho, int iterations);

 private:
  struct Band;
  PdhgPlanes planes_;
  int sweep_;
  std::vector<float> zeros_, steps_;  // BandRows' zeros and steps
  std::vector<Band> bands_;
};

}  // namespace internal
}  // namespace tgpt
