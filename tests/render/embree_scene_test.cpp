// Embree's packet queries against its single-ray queries, on a shipped
// scene: the same hits and the same visibility, for every pattern of active
// lanes (none, one, within the first four, beyond them).
#include "render/embree_scene.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <random>

#include "tests/test_util.h"

namespace tgpt {
namespace {

TEST(EmbreeScene, PacketsAgreeWithSingleRays) {
  SceneDescription scene;
  ASSERT_TRUE(LoadScene(fmt::format("{}/data/scenes/cornell.json", TGPT_SOURCE_DIR), &scene).ok());
  EmbreeScene embree;
  ASSERT_TRUE(embree.Build(scene, scene.Time(3)).ok());
  const Camera camera = scene.CameraAt(scene.Time(3));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> film_x(0, scene.width), film_y(0, scene.height);
  constexpr size_t kLanes = 5;
  int hits = 0, blocked = 0;
  for (unsigned mask = 0; mask < (1u << kLanes); ++mask) {
    for (int trial = 0; trial < 40; ++trial) {
      std::array<Ray, kLanes> rays;
      std::array<bool, kLanes> active;
      for (size_t k = 0; k < kLanes; ++k) {
        rays[k] = camera.GenerateRay(film_x(rng), film_y(rng));
        active[k] = (mask >> k) & 1;
      }
      std::array<SurfaceHit, kLanes> packet;
      embree.IntersectPacket(rays, active, packet);
      // Visibility between the camera hits of two lanes, and towards a light point.
      std::array<Vec3, kLanes> from, to;
      std::array<bool, kLanes> segment_active{}, visible;
      for (size_t k = 0; k < kLanes; ++k) {
        const SurfaceHit single = embree.Intersect(rays[k]);
        if (!active[k]) {
          EXPECT_FALSE(packet[k].hit);
          continue;
        }
        ASSERT_EQ(packet[k].hit, single.hit) << mask << " lane " << k;
        if (!single.hit) continue;
        ++hits;
        EXPECT_EQ(packet[k].object, single.object);
        EXPECT_EQ(packet[k].triangle, single.triangle);
        EXPECT_NEAR(packet[k].t, single.t, 1e-5 * single.t);
        const LightSample ls = embree.SampleLight(0.5, double(trial) / 40, 0.3);
        const Vec3 n = single.geometric_normal;
        from[k] = single.point + n * (Dot(n, ls.point - single.point) > 0 ? 1e-3 : -1e-3);
        to[k] = ls.point + ls.normal * 1e-3;  // on the lit side
        segment_active[k] = true;
      }
      embree.VisiblePacket(from, to, segment_active, visible);
      for (size_t k = 0; k < kLanes; ++k) {
        if (!segment_active[k]) {
          EXPECT_FALSE(visible[k]);
          continue;
        }
        EXPECT_EQ(visible[k], embree.Visible(from[k], to[k])) << mask << " lane " << k;
        blocked += !visible[k];
      }
    }
  }
  // Both outcomes of the visibility test occur.
  EXPECT_GT(hits, 1000);
  EXPECT_GT(blocked, 50);
  EXPECT_LT(blocked, hits - 50);
}

}  // namespace
}  // namespace tgpt
