// The shift of one bounce (render/shift.h) on hand-built vertices: each
// Jacobian against the ratio of solid angles that finite differences of
// the shift's own mapping give, the inverse shift against the round trip,
// and the refusals. tests/render/shift_test.cpp checks the same shifts
// through whole paths, where an error shows only as a bias.
#include <gtest/gtest.h>

#include "render/shift.h"
#include "tests/render/scene_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

// Objects: 0 a diffuse floor, 1 a diffuse panel, 2 a glossy (alpha 0.2)
// sphere, 3 a mirror. Only their materials matter here: the hits are built
// by hand.
SceneDescription Materials(const testing::ScratchDir& dir) {
  return testing::LoadSceneText(dir, R"({
    "width": 4, "height": 4, "frames": 1, "environment": [0.1, 0.1, 0.1],
    "camera": [{"position": [0, 1, 3], "look_at": [0, 0, 0], "fov": 40}],
    "materials": {"d": {"type": "diffuse", "albedo": [0.5, 0.5, 0.5]},
                  "g": {"type": "glossy", "reflectance": [0.9, 0.9, 0.9], "roughness": 0.2},
                  "m": {"type": "mirror", "reflectance": [0.9, 0.9, 0.9]}},
    "objects": [
      {"shape": "quad", "material": "d"},
      {"shape": "quad", "material": "d", "transform": [{"translate": [0, 1, 0]}]},
      {"shape": "sphere", "material": "g", "transform": [{"translate": [2, 0, 0]}]},
      {"shape": "quad", "material": "m", "transform": [{"translate": [0, 2, 0]}]}
    ]})");
}

SurfaceHit Hit(int object, const Vec3& point, const Vec3& normal) {
  SurfaceHit h;
  h.hit = true;
  h.point = point;
  h.geometric_normal = h.shading_normal = Normalize(normal);
  h.object = object;
  h.triangle = 0;
  return h;
}

Vertex At(const SceneDescription& d,
          const PathOptions& options,
          const SurfaceHit& hit,
          const Vec3& wo_world) {
  Vertex v;
  MakeVertex(hit, Normalize(wo_world), d, options.shift_roughness, &v);
  return v;
}

// The materials and options of every test, and the pair of floor vertices
// most of them shift between: the base's at the origin, the offset's
// beside it, seen from different directions.
class ShiftUnit : public ::testing::Test {
 protected:
  Vertex FloorBase() const { return At(d_, options_, Hit(0, {0, 0, 0}, {0, 1, 0}), {0.3, 1, 0.4}); }
  Vertex FloorOffset() const {
    return At(d_, options_, Hit(0, {0.35, 0, -0.2}, {0, 1, 0}), {0.1, 1, 0.5});
  }

  testing::ScratchDir dir_;
  const SceneDescription d_ = Materials(dir_);
  PathOptions options_;
};

// A base bounce at v along the local direction wi (its pdf is v's BSDF's).
BsdfSample Bounce(const Vertex& v, const Vec3& wi) {
  BsdfSample bs;
  bs.wi = Normalize(wi);
  bs.pdf = Bsdf(*v.material, v.albedo).Pdf(v.wo, bs.wi);
  bs.weight = Vec3(1, 1, 1);
  bs.valid = true;
  return bs;
}

// Unit vectors a, b with (w, a, b) orthonormal.
void Tangents(const Vec3& w, Vec3* a, Vec3* b) {
  const Frame f = Frame::FromZ(w);
  *a = f.s;
  *b = f.t;
}

