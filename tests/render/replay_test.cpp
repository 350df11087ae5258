// TraceReplay, --dt offsets' temporal offset, against its oracle: TracePath
// with the same numbers in the next frame's scene. Where TraceReplay takes a
// recorded hit, vertex, light connection or BSDF sample instead of finding
// it again, the path must still be TracePath's, bit for bit: on the Cornell
// box, whose sphere and box move under a static camera (so recorded rays
// recur, and some of them now meet a moved object first), with its light
// moving too (light samples differ), with nothing moved (where the replay
// skips Embree), and on a scene whose camera moves (where nothing can be
// reused).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <array>
#include <cstring>
#include <random>

#include "render/embree_scene.h"
#include "render/integrator.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

bool SameBits(const Vec3& a, const Vec3& b) { return std::memcmp(&a, &b, sizeof(Vec3)) == 0; }

struct Totals {
  int paths = 0, replayed_rays = 0, traced_rays = 0;
};

// Traces `n` samples at random film positions: a recorded base path with
// four offsets in `cur`, then TraceReplay and TracePath of its numbers in
// `next`, and expects the two to agree bit for bit.
Totals CompareReplays(const SceneDescription& scene,
                      const EmbreeScene& cur,
                      const EmbreeScene& next,
                      const Camera& camera_cur,
                      const Camera& camera_next,
                      int frame,
                      int n) {
  const PathOptions options;
  const std::array<FilmOffset, 4> offsets = {{{1, 0}, {-1, 0}, {0, 1}, {0, -1}}};
  std::array<PairEstimate, 4> pairs;
  PathScratch scratch, oracle_scratch;
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> px(0, scene.width - 1), py(0, scene.height - 1);
  Totals totals;
  for (int s = 0; s < n; ++s) {
    const int x = px(rng), y = py(rng);
    const PathSampler sampler(1, uint64_t(frame), uint64_t(y * scene.width + x), uint64_t(s));
    const double fx = x + sampler.Get(0), fy = y + sampler.Get(1);
    TraceGradientPaths(
        cur, scene, camera_cur, fx, fy, offsets, sampler, options, pairs, scratch, true);
    const PathResult replay =
        TraceReplay(next, scene, camera_next, fx, fy, sampler, options, scratch);
    const PathResult oracle =
        TracePath(next, scene, camera_next, fx, fy, sampler, options, oracle_scratch);
    EXPECT_TRUE(SameBits(replay.radiance, oracle.radiance))
        << "sample " << s << " at (" << x << ", " << y << "): " << replay.radiance.x << " vs "
        << oracle.radiance.x;
    EXPECT_TRUE(SameBits(replay.emitted, oracle.emitted)) << "sample " << s;
    EXPECT_TRUE(SameBits(replay.albedo, oracle.albedo)) << "sample " << s;
    EXPECT_TRUE(SameBits(replay.normal, oracle.normal)) << "sample " << s;
    EXPECT_EQ(replay.hit, oracle.hit) << "sample " << s;
    EXPECT_LE(replay.rays, oracle.rays) << "sample " << s;
    ++totals.paths;
    totals.replayed_rays += replay.rays;
    totals.traced_rays += oracle.rays;
  }
  return totals;
}

SceneDescription Load(const std::string& name) {
  SceneDescription scene;
  const Status s = LoadScene(fmt::format("{}/data/scenes/{}.json", TGPT_SOURCE_DIR, name), &scene);
  EXPECT_TRUE(s.ok()) << s.message();
  return scene;
}

TEST(TraceReplay, IsTracePathWhereObjectsMove) {
  const SceneDescription scene = Load("cornell");
  const int k = 5;
  EmbreeScene cur, next;
  ASSERT_TRUE(cur.Build(scene, scene.Time(k)).ok());
  ASSERT_TRUE(next.Build(scene, scene.Time(k + 1), &cur).ok());
  ASSERT_TRUE(next.reuses_hits());
  ASSERT_TRUE(next.has_moved_objects());
  ASSERT_TRUE(next.lights_unchanged());
  int moved = 0;
  for (size_t o = 0; o < scene.objects.size(); ++o) moved += !next.unchanged(int(o));
  EXPECT_EQ(moved, 2);  // the sphere and the box
  const Totals t = CompareReplays(
      scene, cur, next, scene.CameraAt(scene.Time(k)), scene.CameraAt(scene.Time(k + 1)), k, 20000);
  EXPECT_EQ(t.paths, 20000);
  // Reuse happened: rays that miss the moved objects' boxes query nothing.
  EXPECT_LT(t.replayed_rays, t.traced_rays * 3 / 4);
}

