// The scene at one time, built into an Embree BVH, with its emitters.
//
// Built once per frame (plus once for frame k+1 when temporal gradients need
// it). Holds world-space copies of every mesh for shading, and an
// power-weighted distribution over emissive triangles (and the environment
// map) for light sampling.
#pragma once

#include <embree3/rtcore.h>

#include <array>
#include <memory>
#include <span>
#include <vector>

#include "io/status.h"
#include "render/scene.h"

namespace tgpt {

struct SurfaceHit {
  bool hit = false;
  double t = 0;
  Vec3 point;
  Vec3 geometric_normal;  // unit, front-facing side per the triangle winding
  Vec3 shading_normal;    // unit, on the same side as geometric_normal
  int object = -1;
  int triangle = -1;
  // Texture coordinates at the point (0 on an object without a texture or
  // without the mesh's uvs), and the width there, in uv units, of the
  // camera's pixel cone as if the point were seen from the camera: its
  // distance to the camera times the pixel angle over |cos| of the camera's
  // view of the surface (at least 0.05), times the triangle's uv per world
  // unit. It depends on the point alone, not on the ray that found it, so a
  // base path and an offset reconnected to the same point read the same
  // filtered value (and pt the same again); for camera rays it is the ray
  // cone's footprint.
  double u = 0, v = 0;
  double uv_footprint = 0;
};

/// A point on an emitter, or a direction towards the environment map
/// (at_infinity: then `point` is the unit direction, `normal` its opposite
/// and pdf_area a density per unit solid angle).
struct LightSample {
  Vec3 point, normal, emission;
  double pdf_area = 0;  // per unit area, including the light's choice
  bool at_infinity = false;
};

class EmbreeScene {
 public:
  EmbreeScene() = default;
  ~EmbreeScene();
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  /// Builds the BVH of `scene` at `time`. With `since` (the same scene built
  /// at another time, read here only) it also builds a second
  /// BVH of the objects that moved since then (whose transforms differ in any
  /// bit), for the queries among them below, when the camera is where it was
  /// then (position and pixel angle, which a hit's uv footprint reads);
  /// otherwise no hit can be reused (reuses_hits() is false).
  Status Build(const SceneDescription& scene, double time, const EmbreeScene* since = nullptr);

  SurfaceHit Intersect(const Ray& ray, double t_max = 1e30) const;
  /// True when the segment from `from` to `to` is unoccluded.
  bool Visible(const Vec3& from, const Vec3& to) const;
  /// Up to kMaxPacket coherent rays (a base path and its offsets) traced
  /// together: Intersect and Visible for the active lanes, as one 4- or
  /// 8-wide Embree packet (a lone active ray as a single ray); inactive lanes
  /// get a miss and false. The spans have equal sizes.
  static constexpr size_t kMaxPacket = 8;
  void IntersectPacket(std::span<const Ray> rays,
                       std::span<const bool> active,
                       std::span<SurfaceHit> hits) const;
  void VisiblePacket(std::span<const Vec3> from,
                     std::span<const Vec3> to,
                     std::span<const bool> active,
                     std::span<bool> visible) const;

  /// Whether object o is bit for bit where it was in Build's `since`, seen
  /// from the same camera, so that a hit on it found there is the hit that
  /// Intersect here would find along the same ray unless a moved object is
  /// nearer (false without `since`).
  bool unchanged(int object) const { return !unchanged_.empty() && unchanged_[size_t(object)]; }
  /// Whether hits found in `since` can be reused at all (it was given and
  /// the camera is unchanged): those of unchanged() objects, and misses.
  bool reuses_hits() const { return !unchanged_.empty(); }
  /// Whether any object moved since Build's `since` (false without it, and
  /// where the camera moved).
  bool has_moved_objects() const { return moved_ != nullptr; }
  /// Whether light sampling gives what it gave in `since` for the same
  /// numbers: reuses_hits() and no emitter moved (the environment does not).
  bool lights_unchanged() const { return lights_unchanged_; }
  /// Intersect and Visible among the moved objects alone (a miss and true
  /// when none moved), adding to *queries the Embree queries made (none
  /// where the ray misses the moved objects' boxes). Where reuses_hits(), a
  /// ray that found hit h in `since` on an unchanged object finds here the
  /// nearer of h and IntersectMoved(ray, h.t), and one that found nothing
  /// IntersectMoved(ray, 1e30); a segment unoccluded there is unoccluded
  /// here when VisibleAmongMoved.
  SurfaceHit IntersectMoved(const Ray& ray, double t_max, int* queries) const;
  bool VisibleAmongMoved(const Vec3& from, const Vec3& to, int* queries) const;

