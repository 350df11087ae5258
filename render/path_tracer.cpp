#include "render/path_tracer.h"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <new>
#include <numeric>
#include <type_traits>
#include <utility>

#include "io/check.h"
#include "io/stopwatch.h"
#include "io/uninitialised.h"
#include "motion/warp.h"
#include "render/bsdf.h"
#include "render/sampler.h"

namespace tgpt {
namespace {

constexpr int kTile = 16;
// Depth written where a ray escapes to the environment.
constexpr float kMissDepth = 1e10f;
// The sample index of a pixel's aux-feature key (AuxFeatures): beyond any spp.
constexpr uint64_t kAuxSampleKey = uint64_t(1) << 63;

}  // namespace

Status ParseDtMode(const std::string& name, DtMode* mode) {
  if (name == "offsets") {
    *mode = DtMode::kOffsetPaths;
  } else if (name == "replay") {
    *mode = DtMode::kReplay;
  } else {
    return Errorf("--dt '{}': use offsets or replay", name);
  }
  return Status::Ok();
}

std::string_view DtModeName(DtMode mode) { return mode == DtMode::kReplay ? "replay" : "offsets"; }

Status RenderOptions::Validate() const {
  if (spp < 1) return Errorf("--spp {}: must be >= 1", spp);
  if (path.max_depth < 1 || path.max_depth > 1000) {
    return Errorf("--max-depth {}: must be in 1..1000", path.max_depth);
  }
  if (aux_spp < 0 || aux_spp > 65536) return Errorf("--aux-spp {}: must be in 0..65536", aux_spp);
  if (path.rr_depth < 1) return Status::Error("Russian roulette depth must be >= 1");
  if (dt == DtMode::kReplay && !Replays()) {
    // The two buckets exist for dt alone: without dt layers (pt, --no-dt)
    // the option would be silently ignored.
    return Status::Error("--dt replay: needs --mode gpt with dt layers (not --no-dt)");
  }
  // The gpt-only options, refused in pt mode rather than ignored.
  if (mode != RenderMode::kGpt && path.very_direct) {
    return Status::Error("--very-direct: needs --mode gpt (it leaves light out of the gradients)");
  }
  if (mode != RenderMode::kGpt && !mis_primal) {
    return Status::Error(
        "--primal base: needs --mode gpt (a pt frame's colour is its paths alone)");
  }
  if (Replays() && spp < 2) {
    // Half of a frame's samples replay the previous frame's (Buckets).
    return Errorf("--spp {}: --dt replay needs >= 2", spp);
  }
  if (!(path.shift_roughness >= 0 && path.shift_roughness <= 1)) {
    return Errorf("--shift-roughness {}: must be in [0, 1]", path.shift_roughness);
  }
  return Status::Ok();
}

namespace {

// Sums of per-sample values of one estimate, for the mean and the variance of the mean.
struct Moments {
  Vec3 sum, sum2;
  int n = 0;
  void Add(const Vec3& v) {
    sum += v;
    sum2 += v * v;
    ++n;
  }
  Vec3 Mean() const { return n > 0 ? sum / double(n) : Vec3(); }
  Vec3 VarianceOfMean() const {
    if (n < 2) return {};
    const Vec3 m = Mean();
    const Vec3 v = (sum2 - m * m * double(n)) / double(n - 1) / double(n);
    return {std::max(0.0, v.x), std::max(0.0, v.y), std::max(0.0, v.z)};
  }
};

// The surface seen through a pixel centre and where it goes.
struct PixelMotion {
  double fu = 0, fv = 0, bu = 0, bv = 0;
  float depth = 0;
  // The surface (-1: the environment), its point at t_{k+1} and whether the
  // camera of frame k+1 sees that point in front of it.
  int object = -1;
  Vec3 next_point;
  bool next_ok = false;
  bool dt_valid = false;
};

// The generator of AuxFeatures' lattice: the integer nearest n / golden
// ratio that is coprime to n (1 for n <= 2).
int LatticeGenerator(int n) {
  if (n <= 2) return 1;
  int g = int(std::lround(n * 0.6180339887498949));
  while (std::gcd(g, n) != 1) ++g;
  return g;
}

// Adds the albedo and normal of `options.aux_spp` first hits in pixel (x, y)
// (`lattice`: LatticeGenerator(aux_spp))
// to the sums: the feature layers of docs/format.md, sampled apart from the
// paths. A feature layer is a pixel's coverage of each surface, and feature
// guidance takes that coverage from it (reconstruct/feature_regression.h);
// at the path's few samples it is as noisy as the colour, and a regression
// on it copies the noise. The film positions are a rank-1 lattice,
// (s / N, s g / N) mod 1 for the N = aux_spp samples with g the integer
// nearest N / golden ratio that is coprime to N (a Fibonacci lattice when N
// is a Fibonacci number), shifted by one random offset per pixel (Cranley and
// Patterson 1976). Both of its projections are N evenly spaced points, so an
// edge along either axis gets its coverage within 1/N, and other edges
// nearly so, where random positions are off by about 1/sqrt(N).
void AuxFeatures(const EmbreeScene& embree,
                 const SceneDescription& scene,
                 const Camera& camera,
                 const RenderOptions& options,
                 int lattice,
                 int frame,
                 size_t pixel,
                 int x,
                 int y,
                 Vec3* sum_albedo,
                 Vec3* sum_normal) {
  const int n = options.aux_spp, g = lattice;
  // Its own key: the aux samples share no numbers with the paths.
  const PathSampler shift(options.seed, uint64_t(frame), pixel, kAuxSampleKey);
  *sum_albedo = Vec3(), *sum_normal = Vec3();
  for (int s = 0; s < n; ++s) {
    double jx = shift.Get(0) + double(s) / n, jy = shift.Get(1) + double(int64_t(s) * g % n) / n;
    jx -= std::floor(jx), jy -= std::floor(jy);
    const FirstHit h = TraceFirstHit(embree, scene, camera, x + jx, y + jy);
    *sum_albedo += h.albedo;
    *sum_normal += h.normal;
  }
}

// The scene at the time of one frame, as its pixels are traced: the BVH at
// t_k, the cameras of frames k-1, k and k+1, and each object's motion from
// t_k to the neighbouring frames' times.
struct FrameScene {
  FrameScene(const SceneDescription& scene, int k)
      : frame(k),
        camera(scene.CameraAt(scene.Time(k))),
        camera_next(scene.CameraAt(scene.Time(k + 1))),
        camera_prev(scene.CameraAt(scene.Time(k - 1))) {}

