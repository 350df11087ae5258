#include "render/integrator.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <vector>

#include "render/bsdf.h"
#include "render/shift.h"
#include "render/vertex.h"

namespace tgpt {
namespace {

double Sq(double x) { return x * x; }

double PowerHeuristic(double a, double b) { return a > 0 ? a * a / (a * a + b * b) : 0; }

// Next-event estimation's light sample at the base's rough vertex v of a
// bounce, and the base's connection to it, short of its shadow ray.
struct LightConnection {
  LightSample ls;
  Vec3 wi_world, wi;  // towards the light point, world and local
  Vec3 f;             // the BSDF value, 0 unless `above`
  double d2 = 0, cos_z = 0;
  bool above = false;  // on the side of wo's hemisphere, geometric and shading

  // Whether the base path's own estimate needs this connection's shadow ray
  // (its f cos is positive); offsets may need it where the base does not.
  bool BaseNeedsShadowRay() const { return above && cos_z > 0 && f.MaxComponent() > 0; }
};

// The way from point p to a light sample: the unit direction, the squared
// distance and the cosine at the light. Towards the environment they are
// the sample's direction, 1 and 1, so the area-measure formulas below read
// in solid angle there (a directional shift's Jacobian is 1).
struct TowardsLight {
  Vec3 w;
  double d2 = 1, cos = 1;
};
TowardsLight Towards(const LightSample& ls, const Vec3& p) {
  if (ls.at_infinity) return {ls.point, 1, 1};
  const Vec3 to = ls.point - p;
  TowardsLight t;
  t.d2 = Dot(to, to);
  t.w = to / std::sqrt(t.d2);
  t.cos = -Dot(ls.normal, t.w);
  return t;
}

// The shadow ray's segment from point a (normal na) to the light sample.
void LightSegment(const Vec3& a, const Vec3& na, const LightSample& ls, Vec3* from, Vec3* to) {
  if (ls.at_infinity) {
    *from = a + na * (Dot(na, ls.point) > 0 ? Epsilon(a) : -Epsilon(a));
    *to = *from + ls.point * 1e30;
    return;
  }
  Segment(a, na, ls.point, ls.normal, from, to);
}

LightConnection ConnectToLight(const EmbreeScene& scene,
                               const PathSampler& sampler,
                               int bounce,
                               const Vertex& v) {
  LightConnection c;
  c.ls = scene.SampleLight(sampler.Get(BounceDimension(bounce, 0)),
                           sampler.Get(BounceDimension(bounce, 1)),
                           sampler.Get(BounceDimension(bounce, 2)));
  if (!(c.ls.pdf_area > 0)) return c;
  const TowardsLight t = Towards(c.ls, v.hit.point);
  c.d2 = t.d2;
  c.wi_world = t.w;
  c.cos_z = t.cos;
  c.wi = v.frame.ToLocal(c.wi_world);
  c.above = c.wi.z > 0 && Dot(v.ng, c.wi_world) > 0;
  if (c.above) c.f = Bsdf(*v.material, v.albedo).Eval(v.wo, c.wi);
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
  Vec3 from, to;  // its shadow ray's segment, when traced
};

// What one vertex of a recorded base path saw (TraceGradientPaths'
// `record`): the ray into it and its hit, its vertex once made, next-event
// estimation's light connection there and its shadow ray when one was
// traced, and the BSDF sample that left it. Each depends on the vertex and
// the path's numbers alone (the light's also on the emitters), not on the
// throughput, so a replay that reaches the same vertex takes them as they are.
struct RecordedBounce {
  Ray ray;
  SurfaceHit hit;
  Vertex vertex;
  LightConnection light;
  BsdfSample bs;
  bool vertex_made = false, light_made = false, bs_made = false;
  bool shadow_traced = false;      // a shadow ray was traced, along this segment
  bool shadow_unoccluded = false;  // and found it unoccluded
  Vec3 shadow_from, shadow_to;
  // The path's throughput across this bounce is positive, so that a path
  // without offsets carries on from it too (GradientWalk::Bounce); or else
  // it is exactly 0, so that what the base adds beyond is 0 too.
  bool carries_on = false, dark = false;
};

// A recorded base path: bounces[b] for b < count.
struct PathRecord {
  std::vector<RecordedBounce> bounces;
  int count = 0;
};

// Bit for bit, so that a replayed ray is the very ray that was traced.
bool SameBits(const Vec3& a, const Vec3& b) { return std::memcmp(&a, &b, sizeof(Vec3)) == 0; }
bool SameRay(const Ray& a, const Ray& b) {
  return SameBits(a.origin, b.origin) && SameBits(a.direction, b.direction);
}

// The questions a replay puts to the next frame's scene `next` (built since
// the recorded one) about a recorded bounce r, where its ray or shadow ray
// is the recorded one. Whether r's hit can stand there: it was a miss or on
// an object that did not move.
bool HitCanRecur(const EmbreeScene& next, const RecordedBounce& r) {
  return !r.hit.hit || next.unchanged(r.hit.object);
}
// A moved object nearer than r's hit along r's ray (none: the hit recurs).
SurfaceHit MovedHitBefore(const EmbreeScene& next, const RecordedBounce& r, int* queries) {
  return next.IntersectMoved(r.ray, r.hit.hit ? r.hit.t : 1e30, queries);
}
// Whether r's shadow ray (traced) is unoccluded now: if it was, only a
// moved object can block it; if it was not, it still is where no object
// moved (the record does not say which object blocked it), and is traced
// again otherwise.
bool ShadowUnoccluded(const EmbreeScene& next, const RecordedBounce& r, int* queries) {
  if (r.shadow_unoccluded) return next.VisibleAmongMoved(r.shadow_from, r.shadow_to, queries);
  if (!next.has_moved_objects()) return false;
  ++*queries;
  return next.Visible(r.shadow_from, r.shadow_to);
}

}  // namespace

struct PathScratch::State {
  std::array<OffsetPath, kMaxOffsets> off;
  std::array<ShiftPlan, kMaxOffsets> plans;
  std::array<Ray, kLanes> rays;
  std::array<SurfaceHit, kLanes> hits;
  std::array<Vec3, kLanes> seg_from, seg_to;
  Vertex v;  // the base's vertex
  EarlyLight early;
  PathRecord record;
  // What the roulette of the last base path (TraceGradientPaths) followed at
  // each bounce (`ahead` in GradientWalk::Bounce), the first roulette_count
  // entries: the floor of its temporal offset's (TraceReplay).
  std::vector<double> roulette;
  int roulette_count = 0;
  // The answers of the queries Recurs made for the replay of `record`, in
  // the order it made them: the moved objects' hit along recorded ray b for
  // b < moved_count, and whether recorded shadow ray b is unoccluded (1,
  // 0; -1: not asked) for b < shadow_count. Where the path diverges the
  // replay takes them rather than ask again.
  std::vector<SurfaceHit> moved_hits;
  std::vector<signed char> shadow_visible;
  int moved_count = 0, shadow_count = 0;
};

PathScratch::PathScratch() : state_(std::make_unique<State>()) {}
PathScratch::~PathScratch() = default;

namespace {

// Russian roulette on what a path carries on, decided once per bounce from
// one number. It may take any probability that is a function of the path
// so far and positive wherever the continuation can contribute.
class Roulette {
 public:
  Roulette(bool on, double u) : on_(on), u_(u) {}
  // Whether the path survives with the probability min(0.95, carried);
  // that probability is kept for Scale.
  bool Survives(double carried) {
    q_ = on_ ? std::min(0.95, carried) : 1.0;
    return !on_ || u_ < q_;
  }
  // A throughput of a path that survived, divided by its probability.
  Vec3 Scale(const Vec3& beta) const { return on_ ? beta / q_ : beta; }