// |d map(w) / dw|: the ratio of the solid angles that `map` sends a small
// patch of directions around the unit vector w to, by central differences
// along two tangents of w.
template <typename F>
double SolidAngleRatio(const Vec3& w, const F& map) {
  constexpr double kH = 1e-5;
  Vec3 a, b;
  Tangents(w, &a, &b);
  const Vec3 da = (map(Normalize(w + a * kH)) - map(Normalize(w - a * kH))) / (2 * kH);
  const Vec3 db = (map(Normalize(w + b * kH)) - map(Normalize(w - b * kH))) / (2 * kH);
  const Vec3 ea = (Normalize(w + a * kH) - Normalize(w - a * kH)) / (2 * kH);
  const Vec3 eb = (Normalize(w + b * kH) - Normalize(w - b * kH)) / (2 * kH);
  return Length(Cross(da, db)) / Length(Cross(ea, eb));
}

TEST(Roulette, FollowsTheBrightestLiveOffset) {
  // Three offsets: dead (brightest, ignored), connected and apart.
  std::array<OffsetPath, 3> o;
  o[0].link = Link::kDead;
  o[0].beta = Vec3(50, 50, 50);
  o[1].link = Link::kConnected;
  o[1].beta = Vec3(0.1, 4, 0.2);
  o[2].link = Link::kApart;
  o[2].beta = Vec3(3, 0.5, 0.5);
  // Through a weight of (1, 0.5, 2): (0.1, 2, 0.4) and (3, 0.25, 1).
  EXPECT_DOUBLE_EQ(OffsetsAhead(o, Vec3(1, 0.5, 2)), 3.0);
  EXPECT_DOUBLE_EQ(OffsetsAhead(o, Vec3(0.1, 1, 0.1)), 4.0);
  o[1].link = o[2].link = Link::kDead;
  EXPECT_EQ(OffsetsAhead(o, Vec3(1, 1, 1)), 0.0);
  EXPECT_EQ(OffsetsAhead({}, Vec3(1, 1, 1)), 0.0);
}

TEST_F(ShiftUnit, ReconnectionJacobianIsTheRatioOfSolidAngles) {
  // The base's next vertex y on a tilted panel above the floor pair,
  // facing down.
  const Vertex v = FloorBase(), u = FloorOffset();
  const Vec3 y(0.2, 1.0, 0.5), ny = Normalize(Vec3(0.3, -1, 0.2));
  const SurfaceHit next = Hit(1, y, ny);
  const Vec3 wi_world = Normalize(y - v.hit.point);
  const BsdfSample bs = Bounce(v, v.frame.ToLocal(wi_world));
  ShiftPlan plan;
  PlanShift(d_, options_, v, bs, wi_world, next, u, &plan);
  ASSERT_EQ(plan.kind, ShiftPlan::Kind::kReconnect);
  EXPECT_TRUE(plan.ok);
  EXPECT_NEAR(Length(plan.wi_world - Normalize(y - u.hit.point)), 0, 1e-12);
  // The shift's mapping: the base's direction from v hits y's plane at p,
  // which u sees in the direction (p - u) / |p - u|.
  auto map = [&](const Vec3& w) {
    const double t = Dot(y - v.hit.point, ny) / Dot(w, ny);
    return Normalize(v.hit.point + w * t - u.hit.point);
  };
  const double numeric = SolidAngleRatio(wi_world, map);
  EXPECT_NEAR(plan.jacobian / numeric, 1, 1e-6) << plan.jacobian << " against " << numeric;
  EXPECT_GT(std::abs(plan.jacobian - 1), 0.1);  // the check is not of the identity
  // The reverse shift (u's path shifted to v) has the inverse Jacobian.
  const Vec3 wi_u = Normalize(y - u.hit.point);
  ShiftPlan back;
  PlanShift(d_, options_, u, Bounce(u, u.frame.ToLocal(wi_u)), wi_u, next, v, &back);
  ASSERT_EQ(back.kind, ShiftPlan::Kind::kReconnect);
  EXPECT_NEAR(back.jacobian * plan.jacobian, 1, 1e-12);
  EXPECT_NEAR(Length(back.wi_world - wi_world), 0, 1e-12);
}