  Status Build(const SceneDescription& scene, const EmbreeScene* since) {
    TGPT_RETURN_IF_ERROR(embree.Build(scene, scene.Time(frame), since));
    to_next.resize(scene.objects.size());
    to_prev.resize(scene.objects.size());
    for (size_t o = 0; o < scene.objects.size(); ++o) {
      const Mat4& here = embree.transform(int(o));
      const Mat4 inv = here.AffineInverse();
      // An object that did not move maps its points to themselves exactly
      // (T inverse(T) is the identity only up to rounding), so that static
      // content has motion exactly 0 (TraceMotion).
      const auto to = [&](double time) {
        const Mat4 there = scene.objects[o].TransformAt(time);
        return there.m == here.m ? Mat4() : there * inv;
      };
      to_next[o] = to(scene.Time(frame + 1));
      to_prev[o] = to(scene.Time(frame - 1));
    }
    return Status::Ok();
  }

  int frame;
  Camera camera, camera_next, camera_prev;
  EmbreeScene embree;
  std::vector<Mat4> to_next, to_prev;
};

// Builds the scene of frame k (with what moved since `since`, when given:
// EmbreeScene::Build).
Status BuildFrameScene(const SceneDescription& scene,
                       int k,
                       std::unique_ptr<FrameScene>* out,
                       const EmbreeScene* since = nullptr) {
  auto s = std::make_unique<FrameScene>(scene, k);
  TGPT_RETURN_IF_ERROR(s->Build(scene, since));
  *out = std::move(s);
  return Status::Ok();
}

// Depth and motion of the surface seen through the centre of pixel (x, y)
// (one ray, counted in *rays), and what VisibleInNext needs of it.
PixelMotion TraceMotion(const FrameScene& s, int x, int y, int64_t* rays) {
  PixelMotion pm;
  const double cx = x + 0.5, cy = y + 0.5;
  const Ray ray = s.camera.GenerateRay(cx, cy);
  const SurfaceHit hit = s.embree.Intersect(ray);
  ++*rays;
  // Motion is the difference of two projections of the same point, so
  // static content gets exactly 0 whatever the rounding of the hit point.
  double px = cx, py = cy, nx = cx, ny = cy, bx = cx, by = cy;
  if (hit.hit) {
    pm.depth = float(hit.t);
    pm.object = hit.object;
    if (!s.camera.Project(hit.point, &px, &py)) px = cx, py = cy;
    pm.next_point = s.to_next[size_t(hit.object)].Point(hit.point);
    pm.next_ok = s.camera_next.Project(pm.next_point, &nx, &ny);
    if (!pm.next_ok) nx = px, ny = py;
    if (!s.camera_prev.Project(s.to_prev[size_t(hit.object)].Point(hit.point), &bx, &by))
      bx = px, by = py;
  } else {
    pm.depth = kMissDepth;
    if (!s.camera.ProjectDirection(ray.direction, &px, &py)) px = cx, py = cy;
    pm.next_ok = s.camera_next.ProjectDirection(ray.direction, &nx, &ny);
    if (!pm.next_ok) nx = px, ny = py;
    if (!s.camera_prev.ProjectDirection(ray.direction, &bx, &by)) bx = px, by = py;
  }
  // Exactly 0 when the camera and the object are still.
  pm.fu = nx - px, pm.fv = ny - py, pm.bu = bx - px, pm.bv = by - py;
  return pm;
}

// Whether frame k+1 (`next`) sees the surface of pixel (x, y) of a w x h
// film, whose motion is `pm`, at its new position: the ray through it sees
// the same surface (one more ray, counted in *rays).
bool VisibleInNext(const FrameScene& s,
                   const FrameScene& next,
                   const PixelMotion& pm,
                   int x,
                   int y,
                   int w,
                   int h,
                   int64_t* rays) {
  const double nx = x + 0.5 + pm.fu, ny = y + 0.5 + pm.fv;
  if (!(pm.next_ok && nx >= 0 && ny >= 0 && nx <= w && ny <= h)) return false;
  const SurfaceHit again = next.embree.Intersect(s.camera_next.GenerateRay(nx, ny));
  ++*rays;
  if (pm.object < 0) return !again.hit;
  const double expected = Length(pm.next_point - s.camera_next.position());
  return again.hit && again.object == pm.object &&
         std::abs(again.t - expected) <= 1e-3 * expected + 1e-4;
}

// The pixel of a w x h film at whole-pixel motion (u, v) from (x, y)
// (motion/warp.h's WholePixelMotion of the motion as the layers store it),
// or -1 off the film.
int64_t WholePixelStep(int x, int y, double u, double v, int w, int h) {
  const float tx = float(x) + WholePixelMotion(float(u)),
              ty = float(y) + WholePixelMotion(float(v));
  if (!(tx >= 0 && ty >= 0 && tx < float(w) && ty < float(h))) return -1;
  return int64_t(ty) * w + int64_t(tx);
}

// The dt pairs of frames k and k+1 (docs/format.md, tgpt:dtMotion): pixel p
// of frame k and p' = p + WholePixelMotion(forward_k(p)) of frame k+1,
// where also p = p' + WholePixelMotion(backward_{k+1}(p')). The pairing is
// one to one, so each pixel of frame k+1 replays the numbers of at most one
// pixel of frame k, and one thread writes it.
struct DtPairing {
  std::vector<int64_t> target;  // per pixel p of frame k: p', or -1
  std::vector<int64_t> source;  // per pixel p' of frame k+1: p, or -1
  // Per pixel p' with a pair: forward_k(p) - WholePixelMotion(forward_k(p)),
  // the shift of its replays' jitter (modulo the pixel). A replay of the
  // film position p + j then lands at p + j + forward_k(p), where the base
  // path's surface point went, unless the shift wraps it round the pixel;
  // the jitter stays uniform over p', so the replay is a sample of p' all
  // the same.
  std::vector<std::array<double, 2>> shift;
};

DtPairing PairFrames(std::span<const PixelMotion> motion,
                     std::span<const PixelMotion> next_motion,
                     int w,
                     int h) {
  const size_t n = size_t(w) * h;
  DtPairing p;
  p.target.assign(n, -1);
  p.source.assign(n, -1);
  p.shift.assign(n, {0.0, 0.0});
  for (size_t i = 0; i < n; ++i) {
    const int x = int(i % size_t(w)), y = int(i / size_t(w));
    const int64_t t = WholePixelStep(x, y, motion[i].fu, motion[i].fv, w, h);
    if (t < 0) continue;
    const PixelMotion& back = next_motion[size_t(t)];
    if (WholePixelStep(int(t % w), int(t / w), back.bu, back.bv, w, h) != int64_t(i)) continue;
    p.target[i] = t;
    p.source[size_t(t)] = int64_t(i);
    const float u = float(motion[i].fu), v = float(motion[i].fv);
    p.shift[size_t(t)] = {double(u - WholePixelMotion(u)), double(v - WholePixelMotion(v))};
  }
  return p;
}

// The motion of every pixel of frame `s` (without VisibleInNext), with
// the rays each traced added to rays[i].
void TraceMotionField(
    const FrameScene& s, int w, int h, std::span<int64_t> rays, std::span<PixelMotion> m) {
  TGPT_CHECK(m.size() == size_t(w) * h && rays.size() == m.size())
      << "a motion field of " << m.size() << " for " << w << "x" << h;
  tbb::parallel_for(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      m[i] = TraceMotion(s, x, y, &rays[i]);
    }
  });
}

