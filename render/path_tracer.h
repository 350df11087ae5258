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
// - temporal gradients, by default (--dt offsets) from one temporal offset
//   per sample in frame k+1 at the film position p + forward(p), replaying
//   the same numbers in the scene at t_{k+1} (Manzi et al. 2016): dt =
//   f(offset) - f(base), about one more path per sample.
// - or (--dt replay) at no extra paths, from two buckets of samples per
//   frame (Manzi et al. 2016, section 5; the reference implementation's
//   two half-spp passes): bucket B, spp - spp/2 samples with fresh numbers,
//   and bucket A, spp/2 samples that replay the numbers of frame k-1's
//   bucket B. Pixel p of frame k and p' = p + round(forward_k(p)) of frame
//   k+1 are a pair when also p = p' + round(backward_{k+1}(p')) (one to
//   one; motion/warp.h's WholePixelMotion rounds). Sample s of p's bucket B
//   and sample s of p''s bucket A use the same numbers; the replay's jitter
//   j is shifted by forward_k(p) - round(forward_k(p)) modulo the pixel, so
//   it lands at p + j + forward_k(p), on the base path's moved point, unless
//   the shift wraps it. The jitter stays uniform over p', so dt(p) =
//   mean_s [f(A_{k+1}(p', s)) - f(B_k(p, s))] estimates I_{k+1}(p') - I_k(p)
//   over spp/2 correlated pairs, and every path is a primal (and dx, dy)
//   sample of its own frame. With one pair (spp 2 or 3), dt's variance
//   layer is the pair's square (no less than its variance). A pixel without
//   a pair in frame k-1 traces its bucket A with fresh numbers. The header
//   says dt pairs whole pixels (tgpt:dtMotion).
// - dt is valid where (--dt replay) p has a pair and the surface seen
//   through p's centre is visible at p + forward(p) in frame k+1 (the
//   renderer's own visibility test, one ray; motion/warp.h's
//   CorrespondenceMask estimates the same from the layers of frames that
//   lack dt.valid).
// - With --dt replay, SequenceRenderer traces frame k's B and, in
//   lockstep, frame k+1's replays of it; a frame rendered on its own traces
//   its replays of frame k-1 itself, bit for bit the same.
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
#include <memory>
#include <span>
#include <vector>

#include "io/frame_buffers.h"
#include "render/integrator.h"
#include "render/scene.h"

namespace tgpt {

enum class RenderMode { kPt, kGpt };

// Where gpt's dt comes from (the top of this file): one temporal offset path
// per sample (--dt offsets, the default), or the two buckets of samples,
// half of which replay the previous frame's numbers (--dt replay).
enum class DtMode { kOffsetPaths, kReplay };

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
  // gpt mode: the dt layers, from temporal offset paths or from replays (below).
  bool temporal_gradients = true;
  DtMode dt = DtMode::kOffsetPaths;
  /// True when dt comes from the two buckets (--dt replay).
  bool Replays() const {
    return mode == RenderMode::kGpt && temporal_gradients && dt == DtMode::kReplay;
  }
  // gpt mode: the colour is the MIS-combined primal (below), not the base
  // paths alone. tgpt:primal records which.
  bool mis_primal = true;
  /// An error names the option at fault, as the CLI spells it.
  Status Validate() const;
};

struct RenderStats {
  double seconds = 0;
  // Base and offset paths traced (the replays into the next frame included).
  int64_t paths = 0;
  // Embree queries (closest-hit and shadow rays), the motion pass included.
  int64_t rays = 0;
};

/// "offsets" or "replay" (the --dt option), and back; an error names the
/// option.
Status ParseDtMode(const std::string& name, DtMode* mode);
std::string_view DtModeName(DtMode mode);

/// The layers RenderFrame writes with `options` (docs/format.md): colour,
/// variance, emitted, albedo, N, depth and motion; in gpt mode dx, dy and
/// their variances, and dt, dt.valid and dt's variance with temporal
/// gradients (in every frame; the last one's dt.valid is 0).
std::vector<Layer> RenderedLayers(const RenderOptions& options);

/// Renders the frames of one scene. Each call renders one frame, whatever
/// the order; a call for frame k right after the call for frame k-1 reuses
/// the replays of frame k-1's numbers that it traced into frame k, where a
/// call for any other frame traces them itself, so a frame's bits do not
/// depend on what was rendered before it (nor on the thread count).
/// Not for concurrent use.
class SequenceRenderer {
 public:
  /// `scene` must outlive the renderer and not change during its life (a
  /// call reuses the last call's film and may carry its next frame).
  SequenceRenderer(const SceneDescription& scene, const RenderOptions& options);
  ~SequenceRenderer();
  SequenceRenderer(const SequenceRenderer&) = delete;
  SequenceRenderer& operator=(const SequenceRenderer&) = delete;

  /// Renders frame `frame`; an error outside 0 <= frame < scene.frames.
  /// An error does not name the scene file (a vertex beyond float range
  /// names the object and the time): the caller names it, with the frame.
  /// Stats count what this call traced. A failed call drops the carried
  /// frame (the next call sets it up itself).
  Status Render(int frame, FrameBuffers* out, RenderStats* stats);

 private:
  struct FrameState;
  // Sets up frame `frame`: its scene, and `with_film` its film and motion,
  // and its pairs with the frame before it when `pair_with_previous`
  // (frame >= 1). The motion rays are
  // counted in `rays` (empty: the new film's own counts). The film is the
  // spare one when there is one. With `since` (frame k's BVH, for frame
  // k+1's of --dt offsets) the BVH also knows what moved since then
  // (EmbreeScene::Build).
  Status SetUp(int frame,
               bool pair_with_previous,
               bool with_film,
               std::span<int64_t> rays,
               const EmbreeScene* since,
               std::unique_ptr<FrameState>* out);
  // Sets up frame k+1 for frame k (`cur`), whose dt it is (with --dt replay
  // its film and its pairs with frame k), and marks where frame k's dt is
  // valid.
  Status SetUpNext(FrameState& cur, std::unique_ptr<FrameState>* out);

  const SceneDescription& scene_;  // unchanged between calls
  RenderOptions options_;
  std::unique_ptr<FrameState> next_;  // frame k+1, with its replays of the last call's frame k
  // The last call's spent film alone (no scene), zeroed and reused by the
  // next SetUp rather than allocated and first touched anew.
  std::unique_ptr<FrameState> spare_;
};

/// Renders frame `frame` of `scene` on its own (a SequenceRenderer's one
/// call; the caller names the scene in an error).
Status RenderFrame(const SceneDescription& scene,
                   int frame,
                   const RenderOptions& options,
                   FrameBuffers* out,
                   RenderStats* stats);

}  // namespace tgpt
