// Synthetic sequences with known motion: warping frame k+1 back by
// forward_k reproduces frame k, and the masks flag exactly the pixels with
// no correspondence.
#include "motion/warp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "io/sequence.h"

namespace tgpt {
namespace {

constexpr int kW = 64, kH = 48;

// A smooth texture in object coordinates.
double Texture(double x, double y) {
  return 0.5 + std::sin(0.15 * x) * std::cos(0.12 * y) + 0.002 * x;
}

struct Similarity {  // p_image = s R(theta) (p_object - c) + c + t
  double scale = 1, theta = 0, tx = 0, ty = 0;
  void Apply(double x, double y, double* ox, double* oy) const {
    const double cx = kW / 2.0, cy = kH / 2.0;
    const double dx = x - cx, dy = y - cy;
    *ox = scale * (std::cos(theta) * dx - std::sin(theta) * dy) + cx + tx;
    *oy = scale * (std::sin(theta) * dx + std::cos(theta) * dy) + cy + ty;
  }
  void Invert(double x, double y, double* ox, double* oy) const {
    const double cx = kW / 2.0, cy = kH / 2.0;
    const double dx = (x - cx - tx) / scale, dy = (y - cy - ty) / scale;
    *ox = std::cos(theta) * dx + std::sin(theta) * dy + cx;
    *oy = -std::sin(theta) * dx + std::cos(theta) * dy + cy;
  }
};

std::vector<float> Render(const Similarity& t) {
  std::vector<float> img(size_t(kW) * kH);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      double ox, oy;
      t.Invert(x, y, &ox, &oy);
      img[size_t(y) * kW + x] = float(Texture(ox, oy));
    }
  }
  return img;
}

// from(p) = to(from^-1(p)) - p: the motion of the surface seen at p.
MotionField Motion(const Similarity& from, const Similarity& to) {
  MotionField f{kW, kH, std::vector<float>(size_t(kW) * kH), std::vector<float>(size_t(kW) * kH)};
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      double ox, oy, nx, ny;
      from.Invert(x, y, &ox, &oy);
      to.Apply(ox, oy, &nx, &ny);
      f.u[size_t(y) * kW + x] = float(nx - x);
      f.v[size_t(y) * kW + x] = float(ny - y);
    }
  }
  return f;
}

struct MotionCase {
  const char* name;
  Similarity k, next;
};

class WarpTest : public ::testing::TestWithParam<MotionCase> {};

TEST_P(WarpTest, WarpingTheNextFrameBackReproducesThisOne) {
  const MotionCase& c = GetParam();
  const std::vector<float> frame_k = Render(c.k), frame_next = Render(c.next);
  const MotionField forward = Motion(c.k, c.next), backward = Motion(c.next, c.k);
  std::vector<float> warped(frame_k.size());
  std::vector<uint8_t> inside(frame_k.size());
  ASSERT_TRUE(WarpByFlow(frame_next, forward, warped, inside).ok());
  std::vector<uint8_t> valid;
  ASSERT_TRUE(CorrespondenceMask(forward, backward, {}, {}, OcclusionOptions(), &valid).ok());
  double worst = 0;
  int checked = 0;
  for (size_t i = 0; i < warped.size(); ++i) {
    EXPECT_EQ(valid[i], inside[i]) << c.name << " pixel " << i;  // no occluder: valid = on screen
    if (!inside[i]) continue;
    worst = std::max(worst, double(std::abs(warped[i] - frame_k[i])));
    ++checked;
  }
  // Bilinear interpolation error of the texture: (1/8)(|f_xx| + |f_yy|) <= 0.005.
  EXPECT_LT(worst, 0.006) << c.name;
  EXPECT_GT(checked, int(warped.size() * 3 / 4)) << c.name;
}

INSTANTIATE_TEST_SUITE_P(Motions,
                         WarpTest,
                         ::testing::Values(MotionCase{"subpixel", {}, {1, 0, 0.37, -0.61}},
                                           MotionCase{"rotation", {}, {1, 0.035, 0, 0}},
                                           MotionCase{"zoom", {}, {1.03, 0, 0, 0}},
                                           MotionCase{"pan", {1, 0, 2, 0}, {1, 0, 3.5, 0.25}}),
                         [](const auto& info) { return std::string(info.param.name); });

TEST(CorrespondenceMask, FlagsExactlyTheOccludedAndDisoccludedPixels) {
  // A foreground square (depth 1) moves 3 pixels right over a static
  // background (depth 10).
  const int x0 = 20, y0 = 15, size = 10, step = 3;
  auto in_square = [&](int x, int y, int k) {
    return x >= x0 + step * k && x < x0 + step * k + size && y >= y0 && y < y0 + size;
  };
  auto layers = [&](int k, MotionField* fwd, MotionField* bwd, std::vector<float>* depth) {
    const size_t n = size_t(kW) * kH;
    *fwd = MotionField{kW, kH, std::vector<float>(n, 0.0f), std::vector<float>(n, 0.0f)};
    *bwd = *fwd;
    depth->assign(n, 10.0f);
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        if (!in_square(x, y, k)) continue;
        fwd->u[size_t(y) * kW + x] = float(step);
        bwd->u[size_t(y) * kW + x] = float(-step);
        (*depth)[size_t(y) * kW + x] = 1.0f;
      }
    }
  };
  MotionField fwd0, bwd0, fwd1, bwd1;
  std::vector<float> depth0, depth1;
  layers(0, &fwd0, &bwd0, &depth0);
  layers(1, &fwd1, &bwd1, &depth1);
  for (bool use_depth : {false, true}) {
    std::vector<uint8_t> forward_valid, backward_valid;
    ASSERT_TRUE(
        CorrespondenceMask(fwd0,
                           bwd1,
                           use_depth ? std::span<const float>(depth0) : std::span<const float>(),
                           use_depth ? std::span<const float>(depth1) : std::span<const float>(),
                           OcclusionOptions(),
                           &forward_valid)
            .ok());
    // From frame 1 back to frame 0: backward_1 is the "forward" field.
    ASSERT_TRUE(
        CorrespondenceMask(bwd1,
                           fwd0,
                           use_depth ? std::span<const float>(depth1) : std::span<const float>(),
                           use_depth ? std::span<const float>(depth0) : std::span<const float>(),
                           OcclusionOptions(),
                           &backward_valid)
            .ok());
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        // Frame 0 background covered by the square in frame 1: occluded.
        const bool occluded = !in_square(x, y, 0) && in_square(x, y, 1);
        // Frame 1 background the square covered in frame 0: disoccluded.
        const bool disoccluded = !in_square(x, y, 1) && in_square(x, y, 0);
        EXPECT_EQ(forward_valid[size_t(y) * kW + x], occluded ? 0 : 1) << x << "," << y;
        EXPECT_EQ(backward_valid[size_t(y) * kW + x], disoccluded ? 0 : 1) << x << "," << y;
      }
    }
  }
}

TEST(WarpByFlow, BadSizesAreErrors) {
  MotionField f{4, 4, std::vector<float>(16), std::vector<float>(15)};
  std::vector<float> img(16), out(16);
  EXPECT_FALSE(WarpByFlow(img, f, out).ok());
}

}  // namespace
}  // namespace tgpt
