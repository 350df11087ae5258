// The path integrators: a unidirectional path tracer, and the same tracer
// with shifted offset paths for gradient-domain rendering.
//
// TracePath is unidirectional path tracing with next-event estimation,
// multiple importance sampling (power heuristic) between BSDF and light
// sampling, and Russian roulette (Veach 1997; pbrt-v4's PathIntegrator).
//
// TraceGradientPaths traces a base path and, in lockstep, one offset path per
// film offset with the hybrid shift of Kettunen et al. 2015 (Gradient-Domain
// Path Tracing, sections 4 and 5):
// - the offset's camera ray goes through the base's film position plus the
//   offset, so the film Jacobian is 1;
// - at the first pair of consecutive rough vertices the offset reconnects
//   to the base's next vertex, and from there on it shares the base's
//   vertices (Jacobian cos / distance^2 of the moved edge);
// - before that, at glossy and specular vertices, it copies the base's half
//   vector in tangent space (Jacobian (wi' . h) / (wi . h); 1 for delta lobes,
//   where the offset takes the same reflection or refraction lobe); at two
//   Lambertian vertices (whose next base vertex is not rough) it copies the
//   direction in tangent space (Jacobian 1);
// - a shift is refused (the offset dies) when the two vertices are of
//   different kinds, when one path escapes and the other does not, when
//   the reverse shift from the offset would reconnect, so the mapping is
//   invertible, or when a reconnection (to the base's next vertex or to
//   next-event estimation's light point) would reach it on the other face.
// The shift across one bounce, with its Jacobians, is render/shift.h; the
// vertices are render/vertex.h. TraceGradientPaths walks a path in named
// steps: the emission a vertex reaches, next-event estimation, the BSDF
// sample and Russian roulette, the offsets' shifts, and their packets.
//
// Every path length is weighted by the power heuristic over four
// strategies: BSDF and light sampling of the base path, and of the offset
// path seen as a base path of the neighbouring pixel. The weights of a pair
// sum to one over the pixel pair, so the forward-difference estimate of a
// pair is the sum of the estimate of the left pixel's +1 offset and that of
// the right pixel's -1 offset (the sign of the latter reversed).
//
// The offsets' rays of a bounce go to Embree as one packet, joined by the
// base's ray where it does not decide their shift: the camera rays, the
// shadow rays of next-event estimation, the offsets' reconnection tests with
// the base's next shadow ray, and at smooth and delta vertices the
// half-vector copies with the base's continuation.
//
// A vertex is rough when its material is diffuse, glossy with a GGX alpha of
// at least `shift_roughness`, or it is on an emitter (scenes give emitters
// diffuse materials). Next-event estimation runs at rough vertices only.
#pragma once

#include <memory>
#include <span>

#include "render/embree_scene.h"
#include "render/sampler.h"
#include "render/scene.h"

namespace tgpt {

struct PathOptions {
  // Longest path, in segments from the camera: 1 sees emitters only, 2 adds
  // direct lighting, and each further segment one bounce of indirect light.
  int max_depth = 8;
  // Russian roulette starts at this bounce.
  int rr_depth = 3;
  // GGX alpha below which a glossy vertex is not a reconnection vertex
  // (Kettunen et al.'s reference implementation uses 0.001).
  double shift_roughness = 0.001;
  // The G-PT reference's very-direct split: leave the light the camera sees
  // directly (PathResult::emitted) out of the gradients. Off by default: on
  // the Cornell box at 4 spp it leaves the light's pixel-coverage noise
  // unfiltered at its edges (bench/light_edges.py, docs/reconstruction.md).
  bool very_direct = false;
};

/// The radiance along one camera path, and what the first hit saw.
struct PathResult {
  Vec3 radiance;
  // The part of `radiance` that the camera ray sees directly: the emission
  // of its first hit, or the environment where it escapes (the G-PT
  // reference's "very direct" light). PathOptions::very_direct leaves it
  // out of the gradients.
  Vec3 emitted;
  Vec3 albedo, normal;
  bool hit = false;
  // Embree queries traced for this path and its offsets (each lane of a
  // packet counts as one): closest-hit and shadow rays. A replay's rays
  // that reuse a recorded hit or shadow ray (TraceReplay) count only the
  // queries among the moved objects that they still make.
  int rays = 0;
};

/// At most this many offset paths per base path.
inline constexpr int kMaxOffsets = 4;

struct FilmOffset {
  double dx = 0, dy = 0;
};

/// What one offset path gives its pair (sums over path lengths, per unit
/// of the base's pdf p): the MIS-weighted difference, and its two halves,
/// the base's share and the offset's, whose difference it is:
///   gradient = sum w (f(offset) |J| - f(base)) / p,
///   base     = sum w f(base) / p   (where the pair is unpaired, w is the
///                                   base's own MIS weight),
///   offset   = sum w f(offset) |J| / p.
/// With the pair's reverse estimate from the other pixel, `base` and
/// `offset` estimate the two pixels' radiance (the MIS-combined primal of
/// render/path_tracer.h).
struct PairEstimate {
  Vec3 gradient, base, offset;
};

/// The working state of one path and its offsets (about 4.5 KB): vertices,
/// shift plans and the lanes of the ray packets. Tracing a path writes each
/// part before reading it, so a renderer keeps one per thread (or tile) and
/// passes it to every call rather than have each path set it up again.
/// Not for concurrent use.
class PathScratch {
 public:
  PathScratch();
  ~PathScratch();
  PathScratch(const PathScratch&) = delete;
  PathScratch& operator=(const PathScratch&) = delete;

