// The feature regression (reconstruct/feature_regression.h): the
// neighbours' weight against the exponential, exact recovery where the
// answer is known, energy kept when fireflies are moved, no negative output,
// scale equivariance, degenerate shapes, motion-compensated neighbours, and
// the same bits for any thread count and either instruction set of the
// fits.
#include "reconstruct/feature_regression.h"

#include <gtest/gtest.h>
#include <oneapi/tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <utility>

namespace tgpt {
namespace {

// Planes for K frames of W x H, and the FeatureFrames that view them.
struct Scene {
  int width, height, frames;
  std::vector<float> color[3], albedo[3], normal[3], depth;
  std::vector<float> forward_u, forward_v, backward_u, backward_v;  // empty: no motion
  std::vector<float> x[3];         // the solver's answer, frame-major
  std::vector<float> variance[3];  // the colour's; empty: none

  Scene(int w, int h, int k) : width(w), height(h), frames(k) {
    const size_t n = size_t(w) * h * k;
    for (int c = 0; c < 3; ++c) {
      color[c].assign(n, 0.0f);
      albedo[c].assign(n, 0.5f);
      normal[c].assign(n, c == 2 ? 1.0f : 0.0f);
      x[c].assign(n, 0.0f);
    }
    depth.assign(n, 2.0f);
  }
  size_t Index(int k, int px, int py) const { return (size_t(k) * height + py) * width + px; }
  std::vector<FeatureFrame> Frames() const {
    const size_t n = size_t(width) * height;
    std::vector<FeatureFrame> out(static_cast<size_t>(frames));
    auto view = [&](const std::vector<float>& v, int k) {
      return v.empty() ? std::span<const float>() : std::span<const float>(v).subspan(k * n, n);
    };
    for (int k = 0; k < frames; ++k) {
      FeatureFrame& f = out[size_t(k)];
      for (int c = 0; c < 3; ++c) {
        f.color[c] = view(color[c], k);
        f.albedo[c] = view(albedo[c], k);
        f.normal[c] = view(normal[c], k);
        f.variance[c] = view(variance[c], k);
      }
      f.depth = view(depth, k);
      f.forward_u = view(forward_u, k);
      f.forward_v = view(forward_v, k);
      f.backward_u = view(backward_u, k);
      f.backward_v = view(backward_v, k);
    }
    return out;
  }
  // Runs the regression on a copy of x; returns the output channels.
  std::vector<std::vector<float>> Run(
      const FeatureRegressionOptions& o,
      RegressionSummary* summary = nullptr,
      internal::FitKernel kernel = internal::BestFitKernel()) const {
    std::vector<std::vector<float>> out = {x[0], x[1], x[2]};
    RegressionSummary s;
    const Status status = internal::RegressOnFeatures(o, width, height, Frames(), out, &s, kernel);
    EXPECT_TRUE(status.ok()) << status.message();
    if (summary) *summary = s;
    return out;
  }
};

// Two surfaces split at column w/2: albedo 0.2 | 0.8, colour 1 | 3 (and
// scaled per channel). The answer's edge is blurred and in the wrong place,
// as a solve from noisy gradients leaves it.
Scene TwoSurfaces(int w, int h, int k, float noise, uint32_t seed) {
  Scene s(w, h, k);
  std::mt19937 rng(seed);
  std::normal_distribution<float> n01;
  for (int f = 0; f < k; ++f) {
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = s.Index(f, x, y);
        const bool right = x >= w / 2;
        const float blurred = 1.0f + 2.0f / (1.0f + std::exp(-(float(x) - w / 2.0f + 2.5f) / 2.0f));
        for (int c = 0; c < 3; ++c) {
          const float scale = 1.0f + 0.5f * c;
          s.albedo[c][i] = right ? 0.8f : 0.2f;
          s.color[c][i] = scale * ((right ? 3.0f : 1.0f) + noise * n01(rng));
          s.x[c][i] = scale * blurred;
        }
      }
    }
  }
  return s;
}

float Truth(const Scene& s, int x, int c) {
  return (1.0f + 0.5f * c) * (x >= s.width / 2 ? 3.0f : 1.0f);
}

FeatureRegressionOptions SharpOptions() {
  FeatureRegressionOptions o;
  o.sigma_albedo = 0.01;  // the surfaces never mix
  return o;
}