 private:
  bool on_;
  double u_;
  double q_ = 1.0;
};

// One base path and its offset paths, traced bounce by bounce: at each
// vertex the emission it reaches, next-event estimation, the BSDF sample
// and roulette, the offsets' shifts across the bounce, and the packets of
// rays they need. The members are the path's state between those steps.
class GradientWalk {
 public:
  GradientWalk(const EmbreeScene& scene,
               const SceneDescription& d,
               const PathSampler& sampler,
               const PathOptions& options,
               size_t offsets,
               PathScratch::State& s,
               PathResult* result,
               PathRecord* record,
               const PathRecord* replay,
               bool temporal)
      : scene_(scene),
        d_(d),
        sampler_(sampler),
        options_(options),
        n_(offsets),
        s_(s),
        off_(s.off),
        v_(s.v),
        result_(*result),
        record_(record),
        replay_(replay),
        temporal_(temporal) {
    // Vertices 0 ... max_depth - 1, and at least the camera's (resized once
    // per scratch, not per path).
    const size_t vertices = size_t(std::max(options.max_depth, 1));
    if (record_ != nullptr && record_->bounces.size() < vertices) record_->bounces.resize(vertices);
    if (s_.roulette.size() < vertices) s_.roulette.resize(vertices);
    if (replay_ != nullptr && s_.moved_hits.size() < vertices) {
      s_.moved_hits.resize(vertices);
      s_.shadow_visible.resize(vertices);
    }
  }

  // Traces the camera rays at (px, py) and at (px, py) + offsets[j].
  void Start(const Camera& camera, double px, double py, std::span<const FilmOffset> offsets);
  // Runs the bounces until the path ends.
  void Run();
  const PairEstimate& estimate(size_t j) const { return off_[j].estimate; }

