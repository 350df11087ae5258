#include "render/embree_scene.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include "io/check.h"

namespace tgpt {
namespace {

// Half |(p1 - p0) x (p2 - p0)|: the world area of triangle t of a mesh whose
// world positions are `positions`.
double TriangleArea(const Mesh& mesh, const std::vector<Vec3>& positions, size_t t) {
  const auto& tri = mesh.triangles[t];
  const Vec3& p0 = positions[tri[0]];
  return 0.5 * Length(Cross(positions[tri[1]] - p0, positions[tri[2]] - p0));
}

// The largest |coordinate| of p.
double MaxAbs(const Vec3& p) { return std::max({std::abs(p.x), std::abs(p.y), std::abs(p.z)}); }

// How many moved objects get a box each (EmbreeScene::moved_boxes_); more
// share their union.
constexpr size_t kMaxMovedBoxes = 4;

}  // namespace

// The box of world positions, widened by 1e-4 of its largest coordinate (at
// least 1e-4): more than Embree's float rounding of the triangles and rays.
EmbreeScene::Box EmbreeScene::BoundsOf(const std::vector<Vec3>& positions) {
  const double inf = std::numeric_limits<double>::infinity();
  Box b{{inf, inf, inf}, {-inf, -inf, -inf}};
  double largest = 1;
  for (const Vec3& p : positions) {
    b.lo = {std::min(b.lo.x, p.x), std::min(b.lo.y, p.y), std::min(b.lo.z, p.z)};
    b.hi = {std::max(b.hi.x, p.x), std::max(b.hi.y, p.y), std::max(b.hi.z, p.z)};
    largest = std::max(largest, MaxAbs(p));
  }
  const double margin = 1e-4 * largest;
  b.lo = b.lo - Vec3(margin, margin, margin);
  b.hi = b.hi + Vec3(margin, margin, margin);
  return b;
}

EmbreeScene::~EmbreeScene() {
  if (moved_ != nullptr) rtcReleaseScene(moved_);
  if (scene_ != nullptr) rtcReleaseScene(scene_);
  if (device_ != nullptr) rtcReleaseDevice(device_);
}

Status EmbreeScene::Build(const SceneDescription& scene, double time, const EmbreeScene* since) {
  if (device_ == nullptr) {
    device_ = rtcNewDevice(nullptr);
    if (device_ == nullptr) return Status::Error("embree: cannot create a device");
  }
  if (moved_ != nullptr) rtcReleaseScene(moved_);
  moved_ = nullptr;
  unchanged_.clear();
  moved_boxes_.clear();
  lights_unchanged_ = false;
  if (scene_ != nullptr) rtcReleaseScene(scene_);
  scene_ = rtcNewScene(device_);
  description_ = &scene;
  time_ = time;
  const Camera camera = scene.CameraAt(time);
  pixel_angle_ = camera.PixelAngle();
  camera_position_ = camera.position();
  meshes_.assign(scene.objects.size(), WorldMesh());
  transforms_.resize(scene.objects.size());
  lights_.clear();
  light_cdf_.clear();
  light_total_ = 0;
  light_pdf_of_.assign(scene.objects.size(), {});
  EmitterTriangles emitters;
  for (size_t o = 0; o < scene.objects.size(); ++o) {
    if (Status s = PlaceObject(o); !s.ok()) return s;
    if (Status s = AttachObject(o); !s.ok()) return s;
    if (scene.objects[o].is_emissive()) AddEmitter(o, &emitters);
  }
  AddEnvironment();
  for (size_t k = 0; k < lights_.size(); ++k) {
    const auto [o, t] = lights_[k];
    light_pdf_of_[size_t(o)][size_t(t)] = (emitters.weights[k] / light_total_) / emitters.areas[k];
  }
  rtcCommitScene(scene_);
  const RTCError error = rtcGetDeviceError(device_);
  if (error != RTC_ERROR_NONE) return Errorf("embree: scene build failed (error {})", int(error));
  return since != nullptr ? BuildMoved(*since) : Status::Ok();
}

Status EmbreeScene::BuildMoved(const EmbreeScene& since) {
  // A hit's uv footprint is seen from the camera, so hits are reused only
  // under the same camera; and only between two builds of one description.
  if (since.description_ != description_ || since.transforms_.size() != transforms_.size() ||
      std::memcmp(&since.camera_position_, &camera_position_, sizeof(Vec3)) != 0 ||
      std::memcmp(&since.pixel_angle_, &pixel_angle_, sizeof(double)) != 0) {
    return Status::Ok();
  }
  unchanged_.assign(transforms_.size(), false);
  lights_unchanged_ = since.light_cdf_ == light_cdf_;
  for (size_t o = 0; o < transforms_.size(); ++o) {
    // Bit for bit: equal transforms give bit-identical world meshes.
    unchanged_[o] = std::memcmp(since.transforms_[o].m.data(),
                                transforms_[o].m.data(),
                                sizeof(double) * transforms_[o].m.size()) == 0;
    if (unchanged_[o]) continue;
    if (description_->objects[o].is_emissive()) lights_unchanged_ = false;
    // The same geometry, in a second scene under the same ID (Embree lets a
    // geometry belong to several), so that MakeHit reads its mesh.
    if (moved_ == nullptr) moved_ = rtcNewScene(device_);
    rtcAttachGeometryByID(moved_, rtcGetGeometry(scene_, unsigned(o)), unsigned(o));
    moved_boxes_.push_back(BoundsOf(meshes_[o].positions));
  }
  if (moved_boxes_.size() > kMaxMovedBoxes) {
    Box all = moved_boxes_[0];
    for (const Box& b : moved_boxes_) {
      all.lo = {std::min(all.lo.x, b.lo.x), std::min(all.lo.y, b.lo.y), std::min(all.lo.z, b.lo.z)};
      all.hi = {std::max(all.hi.x, b.hi.x), std::max(all.hi.y, b.hi.y), std::max(all.hi.z, b.hi.z)};
    }
    moved_boxes_.assign(1, all);
  }
  if (moved_ != nullptr) rtcCommitScene(moved_);
  const RTCError error = rtcGetDeviceError(device_);
  if (error != RTC_ERROR_NONE) {
    return Errorf("embree: the moved objects' build failed (error {})", int(error));
  }
  return Status::Ok();
}

Status EmbreeScene::PlaceObject(size_t o) {
  const SceneDescription& scene = *description_;
  const Object& obj = scene.objects[o];
  const Mat4 m = obj.TransformAt(time_);
  const Mat4 inv = m.AffineInverse();
  transforms_[o] = m;
  WorldMesh& wm = meshes_[o];
  wm.mesh = &obj.mesh;
  wm.positions.resize(obj.mesh.positions.size());
  for (size_t v = 0; v < wm.positions.size(); ++v) {
    const Vec3 p = m.Point(obj.mesh.positions[v]);
    if (!(MaxAbs(p) <= kMaxWorldCoordinate)) {
      return Errorf(
          "objects[{}] ('{}') has a vertex at ({}, {}, {}) at time {}, beyond ±{} "
          "(too large to trace in float)",
          o,
          obj.name,
          p.x,
          p.y,
          p.z,
          time_,
          kMaxWorldCoordinate);
    }
    wm.positions[v] = p;
  }
  wm.normals.resize(obj.mesh.normals.size());
  for (size_t v = 0; v < wm.normals.size(); ++v) {
    // Normals transform by the inverse transpose.
    const Vec3& n = obj.mesh.normals[v];
    wm.normals[v] = Normalize({inv(0, 0) * n.x + inv(1, 0) * n.y + inv(2, 0) * n.z,
                               inv(0, 1) * n.x + inv(1, 1) * n.y + inv(2, 1) * n.z,
                               inv(0, 2) * n.x + inv(1, 2) * n.y + inv(2, 2) * n.z});
  }
  wm.face_normals.resize(obj.mesh.triangles.size());
  for (size_t t = 0; t < obj.mesh.triangles.size(); ++t) {
    const auto& tri = obj.mesh.triangles[t];
    const Vec3& p0 = wm.positions[tri[0]];
    wm.face_normals[t] = Normalize(Cross(wm.positions[tri[1]] - p0, wm.positions[tri[2]] - p0));
  }
  // Texture coordinates are read by textures alone (SurfaceAlbedo), so
  // hits on an untextured object skip them and their footprint (a square
  // root and a division per hit).
  const bool textured = scene.materials[size_t(obj.material)].texture != nullptr;
  wm.uv_scale.assign(textured && !obj.mesh.uvs.empty() ? obj.mesh.triangles.size() : 0, 0.0);
  for (size_t t = 0; t < wm.uv_scale.size(); ++t) {
    const auto& tri = obj.mesh.triangles[t];
    const auto& a = obj.mesh.uvs[tri[0]];
    const auto& b = obj.mesh.uvs[tri[1]];
    const auto& c = obj.mesh.uvs[tri[2]];
    const double uv_area =
        0.5 * std::abs((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
    const double area = TriangleArea(*wm.mesh, wm.positions, t);
    wm.uv_scale[t] = area > 0 ? std::sqrt(uv_area / area) : 0.0;
  }
  return Status::Ok();
}

Status EmbreeScene::AttachObject(size_t o) {
  const WorldMesh& wm = meshes_[o];
  const auto& triangles = wm.mesh->triangles;
  RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
  float* vb = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), wm.positions.size()));
  unsigned* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), triangles.size()));
  if (vb == nullptr || ib == nullptr) {
    rtcReleaseGeometry(geom);
    return Errorf("embree: out of memory for object '{}'", description_->objects[o].name);
  }
  for (size_t v = 0; v < wm.positions.size(); ++v) {
    vb[3 * v] = float(wm.positions[v].x), vb[3 * v + 1] = float(wm.positions[v].y),
           vb[3 * v + 2] = float(wm.positions[v].z);
  }
  for (size_t t = 0; t < triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) ib[3 * t + size_t(k)] = triangles[t][size_t(k)];
  }
  rtcCommitGeometry(geom);
  rtcAttachGeometryByID(scene_, geom, unsigned(o));
  rtcReleaseGeometry(geom);
  return Status::Ok();
}

