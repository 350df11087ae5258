// Feature-guided reconstruction: a local first-order regression of the
// colour on the screened Poisson answer, weighted by the aux features
// (docs/reconstruction.md, "Feature guidance", has the measurements that
// chose this form).
//
// The solver's answer X has little pixel noise but low-frequency error (L1
// drops energy, L2 keeps fireflies' halos); the colour C is unbiased but
// noisy. For every pixel i of frame k the colour is fitted as an affine
// function of the answer over a neighbourhood, and the fit's value at i is
// the output (weighted local regression: Moon et al. 2014, NFOR by Bitterli
// et al. 2016; the gradient-domain answer as the feature: Back, Yoon, Moon
// 2018; with one feature it is He et al.'s guided filter):
//
//   beta_i = argmin_beta  sum_j w_ij (T_j - beta_0 - sum_c beta_c (X'_j,c - X'_i,c) / s_c
//                                          - sum_c gamma_c (a_j,c - a_i,c) / s_a)^2
//                         + lambda_x,i W_i sum_c beta_c^2 + lambda W_i sum_c gamma_c^2,
//   W_i = sum_j w_ij,   lambda_x,i = lambda (1 + kappa E_i) + eta N_i
//   out_i  = beta_i,0, clamped to [min_j min(T_j, X'_j), max_j max(T_j, X'_j)],
//            and to >= 0 where every C_j is >= 0
//
// - N_i is the noise of the regressors X'/s_c in i's neighbourhood, when the
//   frames carry the colour's variance v (of the pixel's mean):
//     N_i = sum_j w_ij nu_j / W_i,
//     nu_j = 1/3 sum_c rho_c min(v_j,c, noise_clamp vbar_c) / s_c^2,
//     rho_c = min(1, sum |L X'_c|^2 / sum |L C_c|^2) over the frame's interior
//   (L the 4-neighbour Laplacian: rho is the share of C's pixel noise that
//   the solve kept). A regressor whose spread over the neighbourhood is at
//   its noise level explains nothing but its own noise, which the fit would
//   copy into the output (X' comes from C, so their noise is correlated); the
//   ridge shrinks such slopes towards 0, and the fit towards the weighted
//   mean of T (the errors-in-variables attenuation, as a ridge). Where X'
//   has structure well above its noise (an edge, a shadow, a caustic the
//   gradients carry) the slopes stay. Without the variance (or where C's
//   Laplacian is 0 everywhere, as in frames under 3 pixels wide), N_i = 0;
//   non-finite and negative variances count as 0. vbar_c is the channel's
//   mean positive variance over the frame, each taken at most noise_clamp
//   vbar_c (the fixed point of that winsorised mean, so that one firefly's
//   variance does not lift the bound past every pixel): a few pixels whose estimate is
//   far noisier than the rest (a light's edge, where coverage noise makes
//   v hundreds of times the mean; a caustic found by one sample) would
//   otherwise flatten every slope in their reach, differently in every
//   frame. With noise_clamp 30 the Cornell box's flicker falls by about half
//   (docs/reconstruction.md).
// - The albedo terms (gamma), and kappa's, are there only with
//   albedo_regressors (else lambda_x,i = lambda + eta N_i); E_i = max over i's 8 neighbours j
//   of |a_j - a_i|^2 / s_a^2. Where the albedo changes within a pixel's
//   reach (a sub-pixel edge, thin geometry), a few
//   camera samples give C, and so X, coverage noise; clean feature layers
//   do not have it, and the larger ridge makes the fit explain the pixel by
//   its albedo rather than by its noisy X'. Elsewhere X' carries the
//   lighting (shadows, caustics) that the albedo cannot.
// - X' is X with isolated extremes clamped to the range of their 8
//   neighbours (a firefly the solve kept must not become a feature), s_c the
//   spread of X'_c over the frame.
// - T is C with its outliers moved, not dropped: C is clamped about X' to
//   X' + clamp(C - X', -k s, k s), s = 1.4826 median over the 5x5 box of
//   |C - X'| (the colour's noise about the answer, robust to the outliers it
//   finds), and what the clamp took off is spread evenly over the
//   (2S+1)^2 box around its pixel and added back. A firefly becomes a faint
//   wide glow of the same energy; a caustic that the answer lacks is far
//   from X' everywhere around it, so its spread is large and it is kept in
//   place. Sum T = sum C exactly (up to rounding). With motion (and R_t > 0)
//   the spread energy added to frame k is the mean of that of frames
//   k - N_t ... k + N_t at the surface's places (the tracks below), so a
//   glow does not blink with the frame its fireflies fell in (the window's
//   total is kept only roughly: motion can map many pixels to one, and the
//   end frames reach one way; each frame's is restored by the correction at
//   the end).
// - Neighbours j are the (2R+1)^2 box around i in frame k and, when the
//   window has motion, the (2R_t+1)^2 boxes around where i's surface is in
//   frames k -/+ 1 ... N_t (i + backward_k(i), i + forward_k(i), and on from
//   there frame by frame).
// - The weights compare the aux features, so that the fit does not mix
//   surfaces (and, across frames, that a correspondence lands on the same
//   surface):
//     w_ij = exp(-1/2 [ |a_i - a_j|^2 / s_a^2 + |n_i - n_j|^2 / s_n^2
//                     + (log d_i - log d_j)^2 / s_d^2 ])
//   with albedo a, normal n and depth d.
// Last, each frame and channel of the output is scaled so that its sum is
// sum C (when both sums are positive and the gain is within [1/2, 2]): the
// boxes of a window's end frames reach one way in time only, and without
// this their means drift by up to 2%.
// Because the intercept is free, the weighted residuals of T sum to zero over
// each neighbourhood: the fit averages energy rather than moving it. The
// clamp keeps the output inside what its neighbourhood saw, and never
// negative where the colour of its neighbourhood is not (whatever X did). Every pixel is
// independent; the answer does not depend on the thread count.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "io/status.h"

