// The hybrid shift of Kettunen et al. 2015 (Gradient-Domain Path Tracing,
// sections 4 and 5) across one bounce: how an offset path that has not yet
// joined its base path follows the base's bounce from vertex v (sampled
// direction wi, next vertex `next`) at its own vertex u.
//
// - Reconnection, when v, u and `next` are rough (or `next` is the
//   environment): the offset's new direction is wi' = (y - u) / |y - u|
//   towards the base's next vertex y, with the Jacobian of the moved edge,
//       |J| = |cos θ'_y| |y - v|² / (|cos θ_y| |y - u|²),
//   θ_y and θ'_y the angles of the two incoming edges at y's geometric
//   normal. It needs a visibility test (ShiftPlan::from, to). Both paths
//   must reach y on the same face (a two-sided panel seen from behind is a
//   different vertex). Towards the environment, wi' = wi and |J| = 1.
// - Half-vector copy, at vertices of equal kind before a non-rough one:
//   with h = normalize(wo + wi) in v's tangent frame, the offset takes
//       wi' = 2 (wo'·h) h - wo',   |J| = (wo'·h) / |wi·h|,
//   in u's frame. At delta vertices it takes the same lobe (reflection or
//   refraction), |J| = 1; at two Lambertian vertices it copies wi in
//   tangent space, |J| = 1.
// - Otherwise the shift is refused: the offset dies.
//
// PlanShift decides the shift and the ray it needs; the caller traces the
// rays of all offsets as one packet, and FinishShift applies the result.
// The Jacobians are those of the solid-angle measure at u against that at
// v (tests/render/shift_unit_test.cpp checks them by finite differences).
#pragma once

#include <span>

#include "render/bsdf.h"
#include "render/integrator.h"
#include "render/vertex.h"

namespace tgpt {

/// How an offset path relates to its base path.
enum class Link {
  kDead,       // no offset path: the base's contributions are unpaired
  kApart,      // at its own vertex (before reconnection)
  kRecent,     // reconnected: shares the base's vertex, not its incoming direction
  kConnected,  // shares the base's vertex and incoming direction
};

/// An offset path, traced in lockstep with its base path.
struct OffsetPath {
  Link link = Link::kDead;
  Ray ray;
  SurfaceHit hit;  // while apart: the offset's vertex
  Vertex vertex;   // while apart: the same, shaded
  // f(offset prefix) |J| / p(base prefix), with the base's Russian roulette.
  Vec3 beta{1, 1, 1};
  // p(offset prefix) |J| / p(base prefix) up to the segment into the current vertex.
  double ratio = 1;
  // The offset's pdf of the segment into the current vertex, in the base's measure.
  double seg_pdf = 1;
  bool nee_before = false;  // whether next-event estimation ran at the offset's previous vertex
  Vec3 previous;            // while recently connected: the offset's previous vertex
  PairEstimate estimate;

  /// Starts the offset path along its camera ray. The fields not set here
  /// are written before they are read (hit by the camera packet).
  void Begin(const Ray& camera_ray) {
    link = Link::kApart;
    ray = camera_ray;
    beta = Vec3(1, 1, 1);
    ratio = 1;
    seg_pdf = 1;
    nee_before = false;
    estimate = PairEstimate();
  }
};

/// The largest component of what the live offsets carry on through the
/// base's bounce weight, before their shifts: exact for the connected ones
/// (they take the base's bounce), and for the others (recently reconnected,
/// whose bounce is f(wo', wi) cos / pdf, or apart) an estimate, their
/// throughput so far times the base's weight; 0 when every offset is dead. The path's Russian
/// roulette follows the largest of this and the base's throughput, so that
/// an offset much brighter than its base is not cut at the base's small
/// probability and then scaled up by it (a gradient firefly). Any function
/// of the paths so far is a valid roulette probability.
double OffsetsAhead(std::span<const OffsetPath> offsets, const Vec3& weight);

/// The shift of an apart offset path across one bounce of the base, in two
/// halves around the ray it needs.
struct ShiftPlan {
  enum class Kind { kDie, kReconnect, kEnvironment, kHalfVector };
  Kind kind = Kind::kDie;
  Vec3 wi, wi_world;    // the offset's new direction, local and world
  double jacobian = 1;  // |J|, the offset's solid angle per unit of the base's
  bool ok = false;      // reconnection: the edge is valid before its visibility test
  Vec3 value;           // half-vector copy: f cos |J| of the new segment
  double pdf = 0;       // half-vector copy: its pdf |J|
  Vec3 from, to;        // reconnection and environment: the visibility segment
  Ray ray;              // half-vector copy: the ray to trace
};

/// Plans the shift of offset vertex u across the base's bounce from v along
/// bs (wi_world) to `next` (the base's next vertex, or a miss). `next` is
/// read only when v is rough. Writes *out in place (it is hot): the fields
/// its kind does not use keep their old values (a refused shift, kDie, may
/// still have overwritten some of them).
void PlanShift(const SceneDescription& d,
               const PathOptions& options,
               const Vertex& v,
               const BsdfSample& bs,
               const Vec3& wi_world,
               const SurfaceHit& next,
               const Vertex& u,
               ShiftPlan* out);

/// Applies a planned shift to o (whose vertex is u), given the result of
/// its ray: for a reconnection or the environment whether the segment is
/// unoccluded, for a half-vector copy what the ray hit (hit_y). A blocked
/// reconnection keeps its pair with zero contribution and pdf, so that the
/// light-sampling weights of both paths still see it; it dies at the next
/// fold of its pdf ratio.
void FinishShift(const SceneDescription& d,
                 const PathOptions& options,
                 const Vertex& v,
                 const BsdfSample& bs,
                 const SurfaceHit& next,
                 const ShiftPlan& plan,
                 bool unoccluded,
                 const SurfaceHit& hit_y,
                 OffsetPath* o);

}  // namespace tgpt