// The four spatial offsets of a pixel.
enum class Direction { kPlusX, kMinusX, kPlusY, kMinusY };

// The number of a pixel's neighbours in a w x h film: the pairs its
// MIS-combined primal averages.
int Neighbours(int x, int y, int w, int h) {
  return int(x > 0) + int(x + 1 < w) + int(y > 0) + int(y + 1 < h);
}

// Sums over a pixel's paths of what their first hits saw.
struct FirstHitSums {
  Vec3 albedo, normal, emitted;
  int n = 0;
};

// The film's accumulators are left uninitialised by their allocation and
// zeroed by Film::Zero, in parallel, so that their pages are first touched
// by the threads of the zeroing (a 256x256 gpt film is about 60 MB) rather
// than by one thread in the constructor.
template <typename T>
using FilmVector = UninitialisedVector<T>;

// The film: each pixel's accumulators of every estimate, resolved into the
// layers of docs/format.md. Each pixel is written by one thread: its own,
// or for a frame's replays (RenderPixel) the thread of its one source pixel.
class Film {
 public:
  // `replays`: dt from --dt replay's pairs (one pair's variance, below).
  Film(int w, int h, bool gpt, bool temporal, bool mis_primal, bool replays)
      : w_(w),
        h_(h),
        gpt_(gpt),
        temporal_(gpt && temporal),
        mis_primal_(gpt && mis_primal),
        replays_(replays) {
    const size_t n = size_t(w) * h;
    base_.resize(n);
    if (gpt) {
      for (auto* v : {&plus_x_, &minus_x_, &plus_y_, &minus_y_, &temporal_moments_}) v->resize(n);
    }
    if (mis_primal_) {
      for (auto& v : shares_) v.resize(n);
    }
    motion_.resize(n);
    hits_.resize(n);
    aux_.resize(n);
    paths_.resize(n);
    rays_.resize(n);
    Zero(/*motion=*/true);
    AddLayers();
  }

  // Makes a spent film (Resolve handed its layers over) as new, for another
  // frame: its accumulators zeroed in place, new layers. A gpt film holds
  // about 0.9 KB per pixel, and first touching it anew was most of a
  // frame's fixed cost: with the film reused, a 256x256 gpt frame's fell
  // from about 145 to 41 ms (docs/scenes.md, Performance), more than 2 spp
  // of paths. The motion is not zeroed: SetUp traces every pixel's.
  void Reset() {
    Zero(/*motion=*/false);
    AddLayers();
  }

