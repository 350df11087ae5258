// The hybrid shift at large film offsets, where its Jacobians and MIS
// weights are far from those of the identity.
//
// For film points a and b = a + delta, the estimate of the base at a with
// offset +delta plus the (negated) estimate of the base at b with offset
// -delta is an unbiased estimate of L(b) - L(a), the radiance difference of
// the two film points. Checked against path-traced L(a) and L(b), with
// bounds from the sample variances, for each kind of shift.
#include <gtest/gtest.h>
#include <oneapi/tbb/parallel_for.h>

#include <array>

#include "render/integrator.h"
#include "tests/render/scene_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

constexpr int kSize = 20;

std::string Scene(const std::string& sphere, const std::string& floor) {
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 1, "environment": [0.2, 0.2, 0.25],
    "camera": [{{"position": [0, 1.0, 3.0], "look_at": [0, 0.5, 0], "fov": 35}}],
    "materials": {{"floor": {2}, "m": {1}, "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "floor", "transform": [{{"scale": [6, 1, 6]}}]}},
      {{"shape": "sphere", "segments": 48, "material": "m", "transform": [{{"translate": [0, 0.5, 0], "scale": [0.5, 0.5, 0.5]}}]}},
      {{"shape": "quad", "material": "light", "emission": [6, 6, 6],
        "transform": [{{"translate": [0.6, 2.2, 0.6], "rotate": [180, 0, 0]}}]}}
    ]}})",
                     kSize,
                     sphere,
                     floor);
}

// A small light close above a floor, seen from above: reconnection
// Jacobians of 5-pixel shifts are far from 1.
std::string CloseLightScene(const std::string& sphere) {
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 1, "environment": [0.05, 0.05, 0.05],
    "camera": [{{"position": [0, 1.0, 0.7], "look_at": [0, 0, 0], "fov": 60}}],
    "materials": {{"floor": {{"type": "diffuse", "albedo": [0.7, 0.7, 0.7]}}, "m": {1},
                   "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "floor", "transform": [{{"scale": [4, 1, 4]}}]}},
      {{"shape": "sphere", "segments": 48, "material": "m", "transform": [{{"translate": [0.35, 0.15, 0.1], "scale": [0.15, 0.15, 0.15]}}]}},
      {{"shape": "quad", "material": "light", "emission": [5, 5, 5],
        "transform": [{{"translate": [-0.1, 0.25, -0.1], "rotate": [180, 0, 0], "scale": [0.25, 1, 0.25]}}]}}
    ]}})",
                     kSize,
                     sphere);
}

struct Estimate {
  double mean = 0, variance_of_mean = 0;
};

// Mean and variance of the mean of value(s) over s = 0..n-1 (green channel).
Estimate Average(int n, const std::function<double(int)>& value) {
  std::vector<double> v(static_cast<size_t>(n));
  tbb::parallel_for(0, n, [&](int s) { v[size_t(s)] = value(s); });
  double sum = 0, sum2 = 0;
  for (double x : v) sum += x, sum2 += x * x;
  Estimate e;
  e.mean = sum / n;
  e.variance_of_mean = std::max(0.0, (sum2 - sum * e.mean) / (n - 1) / n);
  return e;
}