void EmbreeScene::AddEmitter(size_t o, EmitterTriangles* emitters) {
  const WorldMesh& wm = meshes_[o];
  const double max_emission = description_->objects[o].emission.MaxComponent();
  light_pdf_of_[o].assign(wm.mesh->triangles.size(), 0.0);
  for (size_t t = 0; t < wm.mesh->triangles.size(); ++t) {
    const double area = TriangleArea(*wm.mesh, wm.positions, t);
    if (!(area > 0)) continue;
    const double weight = area * max_emission;
    light_total_ += weight;
    lights_.push_back({int(o), int(t)});
    light_cdf_.push_back(light_total_);
    emitters->weights.push_back(weight);
    emitters->areas.push_back(area);
  }
}

void EmbreeScene::AddEnvironment() {
  const SceneDescription& scene = *description_;
  // The environment map joins the lights by its power into the scene, as
  // pbrt-v4 counts it: the flux 4π² R² L̄ through a sphere of radius R
  // about the scene (SceneDescription::BoundingRadius, the same in every
  // frame), against an area light's π A L (the common π dropped, as in AddEmitter),
  // L̄ its mean largest channel. Its probability is what the cumulative sum
  // gives it, so that a weight below the sum's rounding is never chosen.
  environment_probability_ = 0;
  if (!scene.environment.is_sampled()) return;
  const double r = scene.BoundingRadius();
  const double weight = 4 * std::numbers::pi * r * r * scene.environment.MeanMaxRadiance();
  if (weight > 0 && std::isfinite(weight)) {
    const double before = light_total_;
    light_total_ += weight;
    light_cdf_.push_back(light_total_);
    environment_probability_ = (light_total_ - before) / light_total_;
  }
}

