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
// 2016, Temporal Gradient-Domain Path Tracing). alpha = 0.2 is the default of
// the G-PT reference implementation (Kettunen et al. 2015); beta = 1.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "io/frame_buffers.h"
#include "io/status.h"

namespace tgpt {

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
  // dt.valid and the forward motion of frame k. Empty without temporal terms.
  std::vector<float> dt_valid;
  std::vector<float> forward_u;
  std::vector<float> forward_v;

  int64_t pixels_per_frame() const { return int64_t(width) * height; }
  int64_t unknowns() const { return pixels_per_frame() * frames; }
  bool has_temporal() const { return !dt_valid.empty(); }
  /// Checks sizes and values; an error names the field at fault.
  Status Validate() const;
};

/// How the per-pixel weights are chosen.
enum class WeightMode {
  kUniform,   // w = 1 everywhere
  kVariance,  // w = 1 / sqrt(max(variance, floor)), from the variance layers
};

/// Options for building a problem from frame buffers.
struct ProblemOptions {
  double alpha = 0.2;  // see ScreenedPoissonProblem::alpha
  double beta = 1.0;   // see ScreenedPoissonProblem::beta
  WeightMode weights = WeightMode::kUniform;
  // With kVariance, variances are clamped below at this fraction of the mean
  // positive variance of the same layer, so a zero variance (a pixel that saw
  // only one value) never gives an infinite weight.
  double variance_floor = 1e-3;
  // Add temporal terms from the dt layers (needs dt, dt.valid, forward).
  bool temporal = false;
};

/// The layers a problem built with `options` needs in every frame.
std::vector<Layer> RequiredLayers(const ProblemOptions& options);

/// The layers feature guidance reads (reconstruct/feature_regression.h):
/// albedo, normal, depth, and with temporal terms the motion both ways.
std::vector<Layer> FeatureLayers(bool temporal);

/// The layers a problem uses where a frame has them: emitted.
std::vector<Layer> OptionalLayers();

/// True when the frame's gradients leave out its emitted layer E (the
/// very-direct split of docs/format.md, tgpt:gradients = "radiance -
/// emitted"): its problem's C is then the colour minus E, and the caller adds
/// E back to the answer (SequenceReconstructor does).
bool SplitsEmitted(const FrameMetadata& metadata, bool has_emitted_layer);

/// Builds the problem of `frames` (consecutive frames of one sequence).
/// Temporal terms link frame k to k + 1; the last frame's dt is unused.
Status BuildProblem(const std::vector<const FrameBuffers*>& frames,
                    const ProblemOptions& options,
                    ScreenedPoissonProblem* problem);

}  // namespace tgpt
