// The matrix-free linear operator of the screened Poisson problem.
//
// The residual vector stacks four pixel-indexed blocks (K frames of N = W H
// pixels each):
//   data  [0, KN):          (A x)_i = x_i
//   dx    [KN, 2KN):        (A x)_i = x_{i+1} - x_i          (0 in the last column)
//   dy    [2KN, 3KN):       (A x)_i = x_{i+W} - x_i          (0 in the last row)
//   dt    [3KN, 3KN+(K-1)N): (A x)_i = X_{k+1}(p + f_k(p)) - X_k(p), bilinear
//                            (one tap where f_k is whole, as BuildProblem makes it for dt
//                            on whole pixels)
// A least-squares system is then: minimise sum_i w2_i ((A x)_i - b_i)^2, with
// squared row weights w2 that also mask rows that do not exist (w2 = 0).
// The operator holds geometry only (size, temporal bilinear taps and their
// transpose), so one operator serves every channel and every IRLS reweight.
// A temporal row is stored as its top-left tap and two bilinear fractions
// (12 bytes; the four weights follow from them, TapWeight), and the
// transpose as one 4-byte entry per non-zero tap: about 32 bytes per pixel
// and frame in all (docs/benchmarks.md, "Memory per pixel and frame").
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "motion/warp.h"
#include "reconstruct/parallel.h"
#include "reconstruct/problem.h"

namespace tgpt {

/// The residual blocks, in order.
enum class Block { kData = 0, kDx = 1, kDy = 2, kDt = 3 };

/// A x and its adjoint, matrix-free.
class PoissonOperator {
 public:
  /// Sets up the operator of `problem` (its size and, when present, temporal links).
  explicit PoissonOperator(const ScreenedPoissonProblem& problem);

  int width() const { return width_; }
  int height() const { return height_; }
  int frames() const { return frames_; }
  int64_t pixels_per_frame() const { return int64_t(width_) * height_; }
  int64_t unknowns() const { return pixels_per_frame() * frames_; }
  int64_t residuals() const { return block_offset(Block::kDt) + temporal_rows(); }
  int64_t temporal_rows() const { return has_temporal_ ? pixels_per_frame() * (frames_ - 1) : 0; }
  bool has_temporal() const { return has_temporal_; }
  int64_t block_offset(Block b) const { return unknowns() * int(b); }
  /// True when the temporal row i (0-based within the dt block) links to a
  /// sample inside frame k + 1 and is marked valid.
  bool temporal_row_valid(int64_t i) const { return tap_delta_[size_t(i)] != 0; }

  /// Temporal rows with a correspondence, and those of them with non-zero
  /// motion (bilinear motion compensation); the rest are plain differences.
  int64_t valid_temporal_rows() const { return valid_rows_; }
  int64_t moving_temporal_rows() const { return moving_rows_; }

  /// r = A x.
  void Apply(const float* x, float* r) const;
  /// Calls f(i, (A x)_i) once for every residual row i, in parallel (f may
  /// write entry i of other vectors), and returns the sum of f's double
  /// results in a fixed order. Why: IRLS scores and reweights from the
  /// residuals without a residual-sized vector.
  template <typename F>
  double ReduceResiduals(const float* x, const F& f) const;
  /// y = A^T r.
  void ApplyTranspose(const float* r, float* y) const;
  /// y = A^T diag(w2) b, without a residual-sized product in between.
  void ApplyWeightedTranspose(const float* w2, const float* b, float* y) const;
  /// y = A^T diag(w2) A x, and returns <x, y> (double, fixed order).
  /// `scratch` holds temporal_rows() floats.
  double ApplyNormal(const float* w2, const float* x, float* y, float* scratch) const;
  /// d = diag(A^T diag(w2) A).
  void NormalDiagonal(const float* w2, float* d) const;

  /// The non-zeros of row `row` of A: up to 5 (column, coefficient) pairs.
  int RowEntries(int64_t row, std::array<int64_t, 5>* cols, std::array<float, 5>* coeffs) const;

 private:
  // The weight of tap `corner` (bit 0: the column x0 + 1, bit 1: the row
  // y0 + 1) of bilinear fractions (fx, fy): motion/warp.h's rule.
  static float TapWeight(float fx, float fy, int corner) {
    return BilinearTap::Weight(fx, fy, corner);
  }
  // The offset of tap `corner` from the top-left one.
  int64_t TapOffset(int corner) const {
    return (corner & 1 ? step_x_ : 0) + (corner & 2 ? step_y_ : 0);
  }
  // Calls f(row, weight) for each temporal row that samples unknown N + j
  // (j in frames 1..K-1), in the transpose's fixed order.
  template <typename F>
  void ForEachTapOf(int64_t j, const F& f) const {
    for (uint32_t e = t_begin_[size_t(j)]; e < t_begin_[size_t(j + 1)]; ++e) {
      const uint32_t row = t_entry_[e] / 4;
      f(row, TapWeight(tap_fx_[row], tap_fy_[row], int(t_entry_[e] % 4)));
    }
  }
  // X_{k+1} at temporal row i's four taps, weighted; 0 for a row that does
  // not exist.
  float Sample(int64_t i, const float* x) const;
  // y = A^T r for the residual r(i) of row i (ApplyTranspose's one body).
  template <typename Residual>
  void Transpose(const Residual& r, float* y) const;

