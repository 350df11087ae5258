// Image and flicker metrics of a test sequence against a reference.
//
// - relMSE: mean over pixels and channels of (x - r)^2 / (r^2 + 0.01), the
//   definition behind the G-PT results (Kettunen et al. 2015).
// - MSE, and SSIM (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5,
//   C1 = 0.01^2, C2 = 0.03^2) on tonemapped images, averaged over RGB.
// - Temporal error, the flicker metric: relMSE of the frame differences
//   X_{k+1} - X_k against R_{k+1} - R_k.
// - tOF (TecoGAN, Chu et al. 2020): mean over pixels of the L1 norm of the
//   difference between the Farneback flow of consecutive test frames and of
//   consecutive reference frames, on tonemapped luminance.
// Tonemapping here is clamp(x, 0, 1)^(1/2.2).
//
// A path-traced reference is itself noisy. When it carries its Variance
// layer, the expected relMSE of a perfect test image against it is reported
// beside the measurement: the mean of E[n^2 / ((r + n)^2 + 0.01)] over
// n ~ N(0, Var(r)), and for the flicker metric the same with the frame
// difference and Var(r_k) + Var(r_k+1) (independent frames); the measured r
// stands in for the true one. A measurement near its floor is limited by the
// reference, not by the method.
#pragma once

#include "io/frame_buffers.h"
#include "io/status.h"

namespace tgpt {

struct FrameMetrics {
  double rel_mse = 0;
  double mse = 0;
  double ssim = 0;
  double rel_mse_floor = -1;  // the reference's noise share; -1 without its Variance layer
};

struct PairMetrics {
  double temporal_rel_mse = 0;  // the flicker metric
  double tof = 0;
  double temporal_rel_mse_floor = -1;  // the reference's noise share; -1 without Variance
};

/// relMSE, MSE and SSIM of `test`'s colour against `reference`'s.
Status CompareFrames(const FrameBuffers& test,
                     const FrameBuffers& reference,
                     FrameMetrics* metrics);

/// The flicker metrics of consecutive frames (k, k+1).
Status CompareFramePairs(const FrameBuffers& test_k,
                         const FrameBuffers& test_next,
                         const FrameBuffers& reference_k,
                         const FrameBuffers& reference_next,
                         PairMetrics* metrics);

}  // namespace tgpt