// z = (forward + reverse - reference) / sigma for 18 film-point pairs: their
// aggregate, their largest magnitude, and their mean square are bounded.
void CheckPairs(const std::string& json,
                double shift_roughness,
                const std::string& what,
                int rr_depth = PathOptions().rr_depth,
                bool very_direct = false) {
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(dir, json);
  EmbreeScene embree;
  ASSERT_TRUE(embree.Build(scene, 0).ok());
  const Camera camera = scene.CameraAt(0);
  PathOptions options;
  options.shift_roughness = shift_roughness;
  options.rr_depth = rr_depth;
  options.very_direct = very_direct;
  constexpr int kSamples = 20000;
  constexpr double kDelta = 5;  // pixels
  double z_sum = 0, z2_sum = 0, z_max = 0;
  int pairs = 0;
  for (const FilmOffset delta : {FilmOffset{kDelta, 0}, FilmOffset{0, kDelta}}) {
    for (double ay : {2.3, 7.7, 12.1}) {
      for (double ax : {2.6, 7.2, 12.4}) {
        const double bx = ax + delta.dx, by = ay + delta.dy;
        const uint64_t key = uint64_t(pairs) * 8;
        auto gradient = [&](double px, double py, FilmOffset d, uint64_t k) {
          return [&, px, py, d, k](int s) {
            const PathSampler sampler(7, 0, k, uint64_t(s));
            PathScratch scratch;  // the samples run in parallel
            PairEstimate g;
            TraceGradientPaths(embree,
                               scene,
                               camera,
                               px,
                               py,
                               std::span(&d, 1),
                               sampler,
                               options,
                               std::span(&g, 1),
                               scratch);
            return g.gradient.y;
          };
        };
        auto radiance = [&](double px, double py, uint64_t k) {
          return [&, px, py, k](int s) {
            const PathSampler sampler(7, 0, k, uint64_t(s));
            PathScratch scratch;
            // With the very-direct split the gradients are those of radiance - emitted.
            const PathResult r =
                TracePath(embree, scene, camera, px, py, sampler, options, scratch);
            return options.very_direct ? r.radiance.y - r.emitted.y : r.radiance.y;
          };
        };
        const Estimate forward = Average(kSamples, gradient(ax, ay, delta, key));
        const Estimate reverse =
            Average(kSamples, gradient(bx, by, FilmOffset{-delta.dx, -delta.dy}, key + 1));
        const Estimate la = Average(4 * kSamples, radiance(ax, ay, key + 2));
        const Estimate lb = Average(4 * kSamples, radiance(bx, by, key + 3));
        const double diff = forward.mean - reverse.mean - (lb.mean - la.mean);
        const double sigma = std::sqrt(forward.variance_of_mean + reverse.variance_of_mean +
                                       la.variance_of_mean + lb.variance_of_mean);
        const double z = sigma > 0 ? diff / sigma : (diff == 0 ? 0 : 1e9);
        z_sum += z;
        z2_sum += z * z;
        z_max = std::max(z_max, std::abs(z));
        ++pairs;
      }
    }
  }
  const double z_aggregate = z_sum / std::sqrt(pairs);
  // Fixed seeds: the bounds are p < 1e-3 events for an unbiased estimator
  // (mean z^2 is a chi-square over 18 pairs, divided by 18), and a wrong
  // Jacobian, weight or refusal breaks at least one of them.
  EXPECT_LT(std::abs(z_aggregate), 4.0) << what;
  EXPECT_LT(z_max, 4.5) << what;
  EXPECT_LT(z2_sum / pairs, 2.2) << what;
}

const char* kDiffuse = R"({"type": "diffuse", "albedo": [0.6, 0.5, 0.4]})";

TEST(Shift, ReconnectionIsUnbiased) {
  CheckPairs(
      CloseLightScene(R"({"type": "diffuse", "albedo": [0.7, 0.3, 0.2]})"), 0.001, "close light");
  CheckPairs(Scene(R"({"type": "diffuse", "albedo": [0.7, 0.3, 0.2]})", kDiffuse),
             0.001,
             "diffuse sphere");
  CheckPairs(
      Scene(R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.3})", kDiffuse),
      0.001,
      "rough glossy sphere");
}

TEST(Shift, HalfVectorCopyIsUnbiased) {
  // A threshold above the sphere's alpha makes its vertices glossy-smooth.
  CheckPairs(
      Scene(R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.3})", kDiffuse),
      0.5,
      "glossy sphere by half-vector copy");
  CheckPairs(Scene(R"({"type": "mirror", "reflectance": [0.9, 0.9, 0.9]})", kDiffuse),
             0.001,
             "mirror sphere");
  // Floor vertices whose next vertex is the mirror copy half vectors; offsets
  // that then miss the sphere and reach the light or the floor are refused.
  CheckPairs(CloseLightScene(R"({"type": "mirror", "reflectance": [0.9, 0.9, 0.9]})"),
             0.001,
             "mirror sphere near a light");
  CheckPairs(Scene(R"({"type": "glass", "ior": 1.5})", kDiffuse), 0.001, "glass sphere");
}

// A wall under the sky behind a band of black emitter (the scenes' lights
// have albedo 0), which covers film x from 5 to 10: of the pairs in
// CheckPairs, those at x 2.6 -> 7.6 and 7.2 -> 12.2 straddle its edges.
std::string BlackEmitterScene() {
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 1, "environment": [0.5, 0.5, 0.5],
    "camera": [{{"position": [0, 0, 3], "look_at": [0, 0, 0], "fov": 40}}],
    "materials": {{"wall": {{"type": "diffuse", "albedo": [0.7, 0.7, 0.7]}},
                   "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "wall", "transform": [{{"rotate": [90, 0, 0], "scale": [6, 1, 6]}}]}},
      {{"shape": "quad", "material": "light", "emission": [4, 4, 4],
        "transform": [{{"translate": [-0.246, 0, 0.3], "rotate": [90, 0, 0], "scale": [0.49, 1, 4]}}]}}
    ]}})",
                     kSize);
}