// RobustSpread's box medians (a sorting network, four pixels at a time)
// against std::nth_element on each pixel's clipped box: the same bits, on
// sizes that are and are not multiples of four, thin and one-pixel images,
// and values with many ties (quantised) as well as distinct ones.
TEST(FeatureRegression, RobustSpreadIsTheBoxMedianOfEveryPixel) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-3.0f, 3.0f);
  for (auto [w, h] : {std::pair{13, 9}, {16, 8}, {1, 1}, {2, 3}, {7, 1}, {1, 6}, {5, 5}}) {
    for (bool ties : {false, true}) {
      const size_t n = size_t(w) * h;
      std::vector<float> c(n), x(n), spread(n + 4, -1.0f);  // 4 sentinels past the end
      for (size_t i = 0; i < n; ++i) {
        c[i] = ties ? std::round(2 * u(rng)) / 2 : u(rng);
        x[i] = ties ? std::round(u(rng)) : u(rng);
      }
      internal::RobustSpread(w, h, c.data(), x.data(), spread.data());
      for (int y = 0; y < h; ++y) {
        for (int px = 0; px < w; ++px) {
          std::vector<float> box;
          for (int yy = std::max(0, y - 2); yy <= std::min(h - 1, y + 2); ++yy) {
            for (int xx = std::max(0, px - 2); xx <= std::min(w - 1, px + 2); ++xx) {
              box.push_back(std::abs(c[size_t(yy * w + xx)] - x[size_t(yy * w + xx)]));
            }
          }
          std::nth_element(box.begin(), box.begin() + box.size() / 2, box.end());
          ASSERT_EQ(spread[size_t(y * w + px)], 1.4826f * box[box.size() / 2])
              << w << "x" << h << (ties ? " with ties" : "") << " at " << px << "," << y;
        }
      }
      for (size_t i = n; i < n + 4; ++i) ASSERT_EQ(spread[i], -1.0f) << "written past the image";
    }
  }
}

TEST(FeatureRegression, TheWeightIsTheExponentialToAFewUlps) {
  // exp(-d2 / 2) over the weights' range, d2 in [0, 18.42] (beyond it a
  // neighbour is skipped), against the double exponential; 1 at 0; finite
  // for any input, NaN and infinities too (a distance is never negative,
  // but no input may overflow 2^n). The AVX2 form is compared with this one
  // by SameBitsOnEveryInstructionSet.
  EXPECT_EQ(internal::NeighbourWeight(0.0f), 1.0f);
  double worst = 0;
  for (int i = 0; i <= 200000; ++i) {
    const float d2 = 18.42f * float(i) / 200000;
    const double exact = std::exp(-0.5 * double(d2));
    worst = std::max(worst, std::abs(double(internal::NeighbourWeight(d2)) - exact) / exact);
  }
  EXPECT_LT(worst, 1.5e-7) << "largest relative error";
  for (float d2 : {std::numeric_limits<float>::quiet_NaN(),
                   std::numeric_limits<float>::infinity(),
                   -std::numeric_limits<float>::infinity(),
                   1e30f,
                   -1e30f}) {
    EXPECT_TRUE(std::isfinite(internal::NeighbourWeight(d2))) << d2;
  }
}

TEST(FeatureRegression, RecoversAPiecewiseConstantImageWhoseEdgesAreFeatureEdges) {
  // Noise-free colour: each surface's fit sees only itself, so the output is
  // the colour exactly, whatever the answer's blurred edge says.
  const Scene s = TwoSurfaces(32, 12, 1, 0.0f, 1);
  const auto out = s.Run(SharpOptions());
  for (int c = 0; c < 3; ++c) {
    for (int y = 0; y < s.height; ++y) {
      for (int x = 0; x < s.width; ++x) {
        EXPECT_NEAR(out[c][s.Index(0, x, y)], Truth(s, x, c), 1e-5f * Truth(s, x, c))
            << "pixel " << x << "," << y << " channel " << c;
      }
    }
  }
}

TEST(FeatureRegression, AveragesNoiseDownWithinEachSurface) {
  // Colour noise sigma = 0.3; every pixel's fit averages at least the half
  // box on its own surface (6 x 11 = 66 pixels), so its error is at most
  // about sigma / sqrt(66) = 0.037; the bound is 3 times that, over all pixels
  // of a fixed seed. The input's own error is sigma.
  const float sigma = 0.3f;
  const Scene s = TwoSurfaces(48, 24, 1, sigma, 7);
  const auto out = s.Run(SharpOptions());
  double in_err = 0, out_err = 0;
  size_t count = 0;
  for (int y = 0; y < s.height; ++y) {
    for (int x = 0; x < s.width; ++x) {
      const float t = Truth(s, x, 0);
      const size_t i = s.Index(0, x, y);
      in_err += std::pow(s.color[0][i] - t, 2);
      out_err += std::pow(out[0][i] - t, 2);
      ++count;
    }
  }
  EXPECT_NEAR(std::sqrt(in_err / count), sigma, 0.05 * sigma);
  EXPECT_LT(std::sqrt(out_err / count), 3.0 * sigma / std::sqrt(66.0));
}