  /// Whether there is anything for next-event estimation: emitters, or an
  /// environment map.
  bool has_lights() const { return light_total_ > 0; }
  /// Samples a light from three uniform numbers: u0 chooses an emissive
  /// triangle or the environment map by power, (u1, u2) a point on the
  /// triangle or a direction (Environment::Sample).
  LightSample SampleLight(double u0, double u1, double u2) const;
  /// The solid-angle density of sampling `direction` towards the
  /// environment, including its choice (0 without an environment map).
  double EnvironmentPdf(const Vec3& direction) const;
  /// The area density of sampling the point on (object, triangle).
  double LightPdfArea(int object, int triangle) const;

  const Mat4& transform(int object) const { return transforms_[size_t(object)]; }

 private:
  SurfaceHit MakeHit(unsigned geom, unsigned prim, float u, float v, float t) const;
  SurfaceHit IntersectIn(RTCScene scene, const Ray& ray, double t_max) const;
  static bool VisibleIn(RTCScene scene, const Vec3& from, const Vec3& to);
  template <size_t N>
  void IntersectN(std::span<const Ray> rays,
                  std::span<const bool> active,
                  std::span<SurfaceHit> hits) const;
  template <size_t N>
  void VisibleN(std::span<const Vec3> from,
                std::span<const Vec3> to,
                std::span<const bool> active,
                std::span<bool> visible) const;
  struct WorldMesh {
    std::vector<Vec3> positions, normals;
    std::vector<Vec3> face_normals;  // unit, per triangle, by the winding
    std::vector<double> uv_scale;    // per triangle: sqrt(uv area / world area), or empty
                                     // (no uvs, or an untextured material)
    const Mesh* mesh = nullptr;
  };
  // The emissive triangles' weights (area x max emission) and areas, in
  // the order of lights_, while Build normalises them.
  struct EmitterTriangles {
    std::vector<double> weights, areas;
  };
  // Build's steps, in this order, for each object o of description_:
  // PlaceObject makes its world mesh and transform at time_ (an error for a
  // vertex beyond kMaxWorldCoordinate); AttachObject gives that mesh to
  // Embree (an error when Embree is out of memory); AddEmitter, for an
  // emissive object, appends its triangles of positive area to the lights
  // and sizes light_pdf_of_[o]. Then AddEnvironment gives the environment
  // map its share of the lights.
  Status PlaceObject(size_t o);
  Status AttachObject(size_t o);
  void AddEmitter(size_t o, EmitterTriangles* emitters);
  void AddEnvironment();

  // Build's last step with `since`: unchanged_ and moved_.
  Status BuildMoved(const EmbreeScene& since);

  RTCDevice device_ = nullptr;
  RTCScene scene_ = nullptr;
  // The objects that moved since Build's `since` (null when none did, or
  // without it), and per object whether it is unchanged (empty when no hit
  // can be reused).
  RTCScene moved_ = nullptr;
  std::vector<bool> unchanged_;
  bool lights_unchanged_ = false;
  // The moved objects' world boxes, each widened by a margin (one per object
  // while there are few, else their union): a ray or segment that misses
  // every box misses the moved objects, and skips Embree.
  struct Box {
    Vec3 lo, hi;
  };
  std::vector<Box> moved_boxes_;
  static Box BoundsOf(const std::vector<Vec3>& positions);
  bool MissesMovedBoxes(const Vec3& origin, const Vec3& direction, double t_max) const;
  std::vector<WorldMesh> meshes_;
  std::vector<Mat4> transforms_;
  const SceneDescription* description_ = nullptr;
  double time_ = 0;
  double pixel_angle_ = 0;  // the camera's at time_ (Camera::PixelAngle)
  Vec3 camera_position_;    // and its position
  // Emissive triangles: (object, triangle), cumulative weights (area x max emission).
  std::vector<std::pair<int, int>> lights_;
  std::vector<double> light_cdf_;
  double light_total_ = 0;
  // Per object, per triangle: the area density of light sampling (empty for
  // objects that do not emit).
  std::vector<std::vector<double>> light_pdf_of_;
  // The probability of choosing the environment map (the last entry of
  // light_cdf_, past lights_), 0 without one.
  double environment_probability_ = 0;
};

}  // namespace tgpt