  struct State;
  State& state() { return *state_; }

 private:
  std::unique_ptr<State> state_;
};

/// The first surface seen through the film position (px, py): its albedo
/// (Bsdf::Albedo) and shading normal, as PathResult has them, 0 where the
/// ray escapes. One closest-hit ray; no path.
struct FirstHit {
  Vec3 albedo, normal;
};
FirstHit TraceFirstHit(const EmbreeScene& scene,
                       const SceneDescription& description,
                       const Camera& camera,
                       double px,
                       double py);

/// Traces one path from the film position (px, py) with the numbers of `sampler`.
PathResult TracePath(const EmbreeScene& scene,
                     const SceneDescription& description,
                     const Camera& camera,
                     double px,
                     double py,
                     const PathSampler& sampler,
                     const PathOptions& options,
                     PathScratch& scratch);

/// Traces the base path at (px, py) and an offset path at (px, py) +
/// offsets[j] for each j (at most kMaxOffsets). Returns the base path as
/// TracePath does, and sets pairs[j] to the estimates of the pair.
/// With options.very_direct the paths of one segment (the directly seen
/// emission, PathResult::emitted) are left out, as in the G-PT reference, so
/// the gradients are those of radiance - emitted.
/// With `record` the base path's rays, hits, vertices, light connections,
/// shadow rays and BSDF samples are kept in `scratch` for TraceReplay
/// (until the next call with `record`); on every call what its roulette
/// followed at each bounce is kept there, for its temporal offset's
/// (TraceReplay).
PathResult TraceGradientPaths(const EmbreeScene& scene,
                              const SceneDescription& description,
                              const Camera& camera,
                              double px,
                              double py,
                              std::span<const FilmOffset> offsets,
                              const PathSampler& sampler,
                              const PathOptions& options,
                              std::span<PairEstimate> pairs,
                              PathScratch& scratch,
                              bool record = false);

/// The temporal offset of --dt offsets: the base path last traced in
/// `scratch` (TraceGradientPaths), its numbers replayed in the next frame's
/// scene `next`, as TracePath traces them but for Russian roulette, which
/// follows at each bounce the larger of what this path carries on and what
/// the base path's roulette followed there. That is any function of the
/// numbers before the bounce's own, so the estimate stays unbiased; and
/// where the path is the base path (unchanged content, the same camera), so
/// are its roulette decisions and weights, and dt's sample is exactly 0
/// rather than the difference of two roulettes.
/// With `recorded`, the base path's result, the base path was recorded
/// (TraceGradientPaths' `record`, with `next` built with EmbreeScene::Build's
/// `since` the scene it was traced in), and static content is where the
/// replay saves work (the record's light connections and BSDF samples are of
/// its own numbers: a record of another path must not be replayed). Where
/// one of its rays is bit for bit a recorded ray whose hit was a miss or on
/// an unchanged object (EmbreeScene::unchanged), its hit is the nearer of
/// that one and IntersectMoved's, and that hit's vertex is the recorded one;
/// where a shadow ray is a recorded one that was unoccluded, it is tested
/// against the moved objects alone (one that was occluded still is where no
/// object moved, and is traced again otherwise). Objects that did not move
/// block and are hit as they were, so the answer is the one without
/// `recorded`, up to Embree's rounding of a ray traced in a packet rather
/// than alone, and to which of two hits at exactly one distance is taken
/// (the frames of the shipped scenes are the same bits). Where the whole
/// path recurs (its camera ray is the recorded one, light sampling is
/// unchanged, and each recorded ray, and each recorded shadow ray that the
/// replay traces too, passes those tests, up to the first bounce across
/// which the path carries nothing), the result is *recorded, with the
/// queries the tests made, and no vertex is shaded again.
PathResult TraceReplay(const EmbreeScene& next,
                       const SceneDescription& description,
                       const Camera& camera,
                       double px,
                       double py,
                       const PathSampler& sampler,
                       const PathOptions& options,
                       const PathResult* recorded,
                       PathScratch& scratch);

}  // namespace tgpt