TEST(FeatureRegression, MovesAFireflysEnergyInsteadOfDroppingIt) {
  // A flat image with one firefly that the answer kept too (a solve whose
  // gradients carried it): the firefly is spread out, the total is kept
  // (exactly, by the final energy correction), nothing goes negative.
  Scene s(80, 80, 1);
  for (int c = 0; c < 3; ++c) {
    std::fill(s.color[c].begin(), s.color[c].end(), 1.0f);
    std::fill(s.x[c].begin(), s.x[c].end(), 1.0f);
  }
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.9f, 1.1f);
  for (int c = 0; c < 3; ++c) {
    for (float& v : s.color[c]) v = u(rng);
    s.color[c][s.Index(0, 40, 40)] = 800.0f;
    s.x[c][s.Index(0, 40, 40)] = 700.0f;
  }
  RegressionSummary summary;
  const auto out = s.Run(FeatureRegressionOptions{}, &summary);
  for (int c = 0; c < 3; ++c) {
    const double in_sum = std::accumulate(s.color[c].begin(), s.color[c].end(), 0.0);
    const double out_sum = std::accumulate(out[c].begin(), out[c].end(), 0.0);
    EXPECT_NEAR(out_sum, in_sum, 1e-5 * in_sum) << "channel " << c;  // the energy correction
    EXPECT_LT(*std::max_element(out[c].begin(), out[c].end()), 3.0f);
    EXPECT_GE(*std::min_element(out[c].begin(), out[c].end()), 0.0f);
  }
  EXPECT_GT(summary.moved_energy, 0.08);  // the firefly is a ninth of the energy
  EXPECT_EQ(summary.pixels, 6400);
}

TEST(FeatureRegression, AFireflysGlowIsSharedWithTheNeighbouringFrames) {
  // A static flat scene (zero motion both ways) over 5 frames, with a
  // firefly in frame 2 only that the answer lacks: its clipped energy is
  // spread over its box in frame 2 and, along the motion, over frames 0-4,
  // so the glow does not blink on and off. Without motion it stays in frame 2.
  const int w = 60, h = 60, k = 5;
  Scene s(w, h, k);
  for (int c = 0; c < 3; ++c) {
    std::fill(s.color[c].begin(), s.color[c].end(), 1.0f);
    std::fill(s.x[c].begin(), s.x[c].end(), 1.0f);
    s.color[c][s.Index(2, 30, 30)] = 3000.0f;
  }
  // Above the flat level near the firefly's place, per frame: the glow.
  auto glow = [&](const std::vector<std::vector<float>>& out, int f) {
    double g = 0;
    for (int y = 22; y <= 38; ++y) {
      for (int x = 22; x <= 38; ++x) g += out[0][s.Index(f, x, y)];
    }
    double far = 0;  // the level far away, which the energy correction scales
    for (int y = 0; y < 5; ++y) {
      for (int x = 0; x < 5; ++x) far += out[0][s.Index(f, x, y)];
    }
    return g - far / 25 * 17 * 17;
  };
  const auto alone = s.Run(FeatureRegressionOptions{});
  EXPECT_NEAR(glow(alone, 1), 0.0, 1e-2);
  EXPECT_GT(glow(alone, 2), 100.0);
  const size_t n = size_t(w) * h * k;
  s.forward_u.assign(n, 0.0f);
  s.forward_v.assign(n, 0.0f);
  s.backward_u.assign(n, 0.0f);
  s.backward_v.assign(n, 0.0f);
  const auto shared = s.Run(FeatureRegressionOptions{});
  for (int f : {0, 1, 3, 4}) {
    EXPECT_GT(glow(shared, f), 0.1 * glow(alone, 2)) << "frame " << f;
  }
  EXPECT_LT(glow(shared, 2), 0.5 * glow(alone, 2));
  for (int c = 0; c < 3; ++c) {
    for (float v : shared[size_t(c)]) ASSERT_GE(v, 0.0f);
  }
}