  // The accumulators of pixel i: the primal (the base paths, or with the
  // MIS-combined primal their pairs' base shares); the offsets +x, -x, +y,
  // -y, each as its share of a forward difference (the -1 offsets'
  // estimates negated), and (MIS-combined primal) as its share of the
  // radiance of the pixel it lands in; dt's pairs.
  bool mis_primal() const { return mis_primal_; }
  Moments& base(size_t i) { return base_[i]; }
  Moments& share(Direction d, size_t i) { return shares_[size_t(d)][i]; }
  Moments& plus_x(size_t i) { return plus_x_[i]; }
  Moments& minus_x(size_t i) { return minus_x_[i]; }
  Moments& plus_y(size_t i) { return plus_y_[i]; }
  Moments& minus_y(size_t i) { return minus_y_[i]; }
  Moments& temporal(size_t i) { return temporal_moments_[i]; }
  PixelMotion& motion(size_t i) { return motion_[i]; }
  std::span<const PixelMotion> motions() const { return motion_; }
  std::span<int64_t> rays() { return rays_; }
  std::span<PixelMotion> mutable_motions() { return motion_; }
  int width() const { return w_; }
  int height() const { return h_; }

  // Adds what the first hit of one of pixel i's paths saw.
  void AddFirstHit(size_t i, const PathResult& r) {
    hits_[i].albedo += r.albedo;
    hits_[i].normal += r.normal;
    hits_[i].emitted += r.emitted;
    ++hits_[i].n;
  }
  // Pixel i's albedo and N from aux samples (in place of its paths' first hits).
  void SetAuxFeatures(size_t i, const Vec3& albedo, const Vec3& normal) {
    for (int c = 0; c < 3; ++c) albedo_[c][i] = float(albedo[c]), normal_[c][i] = float(normal[c]);
    aux_[i] = 1;
  }
  // Counts paths and rays that pixel i's thread traced (for any film).
  void AddCost(size_t i, int64_t paths, int64_t rays) {
    paths_[i] += paths;
    rays_[i] += rays;
  }

  // Writes the estimates into the layers, counts the paths and rays, and
  // hands the layers over (the film is spent).
  FrameBuffers Resolve(int64_t* paths, int64_t* rays);

 private:
  // Zeroes the accumulators (and the motion, when `motion`) in parallel.
  void Zero(bool motion) {
    const size_t n = size_t(w_) * h_;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n), [&](const tbb::blocked_range<size_t>& r) {
      const auto b = std::ptrdiff_t(r.begin()), e = std::ptrdiff_t(r.end());
      for (auto* v : {&base_,
                      &plus_x_,
                      &minus_x_,
                      &plus_y_,
                      &minus_y_,
                      &temporal_moments_,
                      &shares_[0],
                      &shares_[1],
                      &shares_[2],
                      &shares_[3]}) {
        if (!v->empty()) std::fill(v->begin() + b, v->begin() + e, Moments());
      }
      std::fill(hits_.begin() + b, hits_.begin() + e, FirstHitSums());
      std::fill(aux_.begin() + b, aux_.begin() + e, 0);
      std::fill(paths_.begin() + b, paths_.begin() + e, 0);
      std::fill(rays_.begin() + b, rays_.begin() + e, 0);
      if (motion) std::fill(motion_.begin() + b, motion_.begin() + e, PixelMotion());
    });
  }

  // New, zeroed layers of the frame (docs/format.md).
  void AddLayers() {
    layers_ = FrameBuffers(w_, h_);
    RenderOptions o;
    o.mode = gpt_ ? RenderMode::kGpt : RenderMode::kPt;
    o.temporal_gradients = temporal_;
    for (Layer l : RenderedLayers(o)) layers_.AddLayer(l);
    albedo_ = layers_.LayerPlanes(Layer::kAlbedo);
    normal_ = layers_.LayerPlanes(Layer::kNormal);
  }
  void ResolveGradients();
  void AddShares(size_t i, Vec3* mean, Vec3* var) const;

  int w_, h_;
  bool gpt_, temporal_, mis_primal_, replays_;
  FrameBuffers layers_;
  FilmVector<Moments> base_, plus_x_, minus_x_, plus_y_, minus_y_, temporal_moments_;
  std::array<FilmVector<Moments>, 4> shares_;  // by Direction
  FilmVector<PixelMotion> motion_;
  FilmVector<FirstHitSums> hits_;
  FilmVector<uint8_t> aux_;
  FilmVector<int64_t> paths_, rays_;
  std::vector<std::span<float>> albedo_, normal_;
};

// The MIS-combined primal of pixel i adds the offsets' shares that land in
// it from its neighbours (independent of its own paths, so the variances
// add).
void Film::AddShares(size_t i, Vec3* mean, Vec3* var) const {
  const int x = int(i % size_t(w_)), y = int(i / size_t(w_));
  auto add = [&](bool exists, Direction d, size_t from) {
    if (!exists) return;
    *mean += shares_[size_t(d)][from].Mean();
    *var += shares_[size_t(d)][from].VarianceOfMean();
  };
  add(x > 0, Direction::kPlusX, i - 1);
  add(x + 1 < w_, Direction::kMinusX, i + 1);
  add(y > 0, Direction::kPlusY, i - size_t(w_));
  add(y + 1 < h_, Direction::kMinusY, i + size_t(w_));
}

