#include "render/path_tracer.h"

#include <oneapi/tbb/parallel_for.h>

#include <chrono>

#include "render/bsdf.h"
#include "render/sampler.h"

namespace tgpt {
namespace {

constexpr int kTile = 16;
// Depth written where a ray escapes to the environment.
constexpr float kMissDepth = 1e10f;

double Epsilon(const Vec3& p) {
  return 1e-4 * std::max(1.0, std::max(std::abs(p.x), std::max(std::abs(p.y), std::abs(p.z))));
}

double PowerHeuristic(double a, double b) { return a * a / (a * a + b * b); }

}  // namespace

bool RenderOptions::IsValid(std::string* error) const {
  if (spp < 1) {
    *error = fmt::format("--spp {}: must be >= 1", spp);
  } else if (max_depth < 1 || max_depth > 1000) {
    *error = fmt::format("--max-depth {}: must be in 1..1000", max_depth);
  } else if (rr_depth < 1) {
    *error = "Russian roulette depth must be >= 1";
  } else {
    return true;
  }
  return false;
}

PathResult TracePath(const EmbreeScene& scene,
                     const SceneDescription& description,
                     const Camera& camera,
                     double px,
                     double py,
                     const PathSampler& sampler,
                     const RenderOptions& options) {
  PathResult result;
  Ray ray = camera.GenerateRay(px, py);
  Vec3 beta(1, 1, 1);
  bool delta_bounce = true;  // the camera ray counts as a delta "bounce"
  double bsdf_pdf = 0;
  for (int bounce = 0; bounce < options.max_depth; ++bounce) {
    const SurfaceHit hit = scene.Intersect(ray);
    if (!hit.hit) {
      // The environment is reached by BSDF sampling only: weight 1.
      result.radiance += beta * description.environment;
      break;
    }
    const Object& object = description.objects[size_t(hit.object)];
    const Material& material = description.materials[size_t(object.material)];
    const Bsdf bsdf(material);
    const Vec3 wo_world = -ray.direction;
    if (bounce == 0) {
      result.hit = true;
      result.albedo = bsdf.Albedo();
      result.normal = hit.shading_normal;
    }
    // Emission from the front face, MIS-weighted against light sampling.
    const double cos_light = Dot(hit.geometric_normal, wo_world);
    if (object.is_emissive() && cos_light > 0) {
      double weight = 1;
      if (!delta_bounce) {
        const double pdf_light =
            scene.LightPdfArea(hit.object, hit.triangle) * hit.t * hit.t / cos_light;
        weight = PowerHeuristic(bsdf_pdf, pdf_light);
      }
      result.radiance += beta * object.emission * weight;
    }
    if (bounce + 1 >= options.max_depth) break;
    // Shading frame. Opaque surfaces are two-sided: face the normals to wo.
    Vec3 ng = hit.geometric_normal, ns = hit.shading_normal;
    if (material.type != MaterialType::kGlass && Dot(ng, wo_world) < 0) {
      ng = -ng;
      ns = -ns;
    }
    const Frame frame = Frame::FromZ(ns);
    const Vec3 wo = frame.ToLocal(wo_world);
    const double eps = Epsilon(hit.point);
    // Next-event estimation.
    if (!bsdf.is_delta() && scene.has_lights()) {
      const LightSample ls = scene.SampleLight(sampler.Get(BounceDimension(bounce, 0)),
                                               sampler.Get(BounceDimension(bounce, 1)),
                                               sampler.Get(BounceDimension(bounce, 2)));
      const Vec3 to_light = ls.point - hit.point;
      const double dist2 = Dot(to_light, to_light);
      const Vec3 wi_world = to_light / std::sqrt(dist2);
      const double cos_l = -Dot(ls.normal, wi_world);
      if (cos_l > 0 && Dot(ng, wi_world) > 0 && ls.pdf_area > 0) {
        const Vec3 wi = frame.ToLocal(wi_world);
        const Vec3 f = bsdf.Eval(wo, wi);
        if (f.MaxComponent() > 0 &&
            scene.Visible(hit.point + ng * eps, ls.point + ls.normal * Epsilon(ls.point))) {
          const double pdf_light = ls.pdf_area * dist2 / cos_l;
          const double weight = PowerHeuristic(pdf_light, bsdf.Pdf(wo, wi));
          result.radiance += beta * f * ls.emission * (std::abs(wi.z) * weight / pdf_light);
        }
      }
    }
    // BSDF sampling.
    const BsdfSample bs = bsdf.Sample(wo,
                                      sampler.Get(BounceDimension(bounce, 3)),
                                      sampler.Get(BounceDimension(bounce, 4)),
                                      sampler.Get(BounceDimension(bounce, 5)));
    if (!bs.valid) break;
    const Vec3 wi_world = frame.FromLocal(bs.wi);
    // Shading normals must not send light through the geometric surface the wrong way.
    const bool reflect = bs.wi.z * wo.z > 0;
    const double side = Dot(ng, wi_world) * Dot(ng, wo_world);
    if ((reflect && side <= 0) || (!reflect && side >= 0)) break;
    beta *= bs.weight;
    delta_bounce = bs.delta;
    bsdf_pdf = bs.pdf;
    ray = {hit.point + ng * (Dot(ng, wi_world) > 0 ? eps : -eps), wi_world};
    if (bounce + 1 >= options.rr_depth) {
      const double q = std::min(0.95, beta.MaxComponent());
      if (!(sampler.Get(BounceDimension(bounce, 6)) < q)) break;
      beta = beta / q;
    }
  }
  return result;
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

}  // namespace

Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats) {
  std::string error;
  if (!options.IsValid(&error)) return Status::Error(error);
  // A default-constructed or failed-to-load description has no camera.
  if (scene.camera.empty() || scene.objects.empty() || scene.width < 1 || scene.height < 1) {
    return Status::Error("render: the scene has no camera, objects or pixels");
  }
  const auto start = std::chrono::steady_clock::now();
  const bool gpt = options.mode == RenderMode::kGpt;
  const double t = scene.Time(frame);
  EmbreeScene embree;
  TGPT_RETURN_IF_ERROR(embree.Build(scene, t));
  // Frame k+1 for the temporal offset paths; the scene's last frame has none.
  const bool has_next = gpt && frame + 1 < scene.frames;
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
                  Layer::kAlbedo,
                  Layer::kNormal,
                  Layer::kDepth,
                  Layer::kForward,
                  Layer::kBackward}) {
    f.AddLayer(l);
  }
  if (gpt) {
    for (Layer l : {Layer::kDx,
                    Layer::kDy,
                    Layer::kDt,
                    Layer::kDtValid,
                    Layer::kDxVariance,
                    Layer::kDyVariance,
                    Layer::kDtVariance}) {
      f.AddLayer(l);
    }
  }
  // Per-pixel moments: base; offsets +x, -x, +y, -y as (offset - base) or
  // (base - offset) so each estimates a forward difference; temporal.
  std::vector<Moments> base(n), plus_x, minus_x, plus_y, minus_y, temporal;
  if (gpt) {
    for (auto* v : {&plus_x, &minus_x, &plus_y, &minus_y, &temporal}) v->assign(n, Moments());
  }
  std::vector<PixelMotion> motion(n);
  auto albedo = f.LayerPlanes(Layer::kAlbedo);
  auto normal = f.LayerPlanes(Layer::kNormal);
  const int tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  tbb::parallel_for(0, tiles_x * tiles_y, [&](int tile) {
    const int x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
    for (int y = y0; y < std::min(y0 + kTile, h); ++y) {
      for (int x = x0; x < std::min(x0 + kTile, w); ++x) {
        const size_t i = size_t(y) * w + x;
        // Depth and motion of the surface seen through the pixel centre.
        PixelMotion& pm = motion[i];
        const double cx = x + 0.5, cy = y + 0.5;
        const Ray ray = camera.GenerateRay(cx, cy);
        const SurfaceHit hit = embree.Intersect(ray);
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
          if (hit.hit) {
            const double expected = Length(next_point - camera_next.position());
            pm.dt_valid = again.hit && again.object == hit.object &&
                          std::abs(again.t - expected) <= 1e-3 * expected + 1e-4;
          } else {
            pm.dt_valid = !again.hit;
          }
        }
        Vec3 sum_albedo, sum_normal;
        for (int s = 0; s < options.spp; ++s) {
          const PathSampler sampler(options.seed, uint64_t(frame), i, uint64_t(s));
          const double jx = sampler.Get(0), jy = sampler.Get(1);
          const PathResult r = TracePath(embree, scene, camera, x + jx, y + jy, sampler, options);
          base[i].Add(r.radiance);
          sum_albedo += r.albedo;
          sum_normal += r.normal;
          if (!gpt) continue;
          auto offset = [&](int dx, int dy) {
            return TracePath(embree, scene, camera, x + dx + jx, y + dy + jy, sampler, options)
                .radiance;
          };
          if (x + 1 < w) plus_x[i].Add(offset(1, 0) - r.radiance);
          if (x > 0) minus_x[i].Add(r.radiance - offset(-1, 0));
          if (y + 1 < h) plus_y[i].Add(offset(0, 1) - r.radiance);
          if (y > 0) minus_y[i].Add(r.radiance - offset(0, -1));
          if (pm.dt_valid) {
            const PathResult rt = TracePath(
                embree_next, scene, camera_next, x + jx + pm.fu, y + jy + pm.fv, sampler, options);
            temporal[i].Add(rt.radiance - r.radiance);
          }
        }
        for (int c = 0; c < 3; ++c) {
          albedo[c][i] = float(sum_albedo[c] / options.spp);
          normal[c][i] = float(sum_normal[c] / options.spp);
        }
      }
    }
  });
  auto color = f.LayerPlanes(Layer::kColor);
  auto variance = f.LayerPlanes(Layer::kVariance);
  auto depth = f.Channel("depth.Z");
  auto fwd = f.LayerPlanes(Layer::kForward);
  auto bwd = f.LayerPlanes(Layer::kBackward);
  int64_t paths = 0;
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
  }
  if (gpt) {
    auto dx = f.LayerPlanes(Layer::kDx), dy = f.LayerPlanes(Layer::kDy),
         dt = f.LayerPlanes(Layer::kDt);
    auto dxv = f.LayerPlanes(Layer::kDxVariance), dyv = f.LayerPlanes(Layer::kDyVariance);
    auto dtv = f.LayerPlanes(Layer::kDtVariance);
    auto valid = f.Channel("dt.valid");
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = size_t(y) * w + x;
        paths += plus_x[i].n + minus_x[i].n + plus_y[i].n + minus_y[i].n + temporal[i].n;
        // The pair (p, p+1) is estimated from p's +x offsets and from p+1's
        // -x offsets, each with MIS weight 1/2.
        if (x + 1 < w) {
          const Vec3 m = (plus_x[i].Mean() + minus_x[i + 1].Mean()) * 0.5;
          const Vec3 v = (plus_x[i].VarianceOfMean() + minus_x[i + 1].VarianceOfMean()) * 0.25;
          for (int c = 0; c < 3; ++c) dx[c][i] = float(m[c]), dxv[c][i] = float(v[c]);
        }
        if (y + 1 < h) {
          const Vec3 m = (plus_y[i].Mean() + minus_y[i + size_t(w)].Mean()) * 0.5;
          const Vec3 v =
              (plus_y[i].VarianceOfMean() + minus_y[i + size_t(w)].VarianceOfMean()) * 0.25;
          for (int c = 0; c < 3; ++c) dy[c][i] = float(m[c]), dyv[c][i] = float(v[c]);
        }
        valid[i] = motion[i].dt_valid ? 1.0f : 0.0f;
        if (motion[i].dt_valid) {
          const Vec3 m = temporal[i].Mean(), v = temporal[i].VarianceOfMean();
          for (int c = 0; c < 3; ++c) dt[c][i] = float(m[c]), dtv[c][i] = float(v[c]);
        }
      }
    }
  }
  FrameMetadata& m = f.metadata();
  m.frame = frame;
  m.spp = options.spp;
  m.seed = int(options.seed);
  m.scene = scene.path;
  m.mode = gpt ? "gpt" : "pt";
  std::array<float, 16> wc, wn;
  const Mat4 world_to_camera = camera.WorldToCamera(), world_to_ndc = camera.WorldToNdc();
  for (int k = 0; k < 16; ++k)
    wc[size_t(k)] = float(world_to_camera.m[size_t(k)]),
    wn[size_t(k)] = float(world_to_ndc.m[size_t(k)]);
  m.world_to_camera = wc;
  m.world_to_ndc = wn;
  stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stats->paths = paths;
  m.render_seconds = stats->seconds;
  *out = std::move(f);
  return Status::Ok();
}

}  // namespace tgpt
