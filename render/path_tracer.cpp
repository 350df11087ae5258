#include "render/path_tracer.h"

#include <chrono>

#include <oneapi/tbb/parallel_for.h>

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
        const double pdf_light = scene.LightPdfArea(hit.object, hit.triangle) * hit.t * hit.t / cos_light;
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
        if (f.MaxComponent() > 0 && scene.Visible(hit.point + ng * eps, ls.point + ls.normal * Epsilon(ls.point))) {
          const double pdf_light = ls.pdf_area * dist2 / cos_l;
          const double weight = PowerHeuristic(pdf_light, bsdf.Pdf(wo, wi));
          result.radiance += beta * f * ls.emission * (std::abs(wi.z) * weight / pdf_light);
        }
      }
    }
    // BSDF sampling.
    const BsdfSample bs = bsdf.Sample(wo, sampler.Get(BounceDimension(bounce, 3)),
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

Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats) {
  std::string error;
  if (!options.IsValid(&error)) return Status::Error(error);
  const auto start = std::chrono::steady_clock::now();
  const double t = scene.Time(frame);
  EmbreeScene embree;
  TGPT_RETURN_IF_ERROR(embree.Build(scene, t));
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
  FrameBuffers f(w, h);
  for (Layer l : {Layer::kColor, Layer::kVariance, Layer::kAlbedo, Layer::kNormal, Layer::kDepth, Layer::kForward,
                  Layer::kBackward}) {
    f.AddLayer(l);
  }
  auto color = f.LayerPlanes(Layer::kColor);
  auto variance = f.LayerPlanes(Layer::kVariance);
  auto albedo = f.LayerPlanes(Layer::kAlbedo);
  auto normal = f.LayerPlanes(Layer::kNormal);
  auto depth = f.Channel("depth.Z");
  auto fwd = f.LayerPlanes(Layer::kForward);
  auto bwd = f.LayerPlanes(Layer::kBackward);
  const int tiles_x = (w + kTile - 1) / kTile, tiles_y = (h + kTile - 1) / kTile;
  tbb::parallel_for(0, tiles_x * tiles_y, [&](int tile) {
    const int x0 = (tile % tiles_x) * kTile, y0 = (tile / tiles_x) * kTile;
    for (int y = y0; y < std::min(y0 + kTile, h); ++y) {
      for (int x = x0; x < std::min(x0 + kTile, w); ++x) {
        const size_t i = size_t(y) * w + x;
        Vec3 sum, sum2, sum_albedo, sum_normal;
        for (int s = 0; s < options.spp; ++s) {
          const PathSampler sampler(options.seed, uint64_t(frame), i, uint64_t(s));
          const PathResult r = TracePath(embree, scene, camera, x + sampler.Get(0), y + sampler.Get(1), sampler, options);
          sum += r.radiance;
          sum2 += r.radiance * r.radiance;
          sum_albedo += r.albedo;
          sum_normal += r.normal;
        }
        const double n = options.spp;
        const Vec3 mean = sum / n;
        // Variance of the mean: the sample variance over n.
        const Vec3 var = n > 1 ? (sum2 - mean * mean * n) / (n - 1) / n : Vec3();
        for (int c = 0; c < 3; ++c) {
          color[c][i] = float(mean[c]);
          variance[c][i] = float(std::max(0.0, var[c]));
          albedo[c][i] = float(sum_albedo[c] / n);
          normal[c][i] = float(sum_normal[c] / n);
        }
        // Depth and motion of the surface seen through the pixel centre.
        const double cx = x + 0.5, cy = y + 0.5;
        const Ray ray = camera.GenerateRay(cx, cy);
        const SurfaceHit hit = embree.Intersect(ray);
        double nx = cx, ny = cy, bx = cx, by = cy;
        if (hit.hit) {
          depth[i] = float(hit.t);
          if (!camera_next.Project(to_next[size_t(hit.object)].Point(hit.point), &nx, &ny)) nx = cx, ny = cy;
          if (!camera_prev.Project(to_prev[size_t(hit.object)].Point(hit.point), &bx, &by)) bx = cx, by = cy;
        } else {
          depth[i] = kMissDepth;
          if (!camera_next.ProjectDirection(ray.direction, &nx, &ny)) nx = cx, ny = cy;
          if (!camera_prev.ProjectDirection(ray.direction, &bx, &by)) bx = cx, by = cy;
        }
        fwd[0][i] = float(nx - cx), fwd[1][i] = float(ny - cy);
        bwd[0][i] = float(bx - cx), bwd[1][i] = float(by - cy);
      }
    }
  });
  FrameMetadata& m = f.metadata();
  m.frame = frame;
  m.spp = options.spp;
  m.seed = int(options.seed);
  m.scene = scene.path;
  m.mode = "pt";
  std::array<float, 16> wc, wn;
  const Mat4 world_to_camera = camera.WorldToCamera(), world_to_ndc = camera.WorldToNdc();
  for (int k = 0; k < 16; ++k) wc[size_t(k)] = float(world_to_camera.m[size_t(k)]), wn[size_t(k)] = float(world_to_ndc.m[size_t(k)]);
  m.world_to_camera = wc;
  m.world_to_ndc = wn;
  stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stats->paths = int64_t(w) * h * options.spp;
  m.render_seconds = stats->seconds;
  *out = std::move(f);
  return Status::Ok();
}

}  // namespace tgpt