TEST(FeatureRegression, NeverNegativeWhereColourAndAnswerAreNot) {
  // Sparse bright samples on black (the light of a dim indirect scene),
  // with an answer that is dark and has negative blotches (as temporal L2
  // leaves around gradient outliers), and random features.
  Scene s(37, 29, 2);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int c = 0; c < 3; ++c) {
    for (size_t i = 0; i < s.color[c].size(); ++i) {
      s.color[c][i] = u(rng) < 0.1f ? 50.0f * u(rng) : 0.0f;
      s.x[c][i] = (i / 50) % 7 == 0 ? -1.6f : 0.3f * u(rng) * u(rng);
      s.albedo[c][i] = u(rng);
      s.normal[c][i] = 2.0f * u(rng) - 1.0f;
    }
  }
  for (float& d : s.depth) d = 1.0f + 5.0f * u(rng);
  const auto out = s.Run(FeatureRegressionOptions{});
  for (int c = 0; c < 3; ++c) {
    for (float v : out[c]) {
      ASSERT_TRUE(std::isfinite(v));
      ASSERT_GE(v, 0.0f);
    }
  }
}

TEST(FeatureRegression, IsScaleEquivariantFrom1e_8To1e8) {
  const Scene base = TwoSurfaces(24, 10, 2, 0.2f, 5);
  const auto reference = base.Run(FeatureRegressionOptions{});
  for (float scale : {1e-8f, 1e-3f, 1e3f, 1e8f}) {
    Scene s = base;
    for (int c = 0; c < 3; ++c) {
      for (float& v : s.color[c]) v *= scale;
      for (float& v : s.x[c]) v *= scale;
    }
    const auto out = s.Run(FeatureRegressionOptions{});
    for (int c = 0; c < 3; ++c) {
      for (size_t i = 0; i < out[c].size(); ++i) {
        ASSERT_NEAR(out[c][i] / scale, reference[c][i], 1e-4f * std::abs(reference[c][i]))
            << "scale " << scale << " channel " << c << " pixel " << i;
      }
    }
  }
}

TEST(FeatureRegression, DegenerateShapesAndConstantFeatures) {
  // 1x1: the fit has one sample, so the output is the colour.
  Scene one(1, 1, 1);
  for (int c = 0; c < 3; ++c) {
    one.color[c][0] = 0.25f * (c + 1);
    one.x[c][0] = 0.1f;
  }
  const auto a = one.Run(FeatureRegressionOptions{});
  for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(a[c][0], 0.25f * (c + 1));
  // N x 1 and 1 x N, constant answer (a singular feature): finite, in range.
  for (auto [w, h] : {std::pair{17, 1}, std::pair{1, 17}}) {
    Scene s(w, h, 1);
    for (int c = 0; c < 3; ++c) {
      for (size_t i = 0; i < s.color[c].size(); ++i) s.color[c][i] = float(i % 3);
      std::fill(s.x[c].begin(), s.x[c].end(), 1.0f);
    }
    RegressionSummary summary;
    const auto out = s.Run(FeatureRegressionOptions{}, &summary);
    for (int c = 0; c < 3; ++c) {
      for (float v : out[c]) {
        EXPECT_TRUE(std::isfinite(v));
        EXPECT_GE(v, 0.0f);
        EXPECT_LE(v, 2.0f);
      }
    }
  }
}

TEST(FeatureRegression, MotionCompensatedNeighboursAverageOverTime) {
  // A surface moving 3 pixels right per frame, with fresh colour noise in
  // every frame: the temporal boxes find it where it moved and lower the
  // error; with the motion left out they cannot.
  const int w = 40, h = 20, k = 3;
  Scene s(w, h, k);
  std::mt19937 rng(9);
  std::normal_distribution<float> n01;
  s.forward_u.assign(size_t(w) * h * k, 3.0f);
  s.forward_v.assign(size_t(w) * h * k, 0.0f);
  s.backward_u.assign(size_t(w) * h * k, -3.0f);
  s.backward_v.assign(size_t(w) * h * k, 0.0f);
  auto truth = [](int x, int f) {
    return 1.0f + 0.05f * float(x - 3 * f);
  };  // moves with the surface
  for (int f = 0; f < k; ++f) {
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = s.Index(f, x, y);
        for (int c = 0; c < 3; ++c) {
          s.x[c][i] = truth(x, f);
          s.color[c][i] = truth(x, f) + 0.2f * n01(rng);
        }
      }
    }
  }
  auto error = [&](const std::vector<std::vector<float>>& out) {
    double e = 0;
    for (int y = 0; y < h; ++y) {
      for (int x = 4; x < w - 4; ++x) e += std::pow(out[0][s.Index(1, x, y)] - truth(x, 1), 2);
    }
    return std::sqrt(e / (h * (w - 8)));
  };
  FeatureRegressionOptions spatial;
  spatial.temporal_radius = 0;
  const double with_time = error(s.Run(FeatureRegressionOptions{}));
  const double without = error(s.Run(spatial));
  // The middle frame gains two 7x7 boxes (98 samples) to its 11x11 (121).
  EXPECT_LT(with_time, 0.85 * without);
  // Every frame keeps its colour's total, the end frames too (their boxes
  // reach one way in time only).
  const auto out = s.Run(FeatureRegressionOptions{});
  for (int f = 0; f < k; ++f) {
    for (int c = 0; c < 3; ++c) {
      double in_sum = 0, out_sum = 0;
      for (size_t i = s.Index(f, 0, 0); i < s.Index(f, 0, 0) + size_t(w) * h; ++i) {
        in_sum += s.color[c][i];
        out_sum += out[c][i];
      }
      EXPECT_NEAR(out_sum, in_sum, 1e-5 * in_sum) << "frame " << f << " channel " << c;
    }
  }
}