SurfaceHit EmbreeScene::MakeHit(unsigned geom, unsigned prim, float uf, float vf, float t) const {
  const double u = uf, v = vf;
  SurfaceHit h;
  if (geom == RTC_INVALID_GEOMETRY_ID) return h;
  h.hit = true;
  h.t = t;
  h.object = int(geom);
  h.triangle = int(prim);
  const WorldMesh& wm = meshes_[size_t(h.object)];
  const auto& tri = wm.mesh->triangles[size_t(h.triangle)];
  const Vec3& p0 = wm.positions[tri[0]];
  const Vec3& p1 = wm.positions[tri[1]];
  const Vec3& p2 = wm.positions[tri[2]];
  // The hit point from barycentrics (more precise than origin + t d).
  h.point = p0 * (1 - u - v) + p1 * u + p2 * v;
  h.geometric_normal = wm.face_normals[size_t(h.triangle)];
  if (!wm.normals.empty()) {
    h.shading_normal = Normalize(wm.normals[tri[0]] * (1 - u - v) + wm.normals[tri[1]] * u +
                                 wm.normals[tri[2]] * v);
    if (Dot(h.shading_normal, h.geometric_normal) < 0) h.shading_normal = -h.shading_normal;
  } else {
    h.shading_normal = h.geometric_normal;
  }
  if (!wm.uv_scale.empty()) {
    const auto& uvs = wm.mesh->uvs;
    h.u = uvs[tri[0]][0] * (1 - u - v) + uvs[tri[1]][0] * u + uvs[tri[2]][0] * v;
    h.v = uvs[tri[0]][1] * (1 - u - v) + uvs[tri[1]][1] * u + uvs[tri[2]][1] * v;
    // At grazing incidence the cone's trace stretches as 1 / |cos|; held at
    // 20 times the width, past which the top levels are a flat mean anyway.
    const Vec3 view = h.point - camera_position_;
    const double distance = Length(view);
    const double cosine =
        distance > 0 ? std::max(0.05, std::abs(Dot(h.geometric_normal, view)) / distance) : 1.0;
    h.uv_footprint = distance * pixel_angle_ / cosine * wm.uv_scale[size_t(h.triangle)];
  }
  return h;
}

