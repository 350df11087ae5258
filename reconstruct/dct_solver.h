// The exact L2 solve for uniform weights, by DCT-II diagonalisation.
//
// With uniform squared weights a (data), g_x and g_y (gradients), the normal
// matrix a I + g_x D_x^T D_x + g_y D_y^T D_y is diagonalised by the
// orthonormal 2D DCT-II, because D^T D with no constraint across the border is
// the Neumann Laplacian of a path, with eigenvalues 2 - 2 cos(pi u / W)
// (Bhat et al. 2008, Fourier analysis of the 2D screened Poisson equation).
// The solve costs two DCTs per frame and channel. It is the fastest exact
// answer, the test oracle for the other solvers, and the DCT preconditioner
// of the cg solver.
//
// With temporal terms that are static (zero motion, every row valid) and
// uniform (squared weight g_t), the normal matrix gains g_t D_t^T D_t along
// the frame axis, a Neumann path Laplacian too: the 3D DCT diagonalises it,
// with eigenvalues ... + g_t (2 - 2 cos(pi w / K)).
#pragma once

#include <memory>
#include <span>
#include <vector>

#include "reconstruct/poisson_operator.h"
#include "reconstruct/solver_types.h"

namespace tgpt {

struct DctScratch;

/// Solves the uniform-weight screened Poisson problem exactly.
class DctSolver {
 public:
  DctSolver();
  ~DctSolver();
  DctSolver(DctSolver&&) noexcept;
  DctSolver& operator=(DctSolver&&) noexcept;

  /// Sets up for an operator with uniform squared weights: `data_w2` on the
  /// data rows, `dx_w2` and `dy_w2` on the gradient rows. Frames are solved
  /// independently and temporal rows are ignored (as in the cg preconditioner).
  Status Compute(const PoissonOperator& op, double data_w2, double dx_w2, double dy_w2);

  /// Reads the uniform weights from `system` and sets up; an error when the
  /// weights vary (use cg) or when temporal rows move or are not all valid.
  Status Compute(const PoissonOperator& op, SystemView system);

  /// x = N^+ rhs for the normal matrix N; on the constant null space (data
  /// weight 0) the mean of x is set to 0.
  void ApplyInverse(const float* rhs, float* x);

  /// Solves `system` (set up with Compute): x minimises the weighted L2 energy.
  /// The mean of each frame is taken from the data directly, since the exact
  /// answer has mean(X) = mean(C): this keeps alpha -> 0 stable.
  SolverSummary Solve(SystemView system, float* x);

  /// Sets up the plane path (SolvePlanes) and returns true when `problem`
  /// has uniform weights (no weight planes) and `op` no temporal rows;
  /// false, with nothing set up, otherwise.
  bool ComputePlanes(const ScreenedPoissonProblem& problem, const PoissonOperator& op);

  /// Solves one channel straight from its planes, without a least-squares
  /// system. Why: at the transform floor the per-row systems (targets and
  /// weights for 3 rows per pixel) cost more than the transforms. The
  /// right-hand side
  ///   rhs = a C + g_x D_x^T G_x + g_y D_y^T G_y
  /// is formed in x in one pass, transformed in float in place, divided by
  /// the eigenvalues (with the mean from C, as Solve), transformed back; the
  /// diagnostics (the objective and the relative normal-equation residual,
  /// in double) are one more pass over the planes.
  SolverSummary SolvePlanes(const ChannelTerms& terms, float* x);

  /// With false (before Compute), Solve skips its diagnostics (the
  /// normal-equation residual and the objective, two passes over the rows)
  /// and Compute allocates no scratch for them: for callers that solve the
  /// same matrix many times and score the answer themselves (admm).
  void set_diagnostics(bool on) { diagnostics_ = on; }

 private:
  // The diagnostics' scratch (Solve's normal-equation residual and objective).
  void AllocateDiagnostics();
  // Solve's two cases, once it has filled rhs_ with the normal equations'
  // rhs and made scratch_planes_->work: the 3D DCT of coupled frames, and
  // each frame's own 2D DCT. `b` is the data target C, for the DC term.
  void SolveCoupled(std::span<const float> b, float* x);
  void SolveFrames(std::span<const float> b, float* x);
  // The 1D DCT along the frame axis of K planes (in place), for the 3D solve.
  void TransformFrames(std::vector<double>* volume, bool inverse);

  // The eigenvalue of DCT mode (u, v): ly_[v] + lx_[u] (ly_ has the data weight).
  double Eigen(int u, int v) const { return ly_[size_t(v)] + lx_[size_t(u)]; }

  const PoissonOperator* op_ = nullptr;
  double data_w2_ = 0, dx_w2_ = 0, dy_w2_ = 0;
  double smallest_inverse_eigen_ = 0;  // eigenvalue floor in ApplyInverse
  double dt_w2_ = 0;                   // > 0: frames are coupled, solved by the 3D DCT
  std::vector<double> volume_;
  std::vector<double> lx_, ly_;  // the separable eigenvalues (Eigen)
  // The transforms' matrices and scratch (OpenCV's, kept out of this
  // header): reconstruct/dct_solver.cpp.
  std::unique_ptr<DctScratch> scratch_planes_;
  std::vector<float> rhs_, r_, scratch_, residuals_;
  bool diagnostics_ = true;
  bool planes_in_double_ = false;  // SolvePlanes transforms in double (ComputePlanes)
};

/// True when the weights of `system` are uniform per block (what DctSolver needs);
/// fills the three weights.
/// With temporal rows, also requires them static, all valid and uniform,
/// and fills `dt_w2` (0 without temporal rows).
bool UniformWeights(const PoissonOperator& op,
                    SystemView system,
                    double* data_w2,
                    double* dx_w2,
                    double* dy_w2,
                    double* dt_w2);

}  // namespace tgpt
