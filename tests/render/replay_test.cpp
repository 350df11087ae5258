// TraceReplay, --dt offsets' temporal offset, against its oracle: the same
// temporal offset without the record, which traces every ray anew in the
// next frame's scene. Where TraceReplay takes a recorded hit, vertex, light
// connection or BSDF sample instead of finding it again, the path must still
// be the oracle's, bit for bit, and the same in a scratch that held no
// earlier path; where nothing changed it must be the base path itself,
// roulette included (dt 0), without a query; and where a whole path recurs
// TraceReplay takes the base's result without shading it: on the Cornell
// box, whose sphere and box move under a static camera (so recorded rays
// recur, and some of them now meet a moved object first; half of the
// replays start a quarter pixel away, where none recurs), with its light
// moving too (light samples differ), with the sphere across the shadow
// rays only the offsets need (which the replay must not ask), with nothing
// moved (where the replay skips Embree), under an environment map in the
// textured scene, and on a scene whose camera moves (where nothing can be
// reused).
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <random>
#include <vector>

#include "render/embree_scene.h"
#include "render/environment.h"
#include "render/integrator.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

bool SameBits(const Vec3& a, const Vec3& b) { return std::memcmp(&a, &b, sizeof(Vec3)) == 0; }

struct Totals {
  int paths = 0, replayed_rays = 0, traced_rays = 0;
  int as_base = 0;  // replays whose radiance is the base path's, bit for bit
};

