// The screened Poisson reconstruction problem (docs/reconstruction.md).
//
// For each channel, over K frames of W x H pixels, find X minimising
//
//   sum_p rho_c(alpha w_c(p) (X(p) - C(p)))
// + sum_p rho_g(w_x(p) (D_x X(p) - G_x(p))) + sum_p rho_g(w_y(p) (D_y X(p) - G_y(p)))
// + sum_k sum_p dt.valid(p) rho_t(beta w_t(p) (X_{k+1}(p + forward_k(p)) - X_k(p) - T_k(p)))
//
// D_x, D_y are the forward differences of docs/format.md, with no constraint
// across the image border (the last column has no D_x row, the last row no
// D_y row). X_{k+1} is sampled bilinearly at p + forward_k(p) (Manzi et al.
// 2016, Temporal Gradient-Domain Path Tracing); where frame k's dt pairs
// whole pixels (tgpt:dtMotion), BuildProblem rounds forward_k
// (motion/warp.h's WholePixelMotion), so the row taps that one pixel. alpha = 0.2 is the default of
// the G-PT reference implementation (Kettunen et al. 2015); beta = 1.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "io/frame_buffers.h"
#include "io/status.h"
#include "motion/warp.h"

namespace tgpt {

/// The most temporal rows (W H (K - 1)) of one problem: PoissonOperator
/// indexes them in 4 bytes (8192^2 frames over 17 frames, 7680x4320 over 33).
inline constexpr int64_t kMaxTemporalRows = (int64_t(1) << 30) - 1;

/// The targets and weights of one colour channel over the problem's frames.
/// Every plane is frame-major: index k * W * H + y * W + x.
struct ChannelTerms {
  std::vector<float> color;  // C, K planes
  std::vector<float> gx;     // G_x, K planes
  std::vector<float> gy;     // G_y, K planes
  std::vector<float> dt;     // T, K - 1 planes; empty without temporal terms
  // Per-pixel weights w (not squared); an empty vector means 1 everywhere.
  std::vector<float> w_color, w_gx, w_gy, w_dt;
};

/// A screened Poisson problem over `frames` frames and several channels.
struct ScreenedPoissonProblem {
  int width = 0;
  int height = 0;
  int frames = 1;
  // Weight of the colour term relative to the gradient terms; 0.2 is the
  // default of the G-PT reference implementation.
  double alpha = 0.2;
  // Weight of the temporal term (Manzi et al. 2016); 1 by default.
  double beta = 1.0;
  std::vector<ChannelTerms> channels;
  // Temporal correspondences shared by all channels, K - 1 planes each:
  // dt.valid and the forward motion of frame k (rounded where frame k's dt
  // pairs whole pixels). Empty without temporal terms.
  std::vector<float> dt_valid;
  std::vector<float> forward_u;
  std::vector<float> forward_v;
  // What the terms are, for the summary: "data", "dx", "dy" (when some frame
  // has gradients), "dt" (targets from dt layers), "dt=0" (target 0, mask
  // from motion). BuildProblem fills it; empty means data, dx, dy and dt.
  std::vector<std::string> terms;