 private:
  int Count(const std::array<bool, kLanes>& a) const {
    return int(std::count(a.begin(), a.end(), true));
  }
  bool AnyOffsetAlive() const {
    return std::any_of(off_.begin(), off_.begin() + std::ptrdiff_t(n_), [](const OffsetPath& o) {
      return o.link != Link::kDead;
    });
  }
  void ShadeVertex(int bounce);
  bool Bounce(int bounce);
  BsdfSample SampleBsdf(int bounce, const Bsdf& bsdf);
  void AddEmission(int bounce);
  bool FoldOffsets();
  void NextEventEstimation(int bounce, const Bsdf& bsdf, bool any_offset);
  void AddLightToOffsets(const LightConnection& c,
                         const Bsdf& bsdf,
                         bool visible,
                         const std::array<Vec3, kMaxOffsets>& wi_y);
  void PlanOffsets(const Bsdf& bsdf,
                   const BsdfSample& bs,
                   const Vec3& wi_world,
                   const SurfaceHit& next,
                   bool nee,
                   bool last_dark);
  double OffsetsCarry(const Vec3& beta_next) const;
  void TraceShiftRays(int bounce, const Ray& next_ray, bool next_first, SurfaceHit* next);
  void FinishShifts(const BsdfSample& bs, const SurfaceHit& next);
  // Chooses what the roulette at `bounce` follows: the largest of what the
  // base (beta_next) and its live offsets carry on across the bounce weight
  // `weight`; for a temporal offset, at least what its base path's followed.
  // A base path keeps its choice for its temporal offset.
  double ChooseRouletteAhead(int bounce, const Vec3& beta_next, const Vec3& weight);
  // The base path's step to vertex number `vertex`, reached along `ray` at
  // `hit` by a segment of pdf `seg_pdf`, after a bounce that ran next-event
  // estimation or not (`nee_before`); recorded when the path is.
  void MoveTo(int vertex, const Ray& ray, const SurfaceHit& hit, double seg_pdf, bool nee_before);
  SurfaceHit TraceBase(int vertex, const Ray& ray);
  // In a replay whose current vertex is the recorded one (reused_), that
  // vertex's record; else null.
  const RecordedBounce* Recorded(int bounce) const {
    return reused_ ? &replay_->bounces[size_t(bounce)] : nullptr;
  }
  // Where the path is recorded, the record of vertex `bounce` (begun by
  // Record); else null.
  RecordedBounce* Recording(int bounce) const {
    return record_ != nullptr ? &record_->bounces[size_t(bounce)] : nullptr;
  }
  bool ReplayVisible(int bounce, const Vec3& from, const Vec3& to);
  void Record(int vertex, const Ray& ray, const SurfaceHit& hit);

