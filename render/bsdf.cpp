#include "render/bsdf.h"

namespace tgpt {
namespace {

constexpr double kInvPi = 1.0 / std::numbers::pi;

Vec3 Schlick(const Vec3& f0, double cos_d) {
  const double m = std::pow(1.0 - std::clamp(cos_d, 0.0, 1.0), 5.0);
  return f0 + (Vec3(1, 1, 1) - f0) * m;
}

// Unpolarised Fresnel reflectance of a dielectric; eta = n_t / n_i.
double FresnelDielectric(double cos_i, double eta) {
  const double sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1.0) return 1.0;
  const double cos_t = std::sqrt(1.0 - sin2_t);
  const double rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
  const double rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
  return 0.5 * (rs * rs + rp * rp);
}

// The GGX normal distribution D(h) for alpha, with h.z = cos(theta_h).
double GgxD(const Vec3& h, double alpha) {
  if (h.z <= 0) return 0;
  const double a2 = alpha * alpha;
  const double c2 = h.z * h.z;
  const double d = c2 * (a2 - 1.0) + 1.0;
  return a2 / (std::numbers::pi * d * d);
}

// Smith's masking G1 for GGX.
double GgxG1(const Vec3& v, double alpha) {
  const double c2 = v.z * v.z;
  if (c2 <= 0) return 0;
  const double tan2 = std::max(0.0, 1.0 - c2) / c2;
  return 2.0 / (1.0 + std::sqrt(1.0 + alpha * alpha * tan2));
}

}  // namespace

Vec3 Bsdf::Eval(const Vec3& wo, const Vec3& wi) const {
  if (wo.z <= 0 || wi.z <= 0) return {};
  switch (m_.type) {
    case MaterialType::kDiffuse:
      return albedo_ * kInvPi;
    case MaterialType::kGlossy: {
      const Vec3 h = Normalize(wo + wi);
      const double a = m_.roughness;
      const double g = GgxG1(wo, a) * GgxG1(wi, a);
      return Schlick(albedo_, Dot(wi, h)) * (GgxD(h, a) * g / (4.0 * wo.z * wi.z));
    }
    default:
      return {};
  }
}

double Bsdf::Pdf(const Vec3& wo, const Vec3& wi) const {
  if (wo.z <= 0 || wi.z <= 0) return 0;
  switch (m_.type) {
    case MaterialType::kDiffuse:
      return wi.z * kInvPi;
    case MaterialType::kGlossy: {
      const Vec3 h = Normalize(wo + wi);
      return GgxD(h, m_.roughness) * h.z / (4.0 * Dot(wo, h));
    }
    default:
      return 0;
  }
}

BsdfSample Bsdf::Sample(const Vec3& wo, double u1, double u2, double u3) const {
  BsdfSample s;
  switch (m_.type) {
    case MaterialType::kDiffuse: {
      if (wo.z <= 0) return s;
      // Cosine-weighted hemisphere (Malley's method on a concentric disk is not needed here).
      const double r = std::sqrt(u1), phi = 2 * std::numbers::pi * u2;
      s.wi = {r * std::cos(phi), r * std::sin(phi), std::sqrt(std::max(0.0, 1.0 - u1))};
      s.pdf = s.wi.z * kInvPi;
      s.weight = albedo_;
      s.valid = s.pdf > 0;
      return s;
    }
    case MaterialType::kGlossy: {
      if (wo.z <= 0) return s;
      // h from D(h) cos(theta_h): tan^2 = alpha^2 u1 / (1 - u1).
      const double a = m_.roughness;
      const double tan2 = a * a * u1 / std::max(1e-300, 1.0 - u1);
      const double cos_t = 1.0 / std::sqrt(1.0 + tan2),
                   sin_t = std::sqrt(std::max(0.0, 1.0 - cos_t * cos_t));
      const double phi = 2 * std::numbers::pi * u2;
      const Vec3 h(sin_t * std::cos(phi), sin_t * std::sin(phi), cos_t);
      const double oh = Dot(wo, h);
      if (oh <= 0) return s;
      s.wi = h * (2 * oh) - wo;
      if (s.wi.z <= 0) return s;
      s.pdf = GgxD(h, a) * h.z / (4.0 * oh);
      if (!(s.pdf > 0)) return s;
      s.weight = Eval(wo, s.wi) * (s.wi.z / s.pdf);
      s.valid = true;
      return s;
    }
    case MaterialType::kMirror:
      return DeltaLobe(wo, true);
    case MaterialType::kGlass: {
      const double eta = wo.z > 0 ? m_.ior : 1.0 / m_.ior;
      return DeltaLobe(wo, u3 < FresnelDielectric(std::abs(wo.z), eta));
    }
  }
  return s;
}

BsdfSample Bsdf::DeltaLobe(const Vec3& wo, bool reflect) const {
  BsdfSample s;
  if (m_.type == MaterialType::kMirror) {
    if (!reflect || wo.z <= 0) return s;
    s.wi = {-wo.x, -wo.y, wo.z};
    s.weight = albedo_;
    s.pdf = 1;
    s.delta = s.valid = true;
    return s;
  }
  if (m_.type != MaterialType::kGlass) return s;
  // The shading normal points outwards: wo.z > 0 means we are outside.
  const bool entering = wo.z > 0;
  const double eta = entering ? m_.ior : 1.0 / m_.ior;  // n_t / n_i
  const double cos_i = std::abs(wo.z);
  const double f = FresnelDielectric(cos_i, eta);
  s.delta = true;
  if (reflect) {
    s.wi = {-wo.x, -wo.y, wo.z};
    s.weight = {1, 1, 1};
    s.pdf = f;
    s.valid = f > 0;
    return s;
  }
  if (f >= 1) return s;  // total internal reflection
  const double sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
  const double cos_t = std::sqrt(std::max(0.0, 1.0 - sin2_t));
  s.wi = Vec3(-wo.x / eta, -wo.y / eta, entering ? -cos_t : cos_t);
  // Radiance is scaled by (n_i / n_t)^2 across the interface.
  const double scale = 1.0 / (eta * eta);
  s.weight = {scale, scale, scale};
  s.pdf = 1 - f;
  s.valid = true;
  return s;
}

}  // namespace tgpt