FrameBuffers Film::Resolve(int64_t* paths, int64_t* rays) {
  const size_t n = size_t(w_) * h_;
  auto color = layers_.LayerPlanes(Layer::kColor);
  auto variance = layers_.LayerPlanes(Layer::kVariance);
  auto emitted = layers_.LayerPlanes(Layer::kEmitted);
  auto depth = layers_.Channel("depth.Z");
  auto fwd = layers_.LayerPlanes(Layer::kForward);
  auto bwd = layers_.LayerPlanes(Layer::kBackward);
  *paths = 0, *rays = 0;
  for (size_t i = 0; i < n; ++i) {
    Vec3 mean = base_[i].Mean(), var = base_[i].VarianceOfMean();
    if (mis_primal_) AddShares(i, &mean, &var);
    const FirstHitSums& h = hits_[i];
    const double hits = std::max(h.n, 1);
    for (int c = 0; c < 3; ++c) {
      color[c][i] = float(mean[c]);
      variance[c][i] = float(var[c]);
      emitted[c][i] = float(h.emitted[c] / hits);
      if (!aux_[i])
        albedo_[c][i] = float(h.albedo[c] / hits), normal_[c][i] = float(h.normal[c] / hits);
    }
    depth[i] = motion_[i].depth;
    fwd[0][i] = float(motion_[i].fu), fwd[1][i] = float(motion_[i].fv);
    bwd[0][i] = float(motion_[i].bu), bwd[1][i] = float(motion_[i].bv);
    *paths += paths_[i];
    *rays += rays_[i];
  }
  if (gpt_) ResolveGradients();
  albedo_.clear(), normal_.clear();  // into the layers handed over
  return std::move(layers_);
}

void Film::ResolveGradients() {
  const size_t n = size_t(w_) * h_;
  auto dx = layers_.LayerPlanes(Layer::kDx), dy = layers_.LayerPlanes(Layer::kDy);
  auto dxv = layers_.LayerPlanes(Layer::kDxVariance), dyv = layers_.LayerPlanes(Layer::kDyVariance);
  for (int y = 0; y < h_; ++y) {
    for (int x = 0; x < w_; ++x) {
      const size_t i = size_t(y) * w_ + x;
      // The pair (p, p+1) is estimated from p's +x offsets and from p+1's
      // -x offsets; their MIS weights sum to one over the pair.
      if (x + 1 < w_) {
        const Vec3 m = plus_x_[i].Mean() + minus_x_[i + 1].Mean();
        const Vec3 v = plus_x_[i].VarianceOfMean() + minus_x_[i + 1].VarianceOfMean();
        for (int c = 0; c < 3; ++c) dx[c][i] = float(m[c]), dxv[c][i] = float(v[c]);
      }
      if (y + 1 < h_) {
        const Vec3 m = plus_y_[i].Mean() + minus_y_[i + size_t(w_)].Mean();
        const Vec3 v = plus_y_[i].VarianceOfMean() + minus_y_[i + size_t(w_)].VarianceOfMean();
        for (int c = 0; c < 3; ++c) dy[c][i] = float(m[c]), dyv[c][i] = float(v[c]);
      }
    }
  }
  if (!temporal_) return;
  auto dt = layers_.LayerPlanes(Layer::kDt), dtv = layers_.LayerPlanes(Layer::kDtVariance);
  auto valid = layers_.Channel("dt.valid");
  for (size_t i = 0; i < n; ++i) {
    valid[i] = motion_[i].dt_valid ? 1.0f : 0.0f;
    if (motion_[i].dt_valid) {
      const Moments& pairs = temporal_moments_[i];
      // With --dt replay one pair (spp 2 or 3) has no spread of its own: its variance is
      // taken as its square, d^2, whose mean is the variance plus the
      // squared mean, so no less than the variance. Where the pair's two
      // paths agree (static content) it is 0, as the pairs' spread is at
      // higher spp; the variance of two independent samples' difference
      // would hide that (on the Cornell box at 2 spp it left the default
      // reconstruction's flicker 5x higher).
      const Vec3 v = pairs.n >= 2 || !replays_ ? pairs.VarianceOfMean() : pairs.sum2;
      const Vec3 m = pairs.Mean();
      for (int c = 0; c < 3; ++c) dt[c][i] = float(m[c]), dtv[c][i] = float(v[c]);
    }
  }
}

// The spatial offsets of pixel i = (x, y) whose pixels exist, and the
// film's accumulator each feeds, with the sign that makes its estimate a
// share of a forward difference.
// With the MIS-combined primal, each also feeds the radiance of the pixel
// it lands in: its `share` accumulator, divided by that pixel's number of
// pairs (`landing_pairs`).
struct SpatialOffsets {
  std::array<FilmOffset, kMaxOffsets> offsets;
  std::array<Moments*, kMaxOffsets> moments, shares;
  std::array<double, kMaxOffsets> sign, landing_pairs;
  size_t n = 0;
};

SpatialOffsets SpatialOffsetsOf(int x, int y, int w, int h, size_t i, Film* film) {
  SpatialOffsets so;
  auto add = [&](bool exists, int dx, int dy, Moments* m, double sign, Direction d) {
    if (!exists) return;
    so.offsets[so.n] = {double(dx), double(dy)};
    so.moments[so.n] = m;
    so.shares[so.n] = film->mis_primal() ? &film->share(d, i) : nullptr;
    so.landing_pairs[so.n] = Neighbours(x + dx, y + dy, w, h);
    so.sign[so.n++] = sign;
  };
  add(x + 1 < w, 1, 0, &film->plus_x(i), 1, Direction::kPlusX);
  add(x > 0, -1, 0, &film->minus_x(i), -1, Direction::kMinusX);
  add(y + 1 < h, 0, 1, &film->plus_y(i), 1, Direction::kPlusY);
  add(y > 0, 0, -1, &film->minus_y(i), -1, Direction::kMinusY);
  return so;
}

// A base path's part of its pixel's MIS-combined primal: the mean of its
// pairs' base shares (each pair's estimate of the pixel's radiance, with the
// neighbour's reverse estimate; render/path_tracer.h).
Vec3 OwnShare(const std::array<PairEstimate, kMaxOffsets>& pairs, size_t n) {
  Vec3 sum;
  for (size_t j = 0; j < n; ++j) sum += pairs[j].base;
  return sum / double(n);
}