  const EmbreeScene& scene_;
  const SceneDescription& d_;
  const PathSampler& sampler_;
  const PathOptions& options_;
  const size_t n_;
  PathScratch::State& s_;
  std::array<OffsetPath, kMaxOffsets>& off_;
  Vertex& v_;  // the base's vertex
  PathResult& result_;
  // Where the base path is recorded (null: it is not), and the recorded
  // path this one replays (TraceReplay; null: none), and whether the current
  // vertex's hit is the recorded one.
  PathRecord* const record_;
  const PathRecord* const replay_;
  bool reused_ = false;
  // A temporal offset (TraceReplay): its roulette follows at least what its
  // base path's did (PathScratch::State::roulette), which it leaves alone;
  // a base path writes it.
  const bool temporal_;
  // The base path: its ray into the current vertex, the hit, the
  // throughput, the pdf of the segment into the vertex (the camera's: 1),
  // whether next-event estimation ran at the previous vertex, and that vertex.
  Ray ray_;
  SurfaceHit hit_;
  Vec3 beta_{1, 1, 1};
  double seg_pdf_ = 1;
  bool nee_before_ = false;
  Vec3 previous_;
  // The lanes of the packets: visibility tests (active, with their
  // results) and closest-hit rays (trace).
  std::array<bool, kLanes> active_{}, unoccluded_{}, trace_{};
};

void GradientWalk::Start(const Camera& camera,
                         double px,
                         double py,
                         std::span<const FilmOffset> offsets) {
  // Every part of the scratch is written before it is read, except the
  // offsets' accumulators and the early light connection, reset here (a
  // record's entries are started by Record, and read up to its count).
  s_.early.ready = false;
  s_.early.unoccluded = false;
  if (!temporal_) s_.roulette_count = 0;
  for (size_t j = 0; j < n_; ++j) {
    s_.rays[j] = camera.GenerateRay(px + offsets[j].dx, py + offsets[j].dy);
    off_[j].Begin(s_.rays[j]);
    active_[j] = true;
  }
  ray_ = s_.rays[kBase] = camera.GenerateRay(px, py);
  if (replay_ != nullptr) {
    hit_ = TraceBase(0, ray_);  // a replay has no offsets
  } else {
    active_[kBase] = true;
    scene_.IntersectPacket(s_.rays, active_, s_.hits);
    result_.rays = Count(active_);
    hit_ = s_.hits[kBase];
    for (size_t j = 0; j < n_; ++j) off_[j].hit = s_.hits[j];
  }
  Record(0, ray_, hit_);
  previous_ = ray_.origin;
}

// The base's closest hit along `ray`, into vertex number `vertex` of the
// path. In a replay, where the ray is bit for bit the recorded one and that
// found nothing or an unchanged object, the nearer of that hit and the
// moved objects' (EmbreeScene::IntersectMoved): objects that did not move
// are where they were and were not nearer then. Sets reused_.
SurfaceHit GradientWalk::TraceBase(int vertex, const Ray& ray) {
  reused_ = false;
  if (replay_ != nullptr && vertex < replay_->count) {
    const RecordedBounce& r = replay_->bounces[size_t(vertex)];
    if (SameRay(r.ray, ray) && HitCanRecur(scene_, r)) {
      const SurfaceHit moved = vertex < s_.moved_count ? s_.moved_hits[size_t(vertex)]
                                                       : MovedHitBefore(scene_, r, &result_.rays);
      if (moved.hit) return moved;
      reused_ = true;
      return r.hit;
    }
  }
  ++result_.rays;
  return scene_.Intersect(ray);
}

// Whether the segment is unoccluded, for the shadow ray of a replay at
// vertex `bounce`: where it is the recorded one, ShadowUnoccluded's answer
// (Recurs' where it asked).
bool GradientWalk::ReplayVisible(int bounce, const Vec3& from, const Vec3& to) {
  if (bounce < replay_->count) {
    const RecordedBounce& r = replay_->bounces[size_t(bounce)];
    if (r.shadow_traced && SameBits(r.shadow_from, from) && SameBits(r.shadow_to, to)) {
      if (bounce < s_.shadow_count && s_.shadow_visible[size_t(bounce)] >= 0) {
        return s_.shadow_visible[size_t(bounce)] != 0;
      }
      return ShadowUnoccluded(scene_, r, &result_.rays);
    }
  }
  ++result_.rays;
  return scene_.Visible(from, to);
}

// Starts the record of vertex number `vertex` (reached along `ray`, at
// `hit`), when the path is recorded.
void GradientWalk::Record(int vertex, const Ray& ray, const SurfaceHit& hit) {
  if (record_ == nullptr) return;
  RecordedBounce& r = record_->bounces[size_t(vertex)];
  r.ray = ray;
  r.hit = hit;
  r.vertex_made = r.light_made = r.bs_made = false;
  r.shadow_traced = r.shadow_unoccluded = r.carries_on = r.dark = false;
  record_->count = vertex + 1;
}

void GradientWalk::Run() {
  for (int bounce = 0; bounce < options_.max_depth; ++bounce) {
    if (hit_.hit) ShadeVertex(bounce);
    AddEmission(bounce);
    if (!hit_.hit || bounce + 1 >= options_.max_depth || !Bounce(bounce)) break;
  }
}

// The base's vertex at the current hit (a replay at the recorded vertex takes
// the recorded one), and at the first what the camera ray saw.
void GradientWalk::ShadeVertex(int bounce) {
  if (const RecordedBounce* r = Recorded(bounce); r != nullptr && r->vertex_made) {
    v_ = r->vertex;  // the same hit, seen along the same ray
  } else {
    MakeVertex(hit_, -ray_.direction, d_, options_.shift_roughness, &v_);
  }
  if (RecordedBounce* r = Recording(bounce)) r->vertex = v_, r->vertex_made = true;
  if (bounce == 0) {
    result_.hit = true;
    result_.albedo = Bsdf(*v_.material, v_.albedo).Albedo();
    result_.normal = hit_.shading_normal;
  }
}

// Applies the planned shifts of the apart offsets, given their rays' results
// (TraceShiftRays).
void GradientWalk::FinishShifts(const BsdfSample& bs, const SurfaceHit& next) {
  for (size_t j = 0; j < n_; ++j) {
    if (off_[j].link != Link::kApart) continue;
    FinishShift(d_,
                options_,
                v_,
                bs,
                next,
                s_.plans[j],
                active_[j] && unoccluded_[j],
                s_.hits[j],
                &off_[j]);
  }
}

// The base's BSDF sample at the current vertex (a replay at the recorded
// vertex takes the recorded sample).
BsdfSample GradientWalk::SampleBsdf(int bounce, const Bsdf& bsdf) {
  const RecordedBounce* recorded = Recorded(bounce);
  const BsdfSample bs = recorded != nullptr && recorded->bs_made
                            ? recorded->bs
                            : bsdf.Sample(v_.wo,
                                          sampler_.Get(BounceDimension(bounce, 3)),
                                          sampler_.Get(BounceDimension(bounce, 4)),
                                          sampler_.Get(BounceDimension(bounce, 5)));
  if (RecordedBounce* r = Recording(bounce)) r->bs = bs, r->bs_made = true;
  return bs;
}

// One bounce from the current vertex: next-event estimation, the BSDF
// sample, Russian roulette, the offsets' shifts and the rays they need, then
// the step to the next vertex. Returns false where the path ends.
bool GradientWalk::Bounce(int bounce) {
  const bool any_offset = FoldOffsets();
  const Bsdf bsdf(*v_.material, v_.albedo);
  // Next-event estimation, at rough vertices.
  const bool nee = v_.kind == VertexKind::kRough && scene_.has_lights();
  if (nee) NextEventEstimation(bounce, bsdf, any_offset);
  const BsdfSample bs = SampleBsdf(bounce, bsdf);
  if (!bs.valid) return false;
  const Vec3 wi_world = v_.frame.FromLocal(bs.wi);
  if (!SidesAgree(v_, bs.wi, wi_world)) return false;
  const Ray next_ray{RayOrigin(v_, wi_world), wi_world};
  // A path whose base carries nothing on (from a black emitter, say) and
  // whose offsets are all dead ends here: nothing further contributes.
  const Vec3 beta_next = beta_ * bs.weight;
  if (RecordedBounce* r = Recording(bounce)) {
    r->carries_on = beta_next.MaxComponent() > 0;
    r->dark = beta_next.x == 0 && beta_next.y == 0 && beta_next.z == 0;
  }
  if (!(beta_next.MaxComponent() > 0) && !AnyOffsetAlive()) return false;
  // Russian roulette on the largest of what the base and its live offsets
  // carry on (OffsetsAhead), so that an offset much brighter than its base
  // is not cut at the base's small probability and then scaled up by it
  // (a gradient firefly). When that is positive the decision comes before
  // this bounce's rays: a path that ends here adds nothing further (every
  // contribution of a vertex is added when the loop reaches it), and the
  // rays it would discard are not traced. In pt mode it is the base's
  // throughput alone.
  const bool on = bounce + 1 >= options_.rr_depth;
  Roulette roulette(on, on ? sampler_.Get(BounceDimension(bounce, 6)) : 0.0);
  const double ahead = ChooseRouletteAhead(bounce, beta_next, bs.weight);
  const bool carries = ahead > 0;
  if (carries && !roulette.Survives(ahead)) return false;
  // From a rough base vertex the offsets may reconnect to the base's next
  // vertex, so that is found first; from the others their shifts do not
  // depend on it, and the base's ray joins the packet of theirs.
  const bool next_first = v_.kind == VertexKind::kRough;
  SurfaceHit next;
  if (next_first) next = TraceBase(bounce + 1, next_ray);
  // When the base's next vertex is the path's last and does not emit, a
  // reconnection to it adds nothing whether it is visible or not (its
  // emission is all the last vertex adds), so its test is not traced.
  const bool last_dark = next_first && next.hit && bounce + 2 >= options_.max_depth &&
                         !d_.objects[size_t(next.object)].is_emissive();
  PlanOffsets(bsdf, bs, wi_world, next, nee, last_dark);
  // Where nothing carries on through the base's bounce weight (the base
  // at a black emitter, say) the live offsets may still carry their pairs'
  // contributions through their own shifts.
  if (!carries) {
    const double carried = OffsetsCarry(beta_next);
    if (!(carried > 0) || !roulette.Survives(carried)) return false;
  }
  TraceShiftRays(bounce, next_ray, next_first, &next);
  FinishShifts(bs, next);
  // The path survived the roulette; the offsets follow the base. MIS
  // weights may ignore it: they only need to sum to one over each pair.
  beta_ = roulette.Scale(beta_next);
  for (size_t j = 0; j < n_; ++j) off_[j].beta = roulette.Scale(off_[j].beta);
  MoveTo(bounce + 1, next_ray, next, bs.pdf, nee);
  return true;
}

double GradientWalk::ChooseRouletteAhead(int bounce, const Vec3& beta_next, const Vec3& weight) {
  double ahead =
      std::max(beta_next.MaxComponent(), OffsetsAhead(std::span(off_.data(), n_), weight));
  // A temporal offset is cut no harder than its base path was at this
  // bounce, with the same number: where its path is the base's (unchanged
  // content) so are its roulette and its weight, and its dt sample is 0.
  if (temporal_) {
    if (bounce < s_.roulette_count) ahead = std::max(ahead, s_.roulette[size_t(bounce)]);
  } else {
    s_.roulette[size_t(bounce)] = ahead;
    s_.roulette_count = bounce + 1;
  }
  return ahead;
}

void GradientWalk::MoveTo(
    int vertex, const Ray& ray, const SurfaceHit& hit, double seg_pdf, bool nee_before) {
  Record(vertex, ray, hit);
  previous_ = hit_.point;
  ray_ = ray;
  hit_ = hit;
  seg_pdf_ = seg_pdf;
  nee_before_ = nee_before;
}

// Emission at the vertex (or the environment), weighted against the
// solid-angle pdf with which next-event estimation at the previous vertex
// finds it, into the radiance and each pair's gradient.
void GradientWalk::AddEmission(int bounce) {
  Vec3 le;
  double light_pdf = 0;
  if (hit_.hit) {
    le = Emitted(hit_, d_, v_.wo_world);
    if (v_.object->is_emissive() && bounce > 0) {
      const Vec3 e = hit_.point - previous_;
      const double cos = std::abs(Dot(hit_.geometric_normal, ray_.direction));
      light_pdf = cos > 0 ? scene_.LightPdfArea(hit_.object, hit_.triangle) * Dot(e, e) / cos : 0;
    }
  } else {
    le = d_.environment.Radiance(ray_.direction);
    if (nee_before_) light_pdf = scene_.EnvironmentPdf(ray_.direction);
  }
  const double lx = nee_before_ ? light_pdf : 0;
  const double alone = lx > 0 ? PowerHeuristic(seg_pdf_, lx) : 1.0;
  result_.radiance += beta_ * le * alone;
  if (bounce == 0) result_.emitted = le;
  // The very-direct split keeps light seen directly out of the gradients
  // (the reconstruction then solves for radiance - emitted and adds it back).
  // Its pairs then see it unpaired.
  const bool unpaired = bounce == 0 && options_.very_direct;
  for (size_t j = 0; j < n_; ++j) {
    OffsetPath& o = off_[j];
    if (unpaired) {
      o.estimate.base += beta_ * le * alone;
      continue;
    }
    if (o.link == Link::kDead) {
      o.estimate.gradient += beta_ * le * -alone;
      o.estimate.base += beta_ * le * alone;
      continue;
    }
    Vec3 le_y;
    double ly = 0;
    if (o.link == Link::kConnected) {
      le_y = le;
      ly = lx;
    } else if (o.link == Link::kRecent) {
      le_y = Emitted(hit_, d_, Normalize(o.previous - hit_.point));
      ly = o.nee_before ? light_pdf : 0;
    } else {
      // Apart, the offset arrived by its camera ray or by a half-vector copy
      // from a vertex that is not rough, as the base did: no light was
      // sampled before either (ly = lx = 0).
      le_y = o.hit.hit ? Emitted(o.hit, d_, -o.ray.direction)
                       : d_.environment.Radiance(o.ray.direction);
    }
    const double w =
        Sq(seg_pdf_) / (Sq(seg_pdf_) + Sq(lx) + Sq(o.ratio) * (Sq(o.seg_pdf) + Sq(ly)));
    o.estimate.gradient += (o.beta * le_y - beta_ * le) * w;
    o.estimate.base += beta_ * le * w;
    o.estimate.offset += o.beta * le_y * w;
  }
}

// Folds the segment into the current vertex into the offsets' pdf ratios,
// kills those whose ratio vanished or which escaped while apart, and
// shades the apart ones' vertices. Returns whether any offset lives.
bool GradientWalk::FoldOffsets() {
  bool any_offset = false;
  for (size_t j = 0; j < n_; ++j) {
    OffsetPath& o = off_[j];
    if (o.link == Link::kDead) continue;
    o.ratio *= o.seg_pdf / seg_pdf_;
    if (!(o.ratio > 0) || (o.link == Link::kApart && !o.hit.hit)) {
      o.link = Link::kDead;
      continue;
    }
    if (o.link == Link::kApart) {
      MakeVertex(o.hit, -o.ray.direction, d_, options_.shift_roughness, &o.vertex);
    }
    any_offset = true;
  }
  return any_offset;
}

// Next-event estimation at the base's rough vertex, for the base and each
// pair. The weights are in area measure at the light point.
void GradientWalk::NextEventEstimation(int bounce, const Bsdf& bsdf, bool any_offset) {
  EarlyLight& early = s_.early;
  const bool was_early = early.ready;
  early.ready = false;
  // A replay at the recorded vertex, under the same emitters, takes the
  // recorded connection.
  const RecordedBounce* recorded = Recorded(bounce);
  const bool reuse = recorded != nullptr && recorded->light_made && scene_.lights_unchanged();
  if (!was_early && !reuse) early.connection = ConnectToLight(scene_, sampler_, bounce, v_);
  const LightConnection& c = reuse && !was_early ? recorded->light : early.connection;
  if (RecordedBounce* r = Recording(bounce)) r->light = c, r->light_made = true;
  const LightSample& ls = c.ls;
  if (!(ls.pdf_area > 0)) return;
  // The base's shadow ray, and those of the apart offsets at rough
  // vertices (they reconnect to the light point), as one packet. (A shadow
  // ray traced early did not know whether offsets survive; if none does and
  // f cos_z is 0, its result multiplies 0.)
  active_[kBase] = !was_early && c.above && (any_offset || c.BaseNeedsShadowRay());
  if (active_[kBase]) {
    LightSegment(hit_.point, v_.ng, ls, &s_.seg_from[kBase], &s_.seg_to[kBase]);
  }
  std::array<Vec3, kMaxOffsets> wi_y;
  for (size_t j = 0; j < n_; ++j) {
    const OffsetPath& o = off_[j];
    active_[j] = false;
    if (o.link != Link::kApart || o.vertex.kind != VertexKind::kRough) continue;
    const Vertex& u = o.vertex;
    const Vec3 e = Towards(ls, u.hit.point).w;
    wi_y[j] = u.frame.ToLocal(e);
    active_[j] = wi_y[j].z > 0 && Dot(u.ng, e) > 0;
    if (active_[j]) LightSegment(u.hit.point, u.ng, ls, &s_.seg_from[j], &s_.seg_to[j]);
  }
  if (replay_ != nullptr) {  // no offsets: the base's lane alone
    unoccluded_[kBase] =
        active_[kBase] && ReplayVisible(bounce, s_.seg_from[kBase], s_.seg_to[kBase]);
  } else {
    scene_.VisiblePacket(s_.seg_from, s_.seg_to, active_, unoccluded_);
    result_.rays += Count(active_);
  }
  const bool visible = was_early ? early.unoccluded : active_[kBase] && unoccluded_[kBase];
  if (RecordedBounce* r = Recording(bounce)) {
    // An early shadow ray was traced where its light point is above (its
    // pdf is positive here).
    r->shadow_traced = was_early ? c.above : active_[kBase];
    r->shadow_unoccluded = visible;
    r->shadow_from = was_early ? early.from : s_.seg_from[kBase];
    r->shadow_to = was_early ? early.to : s_.seg_to[kBase];
  }
  AddLightToOffsets(c, bsdf, visible, wi_y);
}

// The light connection c, whose shadow ray is `visible`, into the base's
// radiance and each pair's gradient; wi_y[j] is the apart offset j's
// direction to the light point, in its frame.
void GradientWalk::AddLightToOffsets(const LightConnection& c,
                                     const Bsdf& bsdf,
                                     bool visible,
                                     const std::array<Vec3, kMaxOffsets>& wi_y) {
  const LightSample& ls = c.ls;
  const double l = ls.pdf_area, d2 = c.d2, cos_z = c.cos_z;
  const Vec3 &wi = c.wi, &f = c.f;
  // Radiance along the connection per unit area-pdf, for a BSDF value f.
  const double g = visible && cos_z > 0 ? wi.z * cos_z / (d2 * l) : 0;
  const Vec3 cx = beta_ * f * ls.emission * g;
  const double bxa = visible ? bsdf.Pdf(v_.wo, wi) * std::abs(cos_z) / d2 : 0;
  const double alone_l = PowerHeuristic(l, bxa);
  result_.radiance += cx * alone_l;
  for (size_t j = 0; j < n_; ++j) {
    OffsetPath& o = off_[j];
    if (o.link == Link::kDead) {
      o.estimate.gradient += cx * -alone_l;
      o.estimate.base += cx * alone_l;
      continue;
    }
    Vec3 cy;
    double bya = 0, ly = 0;
    if (o.link == Link::kConnected) {
      cy = o.beta * f * ls.emission * g;
      bya = bxa;
      ly = l;
    } else if (o.link == Link::kRecent) {
      const Vec3 wo_y_world = Normalize(o.previous - hit_.point);
      const Vec3 wo_y = v_.frame.ToLocal(wo_y_world);
      if (wo_y.z > 0 && Dot(v_.ng, wo_y_world) > 0 && visible) {
        cy = o.beta * bsdf.Eval(wo_y, wi) * ls.emission * g;
        bya = bsdf.Pdf(wo_y, wi) * std::abs(cos_z) / d2;
      }
      ly = l;
    } else if (o.vertex.kind == VertexKind::kRough) {
      // Reconnection to the light point, refused (no pair for this
      // strategy) where the offset would reach it on the other face, as a
      // BSDF-sampled reconnection to the same point is (render/shift.h):
      // the two strategies of one pair must agree on whether it exists.
      const Vertex& u = o.vertex;
      const TowardsLight t_y = Towards(ls, u.hit.point);
      const double d2y = t_y.d2, cos_zy = t_y.cos;
      if (cos_z * cos_zy > 0) {
        if (active_[j] && unoccluded_[j]) {
          const Bsdf bsdf_y(*u.material, u.albedo);
          const double g_y = cos_zy > 0 ? wi_y[j].z * cos_zy / (d2y * l) : 0;
          cy = o.beta * bsdf_y.Eval(u.wo, wi_y[j]) * ls.emission * g_y;
          bya = bsdf_y.Pdf(u.wo, wi_y[j]) * std::abs(cos_zy) / d2y;
        }
        ly = l;
      }
    }  // else the offset vertex is not rough: no pair for this strategy
    const double w = Sq(l) / (Sq(l) + Sq(bxa) + Sq(o.ratio) * (Sq(ly) + Sq(bya)));
    o.estimate.gradient += (cy - cx) * w;
    o.estimate.base += cx * w;
    o.estimate.offset += cy * w;
  }
}

// Carries the joined offsets across the base's bounce bs (from the shared
// vertex, whose BSDF is bsdf) and plans the apart ones' shifts, setting the
// packet lanes their rays need: visibility tests (active) for
// reconnections, unless `last_dark`, and closest hits (trace) for
// half-vector copies.
void GradientWalk::PlanOffsets(const Bsdf& bsdf,
                               const BsdfSample& bs,
                               const Vec3& wi_world,
                               const SurfaceHit& next,
                               bool nee,
                               bool last_dark) {
  trace_.fill(false);
  active_[kBase] = false;
  for (size_t j = 0; j < n_; ++j) {
    OffsetPath& o = off_[j];
    active_[j] = false;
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
        const Vec3 wo_y_world = Normalize(o.previous - hit_.point);
        const Vec3 wo_y = v_.frame.ToLocal(wo_y_world);
        const bool ok = wo_y.z > 0 && Dot(v_.ng, wo_y_world) > 0;
        o.beta *= (ok ? bsdf.Eval(wo_y, bs.wi) : Vec3()) * (bs.wi.z / bs.pdf);
        o.seg_pdf = ok ? bsdf.Pdf(wo_y, bs.wi) : 0;
        o.nee_before = nee;
        o.link = Link::kConnected;
        break;
      }
      case Link::kApart: {
        ShiftPlan& plan = s_.plans[j];
        PlanShift(d_, options_, v_, bs, wi_world, next, o.vertex, &plan);
        if ((plan.kind == ShiftPlan::Kind::kReconnect ||
             plan.kind == ShiftPlan::Kind::kEnvironment) &&
            plan.ok && !last_dark) {
          active_[j] = true;
          s_.seg_from[j] = plan.from;
          s_.seg_to[j] = plan.to;
        } else if (plan.kind == ShiftPlan::Kind::kHalfVector) {
          trace_[j] = true;
          s_.rays[j] = plan.ray;
        }
        break;
      }
    }
  }
}