  int width_, height_, frames_;
  bool has_temporal_;
  // The offsets from a tap to the one right of it and the one below it (0
  // in a 1-pixel-wide or -high frame, where those weights are 0).
  int64_t step_x_ = 1, step_y_ = 1;
  // Temporal row i: the unknown of its top-left tap in frame k + 1, minus i
  // (in (0, 2N); 0 for no row), and its fractions; the top-left tap is
  // chosen so that all four taps are inside the frame.
  std::vector<int32_t> tap_delta_;
  std::vector<float> tap_fx_, tap_fy_;
  int64_t valid_rows_ = 0;
  int64_t moving_rows_ = 0;
  // Transpose of the tap matrix: for unknown j of frames 1..K-1 (offset by
  // N), entries 4 row + corner of the non-zero taps that sample it, CSR.
  std::vector<uint32_t> t_begin_;
  std::vector<uint32_t> t_entry_;
};

template <typename F>
double PoissonOperator::ReduceResiduals(const float* x, const F& f) const {
  const int64_t kn = unknowns();
  const int w = width_, h = height_;
  // The three spatial rows of each unknown together (the rows of Apply).
  double sum = internal::DeterministicSum(
      int64_t(frames_) * h,
      std::max<int64_t>(1, internal::kChunk / w),
      [&](int64_t begin, int64_t end) {
        double s = 0;
        for (int64_t row = begin; row < end; ++row) {
          const int yy = int(row % h);
          const int64_t base = row * w;
          s += internal::LaneSum(0, w, [&](int64_t xx) {
            const int64_t i = base + xx;
            const double d = f(i, x[i]);
            const double gx = f(kn + i, xx + 1 < w ? x[i + 1] - x[i] : 0.0f);
            const double gy = f(2 * kn + i, yy + 1 < h ? x[i + w] - x[i] : 0.0f);
            return (d + gx) + gy;
          });
        }
        return s;
      });
  if (has_temporal_) {
    sum += internal::DeterministicSum(temporal_rows(), internal::kChunk, [&](int64_t b, int64_t e) {
      return internal::LaneSum(b, e, [&](int64_t i) { return f(3 * kn + i, Sample(i, x) - x[i]); });
    });
  }
  return sum;
}

/// One channel's weighted least-squares system on an operator.
struct LeastSquaresSystem {
  std::vector<float> b;   // targets, one per residual row
  std::vector<float> w2;  // squared row weights; 0 removes a row
};

/// A read-only view of a system's targets and weights. Why: IRLS pairs each
/// channel's targets with its reweighted weights, and one weight buffer
/// serves the channels in turn, without a copy of b per channel.
struct SystemView {
  std::span<const float> b;
  std::span<const float> w2;

  SystemView(const LeastSquaresSystem& system)  // NOLINT: a system is a view
      : b(system.b), w2(system.w2) {}
  SystemView(std::span<const float> targets, std::span<const float> weights)
      : b(targets), w2(weights) {}
};

/// Whether two systems' weights are one buffer, as ChannelsShareWeights
/// makes them, so that whatever is computed from one w2 serves both.
inline bool SameWeights(const SystemView& a, const SystemView& b) {
  return a.w2.data() == b.w2.data() && a.w2.size() == b.w2.size();
}

/// The weight group of each system: systems whose weights are one buffer
/// (SameWeights) share a group, numbered 0, 1, ... in order of their first
/// system. What a solver makes from w2 (irls' reweighted w2, admm's W) it
/// makes once per group.
std::vector<size_t> WeightGroups(std::span<const SystemView> systems);

/// Views of `systems`, which must outlive them.
std::vector<SystemView> Views(std::span<const LeastSquaresSystem> systems);

/// The system of channel `channel` of `problem`: b from C, G_x, G_y, T and
/// w2 = (alpha w_c)^2, w_x^2, w_y^2, (beta w_t)^2 dt.valid, with border rows
/// and rows without a temporal correspondence set to 0.
void BuildSystem(const ScreenedPoissonProblem& problem,
                 int channel,
                 const PoissonOperator& op,
                 LeastSquaresSystem* system);

/// BuildSystem's targets b alone (w2 is left empty): for a channel whose
/// weights equal another's (ChannelsShareWeights), whose w2 serves both.
void BuildTargets(const ScreenedPoissonProblem& problem,
                  int channel,
                  const PoissonOperator& op,
                  std::vector<float>* b);

/// True when every channel's weight planes equal the first channel's
/// (uniform weights, --weights uniform, always do), so that their systems'
/// w2 are equal. Why: one w2 for all channels saves 4 bytes per row and
/// channel where the channels are solved together (irls, admm).
bool ChannelsShareWeights(const ScreenedPoissonProblem& problem);

/// rhs = A^T diag(w2) b, the right-hand side of the normal equations.
void NormalRhs(const PoissonOperator& op, SystemView system, float* rhs);

/// r_i = (A x - b)_i (unweighted residuals).
void Residuals(const PoissonOperator& op, SystemView system, const float* x, float* r);

/// sum_i w2_i ((A x - b)_i)^2, accumulated in double. `r` is scratch of residuals() floats.
double L2Objective(const PoissonOperator& op, SystemView system, const float* x, float* r);

/// sum_i ||e_i||_2, e_ic = sqrt(w2_ic) (A x_c - b_c)_i: the group L1 objective
/// over the channels (the G-PT reference's L1, admm's objective). Allocates
/// its scratch; for benchmarks and reports, not for iteration loops.
double GroupL1Objective(const PoissonOperator& op,
                        std::span<const SystemView> systems,
                        std::span<const std::vector<float>> x);

/// sum_i sqrt(w2_i) |(A x - b)_i|, the L1 objective. `r` is scratch.
double L1Objective(const PoissonOperator& op, SystemView system, const float* x, float* r);

}  // namespace tgpt