// The value dt differences: the radiance, or with the very-direct split
// radiance - emitted.
Vec3 DtValue(const PathResult& r, const PathOptions& o) {
  return o.very_direct ? r.radiance - r.emitted : r.radiance;
}

// The jitter of a sample: the sampler's first two numbers plus `shift`
// (DtPairing::shift; 0 but for replays), modulo the pixel.
double Jitter(double u, double shift) {
  const double j = u + shift;
  const double r = j - std::floor(j);
  return r < 1.0 ? r : 0.0;  // j a hair below 0 rounds j - floor(j) up to 1
}

// One sample of pixel (x, y) of `film`, traced in `s` with the numbers of
// `sampler` at the film position (x, y) plus its jitter: the base path (and
// in gpt mode its spatial offsets) into the film's accumulators, the base
// path recorded in `scratch` for TraceReplay when `record`. Returns the
// base path; adds the paths traced to *paths.
PathResult TraceSample(const FrameScene& s,
                       const SceneDescription& scene,
                       const RenderOptions& options,
                       int x,
                       int y,
                       const PathSampler& sampler,
                       const std::array<double, 2>& shift,
                       bool record,
                       PathScratch& scratch,
                       Film* film,
                       int64_t* paths) {
  const int w = scene.width, h = scene.height;
  const size_t i = size_t(y) * w + x;
  const SpatialOffsets so =
      options.mode == RenderMode::kGpt ? SpatialOffsetsOf(x, y, w, h, i, film) : SpatialOffsets{};
  std::array<PairEstimate, kMaxOffsets> pairs;
  const PathResult r = TraceGradientPaths(s.embree,
                                          scene,
                                          s.camera,
                                          x + Jitter(sampler.Get(0), shift[0]),
                                          y + Jitter(sampler.Get(1), shift[1]),
                                          std::span(so.offsets.data(), so.n),
                                          sampler,
                                          options.path,
                                          std::span(pairs.data(), so.n),
                                          scratch,
                                          record);
  film->base(i).Add(film->mis_primal() && so.n > 0 ? OwnShare(pairs, so.n) : r.radiance);
  for (size_t j = 0; j < so.n; ++j) {
    so.moments[j]->Add(pairs[j].gradient * so.sign[j]);
    if (so.shares[j]) so.shares[j]->Add(pairs[j].offset / so.landing_pairs[j]);
  }
  film->AddFirstHit(i, r);
  *paths += 1 + int64_t(so.n);
  return r;
}

// A frame's two buckets of samples (render/path_tracer.h): with --dt
// replay, `replayed` = spp / 2 samples that replay the previous frame's
// numbers (bucket A), and `own` = spp - replayed fresh ones (bucket B), the
// first `replayed` of which frame k+1 replays; otherwise spp own samples.
struct Buckets {
  explicit Buckets(const RenderOptions& o)
      : replayed(o.Replays() ? o.spp / 2 : 0), own(o.spp - replayed) {}
  int replayed, own;
};

// What one call of SequenceRenderer::Render traces: frame k, and the
// replays of its numbers into frame k+1.
struct Pass {
  const SceneDescription& scene;
  const RenderOptions& options;
  Buckets buckets;
  int lattice;
  const FrameScene& cur;
  Film* film;
  // Frame k's pairs with frame k-1 (empty source: none), and whether the
  // replays are still to be traced (they were not by the call for frame k-1).
  const DtPairing& from_previous;
  bool trace_replays;
  // Frame k+1 (null without dt), and with --dt replay its film and frame
  // k's pairs with it (null and empty otherwise).
  const FrameScene* next;
  Film* next_film;
  const DtPairing& to_next;
  // --dt offsets under a camera that did not move: frame k's base paths are
  // recorded, for their temporal offsets to reuse (TraceReplay). Under a
  // moving camera no ray recurs, and the record would cost and save nothing.
  bool record_base_paths;
};

// --dt offsets: sample s's temporal offset path, its numbers replayed at the
// film position (x, y) + jitter + forward(p) in frame k+1 by TraceReplay
// (of the base path just traced in `scratch`, which with
// Pass::record_base_paths it recorded), and dt's sample f(offset) -
// f(base), where dt is valid.
void TraceTemporalOffset(const Pass& pass,
                         int x,
                         int y,
                         const PathSampler& sampler,
                         const PathResult& base,
                         PathScratch& scratch,
                         int64_t* paths,
                         int64_t* rays) {
  const size_t i = size_t(y) * pass.scene.width + x;
  const PixelMotion& pm = pass.film->motion(i);
  if (!pm.dt_valid) return;
  const double px = x + sampler.Get(0) + pm.fu, py = y + sampler.Get(1) + pm.fv;
  const Camera& camera = pass.next->camera;
  const PathOptions& po = pass.options.path;
  // TraceReplay reads the record, which only a recorded base path leaves.
  const PathResult r = TraceReplay(pass.next->embree,
                                   pass.scene,
                                   camera,
                                   px,
                                   py,
                                   sampler,
                                   po,
                                   pass.record_base_paths ? &base : nullptr,
                                   scratch);
  pass.film->temporal(i).Add(DtValue(r, pass.options.path) - DtValue(base, pass.options.path));
  *paths += 1;
  *rays += r.rays;
}