// What the path carries on where the base carries nothing: beta_next's
// largest component (NaN stays NaN, and ends the path), or else that of the
// first live offset that carries something (their pairs' contributions:
// through this bounce for the connected ones, before it for those apart,
// whose shift is not finished).
double GradientWalk::OffsetsCarry(const Vec3& beta_next) const {
  double carried = beta_next.MaxComponent();
  for (size_t j = 0; j < n_ && !(carried > 0); ++j) {
    if (off_[j].link != Link::kDead) carried = std::max(carried, off_[j].beta.MaxComponent());
  }
  return carried;
}

// Traces the bounce's packets: the reconnection tests (with the base's next
// shadow ray when the path will need it), then the half-vector copies'
// rays, with the base's next_ray unless it was traced first (next_first;
// otherwise *next is set to its hit).
void GradientWalk::TraceShiftRays(int bounce,
                                  const Ray& next_ray,
                                  bool next_first,
                                  SurfaceHit* next) {
  EarlyLight& early = s_.early;
  if (Count(active_) > 0) {
    // The next bounce's shadow ray depends only on the base's next vertex:
    // when the path will get there and do next-event estimation, it joins
    // the packet of the reconnection rays.
    if (next->hit && bounce + 2 < options_.max_depth && scene_.has_lights()) {
      MakeVertex(*next, -next_ray.direction, d_, options_.shift_roughness, &early.vertex);
      if (early.vertex.kind == VertexKind::kRough) {
        early.ready = true;
        early.connection = ConnectToLight(scene_, sampler_, bounce + 1, early.vertex);
        const LightConnection& c = early.connection;
        active_[kBase] = c.ls.pdf_area > 0 && c.above;
        if (active_[kBase]) {
          LightSegment(next->point, early.vertex.ng, c.ls, &s_.seg_from[kBase], &s_.seg_to[kBase]);
          early.from = s_.seg_from[kBase];
          early.to = s_.seg_to[kBase];
        }
      }
    }
    scene_.VisiblePacket(s_.seg_from, s_.seg_to, active_, unoccluded_);
    result_.rays += Count(active_);
    early.unoccluded = unoccluded_[kBase];
    active_[kBase] = false;
  }
  if (!next_first && replay_ != nullptr) {  // no offsets: the base's ray alone
    *next = TraceBase(bounce + 1, next_ray);
    return;
  }
  if (!next_first) {
    s_.rays[kBase] = next_ray;
    trace_[kBase] = true;
  }
  if (const int k = Count(trace_); k > 0) {
    scene_.IntersectPacket(s_.rays, trace_, s_.hits);
    result_.rays += k;
  }
  if (!next_first) *next = s_.hits[kBase];
}

