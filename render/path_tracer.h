// The path tracer: unidirectional path tracing with next-event estimation,
// multiple importance sampling (power heuristic) between BSDF and light
// sampling, and Russian roulette (Veach 1997; pbrt-v4's PathIntegrator).
//
// RenderFrame writes one frame in the format of docs/format.md: colour and
// its variance, albedo, normal and depth, and forward and backward motion.
// Gradient-domain sampling (--mode gpt) is not implemented yet.
#pragma once

#include <cstdint>

#include "io/frame_buffers.h"
#include "render/embree_scene.h"
#include "render/sampler.h"
#include "render/scene.h"

namespace tgpt {

struct RenderOptions {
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

/// Renders frame `frame` in pt mode.
Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats);

}  // namespace tgpt