namespace tgpt {

struct FeatureRegressionOptions {
  int radius = 5;             // R: the box in frame k is (2R+1)^2
  int temporal_radius = 3;    // R_t: the boxes in the neighbouring frames (with motion); 0: none
  int temporal_frames = 2;    // N_t: the frames k - N_t ... k + N_t of the window are used
  double sigma_albedo = 0.3;  // s_a
  double sigma_normal = 0.7;  // s_n
  double sigma_depth = 0.5;   // s_d, of log depth
  double ridge = 1e-3;        // lambda
  // Regress on the albedo too (a_j - a_i below). SequenceReconstructor sets
  // it from the frames' metadata (tgpt:auxSpp >= 2 tgpt:spp), whatever it
  // was. Only for feature layers
  // that are much less noisy than the colour (rendered with more camera
  // samples than the paths, tgpt:auxSpp): a regressor as noisy as C copies
  // C's noise into the output (docs/reconstruction.md has the measurement).
  bool albedo_regressors = false;
  double edge_ridge = 10;  // kappa, with albedo regressors
  double noise_ridge = 4;  // eta (with the colour's variance)
  // nu_j reads v_j,c at most noise_clamp times the channel's mean positive
  // variance over the frame (vbar above; at least 1, infinity: unclamped).
  double noise_clamp = 30;
  double outlier_scale = 2;  // k
  int spread_radius = 16;    // S
  /// An error names the option at fault.
  Status Validate() const;
  /// Every option that changes the answer, as " name=value" pairs whose
  /// names start with `prefix` (SequenceOptions::Fingerprint).
  std::string Fingerprint(std::string_view prefix) const;
};

/// One frame's inputs; every plane has W H values.
struct FeatureFrame {
  std::array<std::span<const float>, 3> color;   // C (the problem's: minus emitted when split)
  std::array<std::span<const float>, 3> albedo;  // albedo.R/G/B
  std::array<std::span<const float>, 3> normal;  // N.X/Y/Z
  std::span<const float> depth;                  // depth.Z (> 0; misses are far)
  // Variance.R/G/B (of C's pixel mean): the noise ridge; empty: none.
  std::array<std::span<const float>, 3> variance;
  // Pixels to the surface's place in frames k + 1 and k - 1; empty without
  // motion (then only frame k's box is used).
  std::span<const float> forward_u, forward_v, backward_u, backward_v;
};

/// The bytes per pixel and frame the regression packs its inputs into (the
/// memory estimate's share; feature_regression.cpp checks it).
inline constexpr int kRegressionBytesPerPixel = 72;

/// What the regression did.
struct RegressionSummary {
  int64_t pixels = 0;
  // Pixels whose normal equations were singular: they got the weighted mean.
  int64_t fallbacks = 0;
  // Pixels whose fit left the neighbourhood's range and was clamped.
  int64_t clamped = 0;
  // sum |C - clamped C| / sum |C| over every frame and channel: the share of
  // the energy that was spread out.
  double moved_energy = 0;
  // The largest |gain - 1| of the per-frame energy correction (below).
  double max_gain_change = 0;
  // Mean over pixels of (sum_j w_ij)^2 / sum_j w_ij^2: how many neighbours
  // the fit effectively averaged.
  double effective_neighbours = 0;
  bool albedo_regressors = false;  // FeatureRegressionOptions::albedo_regressors
  double seconds = 0;
};

/// Replaces x (3 channels of K W H values, frame-major: the solver's answer)
/// by the regression above, for the K frames of `frames`. An error names the
/// option at fault or a size that does not match.
Status RegressOnFeatures(const FeatureRegressionOptions& options,
                         int width,
                         int height,
                         std::span<const FeatureFrame> frames,
                         std::span<std::vector<float>> x,
                         RegressionSummary* summary);

namespace internal {

/// The instruction set of the fits' accumulation loop (AVX2: x86-64 only).
/// The kernel does not change the bits (the same products and sums in the
/// same order, no FMA; a test compares them). The weights' exponential is
/// ours (NeighbourWeight), but the depth's logf is glibc's, which picks its
/// code by CPU, so an output is not promised to be the same bits on every
/// CPU.
enum class FitKernel { kBaseline, kAvx2 };

/// Whether this CPU can run the kernel (kBaseline: always).
bool Supported(FitKernel kernel);

/// kAvx2 where Supported, else kBaseline.
FitKernel BestFitKernel();

/// RegressOnFeatures with the fits' instruction set chosen (an error when
/// the CPU cannot run it). Exposed for its test (SameBitsOnEveryInstructionSet).
Status RegressOnFeatures(const FeatureRegressionOptions& options,
                         int width,
                         int height,
                         std::span<const FeatureFrame> frames,
                         std::span<std::vector<float>> x,
                         RegressionSummary* summary,
                         FitKernel kernel);

/// Every pixel's normal equations as its fit accumulates them before the
/// solve, frame by frame and row by row: A's upper triangle row by row, b
/// (M x 3), then sum w, sum w^2 and sum w nu, M = 4, or 7 with albedo
/// regressors. Exposed so that a test can compare the kernels' doubles bit
/// for bit, which the float output would round away.
Status FitEquations(const FeatureRegressionOptions& options,
                    int width,
                    int height,
                    std::span<const FeatureFrame> frames,
                    std::span<const std::vector<float>> x,
                    FitKernel kernel,
                    std::vector<double>* equations);

/// A neighbour's weight exp(-d2 / 2) from its squared feature distance d2,
/// as the fits compute it in every kernel: a polynomial whose relative error
/// is below 1.5e-7 over the weights' range, exactly 1 at d2 = 0 (the same
/// bits on every CPU, unlike expf). Exposed for its test.
float NeighbourWeight(float d2);

/// spread = 1.4826 median over the 5x5 box of |c - x| (clipped to the
/// image; of an even count, the upper middle value): the colour's noise
/// about the answer, robust to the outliers it is used to find. W x H
/// planes; c and x finite. Exposed for its test.
void RobustSpread(int width, int height, const float* c, const float* x, float* spread);

}  // namespace internal

}  // namespace tgpt