// A base path on a black emitter carries nothing on, but an offset beside it
// on the wall does: Russian roulette must not end the pair there. Roulette
// from the first bounce makes every such base path face it.
TEST(Shift, RouletteKeepsOffsetsThatCarryWhatTheBaseDoesNot) {
  CheckPairs(BlackEmitterScene(), 0.001, "black emitter, roulette from the first bounce", 1);
  // The same pairs with the very-direct split: the emitter band is seen
  // directly, and the gradients of radiance - emitted are unbiased too.
  CheckPairs(BlackEmitterScene(), 0.001, "black emitter, very-direct split", 1, true);
  CheckPairs(BlackEmitterScene(), 0.001, "black emitter");
}

// A one-sided light standing on a floor, seen from above: its plane
// (world x = 0.17) is film x 11.9, so the pairs at x 7.2 -> 12.2 have the
// base on one side, the offset just beyond it, and reconnections to the
// light's points that reach them from behind. Where a BSDF-sampled
// reconnection to a light point was refused on the other face and next-event
// estimation's to the same point was not, the pairs' weights did not sum
// to one: z_max 11 here (centred on film x 10, the pairs' geometry is
// nearly symmetric and the error cancels).
std::string StandingLightScene() {
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 1, "environment": [0.05, 0.05, 0.05],
    "camera": [{{"position": [0, 2.5, 0.01], "look_at": [0, 0, 0], "fov": 40}}],
    "materials": {{"floor": {{"type": "diffuse", "albedo": [0.7, 0.7, 0.7]}},
                   "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "floor", "transform": [{{"scale": [6, 1, 6]}}]}},
      {{"shape": "quad", "material": "light", "emission": [5, 5, 5],
        "transform": [{{"translate": [0.17, 0.3, 0], "rotate": [0, 0, 90], "scale": [0.6, 1, 3]}}]}}
    ]}})",
                     kSize);
}

TEST(Shift, ReconnectionsToALightFromBehindAreRefusedByBothStrategies) {
  CheckPairs(StandingLightScene(), 0.001, "standing one-sided light");
}

// A scratch reused across paths of every kind (with and without offsets,
// through glass, off a mirror, onto diffuse and glossy surfaces) gives
// exactly what a fresh scratch gives: nothing of one path leaks into the next.
TEST(Shift, ReusedScratchGivesTheSameAsAFreshOne) {
  for (const char* sphere :
       {R"({"type": "glass", "ior": 1.5})",
        R"({"type": "mirror", "reflectance": [0.9, 0.9, 0.9]})",
        R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.3})"}) {
    testing::ScratchDir dir;
    const SceneDescription scene = testing::LoadSceneText(dir, Scene(sphere, kDiffuse));
    EmbreeScene embree;
    ASSERT_TRUE(embree.Build(scene, 0).ok());
    const Camera camera = scene.CameraAt(0);
    const PathOptions options;
    const std::array<FilmOffset, 4> offsets{{{1, 0}, {-1, 0}, {0, 1}, {0, -1}}};
    PathScratch reused;
    int checked = 0;
    for (int i = 0; i < 400; ++i) {
      const PathSampler sampler(3, 0, uint64_t(i), 0);
      const double px = 0.5 + (i * 7) % kSize, py = 0.5 + (i * 11) % kSize;
      // Alternate 4, 1 and 0 offsets, so that a path follows one with more.
      const size_t n = i % 3 == 0 ? 4 : (i % 3 == 1 ? 1 : 0);
      auto trace = [&](PathScratch& scratch, std::array<PairEstimate, 4>& g) {
        return TraceGradientPaths(embree,
                                  scene,
                                  camera,
                                  px,
                                  py,
                                  std::span(offsets.data(), n),
                                  sampler,
                                  options,
                                  std::span(g.data(), n),
                                  scratch);
      };
      std::array<PairEstimate, 4> g_reused, g_fresh;
      PathScratch fresh;
      const PathResult a = trace(reused, g_reused);
      const PathResult b = trace(fresh, g_fresh);
      for (int c = 0; c < 3; ++c) {
        ASSERT_EQ(a.radiance[c], b.radiance[c]) << sphere << " path " << i;
        for (size_t j = 0; j < n; ++j) {
          ASSERT_EQ(g_reused[j].gradient[c], g_fresh[j].gradient[c])
              << sphere << " path " << i << " offset " << j;
          ASSERT_EQ(g_reused[j].base[c], g_fresh[j].base[c]) << sphere << " path " << i;
          ASSERT_EQ(g_reused[j].offset[c], g_fresh[j].offset[c]) << sphere << " path " << i;
        }
      }
      ASSERT_EQ(a.rays, b.rays);
      checked += a.radiance.MaxComponent() > 0;
    }
    EXPECT_GT(checked, 100) << sphere << ": too few paths carry light to test anything";
  }
}

}  // namespace
}  // namespace tgpt