// Thin dark bars (albedo 0.05) on a wall (0.6) under smooth light L, each
// bar covering a different fraction f of its pixel column. The colour saw 4
// camera samples per pixel, so its coverage is f' ~ Binomial(4, f) / 4; the
// answer X has coverage noise too (a solve cannot tell coverage noise from
// an edge): the mean of f' and another draw f'' when `shared`, else f''
// alone. The albedo layer had many samples and is exact.
Scene ThinBars(uint32_t seed, bool shared, std::vector<float>* truth) {
  Scene s(48, 24, 1);
  std::mt19937 rng(seed);
  std::normal_distribution<float> shading(0.0f, 0.02f);
  truth->assign(size_t(s.width) * s.height, 0.0f);
  for (int y = 0; y < s.height; ++y) {
    for (int x = 0; x < s.width; ++x) {
      const float f = x % 4 == 1 ? 0.15f + 0.1f * float((x / 4) % 7) : 0.0f;  // 0.15 ... 0.75
      std::binomial_distribution<int> hits(4, f);
      const float seen = float(hits(rng)) / 4.0f, solved = float(hits(rng)) / 4.0f;
      const size_t i = s.Index(0, x, y);
      for (int c = 0; c < 3; ++c) {
        const float light = (1.0f + 0.3f * c) * (2.0f + 0.02f * float(y));
        auto shade = [&](float coverage) {
          return light * (0.05f * coverage + 0.6f * (1 - coverage));
        };
        s.albedo[c][i] = 0.05f * f + 0.6f * (1 - f);
        s.color[c][i] = shade(seen) + shading(rng);
        s.x[c][i] = shade(shared ? 0.5f * (seen + solved) : solved);
        if (c == 0) (*truth)[i] = shade(f);
      }
    }
  }
  return s;
}

// The RMS error of channel 0 over the bar columns of ThinBars.
double RmsOnBars(const Scene& s,
                 const std::vector<float>& truth,
                 const std::vector<std::vector<float>>& out) {
  double e = 0;
  int count = 0;
  for (int y = 0; y < s.height; ++y) {
    for (int x = 1; x < s.width; x += 4) {
      const size_t i = s.Index(0, x, y);
      e += std::pow(out[0][i] - truth[i], 2);
      ++count;
    }
  }
  return std::sqrt(e / count);
}

FeatureRegressionOptions ThinBarsOptions() {
  FeatureRegressionOptions o;
  // Bars this dense make the 5x5 boxes' spread of C - X' that of the wall,
  // and the outlier clamp would take the bars' coverage noise for fireflies:
  // off here, these tests are about the fit.
  o.outlier_scale = 1e6;
  return o;
}

TEST(FeatureRegression, CleanAlbedoRegressorsTakeCoverageFromTheFeatures) {
  // Regressed on X' alone, the fit follows X's coverage noise at the bars;
  // with the exact albedo among the regressors it follows the albedo's
  // coverage. Measured (seed 5): RMS error 0.19 without, 0.077 with.
  std::vector<float> truth;
  const Scene s = ThinBars(5, false, &truth);
  FeatureRegressionOptions o = ThinBarsOptions();
  RegressionSummary summary;
  const double without = RmsOnBars(s, truth, s.Run(o, &summary));
  EXPECT_FALSE(summary.albedo_regressors);
  o.albedo_regressors = true;
  const double with = RmsOnBars(s, truth, s.Run(o, &summary));
  EXPECT_TRUE(summary.albedo_regressors);
  EXPECT_LT(with, without / 2) << "without " << without << ", with " << with;
}

