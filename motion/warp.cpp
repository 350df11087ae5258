#include "motion/warp.h"

#include <cmath>
#include <opencv2/imgproc.hpp>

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

// Bilinear sample of a plane at (x, y), which must be inside [0, w-1] x [0, h-1].
float Bilinear(std::span<const float> plane, int w, int h, double x, double y) {
  const int x0 = std::min(int(std::floor(x)), w - 1), y0 = std::min(int(std::floor(y)), h - 1);
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = x - x0, fy = y - y0;
  auto at = [&](int xx, int yy) { return double(plane[size_t(yy) * w + xx]); };
  return float((1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) +
               fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1)));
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
  cv::Mat map_x(h, w, CV_32F), map_y(h, w, CV_32F);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      map_x.at<float>(y, x) = float(x + double(flow.u[i]));
      map_y.at<float>(y, x) = float(y + double(flow.v[i]));
    }
  }
  const cv::Mat src(h, w, CV_32F, const_cast<float*>(image.data()));
  cv::Mat dst(h, w, CV_32F, out.data());
  cv::remap(src, dst, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      const float sx = map_x.at<float>(y, x), sy = map_y.at<float>(y, x);
      const bool in = sx >= 0 && sy >= 0 && sx <= w - 1 && sy <= h - 1;
      if (!inside.empty()) inside[i] = in ? 1 : 0;
      if (!in) out[i] = 0.0f;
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
      if (!(sx >= 0 && sy >= 0 && sx <= w - 1 && sy <= h - 1)) continue;
      const double bu = Bilinear(backward_next.u, w, h, sx, sy);
      const double bv = Bilinear(backward_next.v, w, h, sx, sy);
      const double eu = forward_k.u[i] + bu, ev = forward_k.v[i] + bv;
      if (eu * eu + ev * ev > tol2) continue;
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
