// The vertices of a path as the integrator and the shift see them: a
// surface hit shaded from the direction it is seen from, the kind of
// vertex that decides how an offset path is shifted across it, and the
// origins of the rays that leave it.
//
// Opaque surfaces are two-sided: a vertex's normals are turned to face the
// direction it is seen from (wo). Glass keeps its geometric orientation,
// which tells entering from leaving. Emitters emit from their front face
// only.
#pragma once

#include <algorithm>
#include <cmath>

#include "render/bsdf.h"
#include "render/embree_scene.h"
#include "render/scene.h"

namespace tgpt {

/// The ray offset at p: 1e-4 of its largest coordinate, at least 1e-4.
inline double Epsilon(const Vec3& p) {
  return 1e-4 * std::max(1.0, std::max(std::abs(p.x), std::max(std::abs(p.y), std::abs(p.z))));
}

/// How the hybrid shift treats a vertex: rough vertices (diffuse, glossy
/// with GGX alpha >= the threshold, emitters) are reconnection vertices;
/// smooth (glossy below it) and delta (mirror, glass) vertices are shifted
/// by half-vector copy.
enum class VertexKind { kRough, kSmooth, kDelta };

inline VertexKind KindOf(const Object& object, const Material& material, double threshold) {
  if (object.is_emissive()) return VertexKind::kRough;
  switch (material.type) {
    case MaterialType::kDiffuse:
      return VertexKind::kRough;
    case MaterialType::kGlossy:
      return material.roughness >= threshold ? VertexKind::kRough : VertexKind::kSmooth;
    default:
      return VertexKind::kDelta;
  }
}

/// The kind of the vertex at `hit`; a miss (the environment, reached in a
/// direction) is rough.
inline VertexKind KindOf(const SurfaceHit& hit, const SceneDescription& d, double threshold) {
  if (!hit.hit) return VertexKind::kRough;
  const Object& object = d.objects[size_t(hit.object)];
  return KindOf(object, d.materials[size_t(object.material)], threshold);
}

/// A surface vertex seen from the unit direction wo_world.
struct Vertex {
  SurfaceHit hit;
  const Object* object = nullptr;
  const Material* material = nullptr;
  VertexKind kind = VertexKind::kRough;
  Vec3 albedo;        // the material's at the hit (SurfaceAlbedo)
  Vec3 ng;            // geometric normal, towards wo unless glass
  Frame frame;        // shading frame, its z turned as ng is
  Vec3 wo, wo_world;  // wo in the shading frame, and in the world
  double eps = 0;     // Epsilon(hit.point)
};

/// Sets *out to the vertex at `hit` seen from wo_world (in place: vertices
/// are rebuilt at every bounce of every path).
inline void MakeVertex(const SurfaceHit& hit,
                       const Vec3& wo_world,
                       const SceneDescription& d,
                       double threshold,
                       Vertex* out) {
  Vertex& v = *out;
  v.hit = hit;
  v.object = &d.objects[size_t(hit.object)];
  v.material = &d.materials[size_t(v.object->material)];
  v.kind = KindOf(*v.object, *v.material, threshold);
  v.albedo = SurfaceAlbedo(*v.material, hit.u, hit.v, hit.uv_footprint);
  Vec3 ng = hit.geometric_normal, ns = hit.shading_normal;
  if (v.material->type != MaterialType::kGlass && Dot(ng, wo_world) < 0) {
    ng = -ng;
    ns = -ns;
  }
  v.ng = ng;
  v.frame = Frame::FromZ(ns);
  v.wo_world = wo_world;
  v.wo = v.frame.ToLocal(wo_world);
  v.eps = Epsilon(hit.point);
}

/// Radiance leaving the hit's front face towards the unit direction w.
inline Vec3 Emitted(const SurfaceHit& hit, const SceneDescription& d, const Vec3& w) {
  const Object& object = d.objects[size_t(hit.object)];
  return object.is_emissive() && Dot(hit.geometric_normal, w) > 0 ? object.emission : Vec3();
}

/// The origin of a ray leaving v along w, offset to w's side of the surface.
inline Vec3 RayOrigin(const Vertex& v, const Vec3& w) {
  return v.hit.point + v.ng * (Dot(v.ng, w) > 0 ? v.eps : -v.eps);
}

/// The segment between surface points a and b for a visibility test, each
/// end offset along its normal towards the other.
inline void Segment(
    const Vec3& a, const Vec3& na, const Vec3& b, const Vec3& nb, Vec3* from, Vec3* to) {
  const Vec3 d = b - a;
  *from = a + na * (Dot(na, d) > 0 ? Epsilon(a) : -Epsilon(a));
  *to = b + nb * (Dot(nb, d) < 0 ? Epsilon(b) : -Epsilon(b));
}

/// The base sampler's check that shading normals do not send light through
/// the geometric surface the wrong way: a reflection (wi and wo on one side
/// of the shading frame) stays on wo's side of ng, a refraction crosses.
inline bool SidesAgree(const Vertex& v, const Vec3& wi, const Vec3& wi_world) {
  const double side = Dot(v.ng, wi_world) * Dot(v.ng, v.wo_world);
  return wi.z * v.wo.z > 0 ? side > 0 : side < 0;
}

}  // namespace tgpt