SurfaceHit EmbreeScene::Intersect(const Ray& ray, double t_max) const {
  return IntersectIn(scene_, ray, t_max);
}

SurfaceHit EmbreeScene::IntersectMoved(const Ray& ray, double t_max, int* queries) const {
  if (moved_ == nullptr || MissesMovedBoxes(ray.origin, ray.direction, std::min(t_max, 1e30))) {
    return SurfaceHit();
  }
  ++*queries;
  return IntersectIn(moved_, ray, t_max);
}

bool EmbreeScene::MissesMovedBoxes(const Vec3& origin, const Vec3& direction, double t_max) const {
  // The slab test of each box against the ray's [0, t_max], each box widened
  // further by 1e-4 of the origin's largest coordinate: Embree's float ray
  // is off by about 6e-8 of |origin| + t, and where it meets a box t is at
  // most the origin's distance plus the box's own coordinates, which
  // BoundsOf's margin covers. A zero direction component gives an infinite
  // inverse: outside that slab both bounds are infinite of one sign (a
  // miss). An origin exactly on a widened face gives one NaN bound (0 *
  // inf); std::min and std::max then take the other bound, which is
  // infinite, so the slab constrains nothing or reports a miss. A miss is
  // right there: the ray runs in the face's plane, at least the margin
  // away from the geometry inside.
  const double o[3] = {origin.x, origin.y, origin.z};
  const double inv[3] = {1 / direction.x, 1 / direction.y, 1 / direction.z};
  const double widen = 1e-4 * MaxAbs(origin);
  for (const Box& b : moved_boxes_) {
    const double lo[3] = {b.lo.x, b.lo.y, b.lo.z}, hi[3] = {b.hi.x, b.hi.y, b.hi.z};
    double t0 = 0, t1 = t_max;
    for (int k = 0; k < 3; ++k) {
      const double a = (lo[k] - widen - o[k]) * inv[k], c = (hi[k] + widen - o[k]) * inv[k];
      t0 = std::max(t0, std::min(a, c));
      t1 = std::min(t1, std::max(a, c));
    }
    if (t0 <= t1) return false;
  }
  return true;
}

bool EmbreeScene::Visible(const Vec3& from, const Vec3& to) const {
  return VisibleIn(scene_, from, to);
}

bool EmbreeScene::VisibleAmongMoved(const Vec3& from, const Vec3& to, int* queries) const {
  if (moved_ == nullptr || MissesMovedBoxes(from, to - from, 1.0)) return true;
  ++*queries;
  return VisibleIn(moved_, from, to);
}

SurfaceHit EmbreeScene::IntersectIn(RTCScene scene, const Ray& ray, double t_max) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  rh.ray.org_x = float(ray.origin.x), rh.ray.org_y = float(ray.origin.y),
  rh.ray.org_z = float(ray.origin.z);
  rh.ray.dir_x = float(ray.direction.x), rh.ray.dir_y = float(ray.direction.y),
  rh.ray.dir_z = float(ray.direction.z);
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = float(std::min(t_max, 1e30));
  rh.ray.mask = ~0u;
  rh.ray.flags = 0;
  rh.ray.time = 0.0f;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene, &context, &rh);
  return MakeHit(rh.hit.geomID, rh.hit.primID, rh.hit.u, rh.hit.v, rh.ray.tfar);
}

