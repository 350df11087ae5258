// L1 and Lp reconstruction by iteratively reweighted least squares (IRLS).
//
// Minimises a robust norm of the weighted residuals e_ic = sqrt(w2_i)
// ((A x_c)_i - b_ic) by repeated weighted L2 solves, each a warm-started cg,
// with one IRLS weight u_i per row shared across the colour channels, in one
// of two forms (docs/reconstruction.md has them side by side):
//
// - tgpt's (IrlsWeighting::kTgpt, the "default" and "converged" presets):
//   minimises sum_i sum_c |e_ic|^p for p in [1, 2] with
//     u_i = (m_i^2 + reg_k^2)^((p - 2) / 2),  m_i^2 = mean_c e_ic^2,
//   reg_k = reg_initial reg_decay^k for solves k = 0, 1, ..., starting from
//   the exact L2 answer.
// - the G-PT reference's (IrlsWeighting::kReference, the presets L1D, L1Q,
//   L1L, L2D, L2Q; mmanzi/gradientdomain-mitsuba poisson_solver, calc_w2):
//   minimises sum_i ||e_i||_2 (the Euclidean norm over the channels; L2D and
//   L2Q stop after the unweighted solve, and all report that objective) with
//     u_i = c / (||e_i||_2 + reg_k),  c such that the mean u over the rows is 1,
//   starting from x = C with an unweighted solve (u = 1) and then
//   reg_k = reg_initial reg_decay^(k - 1) for solves k = 1, 2, ...; every
//   solve is exactly inner_iterations unpreconditioned CG iterations. The
//   rescaling c does not change a CG iterate (CG is invariant to scaling A
//   and b together), so the mean is taken over the rows that exist.
//
// The reg term keeps u finite where a residual is exactly 0.
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "reconstruct/cg_solver.h"

namespace tgpt {

/// The form of the IRLS weights (see above).
enum class IrlsWeighting { kTgpt, kReference };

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
  IrlsWeighting weighting = IrlsWeighting::kTgpt;
  // Run the channels' cg solves in parallel, each with its own reweighted
  // weights and scratch (faster on few cores: no barrier between the
  // channels' passes), or one after another through one set (a third of
  // the scratch). The answer is bit-identical either way; SolveProblem
  // chooses from the memory budget, so it is not part of the fingerprint.
  bool channels_at_once = true;

  /// An error names the option at fault.
  Status Validate() const;
  /// Every option that changes the answer, as " name=value" pairs whose
  /// names start with `prefix` (SequenceOptions::Fingerprint).
  std::string Fingerprint(std::string_view prefix) const;
};

/// The named presets: tgpt's "default" (its L1 method, Jacobi-preconditioned)
/// and "converged" (stops on a 1e-4 relative change of the objective), and
/// the G-PT reference's, with its weights and schedule (outer solves x CG
/// iterations, the first solve unweighted): "L1D" (20 x 50, reg 0.05 0.5^k),
/// "L1Q" (64 x 1000, reg 1.0 0.7^k), "L1L" (7 x 20000, reg 1e-4 0.1^k),
/// "L2D" (1 x 50) and "L2Q" (1 x 500).
bool IrlsPreset(const std::string& name, IrlsOptions* options);

/// The names IrlsPreset accepts.
std::vector<std::string> IrlsPresetNames();

/// IRLS over all channels of a problem (the weights are shared across them).
class IrlsSolver {
 public:
  explicit IrlsSolver(const IrlsOptions& options = IrlsOptions()) : options_(options) {}

  /// Sets up for `systems` (one per channel) on `op`. The systems' squared
  /// weights are the base weights; Solve multiplies them by the shared
  /// weights u_i into a weight buffer for each channel's cg. Memory beyond
  /// the systems: one residual-sized float vector (m^2), a cg's scratch for
  /// each channel (channels_at_once) or one for all, and a weight buffer
  /// for each distinct base weight (channels whose systems share one w2
  /// share one buffer, made once an outer iteration) or one for all.
  Status Compute(const PoissonOperator& op, std::span<const SystemView> systems);

  /// Solves; `x` holds one vector per channel and is the starting point.
  SolverSummary Solve(std::span<std::vector<float>> x);

  /// One reweighting pass at `x` with regulariser reg (the residuals of
  /// each channel in turn, summed into m^2 without being stored); returns
  /// the Lp objective at x. Solve calls it once per outer iteration; it is public
  /// for the benchmarks. Needs Compute first.
  /// With kReference weighting and `unweighted`, u = 1 (the first solve).
  double Reweight(std::span<const std::vector<float>> x, double reg, bool unweighted = false);

 private:
  IrlsOptions options_;
  const PoissonOperator* op_ = nullptr;
  std::vector<SystemView> base_;
  // Channel c's system under the last Reweight's weights: base_[c].b and
  // a buffer holding base_[c].w2 u, made unless it holds them already.
  SystemView Weighted(size_t c);
  template <class F>
  auto WithRowWeight(F&& f) const;
  // One outer iteration's solves: each channel's weighted system by cg
  // (the channels in parallel when each has its own cg), from and into x,
  // and its summary into summaries[c] (where Compute fails, only its
  // termination and message). x and summaries have a channel each;
  // `weighted` is scratch, reserved for them by the caller.
  void SolveChannels(std::span<std::vector<float>> x,
                     std::vector<SystemView>* weighted,
                     std::span<SolverSummary> summaries);

  std::vector<CgSolver> cg_;            // one per channel, or one
  std::vector<std::vector<float>> w2_;  // reweighted w2: one per group, or one
  std::vector<size_t> group_;           // channel c's weight group (WeightGroups)
  // The group whose weights each buffer holds, and under which Reweight
  // (its count), so that a buffer is made once for its group.
  std::vector<size_t> held_group_;
  std::vector<int64_t> held_epoch_;
  int64_t epoch_ = 0;           // Reweight calls so far
  std::vector<float> m2_;       // sum_c e_ic^2 at the last Reweight
  double reg_ = 0, scale_ = 1;  // the last Reweight's reg and rescaling
  bool unweighted_ = false;
};

}  // namespace tgpt
