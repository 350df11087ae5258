#include "render/integrator.h"

#include <algorithm>
#include <array>

#include "render/bsdf.h"

namespace tgpt {
namespace {

double Epsilon(const Vec3& p) {
  return 1e-4 * std::max(1.0, std::max(std::abs(p.x), std::max(std::abs(p.y), std::abs(p.z))));
}

double Sq(double x) { return x * x; }

double PowerHeuristic(double a, double b) { return a > 0 ? a * a / (a * a + b * b) : 0; }

enum class VertexKind { kRough, kSmooth, kDelta };

VertexKind KindOf(const Object& object, const Material& material, double threshold) {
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

VertexKind KindOf(const SurfaceHit& hit, const SceneDescription& d, double threshold) {
  if (!hit.hit) return VertexKind::kRough;  // the environment, reached in a direction
  const Object& object = d.objects[size_t(hit.object)];
  return KindOf(object, d.materials[size_t(object.material)], threshold);
}

// A surface vertex seen from the unit direction wo_world. Opaque surfaces
// are two-sided: their normals are flipped to face wo.
struct Vertex {
  SurfaceHit hit;
  const Object* object = nullptr;
  const Material* material = nullptr;
  VertexKind kind = VertexKind::kRough;
  Vec3 ng;            // geometric normal
  Frame frame;        // shading frame
  Vec3 wo, wo_world;  // wo in the shading frame, and in the world
  double eps = 0;
};

// Sets *out to the vertex at `hit` (in place: vertices are rebuilt at
// every bounce of every path).
void MakeVertex(const SurfaceHit& hit,
                const Vec3& wo_world,
                const SceneDescription& d,
                double threshold,
                Vertex* out) {
  Vertex& v = *out;
  v.hit = hit;
  v.object = &d.objects[size_t(hit.object)];
  v.material = &d.materials[size_t(v.object->material)];
  v.kind = KindOf(*v.object, *v.material, threshold);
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

// Radiance leaving the hit's front face (emitters are one-sided) towards the unit direction w.
Vec3 Emitted(const SurfaceHit& hit, const SceneDescription& d, const Vec3& w) {
  const Object& object = d.objects[size_t(hit.object)];
  return object.is_emissive() && Dot(hit.geometric_normal, w) > 0 ? object.emission : Vec3();
}

// The origin of a ray leaving v along w, offset to w's side of the surface.
Vec3 RayOrigin(const Vertex& v, const Vec3& w) {
  return v.hit.point + v.ng * (Dot(v.ng, w) > 0 ? v.eps : -v.eps);
}

// The segment between surface points a and b for a visibility test, each
// end offset along its normal towards the other.
void Segment(const Vec3& a, const Vec3& na, const Vec3& b, const Vec3& nb, Vec3* from, Vec3* to) {
  const Vec3 d = b - a;
  *from = a + na * (Dot(na, d) > 0 ? Epsilon(a) : -Epsilon(a));
  *to = b + nb * (Dot(nb, d) < 0 ? Epsilon(b) : -Epsilon(b));
}

// The base sampler's check that shading normals do not send light through
// the geometric surface the wrong way: a reflection stays on wo's side, a
// refraction crosses.
bool SidesAgree(const Vertex& v, const Vec3& wi, const Vec3& wi_world) {
  const double side = Dot(v.ng, wi_world) * Dot(v.ng, v.wo_world);
  return wi.z * v.wo.z > 0 ? side > 0 : side < 0;
}

// How an offset path relates to its base path.
enum class Link {
  kDead,       // no offset path: the base's contributions are unpaired
  kApart,      // at its own vertex (before reconnection)
  kRecent,     // reconnected: shares the base's vertex, not its incoming direction
  kConnected,  // shares the base's vertex and incoming direction
};

struct OffsetPath {
  Link link = Link::kDead;
  Ray ray;
  SurfaceHit hit;  // while apart: the offset's vertex
  Vertex vertex;   // while apart: the same, shaded
  // f(offset prefix) |J| / p(base prefix), with the base's Russian roulette.
  Vec3 beta{1, 1, 1};
  // p(offset prefix) |J| / p(base prefix) up to the segment into the current vertex.
  double ratio = 1;
  // The offset's pdf of the segment into the current vertex, in the base's measure.
  double seg_pdf = 1;
  bool nee_before = false;  // whether next-event estimation ran at the offset's previous vertex
  Vec3 previous;            // while recently connected: the offset's previous vertex
  Vec3 gradient;

  // Starts the offset path along its camera ray. The fields not set here
  // are written before they are read (hit by the camera packet).
  void Begin(const Ray& camera_ray) {
    link = Link::kApart;
    ray = camera_ray;
    beta = Vec3(1, 1, 1);
    ratio = 1;
    seg_pdf = 1;
    nee_before = false;
    gradient = Vec3();
  }
};

// The shift of an apart offset path across one bounce of the base, in two
// halves around the ray it needs, so that the rays of all offsets of a base
// path are traced as one packet.
struct ShiftPlan {
  enum class Kind { kDie, kReconnect, kEnvironment, kHalfVector };
  Kind kind = Kind::kDie;
  Vec3 wi, wi_world;  // the offset's new direction, local and world
  double jacobian = 1;
  bool ok = false;  // reconnection: the edge is valid before its visibility test
  Vec3 value;       // half-vector copy: f cos |J| of the new segment
  double pdf = 0;   // half-vector copy: its pdf |J|
  Vec3 from, to;    // reconnection and environment: the visibility segment
  Ray ray;          // half-vector copy: the ray to trace
};

// Plans the shift of offset vertex u across the base's bounce from v along
// bs (wi_world) to `next` (the base's next vertex, or a miss). `next` is
// read only when v is rough. Writes *out in place (it is hot): the fields
// its kind does not use keep their old values.
void PlanShift(const SceneDescription& d,
               const PathOptions& options,
               const Vertex& v,
               const BsdfSample& bs,
               const Vec3& wi_world,
               const SurfaceHit& next,
               const Vertex& u,
               ShiftPlan* out) {
  ShiftPlan& plan = *out;
  plan.kind = ShiftPlan::Kind::kDie;
  if (v.kind == VertexKind::kRough && u.kind == VertexKind::kRough &&
      KindOf(next, d, options.shift_roughness) == VertexKind::kRough) {
    if (next.hit) {
      // Reconnection to the base's next vertex.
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
    } else {
      // The environment: the same direction, Jacobian 1, if the offset
      // escapes too. Under a black environment the pair's last segment
      // carries nothing whatever the offset meets, and the base path ends:
      // no test.
      if (!(d.environment.MaxComponent() > 0)) return;
      plan.kind = ShiftPlan::Kind::kEnvironment;
      plan.jacobian = 1;
      plan.wi_world = wi_world;
      plan.wi = u.frame.ToLocal(wi_world);
      plan.ok = plan.wi.z > 0 && Dot(u.ng, wi_world) > 0;
      plan.from = RayOrigin(u, wi_world);
      plan.to = plan.from + wi_world * 1e30;
    }
    return;
  }
  if (v.kind != u.kind) return;
  const Bsdf bsdf(*u.material);
  if (v.material->type == MaterialType::kDiffuse && u.material->type == MaterialType::kDiffuse) {
    // Two Lambertian vertices before a non-rough one: copy the direction in
    // tangent space (Jacobian 1). On a plane it is the same world direction,
    // so caustic paths (a floor seen through glass) stay coherent, where a
    // half-vector copy would turn the offset with the view direction.
    plan.wi = bs.wi;
    plan.pdf = bsdf.Pdf(u.wo, plan.wi);
    plan.value = bsdf.Eval(u.wo, plan.wi) * plan.wi.z;
  } else if (bs.delta) {
    const BsdfSample lobe = bsdf.DeltaLobe(u.wo, bs.wi.z * v.wo.z > 0);
    if (!lobe.valid) return;
    plan.wi = lobe.wi;
    plan.value = lobe.weight * lobe.pdf;
    plan.pdf = lobe.pdf;
  } else {
    // Half-vector copy in tangent space.
    const Vec3 h = Normalize(v.wo + bs.wi);
    const double oh = Dot(u.wo, h), base_oh = std::abs(Dot(bs.wi, h));
    plan.wi = h * (2 * oh) - u.wo;
    if (oh <= 0 || plan.wi.z <= 0 || !(base_oh > 0)) return;
    const double jacobian = oh / base_oh;
    plan.pdf = bsdf.Pdf(u.wo, plan.wi) * jacobian;
    plan.value = bsdf.Eval(u.wo, plan.wi) * (plan.wi.z * jacobian);
  }
  plan.wi_world = u.frame.FromLocal(plan.wi);
  if (!(plan.pdf > 0) || !SidesAgree(u, plan.wi, plan.wi_world)) return;
  plan.kind = ShiftPlan::Kind::kHalfVector;
  plan.ray = Ray{RayOrigin(u, plan.wi_world), plan.wi_world};
}

// Applies a planned shift, given the result of its ray: for a reconnection
// or the environment whether the segment is unoccluded, for a half-vector
// copy what the ray hit.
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
      const Bsdf bsdf(*u.material);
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

// Next-event estimation's light sample at the base's rough vertex v of a
// bounce, and the base's connection to it, short of its shadow ray.
struct LightConnection {
  LightSample ls;
  Vec3 wi_world, wi;  // towards the light point, world and local
  Vec3 f;             // the BSDF value, 0 unless `above`
  double d2 = 0, cos_z = 0;
  bool above = false;  // on the side of wo's hemisphere, geometric and shading
};

LightConnection ConnectToLight(const EmbreeScene& scene,
                               const PathSampler& sampler,
                               int bounce,
                               const Vertex& v) {
  LightConnection c;
  c.ls = scene.SampleLight(sampler.Get(BounceDimension(bounce, 0)),
                           sampler.Get(BounceDimension(bounce, 1)),
                           sampler.Get(BounceDimension(bounce, 2)));
  if (!(c.ls.pdf_area > 0)) return c;
  const Vec3 to = c.ls.point - v.hit.point;
  c.d2 = Dot(to, to);
  c.wi_world = to / std::sqrt(c.d2);
  c.cos_z = -Dot(c.ls.normal, c.wi_world);
  c.wi = v.frame.ToLocal(c.wi_world);
  c.above = c.wi.z > 0 && Dot(v.ng, c.wi_world) > 0;
  if (c.above) c.f = Bsdf(*v.material).Eval(v.wo, c.wi);
  return c;
}

// Packets of rays: lane j < kMaxOffsets for offset j, lane kBase for the base path.
constexpr size_t kBase = kMaxOffsets, kLanes = kMaxOffsets + 1;
static_assert(kLanes <= EmbreeScene::kMaxPacket);

// The next bounce's light connection of the base path, when its shadow ray
// rode in this bounce's packet of reconnection rays.
struct EarlyLight {
  bool ready = false;
  bool unoccluded = false;  // false too when its ray was not traced
  LightConnection connection;
  Vertex vertex;
};

}  // namespace

struct PathScratch::State {
  std::array<OffsetPath, kMaxOffsets> off;
  std::array<ShiftPlan, kMaxOffsets> plans;
  std::array<Ray, kLanes> rays;
  std::array<SurfaceHit, kLanes> hits;
  std::array<Vec3, kLanes> seg_from, seg_to;
  Vertex v;  // the base's vertex
  EarlyLight early;
};

PathScratch::PathScratch() : state_(std::make_unique<State>()) {}
PathScratch::~PathScratch() = default;

PathResult TraceGradientPaths(const EmbreeScene& scene,
                              const SceneDescription& d,
                              const Camera& camera,
                              double px,
                              double py,
                              std::span<const FilmOffset> offsets,
                              const PathSampler& sampler,
                              const PathOptions& options,
                              std::span<Vec3> gradients,
                              PathScratch& scratch) {
  PathResult result;
  const size_t n = std::min(offsets.size(), size_t(kMaxOffsets));
  // Every part of the scratch is written before it is read, except the
  // offsets' accumulators and the early light connection, reset here.
  PathScratch::State& s = scratch.state();
  auto& off = s.off;
  auto& rays = s.rays;
  auto& hits = s.hits;
  auto &seg_from = s.seg_from, &seg_to = s.seg_to;
  auto& plans = s.plans;
  Vertex& v = s.v;
  EarlyLight& early = s.early;
  early.ready = false;
  early.unoccluded = false;
  std::array<bool, kLanes> active{}, unoccluded{};
  auto count = [](const std::array<bool, kLanes>& a) {
    return int(std::count(a.begin(), a.end(), true));
  };
  for (size_t j = 0; j < n; ++j) {
    rays[j] = camera.GenerateRay(px + offsets[j].dx, py + offsets[j].dy);
    off[j].Begin(rays[j]);
    active[j] = true;
  }
  Ray ray = rays[kBase] = camera.GenerateRay(px, py);
  active[kBase] = true;
  scene.IntersectPacket(rays, active, hits);
  result.rays = count(active);
  SurfaceHit hit = hits[kBase];
  for (size_t j = 0; j < n; ++j) off[j].hit = hits[j];
  const double threshold = options.shift_roughness;
  Vec3 beta(1, 1, 1);
  double seg_pdf = 1;  // the base's pdf of the segment into the current vertex (the camera's: 1)
  bool nee_before = false;
  Vec3 previous = ray.origin;
  for (int bounce = 0; bounce < options.max_depth; ++bounce) {
    // Emission at the vertex (or the environment), and the solid-angle pdf
    // with which next-event estimation at the previous vertex finds it.
    Vec3 le;
    double light_pdf = 0;
    if (hit.hit) {
      MakeVertex(hit, -ray.direction, d, threshold, &v);
      if (bounce == 0) {
        result.hit = true;
        result.albedo = Bsdf(*v.material).Albedo();
        result.normal = hit.shading_normal;
      }
      le = Emitted(hit, d, v.wo_world);
      if (v.object->is_emissive() && bounce > 0) {
        const Vec3 e = hit.point - previous;
        const double cos = std::abs(Dot(hit.geometric_normal, ray.direction));
        light_pdf = cos > 0 ? scene.LightPdfArea(hit.object, hit.triangle) * Dot(e, e) / cos : 0;
      }
    } else {
      le = d.environment;  // reached by BSDF sampling only
    }
    const double lx = nee_before ? light_pdf : 0;
    const double alone = lx > 0 ? PowerHeuristic(seg_pdf, lx) : 1.0;
    result.radiance += beta * le * alone;
    if (bounce == 0) result.emitted = le;
    // The very-direct split keeps light seen directly out of the gradients
    // (the reconstruction then solves for radiance - emitted and adds it back).
    const bool in_gradients = bounce > 0 || !options.very_direct;
    for (size_t j = 0; j < n && in_gradients; ++j) {
      OffsetPath& o = off[j];
      if (o.link == Link::kDead) {
        o.gradient += beta * le * -alone;
        continue;
      }
      Vec3 le_y;
      double ly = 0;
      if (o.link == Link::kConnected) {
        le_y = le;
        ly = lx;
      } else if (o.link == Link::kRecent) {
        le_y = Emitted(hit, d, Normalize(o.previous - hit.point));
        ly = o.nee_before ? light_pdf : 0;
      } else {
        le_y = o.hit.hit ? Emitted(o.hit, d, -o.ray.direction) : d.environment;
      }
      const double w =
          Sq(seg_pdf) / (Sq(seg_pdf) + Sq(lx) + Sq(o.ratio) * (Sq(o.seg_pdf) + Sq(ly)));
      o.gradient += (o.beta * le_y - beta * le) * w;
    }
    if (!hit.hit || bounce + 1 >= options.max_depth) break;
    // Fold the segment into the current vertex into the offsets' pdf ratios.
    bool any_offset = false;
    for (size_t j = 0; j < n; ++j) {
      OffsetPath& o = off[j];
      if (o.link == Link::kDead) continue;
      o.ratio *= o.seg_pdf / seg_pdf;
      if (!(o.ratio > 0) || (o.link == Link::kApart && !o.hit.hit)) {
        o.link = Link::kDead;
        continue;
      }
      if (o.link == Link::kApart) MakeVertex(o.hit, -o.ray.direction, d, threshold, &o.vertex);
      any_offset = true;
    }
    const Bsdf bsdf(*v.material);
    // Next-event estimation, at rough vertices. The weights are in area
    // measure at the light point.
    const bool nee = v.kind == VertexKind::kRough && scene.has_lights();
    if (nee) {
      const bool was_early = early.ready;
      early.ready = false;
      const LightConnection& c =
          was_early ? early.connection
                    : (early.connection = ConnectToLight(scene, sampler, bounce, v));
      const LightSample& ls = c.ls;
      const double l = ls.pdf_area;
      if (l > 0) {
        const double d2 = c.d2, cos_z = c.cos_z;
        const Vec3 &wi = c.wi, &f = c.f;
        // The base's shadow ray, and those of the apart offsets at rough
        // vertices (they reconnect to the light point), as one packet. (A
        // shadow ray traced early did not know whether offsets survive; if
        // none does and f cos_z is 0, its result multiplies 0.)
        active[kBase] =
            !was_early && c.above && (any_offset || (cos_z > 0 && f.MaxComponent() > 0));
        if (active[kBase]) {
          Segment(hit.point, v.ng, ls.point, ls.normal, &seg_from[kBase], &seg_to[kBase]);
        }
        std::array<Vec3, kMaxOffsets> wi_y;
        for (size_t j = 0; j < n; ++j) {
          const OffsetPath& o = off[j];
          active[j] = false;
          if (o.link != Link::kApart || o.vertex.kind != VertexKind::kRough) continue;
          const Vertex& u = o.vertex;
          const Vec3 e = Normalize(ls.point - u.hit.point);
          wi_y[j] = u.frame.ToLocal(e);
          active[j] = wi_y[j].z > 0 && Dot(u.ng, e) > 0;
          if (active[j]) Segment(u.hit.point, u.ng, ls.point, ls.normal, &seg_from[j], &seg_to[j]);
        }
        scene.VisiblePacket(seg_from, seg_to, active, unoccluded);
        result.rays += count(active);
        const bool visible = was_early ? early.unoccluded : active[kBase] && unoccluded[kBase];
        // Radiance along the connection per unit area-pdf, for a BSDF value f.
        const double g = visible && cos_z > 0 ? wi.z * cos_z / (d2 * l) : 0;
        const Vec3 cx = beta * f * ls.emission * g;
        const double bxa = visible ? bsdf.Pdf(v.wo, wi) * std::abs(cos_z) / d2 : 0;
        const double alone_l = PowerHeuristic(l, bxa);
        result.radiance += cx * alone_l;
        for (size_t j = 0; j < n; ++j) {
          OffsetPath& o = off[j];
          if (o.link == Link::kDead) {
            o.gradient += cx * -alone_l;
            continue;
          }
          Vec3 cy;
          double bya = 0, ly = 0;
          if (o.link == Link::kConnected) {
            cy = o.beta * f * ls.emission * g;
            bya = bxa;
            ly = l;
          } else if (o.link == Link::kRecent) {
            const Vec3 wo_y_world = Normalize(o.previous - hit.point);
            const Vec3 wo_y = v.frame.ToLocal(wo_y_world);
            if (wo_y.z > 0 && Dot(v.ng, wo_y_world) > 0 && visible) {
              cy = o.beta * bsdf.Eval(wo_y, wi) * ls.emission * g;
              bya = bsdf.Pdf(wo_y, wi) * std::abs(cos_z) / d2;
            }
            ly = l;
          } else if (o.vertex.kind == VertexKind::kRough) {
            // Reconnection to the light point.
            const Vertex& u = o.vertex;
            if (active[j] && unoccluded[j]) {
              const Bsdf bsdf_y(*u.material);
              const Vec3 to_y = ls.point - u.hit.point;
              const double d2y = Dot(to_y, to_y);
              const double cos_zy = -Dot(ls.normal, to_y / std::sqrt(d2y));
              const double g_y = cos_zy > 0 ? wi_y[j].z * cos_zy / (d2y * l) : 0;
              cy = o.beta * bsdf_y.Eval(u.wo, wi_y[j]) * ls.emission * g_y;
              bya = bsdf_y.Pdf(u.wo, wi_y[j]) * std::abs(cos_zy) / d2y;
            }
            ly = l;
          }  // else the offset vertex is not rough: no pair for this strategy
          const double w = Sq(l) / (Sq(l) + Sq(bxa) + Sq(o.ratio) * (Sq(ly) + Sq(bya)));
          o.gradient += (cy - cx) * w;
        }
      }
    }
    // BSDF sampling.
    const BsdfSample bs = bsdf.Sample(v.wo,
                                      sampler.Get(BounceDimension(bounce, 3)),
                                      sampler.Get(BounceDimension(bounce, 4)),
                                      sampler.Get(BounceDimension(bounce, 5)));
    if (!bs.valid) break;
    const Vec3 wi_world = v.frame.FromLocal(bs.wi);
    if (!SidesAgree(v, bs.wi, wi_world)) break;
    const Ray next_ray{RayOrigin(v, wi_world), wi_world};
    // A path whose base carries nothing on (from a black emitter, say) and
    // whose offsets are all dead ends here: nothing further contributes.
    const Vec3 beta_next = beta * bs.weight;
    if (!(beta_next.MaxComponent() > 0) &&
        std::none_of(off.begin(), off.begin() + n, [](const OffsetPath& o) {
          return o.link != Link::kDead;
        })) {
      break;
    }
    // Russian roulette on what the path carries on (below). When the base
    // carries something that is all it looks at, so the decision comes before
    // this bounce's rays: a path that ends here adds nothing further (every
    // contribution of a vertex is added when the loop reaches it), and the
    // rays it would discard are not traced. The numbers are drawn by
    // dimension, so the frames do not change.
    const bool roulette = bounce + 1 >= options.rr_depth;
    const double u_roulette = roulette ? sampler.Get(BounceDimension(bounce, 6)) : 0.0;
    double q = 1.0;
    auto survives = [&](double carried) {
      q = roulette ? std::min(0.95, carried) : 1.0;
      return !roulette || u_roulette < q;
    };
    const bool base_carries = beta_next.MaxComponent() > 0;
    if (base_carries && !survives(beta_next.MaxComponent())) break;
    // From a rough base vertex the offsets may reconnect to the base's next
    // vertex, so that is found first; from the others their shifts do not
    // depend on it, and the base's ray joins the packet of theirs.
    const bool next_first = v.kind == VertexKind::kRough;
    SurfaceHit next;
    if (next_first) {
      next = scene.Intersect(next_ray);
      ++result.rays;
    }
    std::array<bool, kLanes> trace{};
    active[kBase] = false;
    // When the base's next vertex is the path's last and does not emit, a
    // reconnection to it adds nothing whether it is visible or not (its
    // emission is all the last vertex adds), so its test is not traced.
    const bool last_dark = next_first && next.hit && bounce + 2 >= options.max_depth &&
                           !d.objects[size_t(next.object)].is_emissive();
    for (size_t j = 0; j < n; ++j) {
      OffsetPath& o = off[j];
      active[j] = false;
      switch (o.link) {
        case Link::kDead:
          break;
        case Link::kConnected:
          o.beta *= bs.weight;
          o.seg_pdf = bs.pdf;
          o.nee_before = nee;
          break;
        case Link::kRecent: {
          // The shared vertex is rough, so bs is not a delta lobe.
          const Vec3 wo_y_world = Normalize(o.previous - hit.point);
          const Vec3 wo_y = v.frame.ToLocal(wo_y_world);
          const bool ok = wo_y.z > 0 && Dot(v.ng, wo_y_world) > 0;
          o.beta *= (ok ? bsdf.Eval(wo_y, bs.wi) : Vec3()) * (bs.wi.z / bs.pdf);
          o.seg_pdf = ok ? bsdf.Pdf(wo_y, bs.wi) : 0;
          o.nee_before = nee;
          o.link = Link::kConnected;
          break;
        }
        case Link::kApart: {
          ShiftPlan& plan = plans[j];
          PlanShift(d, options, v, bs, wi_world, next, o.vertex, &plan);
          if ((plan.kind == ShiftPlan::Kind::kReconnect ||
               plan.kind == ShiftPlan::Kind::kEnvironment) &&
              plan.ok && !last_dark) {
            active[j] = true;
            seg_from[j] = plan.from;
            seg_to[j] = plan.to;
          } else if (plan.kind == ShiftPlan::Kind::kHalfVector) {
            trace[j] = true;
            rays[j] = plan.ray;
          }
          break;
        }
      }
    }
    // What the path carries on: the base's throughput, or where that is 0
    // (at a black emitter, say) the live offsets', which still carry their
    // pairs' contributions: through this bounce for the connected ones,
    // before it for those apart (their shift is not finished). Russian
    // roulette's decision, made before this bounce's packet rays, may take
    // any probability that is a function of the path so far and positive
    // wherever the continuation can contribute.
    if (!base_carries) {
      double carried = beta_next.MaxComponent();  // NaN stays NaN: the path ends
      for (size_t j = 0; j < n && !(carried > 0); ++j) {
        if (off[j].link != Link::kDead) carried = std::max(carried, off[j].beta.MaxComponent());
      }
      if (!(carried > 0) || !survives(carried)) break;
    }
    if (count(active) > 0) {
      // The next bounce's shadow ray depends only on the base's next vertex:
      // when the path will get there and do next-event estimation, it joins
      // the packet of the reconnection rays.
      if (next.hit && bounce + 2 < options.max_depth && scene.has_lights()) {
        MakeVertex(next, -next_ray.direction, d, threshold, &early.vertex);
        if (early.vertex.kind == VertexKind::kRough) {
          early.ready = true;
          early.connection = ConnectToLight(scene, sampler, bounce + 1, early.vertex);
          const LightConnection& c = early.connection;
          active[kBase] = c.ls.pdf_area > 0 && c.above;
          if (active[kBase]) {
            Segment(next.point,
                    early.vertex.ng,
                    c.ls.point,
                    c.ls.normal,
                    &seg_from[kBase],
                    &seg_to[kBase]);
          }
        }
      }
      scene.VisiblePacket(seg_from, seg_to, active, unoccluded);
      result.rays += count(active);
      early.unoccluded = unoccluded[kBase];
      active[kBase] = false;
    }
    if (!next_first) {
      rays[kBase] = next_ray;
      trace[kBase] = true;
    }
    if (const int k = count(trace); k > 0) {
      scene.IntersectPacket(rays, trace, hits);
      result.rays += k;
    }
    if (!next_first) next = hits[kBase];
    for (size_t j = 0; j < n; ++j) {
      if (off[j].link != Link::kApart) continue;
      FinishShift(d, options, v, bs, next, plans[j], active[j] && unoccluded[j], hits[j], &off[j]);
    }
    beta = beta_next;
    if (roulette) {
      // The path survived the roulette above; the offsets follow the base.
      // MIS weights may ignore it: they only need to sum to one over each
      // pair.
      beta = beta / q;
      for (size_t j = 0; j < n; ++j) off[j].beta = off[j].beta / q;
    }
    previous = hit.point;
    ray = next_ray;
    hit = next;
    seg_pdf = bs.pdf;
    nee_before = nee;
  }
  for (size_t j = 0; j < n; ++j) gradients[j] = off[j].gradient;
  return result;
}

FirstHit TraceFirstHit(const EmbreeScene& scene,
                       const SceneDescription& description,
                       const Camera& camera,
                       double px,
                       double py) {
  const SurfaceHit hit = scene.Intersect(camera.GenerateRay(px, py));
  if (!hit.hit) return {};
  const Object& object = description.objects[size_t(hit.object)];
  return {Bsdf(description.materials[size_t(object.material)]).Albedo(), hit.shading_normal};
}

PathResult TracePath(const EmbreeScene& scene,
                     const SceneDescription& description,
                     const Camera& camera,
                     double px,
                     double py,
                     const PathSampler& sampler,
                     const PathOptions& options,
                     PathScratch& scratch) {
  return TraceGradientPaths(scene, description, camera, px, py, {}, sampler, options, {}, scratch);
}

}  // namespace tgpt