// Traces the samples of pixel (x, y) of frame k. With --dt replay: its
// bucket A where this call traces it (replays of its pair's numbers in frame
// k-1, their jitter shifted by DtPairing::shift, or fresh numbers where it
// has no pair), its bucket B, and in lockstep with B's first samples their
// replays at the pixel's pair in frame k+1, whose differences are dt. With
// --dt offsets: its samples, each with its temporal offset. Then its aux
// features.
void RenderPixel(const Pass& pass, int x, int y, PathScratch& scratch) {
  const SceneDescription& scene = pass.scene;
  const RenderOptions& o = pass.options;
  const int k = pass.cur.frame, w = scene.width;
  const size_t i = size_t(y) * w + x;
  int64_t paths = 0, rays = 0;
  // Where dt is valid, with Pass::record_base_paths, each sample's base
  // path is recorded for its temporal offset (TraceTemporalOffset).
  const bool record = pass.record_base_paths && pass.film->motion(i).dt_valid;
  auto trace = [&](const FrameScene& s,
                   Film* film,
                   size_t pixel,
                   const PathSampler& sampler,
                   const std::array<double, 2>& shift,
                   bool record = false) {
    const PathResult r = TraceSample(
        s, scene, o, int(pixel % w), int(pixel / w), sampler, shift, record, scratch, film, &paths);
    rays += r.rays;
    return r;
  };
  const int64_t src = pass.from_previous.source.empty() ? -1 : pass.from_previous.source[i];
  if (src < 0 || pass.trace_replays) {
    for (int s = 0; s < pass.buckets.replayed; ++s) {
      if (src >= 0) {
        const PathSampler replay(o.seed, uint64_t(k - 1), uint64_t(src), uint64_t(s));
        trace(pass.cur, pass.film, i, replay, pass.from_previous.shift[i]);
      } else {
        const PathSampler fresh(o.seed, uint64_t(k), i, uint64_t(pass.buckets.own + s));
        trace(pass.cur, pass.film, i, fresh, {0.0, 0.0});
      }
    }
  }
  const int64_t t = pass.to_next.target.empty() ? -1 : pass.to_next.target[i];
  for (int s = 0; s < pass.buckets.own; ++s) {
    const PathSampler sampler(o.seed, uint64_t(k), i, uint64_t(s));
    const PathResult b = trace(pass.cur, pass.film, i, sampler, {0.0, 0.0}, record);
    if (pass.next && !o.Replays()) {
      TraceTemporalOffset(pass, x, y, sampler, b, scratch, &paths, &rays);
    } else if (t >= 0 && s < pass.buckets.replayed) {
      const PathResult a =
          trace(*pass.next, pass.next_film, size_t(t), sampler, pass.to_next.shift[size_t(t)]);
      pass.film->temporal(i).Add(DtValue(a, o.path) - DtValue(b, o.path));
    }
  }
  if (o.UsesAuxSamples()) {
    Vec3 albedo, normal;
    AuxFeatures(
        pass.cur.embree, scene, pass.cur.camera, o, pass.lattice, k, i, x, y, &albedo, &normal);
    pass.film->SetAuxFeatures(i, albedo / double(o.aux_spp), normal / double(o.aux_spp));
    rays += o.aux_spp;
  }
  pass.film->AddCost(i, paths, rays);
}

// The header's record of how the frame was made (docs/format.md).
void SetMetadata(const SceneDescription& scene,
                 const RenderOptions& options,
                 int frame,
                 const Camera& camera,
                 FrameMetadata* m) {
  const bool gpt = options.mode == RenderMode::kGpt;
  m->frame = frame;
  m->spp = options.spp;
  if (options.UsesAuxSamples()) m->aux_spp = options.aux_spp;
  m->seed = int(options.seed);
  m->scene = scene.path;
  m->mode = gpt ? "gpt" : "pt";
  if (gpt) {
    m->gradients =
        std::string(options.path.very_direct ? kGradientsOfIndirect : kGradientsOfRadiance);
    m->primal = std::string(options.mis_primal ? kPrimalMis : kPrimalBase);
    if (options.Replays()) m->dt_motion = std::string(kDtMotionWholePixels);
  }
  std::array<float, 16> wc, wn;
  const Mat4 world_to_camera = camera.WorldToCamera(), world_to_ndc = camera.WorldToNdc();
  for (int k = 0; k < 16; ++k) {
    wc[size_t(k)] = float(world_to_camera.m[size_t(k)]);
    wn[size_t(k)] = float(world_to_ndc.m[size_t(k)]);
  }
  m->world_to_camera = wc;
  m->world_to_ndc = wn;
}

// Every pixel of the pass's frame, in tiles of kTile x kTile on oneTBB's
// threads, each tile with its own scratch (the answer does not depend on
// which thread takes which tile).
void RenderPixels(const Pass& pass) {
  const int w = pass.scene.width, h = pass.scene.height;
  const int tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  tbb::parallel_for(0, tiles_x * tiles_y, [&](int tile) {
    PathScratch scratch;
    const int x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
    for (int y = y0; y < std::min(y0 + kTile, h); ++y) {
      for (int x = x0; x < std::min(x0 + kTile, w); ++x) RenderPixel(pass, x, y, scratch);
    }
  });
}
}  // namespace

std::vector<Layer> RenderedLayers(const RenderOptions& options) {
  std::vector<Layer> layers = {Layer::kColor,
                               Layer::kVariance,
                               Layer::kEmitted,
                               Layer::kAlbedo,
                               Layer::kNormal,
                               Layer::kDepth,
                               Layer::kForward,
                               Layer::kBackward};
  if (options.mode == RenderMode::kGpt) {
    layers.insert(layers.end(), {Layer::kDx, Layer::kDy, Layer::kDxVariance, Layer::kDyVariance});
    if (options.temporal_gradients) {
      layers.insert(layers.end(), {Layer::kDt, Layer::kDtValid, Layer::kDtVariance});
    }
  }
  return layers;
}