TEST(FeatureRegression, TheEdgeRidgeTurnsEdgePixelsIntoAlbedoFitsAndLeavesTheRest) {
  // At pixels whose 8 neighbours differ in albedo (the bar columns and the
  // columns beside them) a huge kappa zeroes the slopes on X': the fit is
  // that of a constant answer (which has no X' regressor). Where the albedo
  // is flat around a pixel (every fourth column, x % 4 == 3), E_i = 0 and
  // kappa changes nothing.
  std::vector<float> truth;
  const Scene s = ThinBars(5, true, &truth);
  FeatureRegressionOptions o = ThinBarsOptions();
  o.albedo_regressors = true;
  o.edge_ridge = 0;
  const auto plain = s.Run(o);
  o.edge_ridge = 1e9;
  const auto edged = s.Run(o);
  Scene constant = s;
  for (auto& x : constant.x) x.assign(x.size(), 1.0f);
  const auto albedo_fit = constant.Run(o);
  // Each output frame is scaled by its own gain at the end (the energy
  // correction), so the comparisons are of ratios, which must be one
  // constant over each set of pixels.
  double flat_ratio = 0, edge_ratio = 0;
  for (int y = 0; y < s.height; ++y) {
    for (int x = 0; x < s.width; ++x) {
      const size_t i = s.Index(0, x, y);
      const bool flat = x % 4 == 3;
      const double r = double(edged[0][i]) / (flat ? plain[0][i] : albedo_fit[0][i]);
      double& expected = flat ? flat_ratio : edge_ratio;
      if (expected == 0) expected = r;
      EXPECT_NEAR(r, expected, 1e-4) << (flat ? "flat" : "edge") << " pixel " << x << "," << y;
    }
  }
  EXPECT_NEAR(flat_ratio, 1, 0.02);
  EXPECT_NEAR(edge_ratio, 1, 0.02);
}

// One 48 x 32 surface lit 1 | 3 (a shadow edge at column kShadowEdge: the
// albedo is the same on both sides, so only X' can carry it). C has noise
// sigma; the answer X kept 60% of that same noise (a solve from noisy
// gradients), so X' and T share it.
constexpr int kShadowW = 48, kShadowH = 32, kShadowEdge = 24;
float ShadowTruth(int x) { return x >= kShadowEdge ? 3.0f : 1.0f; }
Scene ShadowEdgeScene(float sigma) {
  Scene s(kShadowW, kShadowH, 1);
  std::mt19937 rng(11);
  std::normal_distribution<float> n01;
  for (int y = 0; y < kShadowH; ++y) {
    for (int x = 0; x < kShadowW; ++x) {
      const size_t i = s.Index(0, x, y);
      for (int c = 0; c < 3; ++c) {
        const float e = sigma * n01(rng);
        s.color[c][i] = ShadowTruth(x) + e;
        s.x[c][i] = ShadowTruth(x) + 0.6f * e;
      }
    }
  }
  return s;
}

TEST(FeatureRegression, TheNoiseRidgeStopsTheFitCopyingTheAnswersNoise) {
  // ShadowEdgeScene: the fit, free to follow X', copies the noise X' and T
  // share. With the colour's variance the noise ridge shrinks the slopes
  // where X' is flat up to its noise, and keeps them across the edge, whose
  // step (2) is far above it.
  const int w = kShadowW, h = kShadowH, edge = kShadowEdge;
  const float sigma = 0.3f;
  Scene s = ShadowEdgeScene(sigma);
  auto truth = ShadowTruth;
  FeatureRegressionOptions o;
  const auto without = s.Run(o);
  Scene with_variance = s;
  for (auto& v : with_variance.variance) v.assign(size_t(w) * h, sigma * sigma);
  const auto with = with_variance.Run(o);
  double flat_without = 0, flat_with = 0, edge_with = 0;
  int flat = 0, at_edge = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = s.Index(0, x, y);
      const double e0 = without[0][i] - truth(x), e1 = with[0][i] - truth(x);
      if (std::abs(x - edge) >= 6) {
        flat_without += e0 * e0;
        flat_with += e1 * e1;
        ++flat;
      } else if (x == edge - 1 || x == edge) {
        edge_with += e1 * e1;
        ++at_edge;
      }
    }
  }
  flat_without = std::sqrt(flat_without / flat);
  flat_with = std::sqrt(flat_with / flat);
  edge_with = std::sqrt(edge_with / at_edge);
  EXPECT_GT(flat_without, 0.3 * sigma);  // the copied noise
  EXPECT_LT(flat_with, flat_without / 2) << "without " << flat_without;
  EXPECT_LT(edge_with, 0.25) << "the edge's two columns";
  // eta = 0: the variance changes nothing, to the bit.
  o.noise_ridge = 0;
  const auto off = with_variance.Run(o);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(0, std::memcmp(off[c].data(), without[c].data(), off[c].size() * sizeof(float)));
  }
}