// Traces `n` samples at random film positions: a recorded base path with
// four offsets in `cur`, then its temporal offset in `next` with and without
// the record, and expects the two to agree bit for bit. Every other temporal
// offset is `motion` pixels to the right of its base, as where the film
// motion of its pixel is not 0 (then no recorded ray recurs). (A reused shadow
// result was traced in a packet and the oracle's alone: the test also
// relies on Embree answering both alike, as it does on these scenes.)
Totals CompareReplays(const SceneDescription& scene,
                      const EmbreeScene& cur,
                      const EmbreeScene& next,
                      const Camera& camera_cur,
                      const Camera& camera_next,
                      int frame,
                      int n,
                      double motion) {
  const PathOptions options;
  const std::array<FilmOffset, 4> offsets = {{{1, 0}, {-1, 0}, {0, 1}, {0, -1}}};
  std::array<PairEstimate, 4> pairs;
  PathScratch scratch;
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> px(0, scene.width - 1), py(0, scene.height - 1);
  Totals totals;
  for (int s = 0; s < n; ++s) {
    const int x = px(rng), y = py(rng);
    const PathSampler sampler(1, uint64_t(frame), uint64_t(y * scene.width + x), uint64_t(s));
    const double fx = x + sampler.Get(0), fy = y + sampler.Get(1);
    const double rx = fx + (s % 2 == 1 ? motion : 0.0);
    const PathResult base = TraceGradientPaths(
        cur, scene, camera_cur, fx, fy, offsets, sampler, options, pairs, scratch, true);
    // A temporal offset leaves the record and the base's roulette as they are.
    const PathResult oracle =
        TraceReplay(next, scene, camera_next, rx, fy, sampler, options, nullptr, scratch);
    const PathResult replay =
        TraceReplay(next, scene, camera_next, rx, fy, sampler, options, &base, scratch);
    // Nothing of the paths before it in `scratch` may reach it (the record,
    // the base's roulette).
    PathScratch fresh;
    const PathResult fresh_base = TraceGradientPaths(
        cur, scene, camera_cur, fx, fy, offsets, sampler, options, pairs, fresh, true);
    const PathResult alone =
        TraceReplay(next, scene, camera_next, rx, fy, sampler, options, &fresh_base, fresh);
    EXPECT_TRUE(SameBits(replay.radiance, alone.radiance)) << "sample " << s;
    EXPECT_TRUE(SameBits(replay.radiance, oracle.radiance))
        << "sample " << s << " at (" << x << ", " << y << "): " << replay.radiance.x << " vs "
        << oracle.radiance.x;
    EXPECT_TRUE(SameBits(replay.emitted, oracle.emitted)) << "sample " << s;
    EXPECT_TRUE(SameBits(replay.albedo, oracle.albedo)) << "sample " << s;
    EXPECT_TRUE(SameBits(replay.normal, oracle.normal)) << "sample " << s;
    EXPECT_EQ(replay.hit, oracle.hit) << "sample " << s;
    EXPECT_LE(replay.rays, oracle.rays) << "sample " << s;
    ++totals.paths;
    totals.as_base += SameBits(replay.radiance, base.radiance);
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

// Frame k's BVH and frame k_next's, built with what moved since frame k.
struct Frames {
  Frames(const SceneDescription& scene, int k, int k_next) : scene(scene), k(k), k_next(k_next) {
    built =
        cur.Build(scene, scene.Time(k)).ok() && next.Build(scene, scene.Time(k_next), &cur).ok();
  }
  // CompareReplays of n samples from frame k into frame k_next.
  Totals Compare(int n, double motion = 0) const {
    return CompareReplays(scene,
                          cur,
                          next,
                          scene.CameraAt(scene.Time(k)),
                          scene.CameraAt(scene.Time(k_next)),
                          k,
                          n,
                          motion);
  }
  const SceneDescription& scene;
  int k, k_next;
  EmbreeScene cur, next;
  bool built = false;
};

TEST(TraceReplay, ReusesTheRecordExactlyWhereObjectsMove) {
  const SceneDescription scene = Load("cornell");
  const Frames f(scene, 5, 6);
  ASSERT_TRUE(f.built);
  ASSERT_TRUE(f.next.reuses_hits());
  ASSERT_TRUE(f.next.has_moved_objects());
  ASSERT_TRUE(f.next.lights_unchanged());
  int moved = 0;
  for (size_t o = 0; o < scene.objects.size(); ++o) moved += !f.next.unchanged(int(o));
  EXPECT_EQ(moved, 2);  // the sphere and the box
  const Totals t = f.Compare(20000, 0.25);
  EXPECT_EQ(t.paths, 20000);
  // Reuse happened: rays that miss the moved objects' boxes query nothing.
  EXPECT_LT(t.replayed_rays, t.traced_rays * 3 / 4);
}

TEST(TraceReplay, ReusesTheRecordExactlyWhereTheLightMoves) {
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
  const Frames f(scene, 5, 6);
  ASSERT_TRUE(f.built);
  ASSERT_TRUE(f.next.reuses_hits());
  ASSERT_FALSE(f.next.lights_unchanged());
  const Totals t = f.Compare(20000);
  EXPECT_LT(t.replayed_rays, t.traced_rays * 3 / 4);  // hits are still reused
}

// The shadow rays that a base path traces only for its offsets (from the
// ceiling beside the one-sided light, whose light points face away from
// it: f cos is not positive for the base) are not asked again for its replay, which
// does not trace them: with the sphere moving just below the ceiling
// beside the light, across their way, no replay may make more queries than
// tracing it anew does (CompareReplays), and the replays stay exact.
TEST(TraceReplay, AsksOnlyWhatTheReplayTraces) {
  SceneDescription scene = Load("cornell");
  for (Object& o : scene.objects) {
    if (o.name != "sphere") continue;
    ASSERT_EQ(o.keys.size(), 2u);
    o.keys[0].translate = Vec3(0.45, 1.8, 0);
    o.keys[1].translate = Vec3(0.65, 1.8, 0.1);
    o.keys[0].scale = o.keys[1].scale = Vec3(0.2, 0.2, 0.2);
  }
  const Frames f(scene, 5, 6);
  ASSERT_TRUE(f.built);
  ASSERT_TRUE(f.next.has_moved_objects());
  const Totals t = f.Compare(20000);
  EXPECT_EQ(t.paths, 20000);
  EXPECT_LT(t.replayed_rays, t.traced_rays * 3 / 4);
}

// Under an environment map (next-event estimation's shadow rays to
// infinity) in the textured scene (textures, an OBJ mesh), with its camera
// held where it is at time 0 so that recorded rays recur: the replays are
// exact, half of them a quarter pixel away.
TEST(TraceReplay, ReusesTheRecordExactlyUnderAnEnvironmentMap) {
  SceneDescription scene = Load("textured");
  ASSERT_GE(scene.camera.size(), 2u);
  scene.camera.resize(1);
  // A dim sky with a bright patch, 16 x 8 texels.
  std::vector<float> rgb(16 * 8 * 3, 0.2f);
  for (int x = 3; x < 6; ++x) rgb[size_t(2 * 16 + x) * 3 + 0] = 40.0f;
  ASSERT_TRUE(Environment::FromPixels(16, 8, rgb, Vec3(1, 1, 1), 0, &scene.environment).ok());
  const Frames f(scene, 5, 6);
  ASSERT_TRUE(f.built);
  ASSERT_TRUE(f.next.reuses_hits());
  ASSERT_TRUE(f.next.has_moved_objects());
  ASSERT_TRUE(f.next.lights_unchanged());
  const Totals t = f.Compare(20000, 0.25);
  EXPECT_EQ(t.paths, 20000);
  EXPECT_LT(t.replayed_rays, t.traced_rays * 3 / 4);
}

// Where every object moved, the moved objects' BVH holds the whole scene,
// so IntersectMoved and VisibleAmongMoved must answer as Intersect and
// Visible do: their boxes may skip Embree only for rays that miss. The
// Cornell box's first `keep` objects are moved (4 or fewer get a box each,
// more share one). A third of the rays are aimed at points of the meshes
// (inside triangles, on their edges and at their corners, or from afar
// just off them) from near and from 1e5 away, where the float ray's
// rounding is largest; the rest are
// random, a third of those along an axis (zero direction components).
void CheckMovedQueries(size_t keep) {
  SceneDescription scene = Load("cornell");
  scene.objects.resize(std::min(keep, scene.objects.size()));
  for (Object& o : scene.objects) {
    TransformKey later = o.keys.back();
    later.time = o.keys.size() > 1 ? later.time + 1 : 1;
    later.translate.y += 0.05;
    o.keys.push_back(later);
  }
  const double t = scene.Time(6);
  const Frames f(scene, 5, 6);
  const EmbreeScene& next = f.next;
  ASSERT_TRUE(f.built);
  ASSERT_TRUE(next.has_moved_objects());
  for (size_t o = 0; o < scene.objects.size(); ++o) ASSERT_FALSE(next.unchanged(int(o)));
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1), unit(0, 1);
  int hits = 0, skipped = 0, blocked = 0;
  for (int i = 0; i < 40000; ++i) {
    const double reach = i % 4 == 0 ? 1e5 : 2;
    Vec3 origin{u(rng) * reach, 1 + u(rng) * reach, u(rng) * reach}, d;
    if (i % 3 == 0) {  // at a point of a mesh
      const Object& o = scene.objects[size_t(unit(rng) * double(scene.objects.size()))];
      const auto& tri = o.mesh.triangles[size_t(unit(rng) * double(o.mesh.triangles.size()))];
      double b1 = unit(rng), b2 = unit(rng) * (1 - b1);
      if (i % 4 == 1) b2 = 0;          // on an edge
      if (i % 8 == 3) b1 = 1, b2 = 0;  // at a corner
      const Mat4 m = o.TransformAt(t);
      const Vec3 p = m.Point(o.mesh.positions[tri[0]]) * (1 - b1 - b2) +
                     m.Point(o.mesh.positions[tri[1]]) * b1 +
                     m.Point(o.mesh.positions[tri[2]]) * b2;
      // From afar, half of them just off the point: the float ray strays
      // by about 6e-8 of its length, so some of those still hit.
      const double off = reach > 10 && i % 2 == 0 ? 1e-2 : 0;
      d = p + Vec3(u(rng), u(rng), u(rng)) * off - origin;
    } else {
      d = {u(rng), u(rng), u(rng)};
      if (i % 3 == 1)
        d = {0, 0, 0}, (i % 9 == 1 ? d.x : i % 9 == 4 ? d.y : d.z) = u(rng) > 0 ? 1 : -1;
      if (i % 5 == 0) origin = {u(rng), 1 + u(rng), u(rng)};  // inside the room
    }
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

TEST(TraceReplay, MovedObjectBoxesSkipOnlyMisses) {
  CheckMovedQueries(3);    // a box each
  CheckMovedQueries(100);  // all eight, in one box
}

TEST(TraceReplay, SkipsEmbreeWhereNothingMoved) {
  const SceneDescription scene = Load("cornell");
  const Frames f(scene, 5, 5);
  ASSERT_TRUE(f.built);
  ASSERT_TRUE(f.next.reuses_hits());
  EXPECT_FALSE(f.next.has_moved_objects());
  const Totals t = f.Compare(5000);
  // Every ray of the replay is a recorded one, so it queries nothing (a
  // recorded shadow ray that was occluded still is, as nothing moved), and
  // its roulette is its base path's: it is that path, bit for bit.
  EXPECT_EQ(t.replayed_rays, 0);
  EXPECT_GT(t.traced_rays, 5000);
  EXPECT_EQ(t.as_base, t.paths);
}

// A base path that ends before its first roulette leaves nothing of the
// path before it for its temporal offset: on the Cornell box with the
// sphere between the camera and the light in the next frame, a camera ray
// at the light ends there in frame k (the light's material is black and
// TracePath has no offsets to carry on), while its temporal offset hits
// the sphere and goes on bouncing. Traced after a long path in one scratch,
// it must be what it is in a scratch of its own (the roulette the path
// before followed must not reach it).
TEST(TraceReplay, TakesNothingFromAnEarlierPath) {
  SceneDescription scene = Load("cornell");
  const int k = 11, k_next = 12;
  int light = -1;
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    Object& o = scene.objects[i];
    if (o.is_emissive()) light = int(i);
    if (o.name != "sphere") continue;
    ASSERT_EQ(o.keys.size(), 2u);
    o.keys[0].time = scene.Time(k);
    o.keys[1].time = scene.Time(k_next);
    // A small sphere whose lower half the line from the camera to the light
    // crosses, so that it reflects the ray down into the box.
    o.keys[1].translate = Vec3(0, 1.95, 0.5);
    o.keys[1].scale = Vec3(0.12, 0.12, 0.12);
  }
  ASSERT_GE(light, 0);
  const Frames f(scene, k, k_next);
  ASSERT_TRUE(f.built);
  const Camera camera = scene.CameraAt(scene.Time(k)), next = scene.CameraAt(scene.Time(k_next));
  double lx = 0, ly = 0;
  ASSERT_TRUE(camera.Project(
      scene.objects[size_t(light)].TransformAt(scene.Time(k)).Point(Vec3()), &lx, &ly));
  const PathOptions options;
  PathScratch shared;
  int ended = 0, bounced = 0, differs = 0;
  for (int s = 0; s < 4000; ++s) {
    // A long path through the middle of the box, then the one at the light.
    const PathSampler before(1, uint64_t(k), 1, uint64_t(s));
    TracePath(f.cur, scene, camera, scene.width / 2.0, scene.height / 2.0, before, options, shared);
    const PathSampler sampler(1, uint64_t(k), 2, uint64_t(s));
    const double px = lx + 0.2 * (sampler.Get(0) - 0.5), py = ly + 0.2 * (sampler.Get(1) - 0.5);
    const PathResult base = TracePath(f.cur, scene, camera, px, py, sampler, options, shared);
    const PathResult after =
        TraceReplay(f.next, scene, next, px, py, sampler, options, nullptr, shared);
    PathScratch own;
    TracePath(f.cur, scene, camera, px, py, sampler, options, own);
    const PathResult alone =
        TraceReplay(f.next, scene, next, px, py, sampler, options, nullptr, own);
    ended += base.rays <= 2;  // the camera ray and its shadow ray at most
    bounced += after.rays > 6;
    differs += !SameBits(after.radiance, alone.radiance);
  }
  EXPECT_EQ(ended, 4000);
  EXPECT_GT(bounced, 400);
  EXPECT_EQ(differs, 0);
}

TEST(TraceReplay, ReusesNothingUnderAMovingCamera) {
  const SceneDescription scene = Load("indirect_room");
  const Frames f(scene, 5, 6);
  ASSERT_TRUE(f.built);
  EXPECT_FALSE(f.next.reuses_hits());
  const Totals t = f.Compare(2000);
  EXPECT_EQ(t.replayed_rays, t.traced_rays);
}

}  // namespace
}  // namespace tgpt
