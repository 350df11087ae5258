// The rough glossy BSDF against quadrature, independently of the renderer:
// what Sample returns agrees with Eval and Pdf, the directions it draws are
// distributed as Pdf says, and the lobe neither creates energy nor loses
// more than its masking and Fresnel terms account for.
#include "render/bsdf.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "render/sampler.h"

namespace tgpt {
namespace {

constexpr double kPi = std::numbers::pi;

Material Glossy(double alpha, double reflectance = 1.0) {
  Material m;
  m.type = MaterialType::kGlossy;
  m.albedo = Vec3(reflectance, reflectance, reflectance);
  m.roughness = alpha;
  return m;
}

Vec3 Direction(double theta, double phi) {
  return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

// Calls f(theta, phi, solid angle) at the midpoints of an n_theta x n_phi
// grid over the upper hemisphere, phi in [0, 2 pi).
template <typename F>
void ForHemisphereGrid(int n_theta, int n_phi, const F& f) {
  const double dt = 0.5 * kPi / n_theta, dp = 2 * kPi / n_phi;
  for (int i = 0; i < n_theta; ++i) {
    const double theta = (i + 0.5) * dt, w = std::sin(theta) * dt * dp;
    for (int j = 0; j < n_phi; ++j) f(theta, (j + 0.5) * dp, w);
  }
}

// The integral over the upper hemisphere of g(wi), by the midpoint rule,
// fine enough for the narrowest lobe below (alpha 0.1).
template <typename G>
double Hemisphere(const G& g) {
  double sum = 0;
  ForHemisphereGrid(
      1200, 480, [&](double theta, double phi, double w) { sum += g(Direction(theta, phi)) * w; });
  return sum;
}

struct Case {
  double alpha, theta_o;
};

const Case kCases[] = {{0.1, 0.0}, {0.2, 0.5}, {0.3, 1.1}, {0.5, 0.3}, {0.5, 1.35}};

TEST(Bsdf, GlossySampleAgreesWithEvalAndPdf) {
  for (const Case& c : kCases) {
    const Material m = Glossy(c.alpha, 0.8);
    const Bsdf bsdf(m, m.albedo);
    const Vec3 wo = Direction(c.theta_o, 0.3);
    int valid = 0;
    for (int s = 0; s < 20000; ++s) {
      const PathSampler u(5, 0, 0, uint64_t(s));
      const BsdfSample b = bsdf.Sample(wo, u.Get(0), u.Get(1), u.Get(2));
      if (!b.valid) continue;
      ++valid;
      ASSERT_FALSE(b.delta);
      ASSERT_GT(b.wi.z, 0);
      const double pdf = bsdf.Pdf(wo, b.wi);
      ASSERT_NEAR(b.pdf, pdf, 1e-9 * pdf) << "alpha " << c.alpha;
      const Vec3 expected = bsdf.Eval(wo, b.wi) * (b.wi.z / pdf);
      for (int k = 0; k < 3; ++k) ASSERT_NEAR(b.weight[k], expected[k], 1e-9 * expected[k]);
    }
    EXPECT_GT(valid, 10000) << "alpha " << c.alpha;
  }
}

// A chi-square test of Sample against Pdf: sampled directions binned in
// (theta, phi), against the counts the quadrature of Pdf over each bin
// predicts, and the samples Sample refuses (below the horizon) against
// 1 - the integral of Pdf.
TEST(Bsdf, GlossySamplesAreDistributedAsPdf) {
  constexpr int kSamples = 200000, kThetaBins = 10, kPhiBins = 12;
  for (const Case& c : kCases) {
    const Material m = Glossy(c.alpha);
    const Bsdf bsdf(m, m.albedo);
    const Vec3 wo = Direction(c.theta_o, 0.0);
    std::vector<double> observed(kThetaBins * kPhiBins + 1, 0.0);
    for (int s = 0; s < kSamples; ++s) {
      const PathSampler u(6, 0, 0, uint64_t(s));
      const BsdfSample b = bsdf.Sample(wo, u.Get(0), u.Get(1), u.Get(2));
      if (!b.valid) {
        observed.back() += 1;
        continue;
      }
      const double theta = std::acos(std::clamp(b.wi.z, -1.0, 1.0));
      const double phi = std::atan2(b.wi.y, b.wi.x) + kPi;
      const int i = std::min(kThetaBins - 1, int(theta / (0.5 * kPi) * kThetaBins));
      const int j = std::min(kPhiBins - 1, int(phi / (2 * kPi) * kPhiBins));
      observed[size_t(i * kPhiBins + j)] += 1;
    }
    // Expected counts: Pdf integrated over each bin on a finer grid.
    // (The bins' phi is atan2's plus pi.)
    std::vector<double> expected(observed.size(), 0.0);
    constexpr int kSub = 120;
    ForHemisphereGrid(kThetaBins * kSub, kPhiBins * kSub, [&](double theta, double phi, double w) {
      const int i = int(theta / (0.5 * kPi) * kThetaBins), j = int(phi / (2 * kPi) * kPhiBins);
      expected[size_t(i * kPhiBins + j)] +=
          bsdf.Pdf(wo, Direction(theta, phi - kPi)) * w * kSamples;
    });
    double inside = 0;
    for (size_t k = 0; k + 1 < expected.size(); ++k) inside += expected[k];
    expected.back() = std::max(0.0, kSamples - inside);
    // Bins expecting fewer than 20 samples are pooled.
    double chi2 = 0, pooled_obs = 0, pooled_exp = 0, max_z = 0;
    int dof = 0;
    for (size_t k = 0; k < expected.size(); ++k) {
      if (expected[k] < 20) {
        pooled_obs += observed[k], pooled_exp += expected[k];
        continue;
      }
      const double z = (observed[k] - expected[k]) / std::sqrt(expected[k]);
      chi2 += z * z, max_z = std::max(max_z, std::abs(z)), ++dof;
    }
    if (pooled_exp >= 20) {
      const double z = (pooled_obs - pooled_exp) / std::sqrt(pooled_exp);
      chi2 += z * z, max_z = std::max(max_z, std::abs(z)), ++dof;
    } else {
      EXPECT_LT(pooled_obs, 40) << "alpha " << c.alpha << ": samples where Pdf has no mass";
    }
    ASSERT_GT(dof, 10) << "alpha " << c.alpha;
    // Fixed seeds; for a correct sampler these are p < 1e-3 events.
    EXPECT_LT(chi2 / dof, 1.6) << "alpha " << c.alpha << ", theta_o " << c.theta_o;
    EXPECT_LT(max_z, 4.5) << "alpha " << c.alpha << ", theta_o " << c.theta_o;
  }
}

// The directional albedo, the integral of f cos over the hemisphere: the
// mean of Sample's weights estimates it. It is at most 1, since a white
// conductor creates no energy. At these roughnesses it is above one half,
// since single scattering loses less than that to masking.
TEST(Bsdf, GlossyAlbedoAgreesWithQuadratureAndConservesEnergy) {
  for (const Case& c : kCases) {
    const Material m = Glossy(c.alpha);
    const Bsdf bsdf(m, m.albedo);
    const Vec3 wo = Direction(c.theta_o, 0.0);
    const double albedo = Hemisphere([&](const Vec3& wi) { return bsdf.Eval(wo, wi).x * wi.z; });
    double sum = 0, sum2 = 0;
    constexpr int n = 100000;
    for (int s = 0; s < n; ++s) {
      const PathSampler u(7, 0, 0, uint64_t(s));
      const BsdfSample b = bsdf.Sample(wo, u.Get(0), u.Get(1), u.Get(2));
      const double x = b.valid ? b.weight.x : 0.0;
      sum += x, sum2 += x * x;
    }
    const double mean = sum / n, error = std::sqrt((sum2 / n - mean * mean) / (n - 1));
    EXPECT_LT(std::abs(mean - albedo), 4 * error + 1e-4)
        << "alpha " << c.alpha << ", theta_o " << c.theta_o << ": " << mean << " +- " << error
        << " vs " << albedo;
    EXPECT_LE(albedo, 1.0 + 1e-3) << "alpha " << c.alpha;
    EXPECT_GT(albedo, 0.5) << "alpha " << c.alpha << ", theta_o " << c.theta_o;
  }
}

}  // namespace
}  // namespace tgpt