TEST(FeatureRegression, AFewHugeVariancesDoNotFlattenTheirNeighbourhood) {
  // The shadow edge of the test above, with the colour's variance sigma^2
  // everywhere but at four pixels beside the edge, whose variance is 10^3
  // times that (a light's edge, a caustic found by one sample). Unclamped,
  // their nu_j dominates N_i over the neighbourhood and the ridge flattens
  // the slopes that carry the edge; clamped at 30 times the frame's mean,
  // the edge stays about as it is with uniform variances. Measured: RMS
  // error at the edge's two columns 0.119 uniform, 0.120 clamped, 0.307
  // unclamped.
  const int w = kShadowW, h = kShadowH, edge = kShadowEdge;
  const float sigma = 0.3f;
  Scene s = ShadowEdgeScene(sigma);
  auto truth = ShadowTruth;
  for (auto& v : s.variance) v.assign(size_t(w) * h, sigma * sigma);
  FeatureRegressionOptions o;
  const auto uniform = s.Run(o);
  for (int y = 4; y < h; y += 8) {
    for (auto& v : s.variance) v[s.Index(0, edge - 3, y)] = 1e3f * sigma * sigma;
  }
  auto edge_error = [&](const std::vector<std::vector<float>>& out) {
    double e2 = 0;
    int n = 0;
    for (int y = 0; y < h; ++y) {
      for (int x : {edge - 1, edge}) {
        const double e = out[0][s.Index(0, x, y)] - truth(x);
        e2 += e * e;
        ++n;
      }
    }
    return std::sqrt(e2 / n);
  };
  const double with_uniform = edge_error(uniform), clamped = edge_error(s.Run(o));
  o.noise_clamp = std::numeric_limits<double>::infinity();
  const double unclamped = edge_error(s.Run(o));
  EXPECT_LT(clamped, 1.3 * with_uniform)
      << "uniform " << with_uniform << ", unclamped " << unclamped;
  EXPECT_GT(unclamped, 2 * clamped) << "clamped " << clamped << ", unclamped " << unclamped;
  // One firefly's variance, 10^8 times the rest, does not lift the bound
  // past the others: the edge stays as clamped.
  o.noise_clamp = FeatureRegressionOptions().noise_clamp;
  for (auto& v : s.variance) v[s.Index(0, 2, 2)] = 1e8f * sigma * sigma;
  EXPECT_LT(edge_error(s.Run(o)), 1.3 * with_uniform);
  // With uniform variances the clamp never bites: bit for bit unclamped.
  Scene flat = s;
  for (auto& v : flat.variance) v.assign(size_t(w) * h, sigma * sigma);
  const auto at_30 = flat.Run(o);
  o.noise_clamp = std::numeric_limits<double>::infinity();
  const auto at_infinity = flat.Run(o);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(0,
              std::memcmp(at_30[c].data(), at_infinity[c].data(), at_30[c].size() * sizeof(float)));
  }
  for (double bad : {0.5, 0.0, -1.0, std::nan("")}) {
    o.noise_clamp = bad;
    EXPECT_FALSE(o.Validate().ok()) << bad;
  }
}

TEST(FeatureRegression, SameBitsForAnyThreadCount) {
  Scene s = TwoSurfaces(64, 48, 2, 0.3f, 13);
  for (auto& v : s.variance) v.assign(s.color[0].size(), 0.09f);  // the noise ridge too
  for (bool albedo : {false, true}) {
    FeatureRegressionOptions o;
    o.albedo_regressors = albedo;
    std::vector<std::vector<float>> one, two;
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
      one = s.Run(o);
    }
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
      two = s.Run(o);
    }
    for (int c = 0; c < 3; ++c) {
      ASSERT_EQ(0, std::memcmp(one[c].data(), two[c].data(), one[c].size() * sizeof(float)))
          << "albedo regressors " << albedo;
    }
  }
}