// A frame being rendered: its scene, its film, and its pairs with the
// frame before it (whose numbers its bucket A replays).
struct SequenceRenderer::FrameState {
  std::unique_ptr<FrameScene> scene;
  std::unique_ptr<Film> film;
  DtPairing from_previous;
};

SequenceRenderer::SequenceRenderer(const SceneDescription& scene, const RenderOptions& options)
    : scene_(scene), options_(options) {}

SequenceRenderer::~SequenceRenderer() = default;

Status SequenceRenderer::SetUp(int frame,
                               bool pair_with_previous,
                               bool with_film,
                               std::span<int64_t> rays,
                               const EmbreeScene* since,
                               std::unique_ptr<FrameState>* out) {
  const int w = scene_.width, h = scene_.height;
  auto f = std::make_unique<FrameState>();
  TGPT_RETURN_IF_ERROR(BuildFrameScene(scene_, frame, &f->scene, since));
  if (!with_film) {
    *out = std::move(f);
    return Status::Ok();
  }
  // The spare film, when it is of this size (the options are the renderer's
  // own, so the same).
  if (spare_ && spare_->film->width() == w && spare_->film->height() == h) {
    f->film = std::move(spare_->film);
    f->film->Reset();
  } else {
    f->film = std::make_unique<Film>(w,
                                     h,
                                     options_.mode == RenderMode::kGpt,
                                     options_.temporal_gradients,
                                     options_.mis_primal,
                                     options_.Replays());
  }
  spare_.reset();
  if (rays.empty()) rays = f->film->rays();
  TraceMotionField(*f->scene, w, h, rays, f->film->mutable_motions());
  if (pair_with_previous) {
    std::unique_ptr<FrameScene> prev;
    TGPT_RETURN_IF_ERROR(BuildFrameScene(scene_, frame - 1, &prev));
    std::vector<PixelMotion> previous(size_t(w) * h);
    TraceMotionField(*prev, w, h, rays, previous);
    f->from_previous = PairFrames(previous, f->film->motions(), w, h);
  }
  *out = std::move(f);
  return Status::Ok();
}

Status SequenceRenderer::SetUpNext(FrameState& cur, std::unique_ptr<FrameState>* out) {
  const int w = scene_.width, h = scene_.height;
  const bool replays = options_.Replays();
  Film* film = cur.film.get();
  // --dt offsets replays frame k's paths in it: its BVH knows what moved.
  const EmbreeScene* since = replays ? nullptr : &cur.scene->embree;
  TGPT_RETURN_IF_ERROR(SetUp(cur.scene->frame + 1, false, replays, film->rays(), since, out));
  FrameState& next = **out;
  if (replays) next.from_previous = PairFrames(film->motions(), next.film->motions(), w, h);
  tbb::parallel_for(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      PixelMotion& pm = film->motion(i);
      pm.dt_valid = (!replays || next.from_previous.target[i] >= 0) &&
                    VisibleInNext(*cur.scene, *next.scene, pm, x, y, w, h, &film->rays()[i]);
    }
  });
  return Status::Ok();
}

Status SequenceRenderer::Render(int frame, FrameBuffers* out, RenderStats* stats) {
  TGPT_RETURN_IF_ERROR(options_.Validate());
  const SceneDescription& scene = scene_;
  // A default-constructed or failed-to-load description has no camera.
  if (scene.camera.empty() || scene.objects.empty() || scene.width < 1 || scene.height < 1) {
    return Status::Error("render: the scene has no camera, objects or pixels");
  }
  if (frame < 0 || frame >= scene.frames) {
    return Errorf("render: frame {} is outside the scene's 0..{}", frame, scene.frames - 1);
  }
  const Stopwatch start;
  const bool replays = options_.Replays();
  // Frame k: carried over from the call for frame k-1, its replays traced,
  // or set up here.
  const bool carried = next_ && next_->scene->frame == frame;
  std::unique_ptr<FrameState> cur = std::move(next_);
  if (!carried) {
    cur.reset();  // a stale carried frame: not alive beside the new one
    TGPT_RETURN_IF_ERROR(SetUp(frame, replays && frame > 0, true, {}, nullptr, &cur));
  }
  Film* film = cur->film.get();
  std::unique_ptr<FrameState> next;
  if (options_.mode == RenderMode::kGpt && options_.temporal_gradients &&
      frame + 1 < scene.frames) {
    TGPT_RETURN_IF_ERROR(SetUpNext(*cur, &next));
  }
  const DtPairing none;
  const Pass pass{scene,
                  options_,
                  Buckets(options_),
                  LatticeGenerator(options_.aux_spp),
                  *cur->scene,
                  film,
                  cur->from_previous,
                  !carried,
                  next ? next->scene.get() : nullptr,
                  next && replays ? next->film.get() : nullptr,
                  next && replays ? next->from_previous : none,
                  next && !replays && next->scene->embree.reuses_hits() &&
                      cur->scene->camera.SameBits(next->scene->camera)};
  RenderPixels(pass);
  FrameBuffers f = film->Resolve(&stats->paths, &stats->rays);
  SetMetadata(scene, options_, frame, cur->scene->camera, &f.metadata());
  // The spent film, for the next frame's SetUp (Film::Reset); its scene is freed.
  cur->scene.reset();
  cur->from_previous = {};
  spare_ = std::move(cur);
  if (replays) next_ = std::move(next);
  stats->seconds = start.Seconds();
  *out = std::move(f);
  return Status::Ok();
}

Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats) {
  SequenceRenderer renderer(scene, options);
  return renderer.Render(frame, out, stats);
}

}  // namespace tgpt