  int64_t pixels_per_frame() const { return int64_t(width) * height; }
  int64_t unknowns() const { return pixels_per_frame() * frames; }
  bool has_temporal() const { return !dt_valid.empty(); }
  /// Checks sizes and values, and that no squared row weight exceeds
  /// kMaxSquaredWeight; an error names the field or the term at fault.
  Status Validate() const;
};

/// The largest alpha, beta and beta_zero: past 1e6 the term already
/// decides the answer to float precision. (A solver squares a term's weight
/// times its per-pixel weight into float; ScreenedPoissonProblem::Validate
/// bounds that product, which variance weights can raise past float's
/// range even with alpha <= 1e6: kMaxSquaredWeight.)
inline constexpr double kMaxTermWeight = 1e6;

/// The largest squared row weight, (alpha w)^2, w^2 or (beta w)^2, that a
/// problem may have. The solvers store it in float (up to 3.4e38) and form
/// its products with their own iterates there: on indirect_room with
/// variance weights, admm's inner CG broke down at about 1e25 and pdhg's
/// at 1e27, so 1e20 leaves five decades. Variance weights reach it only
/// where a layer's variances are below about 1e-17 (1e-3 of their mean,
/// the default floor, under 1e-20), far dimmer than any rendered radiance.
inline constexpr double kMaxSquaredWeight = 1e20;

/// `value` (alpha, beta or beta_zero) is in [0, kMaxTermWeight]; otherwise
/// an error "NAME VALUE: must be in [0, 1e+06]", NAME as the caller spells
/// the option ("--alpha", "alpha", "problem: alpha").
Status CheckTermWeight(std::string_view name, double value);

/// How the per-pixel weights are chosen.
enum class WeightMode {
  kUniform,   // w = 1 everywhere
  kVariance,  // w = 1 / sqrt(max(variance, floor)), from the variance layers
};

/// "uniform" or "variance" (the CLI's and Python's --weights), and back; an
/// error names the unknown value.
Status ParseWeightMode(std::string_view name, WeightMode* mode);
const char* WeightModeName(WeightMode mode);

/// Options for building a problem from frame buffers.
struct ProblemOptions {
  double alpha = 0.2;  // see ScreenedPoissonProblem::alpha
  double beta = 1.0;   // see ScreenedPoissonProblem::beta
  // The weight of target-0 temporal terms (links without dt), used in place
  // of beta: they ask a surface's colour to stay constant along the motion,
  // which moving shadows and highlights break, so they weigh less than the
  // data term (alpha). 0.15 is the best of a sweep on the Blender fixture
  // (docs/reconstruction.md, "Frames without gradients").
  double beta_zero = 0.15;
  WeightMode weights = WeightMode::kUniform;
  // With kVariance, variances are clamped below at this fraction of the mean
  // positive variance of the same layer, so a zero variance (a pixel that saw
  // only one value) never gives an infinite weight.
  double variance_floor = 1e-3;
  // Add motion-compensated temporal terms (needs forward; dt and dt.valid
  // where present, see FrameLayers).
  bool temporal = false;
  // For temporal masks computed from motion (frames without dt.valid).
  OcclusionOptions occlusion;
};

/// The layers a problem built with `options` needs in every frame: R G B,
/// Variance with variance weights, forward with temporal terms. Everything
/// else is used where a frame has it (FrameLayers).
std::vector<Layer> RequiredLayers(const ProblemOptions& options);

/// The layers a problem reads from a frame whose layers are `present`, or an
/// error naming the first missing one and why it is needed:
/// - RequiredLayers(options);
/// - dx and dy where the frame has either: the spatial terms. A frame
///   without them (another renderer's, a pt render) has no spatial terms;
/// - with temporal terms, dt and dt.valid where the frame has either. A
///   frame without them gets the target T = 0 (flicker reduction along the
///   motion) and its mask from the motion: backward is then needed (in the
///   next frame), and depth is read where present (motion/warp.h,
///   CorrespondenceMask);
/// - the variance layer of each term it has, with variance weights (a
///   target-0 temporal term takes the colour's weight);
/// - emitted where present (OptionalLayers()).
Status FrameLayers(const ProblemOptions& options,
                   const std::vector<Layer>& present,
                   std::vector<Layer>* layers);

/// The layers feature guidance reads (reconstruct/feature_regression.h):
/// albedo, normal, depth, and with temporal terms the motion both ways.
std::vector<Layer> FeatureLayers(bool temporal);

/// The layers a problem uses where a frame has them: emitted.
std::vector<Layer> OptionalLayers();

/// The layers feature guidance reads where a frame has them: the colour's
/// variance (the regression's noise ridge).
std::vector<Layer> OptionalFeatureLayers();

/// True when the frame's gradients leave out its emitted layer E (the
/// very-direct split of docs/format.md, tgpt:gradients = "radiance -
/// emitted"): its problem's C is then the colour minus E, and the caller adds
/// E back to the answer (SequenceReconstructor does).
bool SplitsEmitted(const FrameMetadata& metadata, bool has_emitted_layer);

/// Builds the problem of `frames` (consecutive frames of one sequence), each
/// with the layers FrameLayers asks of it. Temporal terms link frame k to
/// k + 1; the last frame's dt is unused. Missing gradient terms have weight 0.
Status BuildProblem(const std::vector<const FrameBuffers*>& frames,
                    const ProblemOptions& options,
                    ScreenedPoissonProblem* problem);

}  // namespace tgpt