// Whether the recorded path recurs in `next` (built since the scene it was
// traced in) bit for bit when replayed from `camera_ray`: that ray is the
// recorded camera ray, light sampling is unchanged, and every recorded ray
// and every recorded shadow ray that a path without offsets traces too
// gets the answer it got, as GradientWalk::TraceBase and ReplayVisible
// would find it (the hit, on an unchanged object or none, with no moved
// object nearer; the shadow ray unoccluded among the moved objects, or
// still occluded), up to the first bounce across which the path carries
// nothing (where the base, kept going by its offsets, adds only zeros
// beyond, or ends). A replay of it then reaches the recorded vertices with
// the recorded throughputs, light connections, BSDF samples and roulette
// (its roulette follows at least the base's, which is its own) and ends
// there, so its result is the base path's: it need not shade them again.
// (The base's other shadow rays, which only its offsets needed, have an f
// cos that is not positive for it and are not asked.) Keeps its answers in s
// (PathScratch::State::moved_hits) and adds the queries made to *queries,
// which are among those the replay would make.
bool Recurs(const EmbreeScene& next,
            const PathRecord& record,
            const Ray& camera_ray,
            PathScratch::State& s,
            int* queries) {
  s.moved_count = s.shadow_count = 0;
  if (record.count == 0 || !next.lights_unchanged() ||
      !SameRay(record.bounces[0].ray, camera_ray)) {
    return false;
  }
  for (int b = 0; b < record.count; ++b) {
    const RecordedBounce& r = record.bounces[size_t(b)];
    if (!HitCanRecur(next, r)) return false;
    const SurfaceHit& moved = s.moved_hits[size_t(b)] = MovedHitBefore(next, r, queries);
    s.moved_count = b + 1;
    if (moved.hit) return false;
    s.shadow_visible[size_t(b)] = -1;
    s.shadow_count = b + 1;
    // The replay, which has no offsets, traces this one (NextEventEstimation).
    if (r.shadow_traced && r.light.BaseNeedsShadowRay()) {
      const bool visible = ShadowUnoccluded(next, r, queries);
      s.shadow_visible[size_t(b)] = visible ? 1 : 0;
      if (visible != r.shadow_unoccluded) return false;
    }
    if (!r.carries_on) return r.dark || b + 1 == record.count;
  }
  return true;
}

}  // namespace

