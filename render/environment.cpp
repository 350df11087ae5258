#include "render/environment.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/texture.h"

namespace tgpt {
namespace {

constexpr double kPi = std::numbers::pi;

// The index k of the entry of a cumulative distribution (increasing,
// ending at 1) that u in [0, 1) falls in, cdf[k - 1] <= u < cdf[k], and u
// stretched to [0, 1) within it. Entries of zero probability are never
// chosen.
size_t SampleCdf(const double* cdf, size_t n, double u, double* rest) {
  const size_t k = std::min(size_t(std::upper_bound(cdf, cdf + n, u) - cdf), n - 1);
  const double lo = k > 0 ? cdf[k - 1] : 0.0, width = cdf[k] - lo;
  *rest = width > 0 ? std::clamp((u - lo) / width, 0.0, std::nextafter(1.0, 0.0)) : 0.0;
  return k;
}

// cos θ at the top edge of row j of h rows.
double CosTop(int j, int h) { return std::cos(kPi * j / h); }

}  // namespace

Status Environment::FromPixels(int width,
                               int height,
                               std::vector<float> rgb,
                               const Vec3& scale,
                               double rotate_degrees,
                               Environment* out) {
  if (width < 1 || height < 1 || width > kMaxEnvironmentSide || height > kMaxEnvironmentSide) {
    return Errorf("{}x{} pixels: each side must be in 1..{}", width, height, kMaxEnvironmentSide);
  }
  if (rgb.size() != size_t(width) * size_t(height) * 3) {
    return Errorf("{} values for {}x{} RGB pixels", rgb.size(), width, height);
  }
  if (!(scale.x >= 0 && scale.y >= 0 && scale.z >= 0) || !std::isfinite(scale.MaxComponent())) {
    return Errorf("the scale must be finite and >= 0");
  }
  if (!std::isfinite(rotate_degrees)) return Errorf("the rotation must be finite");
  auto map = std::make_shared<Map>();
  map->width = width;
  map->height = height;
  map->rotate = rotate_degrees * kPi / 180;
  for (size_t i = 0; i < rgb.size(); ++i) {
    const double v = double(rgb[i]) * scale[int(i % 3)];
    if (!(v >= 0) || !(v <= std::numeric_limits<float>::max())) {
      return Errorf("pixel ({}, {}) has the value {} (after scaling), not a finite radiance >= 0",
                    (i / 3) % size_t(width),
                    (i / 3) / size_t(width),
                    v);
    }
    rgb[i] = float(v);
  }
  map->rgb = std::move(rgb);
  // Pixel weights: the largest channel times the solid angle, summed per
  // row in double, then normalised into the row marginal and each row's
  // conditional.
  map->row_cdf.assign(size_t(height), 0.0);
  map->column_cdf.assign(size_t(width) * height, 0.0);
  double total = 0;
  for (int j = 0; j < height; ++j) {
    const double omega = 2 * kPi / width * (CosTop(j, height) - CosTop(j + 1, height));
    double* row = &map->column_cdf[size_t(j) * width];
    double sum = 0;
    for (int i = 0; i < width; ++i) {
      const float* p = &map->rgb[(size_t(j) * width + i) * 3];
      sum += std::max({p[0], p[1], p[2]}) * omega;
      row[i] = sum;
    }
    for (int i = 0; i < width; ++i) row[i] = sum > 0 ? row[i] / sum : double(i + 1) / width;
    row[width - 1] = 1;
    total += sum;
    map->row_cdf[size_t(j)] = total;
  }
  if (!(total > 0)) {
    *out = Environment();  // black everywhere: nothing to sample or see
    return Status::Ok();
  }
  for (double& c : map->row_cdf) c /= total;
  map->row_cdf.back() = 1;
  map->mean_max = total / (4 * kPi);
  out->constant_ = Vec3();
  out->map_ = std::move(map);
  return Status::Ok();
}

Status Environment::Load(const std::string& path,
                         const Vec3& scale,
                         double rotate_degrees,
                         Environment* out) {
  int width = 0, height = 0;
  std::vector<float> rgb;
  if (Status s = ReadLinearRgb(path, "environment map", kMaxEnvironmentSide, &width, &height, &rgb);
      !s.ok()) {
    return s;
  }
  if (Status s = FromPixels(width, height, std::move(rgb), scale, rotate_degrees, out); !s.ok()) {
    return Errorf("environment map '{}': {}", path, s.message());
  }
  return Status::Ok();
}

void Environment::PixelOf(const Vec3& d, int* column, int* row) const {
  const Map& m = *map_;
  const double phi = std::atan2(d.x, -d.z);
  double u = (phi - m.rotate) / (2 * kPi) + 0.5;
  u -= std::floor(u);
  const double v = std::acos(std::clamp(d.y, -1.0, 1.0)) / kPi;
  // NaN directions land on pixel (0, 0) rather than out of range.
  *column = std::isfinite(u) ? std::clamp(int(u * m.width), 0, m.width - 1) : 0;
  *row = std::isfinite(v) ? std::clamp(int(v * m.height), 0, m.height - 1) : 0;
}

Vec3 Environment::DirectionOf(double column, double row) const {
  const Map& m = *map_;
  const double phi = 2 * kPi * (column / m.width - 0.5) + m.rotate;
  const double theta = kPi * row / m.height;
  const double s = std::sin(theta);
  return {s * std::sin(phi), std::cos(theta), -s * std::cos(phi)};
}

Vec3 Environment::Map::RadianceAt(int i, int j) const {
  const float* p = &rgb[(size_t(j) * width + i) * 3];
  return {p[0], p[1], p[2]};
}

double Environment::Map::PdfAt(int i, int j) const {
  const double* row = &column_cdf[size_t(j) * width];
  const double p_row = row_cdf[size_t(j)] - (j > 0 ? row_cdf[size_t(j) - 1] : 0.0);
  const double p_column = row[i] - (i > 0 ? row[i - 1] : 0.0);
  const double omega = 2 * kPi / width * (CosTop(j, height) - CosTop(j + 1, height));
  return omega > 0 ? p_row * p_column / omega : 0.0;
}

Vec3 Environment::Radiance(const Vec3& d) const {
  if (!map_) return constant_;
  if (!std::isfinite(d.x + d.y + d.z)) return {};
  int i = 0, j = 0;
  PixelOf(d, &i, &j);
  return map_->RadianceAt(i, j);
}

double Environment::Pdf(const Vec3& d) const {
  if (!map_ || !std::isfinite(d.x + d.y + d.z)) return 0;
  int i = 0, j = 0;
  PixelOf(d, &i, &j);
  return map_->PdfAt(i, j);
}

EnvironmentSample Environment::Sample(double u0, double u1) const {
  EnvironmentSample s;
  if (!map_) return s;
  const Map& m = *map_;
  double in_row = 0, in_column = 0;
  const size_t j = SampleCdf(m.row_cdf.data(), m.row_cdf.size(), u0, &in_row);
  const size_t i = SampleCdf(&m.column_cdf[j * size_t(m.width)], size_t(m.width), u1, &in_column);
  // Uniform in (φ, cos θ) inside the pixel: uniform in solid angle.
  const double cos_theta =
      std::lerp(CosTop(int(j), m.height), CosTop(int(j) + 1, m.height), in_row);
  const double sin_theta = std::sqrt(std::max(0.0, 1 - cos_theta * cos_theta));
  const double phi = 2 * kPi * ((double(i) + in_column) / m.width - 0.5) + m.rotate;
  s.direction = {sin_theta * std::sin(phi), cos_theta, -sin_theta * std::cos(phi)};
  // The pixel the direction maps back to is (i, j) up to rounding at its
  // edges; reading it back keeps the radiance and pdf those of one pixel.
  int ri = 0, rj = 0;
  PixelOf(s.direction, &ri, &rj);
  s.radiance = m.RadianceAt(ri, rj);
  s.pdf = m.PdfAt(ri, rj);
  return s;
}

double Environment::MeanMaxRadiance() const {
  return map_ ? map_->mean_max : constant_.MaxComponent();
}

}  // namespace tgpt
