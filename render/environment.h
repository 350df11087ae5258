// The light from infinitely far away: a constant radiance, or a
// latitude-longitude (equirectangular) image, with importance sampling.
//
// Directions and pixels (W x H map, y up, the default camera looking
// along -z): a direction d has polar angle θ = acos(d.y) from +y and
// azimuth φ = atan2(d.x, -d.z) in (-π, π], and is seen at
//     u = (φ - rotate) / 2π + ½ (mod 1),   v = θ / π,
// column floor(u W), row floor(v H) from the top: the middle of the image is
// the -z horizon, its left and right edges +z, its top row the zenith.
// Radiance(d) is that pixel's value times `scale` (a box lookup, so that
// what is sampled is exactly what is seen, and a bright sun stays one pixel
// wide whatever the filter would do).
//
// Importance sampling picks pixel (i, j) with probability P(i, j)
// proportional to its largest channel times its solid angle
//     Ω_j = (2π / W) (cos θ_j,top - cos θ_j,bottom),
// then a direction uniformly in (φ, cos θ) inside the pixel, which is
// uniform in solid angle there, so the density of a direction in pixel
// (i, j) is exactly pdf(d) = P(i, j) / Ω_j, with no sin θ singularity at
// the poles. A grey map is then sampled with zero variance: L(d) / pdf(d)
// is ∫ L dω for every d. Pixels black in every channel are never sampled,
// and give no light either.
//
// A constant environment is not sampled (is_sampled() is false): BSDF
// sampling finds it, and cosine-weighted sampling is exact for its
// diffuse irradiance; next-event estimation samples maps only.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "io/status.h"
#include "render/math.h"

namespace tgpt {

inline constexpr int kMaxEnvironmentSide = 16384;

/// A direction sampled towards the environment.
struct EnvironmentSample {
  Vec3 direction;  // unit, world
  Vec3 radiance;   // arriving from it
  double pdf = 0;  // per unit solid angle
};

class Environment {
 public:
  /// Black.
  Environment() = default;
  /// The same radiance from every direction (each component >= 0).
  explicit Environment(const Vec3& radiance) : constant_(radiance) {}

  /// A lat-long map from `path` (any float or integer format OpenImageIO
  /// reads; integer images are decoded from sRGB unless tagged linear),
  /// times `scale`, turned by `rotate_degrees` about +y. Every value must be
  /// finite, >= 0 and representable as a float. An error names the file.
  static Status Load(const std::string& path,
                     const Vec3& scale,
                     double rotate_degrees,
                     Environment* out);
  /// A map from linear RGB pixels, row-major from the top row (tests).
  static Status FromPixels(int width,
                           int height,
                           std::vector<float> rgb,
                           const Vec3& scale,
                           double rotate_degrees,
                           Environment* out);

  bool is_black() const { return map_ == nullptr && !(constant_.MaxComponent() > 0); }
  bool is_sampled() const { return map_ != nullptr; }  // a map

  /// The radiance arriving from unit direction d (travelling along -d);
  /// black for a direction that is not finite.
  Vec3 Radiance(const Vec3& d) const;
  /// A direction from two uniform numbers (maps only; pdf 0 otherwise).
  EnvironmentSample Sample(double u0, double u1) const;
  /// The solid-angle density with which Sample returns d (0 for constants).
  double Pdf(const Vec3& d) const;
  /// The mean over the sphere of the largest channel, (1/4π) ∫ max_c L dω:
  /// the environment's share in choosing a light (EmbreeScene).
  double MeanMaxRadiance() const;

  /// The pixel a direction is seen at, and the direction through the
  /// centre of a pixel (tests, and the mapping's documentation).
  void PixelOf(const Vec3& d, int* column, int* row) const;
  Vec3 DirectionOf(double column, double row) const;

 private:
  struct Map {
    int width = 0, height = 0;
    std::vector<float> rgb;  // 3 per pixel, times the scale
    double rotate = 0;       // radians
    // Sampling: the marginal over rows and each row's conditional over
    // columns, as cumulative sums ending at 1.
    std::vector<double> row_cdf, column_cdf;
    Vec3 RadianceAt(int column, int row) const;
    double PdfAt(int column, int row) const;  // per unit solid angle
    double mean_max = 0;
  };
  Vec3 constant_{0, 0, 0};
  std::shared_ptr<const Map> map_;
};

}  // namespace tgpt
