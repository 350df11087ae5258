// Renders frames: the path tracer of render/integrator.h over the film, in
// tiles with oneTBB, into the frame format of docs/format.md (colour and its
// variance, albedo, normal and depth, forward and backward motion).
//
// In gpt mode every base path also traces offset paths that share its
// sub-pixel position and random numbers:
// - four spatial offsets at pixels (x +- 1, y) and (x, y +- 1) with the
//   hybrid shift (TraceGradientPaths). The pair (p, p + 1) is estimated from
//   p's +1 offsets and from p + 1's -1 offsets; their MIS weights sum to one,
//   so dx is the sum of the two estimates (Kettunen et al. 2015, section 4).
// - one temporal offset in frame k+1 at the film position p + forward(p),
//   replaying the same numbers in the scene at t_{k+1} (Manzi et al. 2016):
//   dt = f(offset) - f(base), valid where the surface seen through the pixel
//   centre is visible at p + forward(p) in frame k+1 (the renderer's own
//   visibility test, one ray; motion/warp.h's CorrespondenceMask estimates
//   the same from the layers of frames that lack dt.valid).
// - the colour is the MIS-combined primal of the G-PT reference: each pair
//   (p, q) of neighbours, its two estimates taken together (p's base paths
//   with offsets into q, q's with offsets into p), estimates L(p) from the
//   MIS-weighted shares PairEstimate::base of p's paths and
//   PairEstimate::offset of q's; the colour of p is the mean of these
//   estimates over its k_p pairs:
//     C(p) = (1/k_p) sum_q [ E_p(base share towards q) + E_q(offset share into p) ].
//   The shares from different pixels are independent, so the variance layer
//   is the sum of their variances of the mean. On smooth content, where
//   w is about 1/2, this is about a third of the base paths' variance, at
//   no extra rays. RenderOptions::mis_primal = false (--primal base) keeps
//   the base paths alone: pt's estimator (bit for bit pt's colour where no
//   Russian roulette runs; the roulette of gpt paths follows the brightest
//   path of each pair).
#pragma once

#include <cstdint>
#include <vector>

#include "io/frame_buffers.h"
#include "render/integrator.h"
#include "render/scene.h"

namespace tgpt {

enum class RenderMode { kPt, kGpt };

struct RenderOptions {
  RenderMode mode = RenderMode::kPt;
  int spp = 16;
  uint32_t seed = 1;
  // Camera samples of the feature layers (albedo, N), first hits only, apart
  // from the paths, when more than spp; otherwise (and with 0) the paths'
  // first hits. tgpt:auxSpp records it. 16 add 10-20% to a gpt 4-spp
  // render (docs/scenes.md).
  int aux_spp = 16;
  /// True when albedo and N come from aux samples (aux_spp > spp).
  bool UsesAuxSamples() const { return aux_spp > spp; }
  PathOptions path;
  // gpt mode: trace the temporal offset paths (the dt layers).
  bool temporal_gradients = true;
  // gpt mode: the colour is the MIS-combined primal (below), not the base
  // paths alone. tgpt:primal records which.
  bool mis_primal = true;
  /// An error names the option at fault, as the CLI spells it.
  Status Validate() const;
};

struct RenderStats {
  double seconds = 0;
  int64_t paths = 0;
  // Embree queries (closest-hit and shadow rays), the motion pass included.
  int64_t rays = 0;
};

/// The layers RenderFrame writes with `options` (docs/format.md): colour,
/// variance, emitted, albedo, N, depth and motion; in gpt mode dx, dy and
/// their variances, and dt, dt.valid and dt's variance with temporal
/// gradients (in every frame; the last one's dt.valid is 0).
std::vector<Layer> RenderedLayers(const RenderOptions& options);

/// Renders frame `frame` of `scene`.
Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats);

}  // namespace tgpt
