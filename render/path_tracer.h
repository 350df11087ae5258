// The path tracer: unidirectional path tracing with next-event estimation,
// multiple importance sampling (power heuristic) between BSDF and light
// sampling, and Russian roulette (Veach 1997; pbrt-v4's PathIntegrator).
//
// RenderFrame writes one frame in the format of docs/format.md: colour and
// its variance, albedo, normal and depth, and forward and backward motion.
//
// In gpt mode every base path also traces offset paths that share its
// sub-pixel position and random numbers:
// - four spatial offsets at pixels (x +- 1, y) and (x, y +- 1), with the
//   random-replay shift (the identity in primary sample space, Jacobian 1).
//   Each pixel pair is estimated from both of its pixels, with the balance
//   heuristic weights 1/2 that an invertible unit-Jacobian shift gets
//   (Kettunen et al. 2015, Gradient-Domain Path Tracing, section 4).
//   The hybrid reconnection / half-vector shift of the paper is not
//   implemented yet.
// - one temporal offset in frame k+1 at the film position p + forward(p),
//   replaying the same numbers in the scene at t_{k+1} (Manzi et al. 2016).
#pragma once

#include <cstdint>

#include "io/frame_buffers.h"
#include "render/embree_scene.h"
#include "render/sampler.h"
#include "render/scene.h"

namespace tgpt {

enum class RenderMode { kPt, kGpt };

struct RenderOptions {
  RenderMode mode = RenderMode::kPt;
  int spp = 16;
  uint32_t seed = 1;
  // Longest path, in bounces (a camera ray that hits a light is 1 bounce... of 0).
  int max_depth = 8;
  // Russian roulette starts at this bounce.
  int rr_depth = 3;
  bool IsValid(std::string* error) const;
};

struct RenderStats {
  double seconds = 0;
  int64_t paths = 0;
};

/// The radiance along one camera path, and what the first hit saw.
struct PathResult {
  Vec3 radiance;
  Vec3 albedo, normal;
  bool hit = false;
};

/// Traces one path from the film position (px, py) with the numbers of `sampler`.
PathResult TracePath(const EmbreeScene& scene,
                     const SceneDescription& description,
                     const Camera& camera,
                     double px,
                     double py,
                     const PathSampler& sampler,
                     const RenderOptions& options);

/// Renders frame `frame` of `scene`.
Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats);

}  // namespace tgpt
