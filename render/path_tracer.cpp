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

}  // namespace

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
  const bool gpt = options.mode == RenderMode::kGpt;
  const double t = scene.Time(frame);
  EmbreeScene embree;
  TGPT_RETURN_IF_ERROR(embree.Build(scene, t));
  // Frame k+1 for the temporal offset paths; the scene's last frame has none.
  const bool has_next = gpt && options.temporal_gradients && frame + 1 < scene.frames;
  EmbreeScene embree_next;
  if (has_next) TGPT_RETURN_IF_ERROR(embree_next.Build(scene, scene.Time(frame + 1)));
  const Camera camera = scene.CameraAt(t);
  const Camera camera_next = scene.CameraAt(scene.Time(frame + 1));
  const Camera camera_prev = scene.CameraAt(scene.Time(frame - 1));
  std::vector<Mat4> to_next(scene.objects.size()), to_prev(scene.objects.size());
  for (size_t o = 0; o < scene.objects.size(); ++o) {
    const Mat4 inv = embree.transform(int(o)).AffineInverse();
    to_next[o] = scene.objects[o].TransformAt(scene.Time(frame + 1)) * inv;
    to_prev[o] = scene.objects[o].TransformAt(scene.Time(frame - 1)) * inv;
  }
  const int w = scene.width, h = scene.height;
  const size_t n = size_t(w) * h;
  FrameBuffers f(w, h);
  for (Layer l : {Layer::kColor,
                  Layer::kVariance,
                  Layer::kEmitted,
                  Layer::kAlbedo,
                  Layer::kNormal,
                  Layer::kDepth,
                  Layer::kForward,
                  Layer::kBackward}) {
    f.AddLayer(l);
  }
  if (gpt) {
    for (Layer l : {Layer::kDx, Layer::kDy, Layer::kDxVariance, Layer::kDyVariance}) f.AddLayer(l);
    if (options.temporal_gradients) {
      for (Layer l : {Layer::kDt, Layer::kDtValid, Layer::kDtVariance}) f.AddLayer(l);
    }
  }
  // Per-pixel moments: base; offsets +x, -x, +y, -y, each as its share of
  // a forward difference (the -1 offsets' estimates negated); temporal.
  std::vector<Moments> base(n), plus_x, minus_x, plus_y, minus_y, temporal;
  if (gpt) {
    for (auto* v : {&plus_x, &minus_x, &plus_y, &minus_y, &temporal}) v->assign(n, Moments());
  }
  std::vector<PixelMotion> motion(n);
  auto emitted = f.LayerPlanes(Layer::kEmitted);
  std::vector<int64_t> pixel_rays(n);
  auto albedo = f.LayerPlanes(Layer::kAlbedo);
  auto normal = f.LayerPlanes(Layer::kNormal);
  const int lattice = LatticeGenerator(options.aux_spp);
  const int tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  tbb::parallel_for(0, tiles_x * tiles_y, [&](int tile) {
    PathScratch scratch;
    const int x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
    for (int y = y0; y < std::min(y0 + kTile, h); ++y) {
      for (int x = x0; x < std::min(x0 + kTile, w); ++x) {
        const size_t i = size_t(y) * w + x;
        // Depth and motion of the surface seen through the pixel centre.
        PixelMotion& pm = motion[i];
        const double cx = x + 0.5, cy = y + 0.5;
        const Ray ray = camera.GenerateRay(cx, cy);
        const SurfaceHit hit = embree.Intersect(ray);
        int64_t rays = 1;
        // Motion is the difference of two projections of the same point, so
        // static content gets exactly 0 whatever the rounding of the hit point.
        double px = cx, py = cy, nx = cx, ny = cy, bx = cx, by = cy;
        bool next_ok = false;
        Vec3 next_point;
        if (hit.hit) {
          pm.depth = float(hit.t);
          if (!camera.Project(hit.point, &px, &py)) px = cx, py = cy;
          next_point = to_next[size_t(hit.object)].Point(hit.point);
          next_ok = camera_next.Project(next_point, &nx, &ny);
          if (!next_ok) nx = px, ny = py;
          if (!camera_prev.Project(to_prev[size_t(hit.object)].Point(hit.point), &bx, &by))
            bx = px, by = py;
        } else {
          pm.depth = kMissDepth;
          if (!camera.ProjectDirection(ray.direction, &px, &py)) px = cx, py = cy;
          next_ok = camera_next.ProjectDirection(ray.direction, &nx, &ny);
          if (!next_ok) nx = px, ny = py;
          if (!camera_prev.ProjectDirection(ray.direction, &bx, &by)) bx = px, by = py;
        }
        // Exactly 0 when the camera and the object are still.
        pm.fu = nx - px, pm.fv = ny - py, pm.bu = bx - px, pm.bv = by - py;
        nx = cx + pm.fu, ny = cy + pm.fv;
        if (has_next && next_ok && nx >= 0 && ny >= 0 && nx <= w && ny <= h) {
          // Visible in frame k+1: the ray through the new position sees the same surface.
          const SurfaceHit again = embree_next.Intersect(camera_next.GenerateRay(nx, ny));
          ++rays;
          if (hit.hit) {
            const double expected = Length(next_point - camera_next.position());
            pm.dt_valid = again.hit && again.object == hit.object &&
                          std::abs(again.t - expected) <= 1e-3 * expected + 1e-4;
          } else {
            pm.dt_valid = !again.hit;
          }
        }
        // The offsets whose pixel exists, and the moments each feeds.
        std::array<FilmOffset, kMaxOffsets> offsets;
        std::array<Moments*, kMaxOffsets> moments;
        std::array<double, kMaxOffsets> sign;
        size_t n_offsets = 0;
        auto add_offset = [&](bool exists, double dx, double dy, Moments* m, double s) {
          if (!exists) return;
          offsets[n_offsets] = {dx, dy};
          moments[n_offsets] = m;
          sign[n_offsets++] = s;
        };
        if (gpt) {
          add_offset(x + 1 < w, 1, 0, &plus_x[i], 1);
          add_offset(x > 0, -1, 0, &minus_x[i], -1);
          add_offset(y + 1 < h, 0, 1, &plus_y[i], 1);
          add_offset(y > 0, 0, -1, &minus_y[i], -1);
        }
        std::array<Vec3, kMaxOffsets> gradients;
        Vec3 sum_albedo, sum_normal, sum_emitted;
        for (int s = 0; s < options.spp; ++s) {
          const PathSampler sampler(options.seed, uint64_t(frame), i, uint64_t(s));
          const double jx = sampler.Get(0), jy = sampler.Get(1);
          const PathResult r = TraceGradientPaths(embree,
                                                  scene,
                                                  camera,
                                                  x + jx,
                                                  y + jy,
                                                  std::span(offsets.data(), n_offsets),
                                                  sampler,
                                                  options.path,
                                                  std::span(gradients.data(), n_offsets),
                                                  scratch);
          base[i].Add(r.radiance);
          rays += r.rays;
          sum_albedo += r.albedo;
          sum_normal += r.normal;
          sum_emitted += r.emitted;
          for (size_t j = 0; j < n_offsets; ++j) moments[j]->Add(gradients[j] * sign[j]);
          if (pm.dt_valid) {
            const PathResult rt = TracePath(embree_next,
                                            scene,
                                            camera_next,
                                            x + jx + pm.fu,
                                            y + jy + pm.fv,
                                            sampler,
                                            options.path,
                                            scratch);
            // With the very-direct split dt, like dx and dy, is a difference
            // of radiance - emitted.
            temporal[i].Add(options.path.very_direct
                                ? (rt.radiance - rt.emitted) - (r.radiance - r.emitted)
                                : rt.radiance - r.radiance);
            rays += rt.rays;
          }
        }
        int feature_samples = options.spp;
        if (options.UsesAuxSamples()) {
          AuxFeatures(
              embree, scene, camera, options, lattice, frame, i, x, y, &sum_albedo, &sum_normal);
          feature_samples = options.aux_spp;
          rays += options.aux_spp;
        }
        pixel_rays[i] = rays;
        for (int c = 0; c < 3; ++c) {
          albedo[c][i] = float(sum_albedo[c] / feature_samples);
          normal[c][i] = float(sum_normal[c] / feature_samples);
          emitted[c][i] = float(sum_emitted[c] / options.spp);
        }
      }
    }
  });
  auto color = f.LayerPlanes(Layer::kColor);
  auto variance = f.LayerPlanes(Layer::kVariance);
  auto depth = f.Channel("depth.Z");
  auto fwd = f.LayerPlanes(Layer::kForward);
  auto bwd = f.LayerPlanes(Layer::kBackward);
  int64_t paths = 0, rays = 0;
  for (size_t i = 0; i < n; ++i) {
    const Vec3 mean = base[i].Mean(), var = base[i].VarianceOfMean();
    for (int c = 0; c < 3; ++c) {
      color[c][i] = float(mean[c]);
      variance[c][i] = float(var[c]);
    }
    depth[i] = motion[i].depth;
    fwd[0][i] = float(motion[i].fu), fwd[1][i] = float(motion[i].fv);
    bwd[0][i] = float(motion[i].bu), bwd[1][i] = float(motion[i].bv);
    paths += base[i].n;
    rays += pixel_rays[i];
  }
  if (gpt) {
    auto dx = f.LayerPlanes(Layer::kDx), dy = f.LayerPlanes(Layer::kDy);
    auto dxv = f.LayerPlanes(Layer::kDxVariance), dyv = f.LayerPlanes(Layer::kDyVariance);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = size_t(y) * w + x;
        paths += plus_x[i].n + minus_x[i].n + plus_y[i].n + minus_y[i].n + temporal[i].n;
        // The pair (p, p+1) is estimated from p's +x offsets and from p+1's
        // -x offsets; their MIS weights sum to one over the pair.
        if (x + 1 < w) {
          const Vec3 m = plus_x[i].Mean() + minus_x[i + 1].Mean();
          const Vec3 v = plus_x[i].VarianceOfMean() + minus_x[i + 1].VarianceOfMean();
          for (int c = 0; c < 3; ++c) dx[c][i] = float(m[c]), dxv[c][i] = float(v[c]);
        }
        if (y + 1 < h) {
          const Vec3 m = plus_y[i].Mean() + minus_y[i + size_t(w)].Mean();
          const Vec3 v = plus_y[i].VarianceOfMean() + minus_y[i + size_t(w)].VarianceOfMean();
          for (int c = 0; c < 3; ++c) dy[c][i] = float(m[c]), dyv[c][i] = float(v[c]);
        }
      }
    }
  }
  if (gpt && options.temporal_gradients) {
    auto dt = f.LayerPlanes(Layer::kDt), dtv = f.LayerPlanes(Layer::kDtVariance);
    auto valid = f.Channel("dt.valid");
    for (size_t i = 0; i < n; ++i) {
      valid[i] = motion[i].dt_valid ? 1.0f : 0.0f;
      if (motion[i].dt_valid) {
        const Vec3 m = temporal[i].Mean(), v = temporal[i].VarianceOfMean();
        for (int c = 0; c < 3; ++c) dt[c][i] = float(m[c]), dtv[c][i] = float(v[c]);
      }
    }
  }
  FrameMetadata& m = f.metadata();
  m.frame = frame;
  m.spp = options.spp;
  if (options.UsesAuxSamples()) m.aux_spp = options.aux_spp;
  m.seed = int(options.seed);
  m.scene = scene.path;
  m.mode = gpt ? "gpt" : "pt";
  if (gpt)
    m.gradients =
        std::string(options.path.very_direct ? kGradientsOfIndirect : kGradientsOfRadiance);
  std::array<float, 16> wc, wn;
  const Mat4 world_to_camera = camera.WorldToCamera(), world_to_ndc = camera.WorldToNdc();
  for (int k = 0; k < 16; ++k)
    wc[size_t(k)] = float(world_to_camera.m[size_t(k)]),
    wn[size_t(k)] = float(world_to_ndc.m[size_t(k)]);
  m.world_to_camera = wc;
  m.world_to_ndc = wn;
  stats->seconds = start.Seconds();
  stats->paths = paths;
  stats->rays = rays;
  *out = std::move(f);
  return Status::Ok();
}

}  // namespace tgpt
