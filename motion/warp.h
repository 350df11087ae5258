// Warping frames by motion fields, and validity masks for the warp.
//
// Motion follows docs/format.md (OpenCV's flow convention): forward_k(p) is
// where the surface seen at p is in frame k+1, as p_next - p_cur, in pixels,
// x right and y down. Warping frame k+1 "back" by forward_k samples it at
// p + forward_k(p), which reproduces frame k away from occlusions. Other
// tools' motion layers are converted to this convention when they are read
// (io/layer_map.h).
#pragma once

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

/// out(p) = image(p + flow(p)), bilinear (cv::remap). `inside`, when not
/// empty, is set to 1 where p + flow(p) lies inside the image and 0 elsewhere
/// (there out is 0).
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
