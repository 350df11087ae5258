// The materials of the shipped scenes: Lambertian diffuse, rough glossy
// (GGX microfacet conductor with Schlick Fresnel, Walter et al. 2007), ideal
// mirror, and ideal dielectric. Directions are in the local shading frame,
// z along the shading normal.
#pragma once

#include "render/math.h"
#include "render/scene.h"

namespace tgpt {

struct BsdfSample {
  Vec3 wi;
  Vec3 weight;     // f cos / pdf
  double pdf = 0;  // solid angle; for delta lobes the discrete probability of the lobe
  bool delta = false;
  bool valid = false;
};

class Bsdf {
 public:
  /// With the albedo (or reflectance) at the point: the material's times
  /// its texture (SurfaceAlbedo). There is no constructor from the material
  /// alone, which would drop the texture.
  Bsdf(const Material& m, const Vec3& albedo) : m_(m), albedo_(albedo) {}
  /// f(wo, wi) for non-delta materials.
  Vec3 Eval(const Vec3& wo, const Vec3& wi) const;
  double Pdf(const Vec3& wo, const Vec3& wi) const;
  /// Samples wi from (u1, u2) and u3 (the dielectric's lobe choice).
  BsdfSample Sample(const Vec3& wo, double u1, double u2, double u3) const;
  /// For delta materials: the reflected (or refracted) lobe of wo, with the
  /// probability Sample gives it. Invalid when the lobe does not exist (a
  /// mirror's refraction, total internal reflection).
  BsdfSample DeltaLobe(const Vec3& wo, bool reflect) const;
  /// The albedo written to the aux layer.
  Vec3 Albedo() const { return m_.type == MaterialType::kGlass ? Vec3(1, 1, 1) : albedo_; }

 private:
  const Material& m_;
  Vec3 albedo_;
};

/// The material's albedo (or reflectance) at a hit: times its texture at
/// the hit's uv, filtered over the hit's footprint.
inline Vec3 SurfaceAlbedo(const Material& m, double u, double v, double uv_footprint) {
  if (!m.texture) return m.albedo;
  const double s = m.texture_scale;
  return m.albedo * m.texture->Lookup(u * s, v * s, uv_footprint * s);
}

}  // namespace tgpt