TEST(TraceReplay, IsTracePathWhereTheLightMoves) {
  SceneDescription scene = Load("cornell");
  // The ceiling light slides along x over the second.
  for (Object& o : scene.objects) {
    if (!o.is_emissive()) continue;
    ASSERT_EQ(o.keys.size(), 1u);
    TransformKey later = o.keys[0];
    later.time = 1;
    later.translate.x += 0.3;
    o.keys.push_back(later);
  }
  const int k = 5;
  EmbreeScene cur, next;
  ASSERT_TRUE(cur.Build(scene, scene.Time(k)).ok());
  ASSERT_TRUE(next.Build(scene, scene.Time(k + 1), &cur).ok());
  ASSERT_TRUE(next.reuses_hits());
  ASSERT_FALSE(next.lights_unchanged());
  const Totals t = CompareReplays(
      scene, cur, next, scene.CameraAt(scene.Time(k)), scene.CameraAt(scene.Time(k + 1)), k, 20000);
  EXPECT_LT(t.replayed_rays, t.traced_rays * 3 / 4);  // hits are still reused
}

// Where every object moved, the moved objects' BVH holds the whole scene,
// so IntersectMoved and VisibleAmongMoved must answer as Intersect and
// Visible do: their boxes may skip Embree only for rays that miss. Rays
// from near and far (1e5 away), and along the axes, whose zero direction
// components the box test divides by.
TEST(TraceReplay, MovedObjectBoxesSkipOnlyMisses) {
  SceneDescription scene = Load("cornell");
  for (Object& o : scene.objects) {
    TransformKey later = o.keys.back();
    later.time = o.keys.size() > 1 ? later.time + 1 : 1;
    later.translate.y += 0.05;
    o.keys.push_back(later);
  }
  EmbreeScene cur, next;
  ASSERT_TRUE(cur.Build(scene, scene.Time(5)).ok());
  ASSERT_TRUE(next.Build(scene, scene.Time(6), &cur).ok());
  ASSERT_TRUE(next.has_moved_objects());
  for (size_t o = 0; o < scene.objects.size(); ++o) ASSERT_FALSE(next.unchanged(int(o)));
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  int hits = 0, skipped = 0, blocked = 0;
  for (int i = 0; i < 40000; ++i) {
    const double reach = i % 4 == 0 ? 1e5 : 2;
    Vec3 origin{u(rng) * reach, 1 + u(rng) * reach, u(rng) * reach};
    Vec3 d{u(rng), u(rng), u(rng)};
    if (i % 3 == 0) d = {0, 0, 0}, (i % 2 ? d.x : d.z) = u(rng) > 0 ? 1 : -1;  // along an axis
    if (i % 5 == 0) origin = {u(rng), 1 + u(rng), u(rng)};                     // inside the box
    const Ray ray{origin, Normalize(d)};
    int queries = 0;
    const SurfaceHit a = next.IntersectMoved(ray, 1e30, &queries), b = next.Intersect(ray);
    ASSERT_EQ(a.hit, b.hit) << "ray " << i;
    if (b.hit) {
      ++hits;
      EXPECT_EQ(a.object, b.object) << "ray " << i;
      EXPECT_EQ(a.triangle, b.triangle) << "ray " << i;
    }
    skipped += queries == 0;
    const Vec3 to = origin + ray.direction * (reach * u(rng) + reach);
    int segment_queries = 0;
    const bool visible = next.Visible(origin, to);
    ASSERT_EQ(next.VisibleAmongMoved(origin, to, &segment_queries), visible) << "segment " << i;
    blocked += !visible;
  }
  // Both kinds of ray occur, and the boxes do skip some.
  EXPECT_GT(hits, 5000);
  EXPECT_GT(skipped, 5000);
  EXPECT_GT(blocked, 5000);
}

TEST(TraceReplay, SkipsEmbreeWhereNothingMoved) {
  const SceneDescription scene = Load("cornell");
  const int k = 5;
  EmbreeScene cur, same;
  ASSERT_TRUE(cur.Build(scene, scene.Time(k)).ok());
  ASSERT_TRUE(same.Build(scene, scene.Time(k), &cur).ok());
  ASSERT_TRUE(same.reuses_hits());
  EXPECT_FALSE(same.has_moved_objects());
  const Camera camera = scene.CameraAt(scene.Time(k));
  const Totals t = CompareReplays(scene, cur, same, camera, camera, k, 5000);
  // Every ray of the replay is a recorded one, so it queries nothing, but
  // where the base's roulette ended the path and the replay's own goes on.
  EXPECT_LT(t.replayed_rays, t.traced_rays / 10);
}

TEST(TraceReplay, ReusesNothingUnderAMovingCamera) {
  const SceneDescription scene = Load("indirect_room");
  const int k = 5;
  EmbreeScene cur, next;
  ASSERT_TRUE(cur.Build(scene, scene.Time(k)).ok());
  ASSERT_TRUE(next.Build(scene, scene.Time(k + 1), &cur).ok());
  EXPECT_FALSE(next.reuses_hits());
  const Totals t = CompareReplays(
      scene, cur, next, scene.CameraAt(scene.Time(k)), scene.CameraAt(scene.Time(k + 1)), k, 2000);
  EXPECT_EQ(t.replayed_rays, t.traced_rays);
}

}  // namespace
}  // namespace tgpt