bool EmbreeScene::VisibleIn(RTCScene scene, const Vec3& from, const Vec3& to) {
  const Vec3 d = to - from;
  const double dist = Length(d);
  if (!(dist > 0)) return true;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay r;
  r.org_x = float(from.x), r.org_y = float(from.y), r.org_z = float(from.z);
  r.dir_x = float(d.x / dist), r.dir_y = float(d.y / dist), r.dir_z = float(d.z / dist);
  r.tnear = 0.0f;
  r.tfar = float(dist * (1.0 - 1e-4));
  r.mask = ~0u;
  r.flags = 0;
  r.time = 0.0f;
  rtcOccluded1(scene, &context, &r);
  return r.tfar >= 0.0f;
}

namespace {

// Embree's packet types and calls for a packet width.
template <size_t N>
struct PacketApi;
template <>
struct PacketApi<4> {
  using RayHit = RTCRayHit4;
  using Ray = RTCRay4;
  static void Intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* rh) {
    rtcIntersect4(valid, s, c, rh);
  }
  static void Occluded(const int* valid, RTCScene s, RTCIntersectContext* c, Ray* r) {
    rtcOccluded4(valid, s, c, r);
  }
};
template <>
struct PacketApi<8> {
  using RayHit = RTCRayHit8;
  using Ray = RTCRay8;
  static void Intersect(const int* valid, RTCScene s, RTCIntersectContext* c, RayHit* rh) {
    rtcIntersect8(valid, s, c, rh);
  }
  static void Occluded(const int* valid, RTCScene s, RTCIntersectContext* c, Ray* r) {
    rtcOccluded8(valid, s, c, r);
  }
};

}  // namespace

// Traces the first N lanes as one packet; the callers ensure that no lane
// beyond them is active.
template <size_t N>
void EmbreeScene::IntersectN(std::span<const Ray> rays,
                             std::span<const bool> active,
                             std::span<SurfaceHit> hits) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(4 * N) typename PacketApi<N>::RayHit rh;
  alignas(4 * N) int valid[N];
  for (size_t k = 0; k < N; ++k) {
    const Ray r = k < rays.size() ? rays[k] : Ray{};
    valid[k] = k < rays.size() && active[k] ? -1 : 0;
    rh.ray.org_x[k] = float(r.origin.x), rh.ray.org_y[k] = float(r.origin.y),
    rh.ray.org_z[k] = float(r.origin.z);
    rh.ray.dir_x[k] = float(r.direction.x), rh.ray.dir_y[k] = float(r.direction.y),
    rh.ray.dir_z[k] = float(r.direction.z);
    rh.ray.tnear[k] = 0.0f;
    rh.ray.tfar[k] = 1e30f;
    rh.ray.mask[k] = ~0u;
    rh.ray.flags[k] = 0;
    rh.ray.time[k] = 0.0f;
    rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
  }
  PacketApi<N>::Intersect(valid, scene_, &context, &rh);
  for (size_t k = 0; k < rays.size(); ++k) {
    hits[k] =
        k < N && valid[k] != 0
            ? MakeHit(rh.hit.geomID[k], rh.hit.primID[k], rh.hit.u[k], rh.hit.v[k], rh.ray.tfar[k])
            : SurfaceHit();
  }
}

template <size_t N>
void EmbreeScene::VisibleN(std::span<const Vec3> from,
                           std::span<const Vec3> to,
                           std::span<const bool> active,
                           std::span<bool> visible) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  alignas(4 * N) typename PacketApi<N>::Ray r;
  alignas(4 * N) int valid[N];
  std::array<bool, N> traced{};
  for (size_t k = 0; k < N; ++k) {
    const bool lane = k < from.size() && active[k];
    const Vec3 a = lane ? from[k] : Vec3(), d = lane ? to[k] - a : Vec3();
    const double dist = Length(d);
    traced[k] = lane && dist > 0;
    valid[k] = traced[k] ? -1 : 0;
    const double inv = dist > 0 ? 1.0 / dist : 0.0;
    r.org_x[k] = float(a.x), r.org_y[k] = float(a.y), r.org_z[k] = float(a.z);
    r.dir_x[k] = float(d.x * inv), r.dir_y[k] = float(d.y * inv), r.dir_z[k] = float(d.z * inv);
    r.tnear[k] = 0.0f;
    r.tfar[k] = float(dist * (1.0 - 1e-4));
    r.mask[k] = ~0u;
    r.flags[k] = 0;
    r.time[k] = 0.0f;
  }
  PacketApi<N>::Occluded(valid, scene_, &context, &r);
  // A zero-length segment is visible, as in Visible.
  for (size_t k = 0; k < from.size(); ++k) {
    visible[k] = k < N && active[k] && (!traced[k] || r.tfar[k] >= 0.0f);
  }
}

