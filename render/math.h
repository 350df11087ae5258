// Small vector and matrix types for the renderer (pbrt-v4 naming, double precision).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

namespace tgpt {

struct Vec3 {
  double x = 0, y = 0, z = 0;
  constexpr Vec3() = default;
  constexpr Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}
  constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  constexpr Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  constexpr Vec3 operator-() const { return {-x, -y, -z}; }
  constexpr Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  constexpr Vec3 operator/(double s) const { return {x / s, y / s, z / s}; }
  constexpr Vec3 operator*(const Vec3& o) const { return {x * o.x, y * o.y, z * o.z}; }
  Vec3& operator+=(const Vec3& o) { return *this = *this + o; }
  Vec3& operator*=(const Vec3& o) { return *this = *this * o; }
  constexpr double MaxComponent() const { return std::max(x, std::max(y, z)); }
};

constexpr Vec3 operator*(double s, const Vec3& v) { return v * s; }
constexpr double Dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3 Cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double Length(const Vec3& v) { return std::sqrt(Dot(v, v)); }
inline Vec3 Normalize(const Vec3& v) {
  const double l = Length(v);
  return l > 0 ? v / l : Vec3(0, 0, 1);
}
inline Vec3 Lerp(double t, const Vec3& a, const Vec3& b) { return a * (1 - t) + b * t; }

/// An orthonormal frame around n (Duff et al. 2017).
struct Frame {
  Vec3 s, t, n;
  static Frame FromZ(const Vec3& n) {
    const double sign = std::copysign(1.0, n.z);
    const double a = -1.0 / (sign + n.z);
    const double b = n.x * n.y * a;
    return {Vec3(1 + sign * n.x * n.x * a, sign * b, -sign * n.x),
            Vec3(b, sign + n.y * n.y * a, -n.y),
            n};
  }
  Vec3 ToLocal(const Vec3& v) const { return {Dot(v, s), Dot(v, t), Dot(v, n)}; }
  Vec3 FromLocal(const Vec3& v) const { return s * v.x + t * v.y + n * v.z; }
};

/// A 4x4 row-major affine or projective matrix.
struct Mat4 {
  std::array<double, 16> m{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  double operator()(int r, int c) const { return m[size_t(4 * r + c)]; }
  double& operator()(int r, int c) { return m[size_t(4 * r + c)]; }
  Mat4 operator*(const Mat4& o) const {
    Mat4 p;
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) {
        double s = 0;
        for (int k = 0; k < 4; ++k) s += (*this)(r, k) * o(k, c);
        p(r, c) = s;
      }
    }
    return p;
  }
  Vec3 Point(const Vec3& p) const {
    const double w =
        (*this)(3, 0) * p.x + (*this)(3, 1) * p.y + (*this)(3, 2) * p.z + (*this)(3, 3);
    const Vec3 q{(*this)(0, 0) * p.x + (*this)(0, 1) * p.y + (*this)(0, 2) * p.z + (*this)(0, 3),
                 (*this)(1, 0) * p.x + (*this)(1, 1) * p.y + (*this)(1, 2) * p.z + (*this)(1, 3),
                 (*this)(2, 0) * p.x + (*this)(2, 1) * p.y + (*this)(2, 2) * p.z + (*this)(2, 3)};
    return w != 0 && w != 1 ? q / w : q;
  }
  Vec3 Vector(const Vec3& v) const {
    return {(*this)(0, 0) * v.x + (*this)(0, 1) * v.y + (*this)(0, 2) * v.z,
            (*this)(1, 0) * v.x + (*this)(1, 1) * v.y + (*this)(1, 2) * v.z,
            (*this)(2, 0) * v.x + (*this)(2, 1) * v.y + (*this)(2, 2) * v.z};
  }
  static Mat4 Translate(const Vec3& t) {
    Mat4 r;
    r(0, 3) = t.x, r(1, 3) = t.y, r(2, 3) = t.z;
    return r;
  }
  static Mat4 Scale(const Vec3& s) {
    Mat4 r;
    r(0, 0) = s.x, r(1, 1) = s.y, r(2, 2) = s.z;
    return r;
  }
  // Rotation by Euler angles in degrees, applied X, then Y, then Z.
  static Mat4 RotateXyz(const Vec3& degrees) {
    const double d = std::numbers::pi / 180.0;
    const double cx = std::cos(degrees.x * d), sx = std::sin(degrees.x * d);
    const double cy = std::cos(degrees.y * d), sy = std::sin(degrees.y * d);
    const double cz = std::cos(degrees.z * d), sz = std::sin(degrees.z * d);
    Mat4 rx, ry, rz;
    rx(1, 1) = cx, rx(1, 2) = -sx, rx(2, 1) = sx, rx(2, 2) = cx;
    ry(0, 0) = cy, ry(0, 2) = sy, ry(2, 0) = -sy, ry(2, 2) = cy;
    rz(0, 0) = cz, rz(0, 1) = -sz, rz(1, 0) = sz, rz(1, 1) = cz;
    return rz * ry * rx;
  }
  /// The inverse of an affine matrix (last row 0 0 0 1).
  Mat4 AffineInverse() const {
    const double a = (*this)(0, 0), b = (*this)(0, 1), c = (*this)(0, 2);
    const double d = (*this)(1, 0), e = (*this)(1, 1), f = (*this)(1, 2);
    const double g = (*this)(2, 0), h = (*this)(2, 1), i = (*this)(2, 2);
    const double det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
    Mat4 r;
    r(0, 0) = (e * i - f * h) / det, r(0, 1) = (c * h - b * i) / det,
         r(0, 2) = (b * f - c * e) / det;
    r(1, 0) = (f * g - d * i) / det, r(1, 1) = (a * i - c * g) / det,
         r(1, 2) = (c * d - a * f) / det;
    r(2, 0) = (d * h - e * g) / det, r(2, 1) = (b * g - a * h) / det,
         r(2, 2) = (a * e - b * d) / det;
    const Vec3 t{(*this)(0, 3), (*this)(1, 3), (*this)(2, 3)};
    const Vec3 rt = r.Vector(t);
    r(0, 3) = -rt.x, r(1, 3) = -rt.y, r(2, 3) = -rt.z;
    return r;
  }
};

}  // namespace tgpt