TEST_F(ShiftUnit, ReconnectionOntoTheOtherFaceIsRefusedBothWays) {
  // A panel in the plane x = 0.5; the base reaches y from x < 0.5. An
  // offset on the same side reconnects; one beyond the panel would reach
  // y from behind and is refused, and so is the reverse shift.
  const Vec3 y(0.5, 0.4, 0), ny(1, 0, 0);
  const SurfaceHit next = Hit(1, y, ny);
  const Vertex v = At(d_, options_, Hit(0, {0.2, 0, 0}, {0, 1, 0}), {0, 1, 0.3});
  const Vertex same = At(d_, options_, Hit(0, {0.3, 0, 0.1}, {0, 1, 0}), {0, 1, 0.3});
  const Vertex behind = At(d_, options_, Hit(0, {0.8, 0, 0.1}, {0, 1, 0}), {0, 1, 0.3});
  const Vec3 wi_world = Normalize(y - v.hit.point);
  const BsdfSample bs = Bounce(v, v.frame.ToLocal(wi_world));
  ShiftPlan plan;
  PlanShift(d_, options_, v, bs, wi_world, next, same, &plan);
  EXPECT_EQ(plan.kind, ShiftPlan::Kind::kReconnect);
  PlanShift(d_, options_, v, bs, wi_world, next, behind, &plan);
  EXPECT_EQ(plan.kind, ShiftPlan::Kind::kDie);
  const Vec3 wi_behind = Normalize(y - behind.hit.point);
  PlanShift(d_,
            options_,
            behind,
            Bounce(behind, behind.frame.ToLocal(wi_behind)),
            wi_behind,
            next,
            v,
            &plan);
  EXPECT_EQ(plan.kind, ShiftPlan::Kind::kDie);
}

TEST_F(ShiftUnit, EnvironmentKeepsTheDirection) {
  const Vertex v = FloorBase(), u = FloorOffset();
  const Vec3 wi_world = Normalize(Vec3(0.2, 1, -0.3));
  ShiftPlan plan;
  PlanShift(
      d_, options_, v, Bounce(v, v.frame.ToLocal(wi_world)), wi_world, SurfaceHit{}, u, &plan);
  ASSERT_EQ(plan.kind, ShiftPlan::Kind::kEnvironment);
  EXPECT_EQ(plan.jacobian, 1);
  EXPECT_NEAR(Length(plan.wi_world - wi_world), 0, 1e-15);
}

TEST_F(ShiftUnit, HalfVectorJacobianIsTheRatioOfSolidAnglesAndTheShiftInvertsItself) {
  options_.shift_roughness = 0.5;  // the glossy sphere (alpha 0.2) is smooth
  const Vertex v = At(d_, options_, Hit(2, {2, 1, 0}, {0.1, 1, 0.2}), {0.5, 1, 0.6});
  const Vertex u = At(d_, options_, Hit(2, {2.1, 0.98, 0.1}, {0.3, 1, 0.1}), {0.2, 0.7, 0.9});
  ASSERT_EQ(v.kind, VertexKind::kSmooth);
  const Vec3 wi = Normalize(Vec3(-0.3, -0.2, 1));
  auto shift = [&](const Vertex& from, const Vertex& to, const Vec3& w) {
    ShiftPlan p;
    PlanShift(d_, options_, from, Bounce(from, w), from.frame.FromLocal(w), SurfaceHit{}, to, &p);
    return p;
  };
  const ShiftPlan plan = shift(v, u, wi);
  ASSERT_EQ(plan.kind, ShiftPlan::Kind::kHalfVector);
  const double numeric = SolidAngleRatio(wi, [&](const Vec3& w) { return shift(v, u, w).wi; });
  EXPECT_NEAR(plan.jacobian / numeric, 1, 1e-6) << plan.jacobian << " against " << numeric;
  EXPECT_GT(std::abs(plan.jacobian - 1), 0.05);
  // The pdf and value carry the Jacobian.
  const Bsdf bsdf(*u.material, u.albedo);
  EXPECT_NEAR(plan.pdf, bsdf.Pdf(u.wo, plan.wi) * plan.jacobian, 1e-12 * plan.pdf);
  // Round trip: the offset's direction shifted back is the base's, with the
  // inverse Jacobian.
  const ShiftPlan back = shift(u, v, plan.wi);
  ASSERT_EQ(back.kind, ShiftPlan::Kind::kHalfVector);
  EXPECT_NEAR(Length(back.wi - wi), 0, 1e-12);
  EXPECT_NEAR(back.jacobian * plan.jacobian, 1, 1e-12);
}

