// Warping frames by motion fields, and validity masks for the warp.
//
// Motion follows docs/format.md (OpenCV's flow convention): forward_k(p) is
// where the surface seen at p is in frame k+1, as p_next - p_cur, in pixels,
// x right and y down. Warping frame k+1 "back" by forward_k samples it at
// p + forward_k(p), which reproduces frame k away from occlusions. Other
// tools' motion layers are converted to this convention when they are read
// (io/layer_map.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include "io/status.h"

namespace tgpt {

/// A W x H motion field, planar (u and v), in pixels.
struct MotionField {
  int width = 0;
  int height = 0;
  std::vector<float> u, v;
};

/// A bilinear sample of a W x H plane: its top-left tap (x0, y0) and the
/// fractions (fx, fy) towards the column x0 + 1 and the row y0 + 1. The tap
/// is chosen so that all four are inside the plane: at the last column the
/// tap is W - 2 with fraction 1; in a plane one pixel wide it is 0 with
/// fraction 0 (the column after it has weight 0). The one bilinear rule of
/// the project: the warps here and the temporal rows of the reconstruction
/// (reconstruct/poisson_operator.h) sample through it.
struct BilinearTap {
  int x0 = 0, y0 = 0;
  float fx = 0, fy = 0;

  /// The weight of corner `corner` (bit 0: the column x0 + 1, bit 1: the
  /// row y0 + 1) of fractions (fx, fy).
  static float Weight(float fx, float fy, int corner) {
    return (corner & 1 ? fx : 1.0f - fx) * (corner & 2 ? fy : 1.0f - fy);
  }
};

/// The tap of the sample at (x, y) of a W x H plane; false (and *tap
/// untouched) when (x, y) lies outside [0, W-1] x [0, H-1] or is NaN.
inline bool BilinearTapAt(double x, double y, int w, int h, BilinearTap* tap) {
  if (!(x >= 0 && y >= 0 && x <= w - 1 && y <= h - 1)) return false;
  auto split = [](double s, int size, int* t, float* fraction) {
    *t = std::min(int(std::floor(s)), std::max(0, size - 2));
    *fraction = size > 1 ? float(s - *t) : 0.0f;
  };
  split(x, w, &tap->x0, &tap->fx);
  split(y, h, &tap->y0, &tap->fy);
  return true;
}

/// The W x H plane at the tap: sum over corners of Weight * value.
inline float SampleBilinear(std::span<const float> plane, int w, int h, const BilinearTap& tap) {
  const size_t i = size_t(tap.y0) * size_t(w) + size_t(tap.x0);
  const size_t sx = w > 1 ? 1 : 0, sy = h > 1 ? size_t(w) : 0;
  return BilinearTap::Weight(tap.fx, tap.fy, 0) * plane[i] +
         BilinearTap::Weight(tap.fx, tap.fy, 1) * plane[i + sx] +
         BilinearTap::Weight(tap.fx, tap.fy, 2) * plane[i + sy] +
         BilinearTap::Weight(tap.fx, tap.fy, 3) * plane[i + sx + sy];
}

/// The whole-pixel motion of a dt pair (tgpt:dtMotion = "whole pixels",
/// docs/format.md): the renderer pairs pixel p of frame k with pixel
/// p + WholePixelMotion(forward_k(p)) of frame k+1, and the reconstruction's
/// temporal rows of such frames tap that pixel alone. Rounds halves away
/// from zero; a non-finite motion stays as it is (no pixel).
inline float WholePixelMotion(float m) { return std::isfinite(m) ? std::round(m) : m; }

/// out(p) = image(p + flow(p)), bilinear (BilinearTapAt). `inside`, when
/// not empty, is set to 1 where p + flow(p) lies inside the image and 0
/// elsewhere (there out is 0).
Status WarpByFlow(std::span<const float> image,
                  const MotionField& flow,
                  std::span<float> out,
                  std::span<uint8_t> inside = {});

struct OcclusionOptions {
  // Forward-backward check: |forward_k(p) + backward_{k+1}(p + forward_k(p))|
  // must be below this many pixels.
  double consistency_pixels = 0.5;
  // Depth test: |depth_{k+1}(p + f) - depth_k(p)| must be below this
  // fraction of depth_k(p) (plus the camera's own motion along the ray,
  // which the fraction absorbs for small steps).
  double depth_fraction = 0.05;
};

/// valid(p) = 1 where the surface seen at p in frame k is visible at
/// p + forward_k(p) in frame k+1: on screen, forward-backward consistent, and
/// (when depths are given) at a matching depth. 0 marks occlusion,
/// disocclusion and off-screen motion.
Status CorrespondenceMask(const MotionField& forward_k,
                          const MotionField& backward_next,
                          std::span<const float> depth_k,
                          std::span<const float> depth_next,
                          const OcclusionOptions& options,
                          std::vector<uint8_t>* valid);

}  // namespace tgpt