namespace {

// The number of active lanes, and one past the last of them.
std::pair<size_t, size_t> ActiveLanes(std::span<const bool> active) {
  TGPT_CHECK(active.size() <= EmbreeScene::kMaxPacket) << "a packet of " << active.size();
  size_t count = 0, end = 0;
  for (size_t k = 0; k < active.size(); ++k) {
    if (active[k]) ++count, end = k + 1;
  }
  return {count, end};
}

}  // namespace

void EmbreeScene::IntersectPacket(std::span<const Ray> rays,
                                  std::span<const bool> active,
                                  std::span<SurfaceHit> hits) const {
  const auto [count, end] = ActiveLanes(active);
  if (count <= 1) {
    for (size_t k = 0; k < rays.size(); ++k)
      hits[k] = active[k] ? Intersect(rays[k]) : SurfaceHit();
  } else if (end <= 4) {
    IntersectN<4>(rays, active, hits);
  } else {
    IntersectN<8>(rays, active, hits);
  }
}

void EmbreeScene::VisiblePacket(std::span<const Vec3> from,
                                std::span<const Vec3> to,
                                std::span<const bool> active,
                                std::span<bool> visible) const {
  const auto [count, end] = ActiveLanes(active);
  if (count <= 1) {
    for (size_t k = 0; k < from.size(); ++k) visible[k] = active[k] && Visible(from[k], to[k]);
  } else if (end <= 4) {
    VisibleN<4>(from, to, active, visible);
  } else {
    VisibleN<8>(from, to, active, visible);
  }
}

LightSample EmbreeScene::SampleLight(double u0, double u1, double u2) const {
  LightSample s;
  if (light_cdf_.empty()) return s;
  const double target = u0 * light_total_;
  const size_t i =
      size_t(std::lower_bound(light_cdf_.begin(), light_cdf_.end(), target) - light_cdf_.begin());
  if (environment_probability_ > 0 && i + 1 >= light_cdf_.size()) {
    // The environment, the last entry: a direction, its density per unit
    // solid angle, the "normal" facing back along it (so cos at the light is 1).
    const EnvironmentSample e = description_->environment.Sample(u1, u2);
    s.at_infinity = true;
    s.normal = -e.direction;
    s.point = e.direction;
    s.emission = e.radiance;
    s.pdf_area = e.pdf * environment_probability_;
    return s;
  }
  const size_t k = std::min(i, lights_.size() - 1);
  const auto [o, t] = lights_[k];
  const WorldMesh& wm = meshes_[size_t(o)];
  const auto& tri = wm.mesh->triangles[size_t(t)];
  // Uniform on the triangle.
  const double su = std::sqrt(u1);
  const double b0 = 1 - su, b1 = u2 * su;
  s.point =
      wm.positions[tri[0]] * b0 + wm.positions[tri[1]] * b1 + wm.positions[tri[2]] * (1 - b0 - b1);
  s.normal = wm.face_normals[size_t(t)];
  s.emission = description_->objects[size_t(o)].emission;
  s.pdf_area = light_pdf_of_[size_t(o)][size_t(t)];
  return s;
}

double EmbreeScene::EnvironmentPdf(const Vec3& direction) const {
  return environment_probability_ > 0
             ? description_->environment.Pdf(direction) * environment_probability_
             : 0.0;
}

double EmbreeScene::LightPdfArea(int object, int triangle) const {
  const auto& pdfs = light_pdf_of_[size_t(object)];
  return pdfs.empty() ? 0.0 : pdfs[size_t(triangle)];
}

}  // namespace tgpt
