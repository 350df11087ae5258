#include "render/shift.h"

#include <algorithm>
#include <cmath>

namespace tgpt {

double OffsetsAhead(std::span<const OffsetPath> offsets, const Vec3& weight) {
  double ahead = 0;
  for (const OffsetPath& o : offsets) {
    if (o.link != Link::kDead) ahead = std::max(ahead, (o.beta * weight).MaxComponent());
  }
  return ahead;
}

namespace {

// PlanShift's three cases. Each needs out->kind == kDie on entry and leaves
// it so where the shift is refused (other fields may be partly written); a
// reconnection whose edge is invalid (ok false) keeps kReconnect.

// Reconnection of the offset's vertex u to the base's next vertex.
void PlanReconnection(const Vertex& v,
                      const Vec3& wi_world,
                      const SurfaceHit& next,
                      const Vertex& u,
                      ShiftPlan* out) {
  ShiftPlan& plan = *out;
  const Vec3 to = next.point - u.hit.point, edge = next.point - v.hit.point;
  const double d2y = Dot(to, to), d2x = Dot(edge, edge);
  if (!(d2y > 0)) return;
  plan.wi_world = to / std::sqrt(d2y);
  // Both paths must reach the vertex on the same face. An offset that
  // reaches a two-sided surface from behind (across the contact line of
  // a panel and a floor, say) is another path from there on, but the
  // shared vertex is shaded in the base's frame, where the offset
  // would carry nothing while keeping its light pdf, so the pair's
  // weights would sum to less than one. The refusal is symmetric: the
  // offset's own shift back to the base's pixel is refused too.
  const double side_x = Dot(next.geometric_normal, wi_world);
  const double side_y = Dot(next.geometric_normal, plan.wi_world);
  if (!(side_x * side_y > 0)) return;
  plan.kind = ShiftPlan::Kind::kReconnect;
  const double cos_x = std::abs(side_x), cos_y = std::abs(side_y);
  plan.jacobian = cos_x > 0 ? cos_y * d2x / (cos_x * d2y) : 0;
  plan.wi = u.frame.ToLocal(plan.wi_world);
  plan.ok = plan.jacobian > 0 && plan.wi.z > 0 && Dot(u.ng, plan.wi_world) > 0;
  Segment(u.hit.point, u.ng, next.point, next.geometric_normal, &plan.from, &plan.to);
}

// The base escaped: the offset takes the same direction, Jacobian 1, and
// must escape too. Under a black environment the pair's last segment
// carries nothing whatever the offset meets, and the base path ends: no
// test.
void PlanEnvironment(const SceneDescription& d,
                     const Vec3& wi_world,
                     const Vertex& u,
                     ShiftPlan* out) {
  ShiftPlan& plan = *out;
  if (d.environment.is_black()) return;
  plan.kind = ShiftPlan::Kind::kEnvironment;
  plan.jacobian = 1;
  plan.wi_world = wi_world;
  plan.wi = u.frame.ToLocal(wi_world);
  plan.ok = plan.wi.z > 0 && Dot(u.ng, wi_world) > 0;
  plan.from = RayOrigin(u, wi_world);
  plan.to = plan.from + wi_world * 1e30;
}

// At u, of v's kind (and not v, u and next all rough), a copy of the base's
// direction: in tangent space between two Lambertian vertices, the same
// delta lobe, or the half-vector copy; u's own ray follows it.
void PlanCopy(const Vertex& v, const BsdfSample& bs, const Vertex& u, ShiftPlan* out) {
  ShiftPlan& plan = *out;
  const Bsdf bsdf(*u.material, u.albedo);
  if (v.material->type == MaterialType::kDiffuse && u.material->type == MaterialType::kDiffuse) {
    // Two Lambertian vertices before a non-rough one: copy the direction in
    // tangent space (Jacobian 1). On a plane it is the same world direction,
    // so caustic paths (a floor seen through glass) stay coherent, where a
    // half-vector copy would turn the offset with the view direction.
    plan.wi = bs.wi;
    plan.jacobian = 1;
    plan.pdf = bsdf.Pdf(u.wo, plan.wi);
    plan.value = bsdf.Eval(u.wo, plan.wi) * plan.wi.z;
  } else if (bs.delta) {
    const BsdfSample lobe = bsdf.DeltaLobe(u.wo, bs.wi.z * v.wo.z > 0);
    if (!lobe.valid) return;
    plan.wi = lobe.wi;
    plan.jacobian = 1;
    plan.value = lobe.weight * lobe.pdf;
    plan.pdf = lobe.pdf;
  } else {
    // Half-vector copy in tangent space.
    const Vec3 h = Normalize(v.wo + bs.wi);
    const double oh = Dot(u.wo, h), base_oh = std::abs(Dot(bs.wi, h));
    plan.wi = h * (2 * oh) - u.wo;
    if (oh <= 0 || plan.wi.z <= 0 || !(base_oh > 0)) return;
    plan.jacobian = oh / base_oh;
    plan.pdf = bsdf.Pdf(u.wo, plan.wi) * plan.jacobian;
    plan.value = bsdf.Eval(u.wo, plan.wi) * (plan.wi.z * plan.jacobian);
  }
  plan.wi_world = u.frame.FromLocal(plan.wi);
  if (!(plan.pdf > 0) || !SidesAgree(u, plan.wi, plan.wi_world)) return;
  plan.kind = ShiftPlan::Kind::kHalfVector;
  plan.ray = Ray{RayOrigin(u, plan.wi_world), plan.wi_world};
}

}  // namespace

void PlanShift(const SceneDescription& d,
               const PathOptions& options,
               const Vertex& v,
               const BsdfSample& bs,
               const Vec3& wi_world,
               const SurfaceHit& next,
               const Vertex& u,
               ShiftPlan* out) {
  out->kind = ShiftPlan::Kind::kDie;
  if (v.kind == VertexKind::kRough && u.kind == VertexKind::kRough &&
      KindOf(next, d, options.shift_roughness) == VertexKind::kRough) {
    if (next.hit) {
      PlanReconnection(v, wi_world, next, u, out);
    } else {
      PlanEnvironment(d, wi_world, u, out);
    }
  } else if (v.kind == u.kind) {
    PlanCopy(v, bs, u, out);
  }
}

void FinishShift(const SceneDescription& d,
                 const PathOptions& options,
                 const Vertex& v,
                 const BsdfSample& bs,
                 const SurfaceHit& next,
                 const ShiftPlan& plan,
                 bool unoccluded,
                 const SurfaceHit& hit_y,
                 OffsetPath* o) {
  const Vertex& u = o->vertex;
  switch (plan.kind) {
    case ShiftPlan::Kind::kDie:
      o->link = Link::kDead;
      return;
    case ShiftPlan::Kind::kReconnect:
    case ShiftPlan::Kind::kEnvironment: {
      // A blocked connection keeps its pair (with zero contribution and pdf)
      // so that the light-sampling weights of both paths still see it; it
      // dies at the next fold.
      const bool ok = plan.ok && unoccluded;
      const Bsdf bsdf(*u.material, u.albedo);
      const Vec3 f = ok ? bsdf.Eval(u.wo, plan.wi) : Vec3();
      const double pdf = ok ? bsdf.Pdf(u.wo, plan.wi) : 0;
      o->beta *= f * (plan.wi.z * plan.jacobian / bs.pdf);
      o->seg_pdf = pdf * plan.jacobian;
      o->nee_before = true;
      if (plan.kind == ShiftPlan::Kind::kReconnect) {
        o->previous = u.hit.point;
        o->link = Link::kRecent;
      } else {
        o->link = Link::kConnected;
      }
      return;
    }
    case ShiftPlan::Kind::kHalfVector:
      // One path escaping and the other not has no reverse shift; nor has an
      // offset vertex from which the reverse shift would reconnect.
      if (hit_y.hit != next.hit ||
          (hit_y.hit && v.kind == VertexKind::kRough &&
           KindOf(hit_y, d, options.shift_roughness) == VertexKind::kRough)) {
        o->link = Link::kDead;
        return;
      }
      o->ray = plan.ray;
      o->hit = hit_y;
      o->beta *= plan.value / bs.pdf;
      o->seg_pdf = plan.pdf;
      o->nee_before = u.kind == VertexKind::kRough;
      return;
  }
}

}  // namespace tgpt