TEST_F(ShiftUnit, DeltaAndLambertianCopiesHaveJacobianOne) {
  // Mirror: the offset takes its own reflection.
  const Vertex v = At(d_, options_, Hit(3, {0, 2, 0}, {0, 1, 0}), {0.5, 1, 0.6});
  const Vertex u = At(d_, options_, Hit(3, {0.1, 2, 0.1}, {0, 1, 0}), {-0.2, 0.7, 0.9});
  const Vec3 reflected(-v.wo.x, -v.wo.y, v.wo.z);
  BsdfSample bs = Bsdf(*v.material, v.albedo).DeltaLobe(v.wo, true);
  ASSERT_TRUE(bs.valid && bs.delta);
  ASSERT_NEAR(Length(bs.wi - reflected), 0, 1e-12);
  ShiftPlan plan;
  PlanShift(d_, options_, v, bs, v.frame.FromLocal(bs.wi), SurfaceHit{}, u, &plan);
  ASSERT_EQ(plan.kind, ShiftPlan::Kind::kHalfVector);
  EXPECT_EQ(plan.jacobian, 1);
  EXPECT_NEAR(Length(plan.wi - Vec3(-u.wo.x, -u.wo.y, u.wo.z)), 0, 1e-12);
  // Two Lambertian vertices before a mirror: the same tangent-space
  // direction.
  const Vertex a = FloorBase(), b = FloorOffset();
  const Vec3 wi_world = Normalize(Vec3(0.1, 1, 0.1));
  const SurfaceHit mirror = Hit(3, {0.2, 2, 0.2}, {0, -1, 0});
  PlanShift(d_, options_, a, Bounce(a, a.frame.ToLocal(wi_world)), wi_world, mirror, b, &plan);
  ASSERT_EQ(plan.kind, ShiftPlan::Kind::kHalfVector);
  EXPECT_EQ(plan.jacobian, 1);
  EXPECT_NEAR(Length(plan.wi - a.frame.ToLocal(wi_world)), 0, 1e-12);
}

TEST_F(ShiftUnit, ShiftsBetweenKindsAreRefused) {
  const Vertex diffuse = FloorBase();
  const Vertex mirror = At(d_, options_, Hit(3, {0.1, 2, 0.1}, {0, 1, 0}), {-0.2, 0.7, 0.9});
  const BsdfSample bs = Bsdf(*mirror.material, mirror.albedo).DeltaLobe(mirror.wo, true);
  ShiftPlan plan;
  PlanShift(d_, options_, mirror, bs, mirror.frame.FromLocal(bs.wi), SurfaceHit{}, diffuse, &plan);
  EXPECT_EQ(plan.kind, ShiftPlan::Kind::kDie);
  // A rough base vertex whose next vertex is a mirror, with a mirror offset.
  const Vec3 wi_world = Normalize(Vec3(0.1, 1, 0.1));
  PlanShift(d_,
            options_,
            diffuse,
            Bounce(diffuse, diffuse.frame.ToLocal(wi_world)),
            wi_world,
            Hit(3, {0.2, 2, 0.2}, {0, -1, 0}),
            mirror,
            &plan);
  EXPECT_EQ(plan.kind, ShiftPlan::Kind::kDie);
}

}  // namespace
}  // namespace tgpt
