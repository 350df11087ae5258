#include "render/path_tracer.h"

#include <oneapi/tbb/parallel_for.h>

#include <cmath>
#include <numeric>

#include "io/stopwatch.h"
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

Status RenderOptions::Validate() const {
  if (spp < 1) return Errorf("--spp {}: must be >= 1", spp);
  if (path.max_depth < 1 || path.max_depth > 1000) {
    return Errorf("--max-depth {}: must be in 1..1000", path.max_depth);
  }
  if (aux_spp < 0 || aux_spp > 65536) return Errorf("--aux-spp {}: must be in 0..65536", aux_spp);
  if (path.rr_depth < 1) return Status::Error("Russian roulette depth must be >= 1");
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

// What a frame's pixels are traced with: the scene at t_k (and at t_{k+1}
// for the temporal offset paths), the cameras of frames k-1, k and k+1, and
// each object's motion from t_k to the neighbouring frames' times.
struct FrameSetup {
  FrameSetup(const SceneDescription& scene, int frame)
      : camera(scene.CameraAt(scene.Time(frame))),
        camera_next(scene.CameraAt(scene.Time(frame + 1))),
        camera_prev(scene.CameraAt(scene.Time(frame - 1))) {}

  // Builds the scenes and the objects' motion.
  Status Build(const SceneDescription& scene, int frame, const RenderOptions& options) {
    TGPT_RETURN_IF_ERROR(embree.Build(scene, scene.Time(frame)));
    // The scene's last frame has no next one.
    has_next =
        options.mode == RenderMode::kGpt && options.temporal_gradients && frame + 1 < scene.frames;
    if (has_next) TGPT_RETURN_IF_ERROR(embree_next.Build(scene, scene.Time(frame + 1)));
    to_next.resize(scene.objects.size());
    to_prev.resize(scene.objects.size());
    for (size_t o = 0; o < scene.objects.size(); ++o) {
      const Mat4 inv = embree.transform(int(o)).AffineInverse();
      to_next[o] = scene.objects[o].TransformAt(scene.Time(frame + 1)) * inv;
      to_prev[o] = scene.objects[o].TransformAt(scene.Time(frame - 1)) * inv;
    }
    return Status::Ok();
  }

  Camera camera, camera_next, camera_prev;
  EmbreeScene embree, embree_next;
  bool has_next = false;  // frame k+1 is traced (gpt with dt, not the last frame)
  std::vector<Mat4> to_next, to_prev;
};

// Depth and motion of the surface seen through the centre of pixel (x, y)
// of a w x h film, and whether frame k+1 sees it at its new position (one
// more ray, counted in *rays).
PixelMotion TraceMotion(const FrameSetup& s, int x, int y, int w, int h, int64_t* rays) {
  PixelMotion pm;
  const double cx = x + 0.5, cy = y + 0.5;
  const Ray ray = s.camera.GenerateRay(cx, cy);
  const SurfaceHit hit = s.embree.Intersect(ray);
  ++*rays;
  // Motion is the difference of two projections of the same point, so
  // static content gets exactly 0 whatever the rounding of the hit point.
  double px = cx, py = cy, nx = cx, ny = cy, bx = cx, by = cy;
  bool next_ok = false;
  Vec3 next_point;
  if (hit.hit) {
    pm.depth = float(hit.t);
    if (!s.camera.Project(hit.point, &px, &py)) px = cx, py = cy;
    next_point = s.to_next[size_t(hit.object)].Point(hit.point);
    next_ok = s.camera_next.Project(next_point, &nx, &ny);
    if (!next_ok) nx = px, ny = py;
    if (!s.camera_prev.Project(s.to_prev[size_t(hit.object)].Point(hit.point), &bx, &by))
      bx = px, by = py;
  } else {
    pm.depth = kMissDepth;
    if (!s.camera.ProjectDirection(ray.direction, &px, &py)) px = cx, py = cy;
    next_ok = s.camera_next.ProjectDirection(ray.direction, &nx, &ny);
    if (!next_ok) nx = px, ny = py;
    if (!s.camera_prev.ProjectDirection(ray.direction, &bx, &by)) bx = px, by = py;
  }
  // Exactly 0 when the camera and the object are still.
  pm.fu = nx - px, pm.fv = ny - py, pm.bu = bx - px, pm.bv = by - py;
  nx = cx + pm.fu, ny = cy + pm.fv;
  if (s.has_next && next_ok && nx >= 0 && ny >= 0 && nx <= w && ny <= h) {
    // Visible in frame k+1: the ray through the new position sees the same surface.
    const SurfaceHit again = s.embree_next.Intersect(s.camera_next.GenerateRay(nx, ny));
    ++*rays;
    if (hit.hit) {
      const double expected = Length(next_point - s.camera_next.position());
      pm.dt_valid = again.hit && again.object == hit.object &&
                    std::abs(again.t - expected) <= 1e-3 * expected + 1e-4;
    } else {
      pm.dt_valid = !again.hit;
    }
  }
  return pm;
}

// The four spatial offsets of a pixel.
enum class Direction { kPlusX, kMinusX, kPlusY, kMinusY };

// The number of a pixel's neighbours in a w x h film: the pairs its
// MIS-combined primal averages.
int Neighbours(int x, int y, int w, int h) {
  return int(x > 0) + int(x + 1 < w) + int(y > 0) + int(y + 1 < h);
}

// The film: each pixel's accumulators of every estimate, resolved into the
// layers of docs/format.md. Pixels are written by one thread each.
class Film {
 public:
  Film(int w, int h, bool gpt, bool temporal, bool mis_primal)
      : w_(w),
        h_(h),
        gpt_(gpt),
        temporal_(gpt && temporal),
        mis_primal_(gpt && mis_primal),
        layers_(w, h) {
    const size_t n = size_t(w) * h;
    base_.assign(n, Moments());
    if (gpt) {
      for (auto* v : {&plus_x_, &minus_x_, &plus_y_, &minus_y_, &temporal_moments_}) {
        v->assign(n, Moments());
      }
    }
    if (mis_primal_) {
      for (auto& v : shares_) v.assign(n, Moments());
    }
    motion_.assign(n, PixelMotion());
    rays_.assign(n, 0);
    RenderOptions o;
    o.mode = gpt ? RenderMode::kGpt : RenderMode::kPt;
    o.temporal_gradients = temporal;
    for (Layer l : RenderedLayers(o)) layers_.AddLayer(l);
    emitted_ = layers_.LayerPlanes(Layer::kEmitted);
    albedo_ = layers_.LayerPlanes(Layer::kAlbedo);
    normal_ = layers_.LayerPlanes(Layer::kNormal);
  }

  // The accumulators of pixel i: the primal (the base paths, or with the
  // MIS-combined primal their pairs' base shares); the offsets +x, -x, +y,
  // -y, each as its share of a forward difference (the -1 offsets'
  // estimates negated), and (MIS-combined primal) as its share of the
  // radiance of the pixel it lands in; the temporal offsets.
  bool mis_primal() const { return mis_primal_; }
  Moments& base(size_t i) { return base_[i]; }
  Moments& share(Direction d, size_t i) { return shares_[size_t(d)][i]; }
  Moments& plus_x(size_t i) { return plus_x_[i]; }
  Moments& minus_x(size_t i) { return minus_x_[i]; }
  Moments& plus_y(size_t i) { return plus_y_[i]; }
  Moments& minus_y(size_t i) { return minus_y_[i]; }
  Moments& temporal(size_t i) { return temporal_moments_[i]; }
  PixelMotion& motion(size_t i) { return motion_[i]; }

  // Pixel i's means of the feature layers and the directly seen emission,
  // and the rays traced for it.
  void SetFeatures(
      size_t i, const Vec3& albedo, const Vec3& normal, const Vec3& emitted, int64_t rays) {
    for (int c = 0; c < 3; ++c) {
      albedo_[c][i] = float(albedo[c]);
      normal_[c][i] = float(normal[c]);
      emitted_[c][i] = float(emitted[c]);
    }
    rays_[i] = rays;
  }

  // Writes the estimates into the layers, counts the paths and rays, and
  // hands the layers over (the film is spent).
  FrameBuffers Resolve(int64_t* paths, int64_t* rays);

 private:
  void ResolveGradients(int64_t* paths);
  void AddShares(size_t i, Vec3* mean, Vec3* var) const;

  int w_, h_;
  bool gpt_, temporal_, mis_primal_;
  FrameBuffers layers_;
  std::vector<Moments> base_, plus_x_, minus_x_, plus_y_, minus_y_, temporal_moments_;
  std::array<std::vector<Moments>, 4> shares_;  // by Direction
  std::vector<PixelMotion> motion_;
  std::vector<int64_t> rays_;
  std::vector<std::span<float>> emitted_, albedo_, normal_;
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
  auto depth = layers_.Channel("depth.Z");
  auto fwd = layers_.LayerPlanes(Layer::kForward);
  auto bwd = layers_.LayerPlanes(Layer::kBackward);
  *paths = 0, *rays = 0;
  for (size_t i = 0; i < n; ++i) {
    Vec3 mean = base_[i].Mean(), var = base_[i].VarianceOfMean();
    if (mis_primal_) AddShares(i, &mean, &var);
    for (int c = 0; c < 3; ++c) {
      color[c][i] = float(mean[c]);
      variance[c][i] = float(var[c]);
    }
    depth[i] = motion_[i].depth;
    fwd[0][i] = float(motion_[i].fu), fwd[1][i] = float(motion_[i].fv);
    bwd[0][i] = float(motion_[i].bu), bwd[1][i] = float(motion_[i].bv);
    *paths += base_[i].n;
    *rays += rays_[i];
  }
  if (gpt_) ResolveGradients(paths);
  return std::move(layers_);
}

void Film::ResolveGradients(int64_t* paths) {
  const size_t n = size_t(w_) * h_;
  auto dx = layers_.LayerPlanes(Layer::kDx), dy = layers_.LayerPlanes(Layer::kDy);
  auto dxv = layers_.LayerPlanes(Layer::kDxVariance), dyv = layers_.LayerPlanes(Layer::kDyVariance);
  for (int y = 0; y < h_; ++y) {
    for (int x = 0; x < w_; ++x) {
      const size_t i = size_t(y) * w_ + x;
      *paths +=
          plus_x_[i].n + minus_x_[i].n + plus_y_[i].n + minus_y_[i].n + temporal_moments_[i].n;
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
      const Vec3 m = temporal_moments_[i].Mean(), v = temporal_moments_[i].VarianceOfMean();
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

// Renders pixel (x, y) of frame `frame` into the film: its motion, its
// spp base paths with their spatial and temporal offsets, and its features.
void RenderPixel(const FrameSetup& s,
                 const SceneDescription& scene,
                 const RenderOptions& options,
                 int frame,
                 int lattice,
                 int x,
                 int y,
                 PathScratch& scratch,
                 Film* film) {
  const int w = scene.width, h = scene.height;
  const bool gpt = options.mode == RenderMode::kGpt;
  const size_t i = size_t(y) * w + x;
  int64_t rays = 0;
  PixelMotion& pm = film->motion(i);
  pm = TraceMotion(s, x, y, w, h, &rays);
  const SpatialOffsets so = gpt ? SpatialOffsetsOf(x, y, w, h, i, film) : SpatialOffsets{};
  std::array<PairEstimate, kMaxOffsets> pairs;
  Vec3 sum_albedo, sum_normal, sum_emitted;
  for (int k = 0; k < options.spp; ++k) {
    const PathSampler sampler(options.seed, uint64_t(frame), i, uint64_t(k));
    const double jx = sampler.Get(0), jy = sampler.Get(1);
    const PathResult r = TraceGradientPaths(s.embree,
                                            scene,
                                            s.camera,
                                            x + jx,
                                            y + jy,
                                            std::span(so.offsets.data(), so.n),
                                            sampler,
                                            options.path,
                                            std::span(pairs.data(), so.n),
                                            scratch);
    film->base(i).Add(film->mis_primal() && so.n > 0 ? OwnShare(pairs, so.n) : r.radiance);
    rays += r.rays;
    sum_albedo += r.albedo;
    sum_normal += r.normal;
    sum_emitted += r.emitted;
    for (size_t j = 0; j < so.n; ++j) {
      so.moments[j]->Add(pairs[j].gradient * so.sign[j]);
      if (so.shares[j]) so.shares[j]->Add(pairs[j].offset / so.landing_pairs[j]);
    }
    if (pm.dt_valid) {
      const PathResult rt = TracePath(s.embree_next,
                                      scene,
                                      s.camera_next,
                                      x + jx + pm.fu,
                                      y + jy + pm.fv,
                                      sampler,
                                      options.path,
                                      scratch);
      // With the very-direct split dt, like dx and dy, is a difference
      // of radiance - emitted.
      film->temporal(i).Add(options.path.very_direct
                                ? (rt.radiance - rt.emitted) - (r.radiance - r.emitted)
                                : rt.radiance - r.radiance);
      rays += rt.rays;
    }
  }
  int feature_samples = options.spp;
  if (options.UsesAuxSamples()) {
    AuxFeatures(
        s.embree, scene, s.camera, options, lattice, frame, i, x, y, &sum_albedo, &sum_normal);
    feature_samples = options.aux_spp;
    rays += options.aux_spp;
  }
  film->SetFeatures(i,
                    sum_albedo / double(feature_samples),
                    sum_normal / double(feature_samples),
                    sum_emitted / double(options.spp),
                    rays);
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

Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats) {
  TGPT_RETURN_IF_ERROR(options.Validate());
  // A default-constructed or failed-to-load description has no camera.
  if (scene.camera.empty() || scene.objects.empty() || scene.width < 1 || scene.height < 1) {
    return Status::Error("render: the scene has no camera, objects or pixels");
  }
  const Stopwatch start;
  FrameSetup setup(scene, frame);
  TGPT_RETURN_IF_ERROR(setup.Build(scene, frame, options));
  const int w = scene.width, h = scene.height;
  Film film(w, h, options.mode == RenderMode::kGpt, options.temporal_gradients, options.mis_primal);
  const int lattice = LatticeGenerator(options.aux_spp);
  const int tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  tbb::parallel_for(0, tiles_x * tiles_y, [&](int tile) {
    PathScratch scratch;
    const int x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
    for (int y = y0; y < std::min(y0 + kTile, h); ++y) {
      for (int x = x0; x < std::min(x0 + kTile, w); ++x) {
        RenderPixel(setup, scene, options, frame, lattice, x, y, scratch, &film);
      }
    }
  });
  FrameBuffers f = film.Resolve(&stats->paths, &stats->rays);
  SetMetadata(scene, options, frame, setup.camera, &f.metadata());
  stats->seconds = start.Seconds();
  *out = std::move(f);
  return Status::Ok();
}

}  // namespace tgpt