PathResult TraceGradientPaths(const EmbreeScene& scene,
                              const SceneDescription& d,
                              const Camera& camera,
                              double px,
                              double py,
                              std::span<const FilmOffset> offsets,
                              const PathSampler& sampler,
                              const PathOptions& options,
                              std::span<PairEstimate> pairs,
                              PathScratch& scratch,
                              bool record) {
  PathResult result;
  const size_t n = std::min(offsets.size(), size_t(kMaxOffsets));
  PathScratch::State& s = scratch.state();
  GradientWalk walk(
      scene, d, sampler, options, n, s, &result, record ? &s.record : nullptr, nullptr, false);
  walk.Start(camera, px, py, offsets);
  walk.Run();
  for (size_t j = 0; j < n; ++j) pairs[j] = walk.estimate(j);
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
  const Material& material = description.materials[size_t(object.material)];
  return {Bsdf(material, SurfaceAlbedo(material, hit.u, hit.v, hit.uv_footprint)).Albedo(),
          hit.shading_normal};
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

PathResult TraceReplay(const EmbreeScene& next,
                       const SceneDescription& description,
                       const Camera& camera,
                       double px,
                       double py,
                       const PathSampler& sampler,
                       const PathOptions& options,
                       const PathResult* recorded,
                       PathScratch& scratch) {
  PathResult result;
  PathScratch::State& s = scratch.state();
  const PathRecord* replay = recorded != nullptr && next.reuses_hits() ? &s.record : nullptr;
  GradientWalk walk(next, description, sampler, options, 0, s, &result, nullptr, replay, true);
  if (replay != nullptr && Recurs(next, *replay, camera.GenerateRay(px, py), s, &result.rays)) {
    const int queries = result.rays;
    result = *recorded;
    result.rays = queries;
    return result;
  }
  walk.Start(camera, px, py, {});
  walk.Run();
  return result;
}

}  // namespace tgpt
