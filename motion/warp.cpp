#include "motion/warp.h"

#include <cmath>

namespace tgpt {
namespace {

Status CheckField(const MotionField& f, const char* what) {
  const size_t n = size_t(f.width) * size_t(f.height);
  if (f.width < 1 || f.height < 1 || f.u.size() != n || f.v.size() != n) {
    return Errorf("motion: {} field is {}x{} with {} and {} values",
                  what,
                  f.width,
                  f.height,
                  f.u.size(),
                  f.v.size());
  }
  return Status::Ok();
}

}  // namespace

Status WarpByFlow(std::span<const float> image,
                  const MotionField& flow,
                  std::span<float> out,
                  std::span<uint8_t> inside) {
  TGPT_RETURN_IF_ERROR(CheckField(flow, "warp"));
  const int w = flow.width, h = flow.height;
  const size_t n = size_t(w) * h;
  if (image.size() != n || out.size() != n || (!inside.empty() && inside.size() != n)) {
    return Errorf("motion: warp of a {}-pixel image by a {}x{} field", image.size(), w, h);
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      BilinearTap tap;
      const bool in = BilinearTapAt(x + double(flow.u[i]), y + double(flow.v[i]), w, h, &tap);
      if (!inside.empty()) inside[i] = in ? 1 : 0;
      out[i] = in ? SampleBilinear(image, w, h, tap) : 0.0f;
    }
  }
  return Status::Ok();
}

Status CorrespondenceMask(const MotionField& forward_k,
                          const MotionField& backward_next,
                          std::span<const float> depth_k,
                          std::span<const float> depth_next,
                          const OcclusionOptions& options,
                          std::vector<uint8_t>* valid) {
  TGPT_RETURN_IF_ERROR(CheckField(forward_k, "forward"));
  TGPT_RETURN_IF_ERROR(CheckField(backward_next, "backward"));
  const int w = forward_k.width, h = forward_k.height;
  const size_t n = size_t(w) * h;
  if (backward_next.width != w || backward_next.height != h) {
    return Status::Error("motion: forward and backward fields differ in size");
  }
  const bool depth = !depth_k.empty() || !depth_next.empty();
  if (depth && (depth_k.size() != n || depth_next.size() != n)) {
    return Status::Error("motion: depth planes do not match the motion field");
  }
  valid->assign(n, 0);
  const double tol2 = options.consistency_pixels * options.consistency_pixels;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      const double sx = x + double(forward_k.u[i]), sy = y + double(forward_k.v[i]);
      BilinearTap tap;
      if (!BilinearTapAt(sx, sy, w, h, &tap)) continue;
      const double bu = SampleBilinear(backward_next.u, w, h, tap);
      const double bv = SampleBilinear(backward_next.v, w, h, tap);
      const double eu = forward_k.u[i] + bu, ev = forward_k.v[i] + bv;
      if (!(eu * eu + ev * ev <= tol2)) continue;  // NaN motion is no correspondence
      if (depth) {
        const double dk = depth_k[i];
        // Nearest sample: interpolating depth across an edge would invent a surface.
        const int nx = std::min(int(std::lround(sx)), w - 1),
                  ny = std::min(int(std::lround(sy)), h - 1);
        const double dn = depth_next[size_t(ny) * w + nx];
        if (!(std::abs(dn - dk) <= options.depth_fraction * std::abs(dk))) continue;
      }
      (*valid)[i] = 1;
    }
  }
  return Status::Ok();
}

}  // namespace tgpt