TEST(FeatureRegression, SameBitsOnEveryInstructionSet) {
  // The AVX2 loop must give the baseline's bits (no FMA, the same sums in
  // the same order), or an output would depend on the CPU it was made on.
  if (!internal::Supported(internal::FitKernel::kAvx2)) {
    GTEST_SKIP() << "this CPU has no AVX2: there is one instruction set to compare";
  }
  Scene s = TwoSurfaces(64, 48, 3, 0.3f, 21);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-0.3f, 0.3f), shade(0.2f, 0.9f);
  for (auto& v : s.variance) v.assign(s.color[0].size(), 0.09f);  // the noise ridge too
  for (auto* m : {&s.forward_u, &s.forward_v, &s.backward_u, &s.backward_v}) {
    m->resize(s.color[0].size());
    for (float& v : *m) v = 1.5f + u(rng);  // fractional motion: temporal boxes too
  }
  for (auto& a : s.albedo) {
    for (float& v : a) v = shade(rng);  // weights that differ from neighbour to neighbour
  }
  for (bool albedo : {false, true}) {
    FeatureRegressionOptions o;
    o.albedo_regressors = albedo;
    RegressionSummary base_summary, wide_summary;
    const auto base = s.Run(o, &base_summary, internal::FitKernel::kBaseline);
    const auto wide = s.Run(o, &wide_summary, internal::FitKernel::kAvx2);
    for (int c = 0; c < 3; ++c) {
      ASSERT_EQ(0, std::memcmp(base[c].data(), wide[c].data(), base[c].size() * sizeof(float)))
          << "albedo regressors " << albedo << ", channel " << c;
    }
    // The normal equations themselves, in double: an addition out of order,
    // or a product left out, shows here even where the float output rounds
    // it away. ((w z_s) z_r for (w z_r) z_s would not: w z is exact in
    // double, w a float and z a difference of floats, so both orders round
    // the same exact product once.)
    std::vector<double> base_equations, wide_equations;
    const std::vector<std::vector<float>> x = {s.x[0], s.x[1], s.x[2]};
    ASSERT_TRUE(
        internal::FitEquations(
            o, s.width, s.height, s.Frames(), x, internal::FitKernel::kBaseline, &base_equations)
            .ok());
    ASSERT_TRUE(
        internal::FitEquations(
            o, s.width, s.height, s.Frames(), x, internal::FitKernel::kAvx2, &wide_equations)
            .ok());
    const size_t per_pixel = albedo ? 28 + 21 + 3 : 10 + 12 + 3;
    ASSERT_EQ(base_equations.size(), per_pixel * s.x[0].size());
    ASSERT_EQ(base_equations.size(), wide_equations.size());
    size_t differ = 0;
    for (size_t i = 0; i < base_equations.size(); ++i) {
      differ += std::memcmp(&base_equations[i], &wide_equations[i], sizeof(double)) != 0;
    }
    EXPECT_EQ(differ, 0u) << "of " << base_equations.size() << " doubles, albedo regressors "
                          << albedo;
    EXPECT_EQ(base_summary.fallbacks, wide_summary.fallbacks);
    EXPECT_EQ(base_summary.clamped, wide_summary.clamped);
    EXPECT_EQ(base_summary.effective_neighbours, wide_summary.effective_neighbours);
    EXPECT_GT(base_summary.effective_neighbours, 10) << "the weights must mix many neighbours";
    // Most pixels must be the fit's own value, not a clamp to the range.
    EXPECT_LT(base_summary.clamped, base_summary.pixels / 4);
  }
}

TEST(FeatureRegression, BadOptionsAndSizesAreErrors) {
  Scene s(4, 4, 1);
  std::vector<std::vector<float>> x = {s.x[0], s.x[1], s.x[2]};
  RegressionSummary summary;
  FeatureRegressionOptions o;
  o.sigma_normal = 0;
  Status st = RegressOnFeatures(o, 4, 4, s.Frames(), x, &summary);
  EXPECT_NE(st.message().find("normal bandwidth"), std::string::npos) << st.message();
  o = FeatureRegressionOptions{};
  o.radius = -1;
  EXPECT_FALSE(RegressOnFeatures(o, 4, 4, s.Frames(), x, &summary).ok());
  o = FeatureRegressionOptions{};
  o.edge_ridge = -1;
  st = RegressOnFeatures(o, 4, 4, s.Frames(), x, &summary);
  EXPECT_NE(st.message().find("edge ridge"), std::string::npos) << st.message();
  o = FeatureRegressionOptions{};
  o.noise_ridge = std::nan("");
  st = RegressOnFeatures(o, 4, 4, s.Frames(), x, &summary);
  EXPECT_NE(st.message().find("noise ridge"), std::string::npos) << st.message();
  o = FeatureRegressionOptions{};
  Scene partial = s;
  partial.variance[0].assign(16, 0.1f);  // R only
  st = RegressOnFeatures(o, 4, 4, partial.Frames(), x, &summary);
  EXPECT_NE(st.message().find("needs R, G and B"), std::string::npos) << st.message();
  st = RegressOnFeatures(o, 5, 4, s.Frames(), x, &summary);
  EXPECT_NE(st.message().find("values, not 20"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace tgpt
