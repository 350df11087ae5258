#include "reconstruct/feature_regression.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>
#include <utility>

#include "io/stopwatch.h"
#include "reconstruct/parallel.h"

namespace tgpt {
namespace {

// Neighbours below this weight are skipped: exp(-d2 / 2) < 1e-4.
constexpr float kMaxDistance2 = 18.42f;
constexpr float kInfinity = std::numeric_limits<float>::infinity();

// GCC's vector extension: 4 and 8 floats (16 and 32 bytes), 8 ints.
using Floats4 = float __attribute__((vector_size(16)));
using Floats8 = float __attribute__((vector_size(32)));
using Ints8 = int32_t __attribute__((vector_size(32)));

// exp(-d2 / 2) to about 1 float ulp, for d2 a float or a Floats8 (the same
// operations lane by lane, so the same bits either way). Ours rather than
// expf, which the default reconstruction called once per neighbour, and
// whose code glibc picks by CPU: x = -d2 / 2 = n ln 2 + r, |r| <= ln 2 / 2,
// n rounded by the 1.5 * 2^23 shifter (-ffp-contract=off keeps every step
// rounded as written), e^r by its Taylor series to r^7 (error r^8 / 8! <
// 2^-26), and 2^n from the exponent's bits. x is clamped to [-87, 0], so
// 2^n is a normal float and the conversion to int is defined: a NaN d2
// gives a finite weight, but such a neighbour is beyond kMaxDistance2 and
// never added.
template <typename F, typename I>
[[gnu::always_inline]] inline void ExpMinusHalf(const F& d2, F* out) {
  const F zero{}, lowest = zero - 87.0f, shifter = zero + 12582912.0f;
  F x = -0.5f * d2;
  x = x > lowest ? x : lowest;  // a NaN too
  x = x < zero ? x : zero;
  const F n = (x * 1.44269504f + shifter) - shifter;
  const F r = (x - n * 0.693359375f) - n * -2.12194440e-4f;
  F e = r * (1.0f / 5040) + (1.0f / 720);
  e = e * r + (1.0f / 120);
  e = e * r + (1.0f / 24);
  e = e * r + (1.0f / 6);
  e = e * r + 0.5f;
  e = e * r + 1.0f;
  e = e * r + 1.0f;
  I bits;
  if constexpr (std::is_same_v<F, float>) {
    bits = (I(n) + 127) << 23;
  } else {
    bits = (__builtin_convertvector(n, I) + 127) << 23;
  }
  F scale;
  static_assert(sizeof(bits) == sizeof(scale));
  std::memcpy(&scale, &bits, sizeof(scale));
  *out = e * scale;
}

// The weights of the first n <= kWeightLanes neighbours from their squared
// distances: all kWeightLanes lanes in one vector with AVX2 (the padding
// lanes' weights are never read), the n alone one at a time without.
constexpr int kWeightLanes = 8;
template <bool kAvx2>
[[gnu::always_inline]] inline void NeighbourWeights(const float* d2, int n, float* weight) {
  if constexpr (kAvx2) {
    static_assert(sizeof(Floats8) == kWeightLanes * sizeof(float));
    Floats8 v, w;
    std::memcpy(&v, d2, sizeof(v));
    ExpMinusHalf<Floats8, Ints8>(v, &w);
    std::memcpy(weight, &w, sizeof(w));
  } else {
    for (int j = 0; j < n; ++j) ExpMinusHalf<float, int32_t>(d2[j], &weight[j]);
  }
}

// Calls f(y) for every row, in parallel (rows are independent).
template <typename F>
void ForEachRow(int height, const F& f) {
  internal::ParallelFor(height, 1, [&](int64_t begin, int64_t end) {
    for (int64_t y = begin; y < end; ++y) f(int(y));
  });
}

// out = in with each value clamped to the range of its 8 neighbours: an
// isolated extreme (a firefly) goes, an edge or a one-pixel line stays. It
// also takes the tips off the answer's pixel noise, the prefiltering that
// NFOR gives its features (measured: thin_bars 7% and the Cornell box 2%
// lower relMSE than clamping only values that leave the range by more than
// its width).
void Despeckle(int width, int height, const float* in, float* out) {
  ForEachRow(height, [&](int y) {
    for (int x = 0; x < width; ++x) {
      float lo = kInfinity, hi = -kInfinity;
      for (int yy = std::max(0, y - 1); yy <= std::min(height - 1, y + 1); ++yy) {
        for (int xx = std::max(0, x - 1); xx <= std::min(width - 1, x + 1); ++xx) {
          if (yy == y && xx == x) continue;
          lo = std::min(lo, in[int64_t(yy) * width + xx]);
          hi = std::max(hi, in[int64_t(yy) * width + xx]);
        }
      }
      const float v = in[int64_t(y) * width + x];
      out[int64_t(y) * width + x] = lo <= hi ? std::clamp(v, lo, hi) : v;  // 1x1: no neighbours
    }
  });
}

// Calls f(i, j), i < j, for each compare-exchange of Batcher's odd-even
// merge sort of n values (n a power of two), in order: after all of them the
// values ascend.
template <typename F>
constexpr void ForEachBatcherPair(int n, const F& f) {
  for (int p = 1; p < n; p *= 2) {
    for (int k = p; k >= 1; k /= 2) {
      for (int j = k % p; j + k < n; j += 2 * k) {
        for (int i = 0; i < k && i + j + k < n; ++i) {
          if ((i + j) / (2 * p) == (i + j + k) / (2 * p)) f(i + j, i + j + k);
        }
      }
    }
  }
}
constexpr int BatcherPairCount(int n) {
  int count = 0;
  ForEachBatcherPair(n, [&](int, int) { ++count; });
  return count;
}

// RobustSpread's network: 32 values, enough for a 5x5 box.
constexpr int kSortLanes = 32;
struct SortNetwork {
  std::array<std::pair<uint8_t, uint8_t>, BatcherPairCount(kSortLanes)> pairs;
  constexpr SortNetwork() : pairs() {
    size_t e = 0;
    ForEachBatcherPair(kSortLanes, [&](int i, int j) { pairs[e++] = {uint8_t(i), uint8_t(j)}; });
  }
};
constexpr SortNetwork kSortNetwork;
static_assert(kSortNetwork.pairs.size() == 191);  // Batcher's count for 32

}  // namespace

namespace internal {

void RobustSpread(int width, int height, const float* c, const float* x, float* spread) {
  constexpr int m = 2;  // the 5x5 box
  static_assert((2 * m + 1) * (2 * m + 1) <= kSortLanes);
  // Four pixels at a time, one per lane: each lane's box padded with +inf
  // and sorted by the network (min and max per lane, which vectorise), then
  // its median read at its own count's middle. The median is a selection,
  // so this gives the value std::nth_element gives, bit for bit, on any
  // input without NaN (the colour is checked finite, and solvers fail on a
  // non-finite answer): std::abs makes every zero +0, so min and max only
  // choose between values with the same bits.
  constexpr int kPixels = 4;
  ForEachRow(height, [&](int y) {
    for (int px0 = 0; px0 < width; px0 += kPixels) {
      float v[kSortLanes][kPixels];
      int count[kPixels];
      for (int l = 0; l < kPixels; ++l) {
        const int px = std::min(px0 + l, width - 1);  // a short last block repeats
        int n = 0;
        for (int yy = std::max(0, y - m); yy <= std::min(height - 1, y + m); ++yy) {
          for (int xx = std::max(0, px - m); xx <= std::min(width - 1, px + m); ++xx) {
            const int64_t j = int64_t(yy) * width + xx;
            v[n++][l] = std::abs(c[j] - x[j]);
          }
        }
        count[l] = n;
        for (; n < kSortLanes; ++n) v[n][l] = kInfinity;
      }
      for (const auto& [i, j] : kSortNetwork.pairs) {
        float* a = v[i];
        float* b = v[j];
        for (int l = 0; l < kPixels; ++l) {
          const float lo = std::min(a[l], b[l]), hi = std::max(a[l], b[l]);
          a[l] = lo;
          b[l] = hi;
        }
      }
      for (int l = 0; l < kPixels && px0 + l < width; ++l) {
        spread[int64_t(y) * width + px0 + l] = 1.4826f * v[count[l] / 2][l];
      }
    }
  });
}

}  // namespace internal

namespace {

// Spreads r over the (2s+1)^2 box around each pixel, clipped to the image,
// dividing by the box's size in the image: the sum of r is kept exactly.
void SpreadEnergy(int width, int height, int s, std::vector<float>* r) {
  const int64_t n = int64_t(width) * height;
  std::vector<double> rows(static_cast<size_t>(n)), out(static_cast<size_t>(n));
  auto extent = [s](int i, int size) { return std::min(size - 1, i + s) - std::max(0, i - s) + 1; };
  for (int64_t i = 0; i < n; ++i) {
    const int x = int(i % width), y = int(i / width);
    rows[size_t(i)] = double((*r)[size_t(i)]) / (double(extent(x, width)) * extent(y, height));
  }
  // Box sums along x, then along y, by running sums (the box is symmetric,
  // so the pixels a source reaches are those whose box holds it).
  std::vector<double> line(size_t(std::max(width, height)) + 1);
  for (int y = 0; y < height; ++y) {
    double* row = rows.data() + int64_t(y) * width;
    line[0] = 0;
    for (int x = 0; x < width; ++x) line[size_t(x) + 1] = line[size_t(x)] + row[x];
    for (int x = 0; x < width; ++x) {
      out[size_t(int64_t(y) * width + x)] =
          line[size_t(std::min(width - 1, x + s)) + 1] - line[size_t(std::max(0, x - s))];
    }
  }
  for (int x = 0; x < width; ++x) {
    line[0] = 0;
    for (int y = 0; y < height; ++y)
      line[size_t(y) + 1] = line[size_t(y)] + out[size_t(int64_t(y) * width + x)];
    for (int y = 0; y < height; ++y) {
      (*r)[size_t(int64_t(y) * width + x)] =
          float(line[size_t(std::min(height - 1, y + s)) + 1] - line[size_t(std::max(0, y - s))]);
    }
  }
}

// One frame's planes after the robust steps: X', the clipped colour, and
// what the clip took off spread over its box (T is their sum, once the
// spread energy has been averaged along the motion: SpreadOverTime).
struct Prepared {
  std::vector<float> x[3], t[3], excess[3];
  double moved = 0, energy = 0;  // sum |C - clipped C| and sum |C| over RGB
};

void Prepare(const FeatureRegressionOptions& o,
             int width,
             int height,
             const FeatureFrame& f,
             const std::vector<float>* x,
             int64_t offset,
             Prepared* p) {
  const int64_t n = int64_t(width) * height;
  std::vector<float> spread(static_cast<size_t>(n));
  p->moved = p->energy = 0;
  for (int c = 0; c < 3; ++c) {
    const std::span<const float> color = f.color[size_t(c)];
    std::vector<float>& excess = p->excess[c];
    p->x[c].resize(size_t(n));
    p->t[c].resize(size_t(n));
    excess.resize(size_t(n));
    Despeckle(width, height, x[c].data() + offset, p->x[c].data());
    internal::RobustSpread(width, height, color.data(), p->x[c].data(), spread.data());
    for (int64_t i = 0; i < n; ++i) {
      const float v = color[size_t(i)], xi = p->x[c][size_t(i)];
      const float bound = float(o.outlier_scale) * spread[size_t(i)];
      p->t[c][size_t(i)] = xi + std::clamp(v - xi, -bound, bound);
      excess[size_t(i)] = v - p->t[c][size_t(i)];
      p->moved += std::abs(double(excess[size_t(i)]));
      p->energy += std::abs(double(v));
    }
    SpreadEnergy(width, height, o.spread_radius, &excess);
  }
}

// One pixel's inputs, packed so that a neighbour is read from one place.
struct Packed {
  float reg[3];   // X' / s: the regression's features
  float dist[7];  // albedo / s_a, normal / s_n, log depth / s_d: the weights' features
  float t[3];     // T, the regression's target
  float x[3];     // X' (the clamp's range is that of T and X')
  float c_min;    // min over RGB of C: the clamp's floor is 0 where all C >= 0
  float noise;    // nu: the regressors' noise variance (0 without the colour's variance)
};

static_assert(sizeof(Packed) == kRegressionBytesPerPixel, "the memory estimate's share");

float LogDepth(float d) { return std::log(std::max(d, 1e-20f)); }

// sum |L a|^2 over the frame's interior, L the 4-neighbour Laplacian.
double LaplacianEnergy(int width, int height, std::span<const float> a) {
  double e = 0;
  for (int y = 1; y + 1 < height; ++y) {
    for (int x = 1; x + 1 < width; ++x) {
      const int64_t i = int64_t(y) * width + x;
      const double l = 4.0 * a[size_t(i)] - a[size_t(i - 1)] - a[size_t(i + 1)] -
                       a[size_t(i - width)] - a[size_t(i + width)];
      e += l * l;
    }
  }
  return e;
}

void Pack(const FeatureRegressionOptions& o,
          int width,
          int height,
          const FeatureFrame& f,
          const Prepared& p,
          std::vector<Packed>* out) {
  const size_t n = p.x[0].size();
  out->resize(n);
  float inv_spread[3];
  for (int c = 0; c < 3; ++c) {
    double sum = 0, sum2 = 0;
    for (float v : p.x[c]) {
      sum += v;
      sum2 += double(v) * v;
    }
    const double mean = sum / double(n), var = std::max(0.0, sum2 / double(n) - mean * mean);
    // A constant feature (or one whose spread is lost in rounding) is left unscaled.
    inv_spread[c] = var > 1e-10 * mean * mean && var > 0 ? float(1.0 / std::sqrt(var)) : 1.0f;
  }
  // nu_j's per-channel factors rho_c / s_c^2 / 3 (the header's formula).
  float noise_scale[3] = {0, 0, 0};
  if (!f.variance[0].empty()) {
    for (int c = 0; c < 3; ++c) {
      const double ec = LaplacianEnergy(width, height, f.color[size_t(c)]);
      const double rho = ec > 0 ? LaplacianEnergy(width, height, p.x[c]) / ec : 0.0;
      noise_scale[c] = float(std::min(rho, 1.0) * inv_spread[c] * inv_spread[c] / 3);
    }
  }
  // Each pixel's variance, as nu_j reads it, at most noise_clamp times the
  // channel's mean positive variance over the frame (the header's v-bar):
  // the mean of the variances so clamped, found by iterating from the
  // plain mean (each pass lowers it; a few reach the fixed point), so that
  // one firefly's variance (millions of times the rest) does not lift the
  // bound past every other pixel.
  float v_max[3] = {0, 0, 0};
  for (int c = 0; c < 3; ++c) {
    if (!(noise_scale[c] > 0)) continue;
    double bound = std::numeric_limits<double>::infinity();
    for (int pass = 0; pass < 32; ++pass) {
      const double before = bound;
      double sum = 0;
      size_t count = 0;
      for (float v : f.variance[size_t(c)]) {
        if (std::isfinite(v) && v > 0) sum += std::min(double(v), bound), ++count;
      }
      bound = count > 0 ? o.noise_clamp * sum / double(count) : 0.0;
      if (!(bound < before * (1 - 1e-4))) break;
    }
    v_max[c] = float(std::min(bound, double(std::numeric_limits<float>::max())));
  }
  const float inv_a = float(1.0 / o.sigma_albedo), inv_n = float(1.0 / o.sigma_normal),
              inv_d = float(1.0 / o.sigma_depth);
  for (size_t i = 0; i < n; ++i) {
    Packed& q = (*out)[i];
    for (int c = 0; c < 3; ++c) {
      q.reg[c] = p.x[c][i] * inv_spread[c];
      q.dist[c] = f.albedo[size_t(c)][i] * inv_a;
      q.dist[3 + c] = f.normal[size_t(c)][i] * inv_n;
      q.t[c] = p.t[c][i];
      q.x[c] = p.x[c][i];
    }
    q.dist[6] = LogDepth(f.depth[i]) * inv_d;
    q.c_min = std::min({f.color[0][i], f.color[1][i], f.color[2][i]});
    q.noise = 0;
    for (int c = 0; c < 3; ++c) {
      if (!(noise_scale[c] > 0)) continue;
      const float v = f.variance[size_t(c)][i];
      q.noise += std::isfinite(v) && v > 0 ? noise_scale[c] * std::min(v, v_max[c]) : 0.0f;
    }
  }
}

// The weighted normal equations of one pixel's fit, in double, with M
// unknowns: 4, or 7 with albedo regressors (a compile-time count, so that the
// accumulation loops unroll).
//
// Row r holds A's row r (its upper triangle is used) padded to P = M rounded
// up to 4, then the row's three right-hand sides and a pad. With AVX2 each
// neighbour adds (w z_r) (z, 0..., t, 0) to row r in whole vectors of 4
// doubles, from the vector holding column r on; without it, only A's upper
// triangle and b get their products.
// The entries read get the same products, added in the same order, either
// way (and no FMA: AddBoxAvx2), so the kernel chosen does not change the
// fit's bits; the rest the vectors cover (part of the lower triangle, the
// pads) is computed and never read.
template <int M>
struct Fit {
  static constexpr int m = M;
  static constexpr int kPadded = (M + 3) / 4 * 4;  // P
  static constexpr int kRow = kPadded + 4;         // L
  static constexpr int kVectors = kRow / 4;
  using Lanes = double __attribute__((vector_size(32)));  // GCC's vector extension
  static_assert(kRow % 4 == 0 && kVectors == kPadded / 4 + 1 &&
                sizeof(Lanes) == 4 * sizeof(double));
  alignas(32) double row[M][kRow];
  double w, w2;
  double noise;  // sum_j w_ij nu_j
  float lo[3], hi[3];
  float c_min;  // the smallest colour among the samples

  double& a(int r, int s) { return row[r][s]; }
  double& b(int r, int c) { return row[r][kPadded + c]; }

  void Reset() {
    std::fill(&row[0][0], &row[0][0] + M * kRow, 0.0);
    w = w2 = noise = 0;
    std::fill(lo, lo + 3, kInfinity);
    std::fill(hi, hi + 3, -kInfinity);
    c_min = kInfinity;
  }

  // The 4 floats of `q` from byte kOffset on, as doubles (exact). The
  // caller uses 3 of them and replaces the 4th lane. (An out parameter: a returned 32-byte vector
  // would change the ABI of code compiled without AVX, -Wpsabi.)
  template <size_t kOffset>
  [[gnu::always_inline]] static void Widen(const Packed& q, Lanes* out) {
    static_assert(kOffset + sizeof(Floats4) <= sizeof(Packed), "inside the pixel");
    Floats4 f;
    std::memcpy(&f, reinterpret_cast<const char*>(&q) + kOffset, sizeof(f));
    *out = __builtin_convertvector(f, Lanes);
  }

  // Adds neighbour q of centre p with its weight (NeighbourWeights). The
  // two forms give the same bits (see the struct's comment); kAvx2 is for
  // code compiled for AVX2 (AddBoxAvx2).
  template <bool kAvx2>
  [[gnu::always_inline]] void Add(const Packed& p, const Packed& q, double weight) {
    if constexpr (!kAvx2) {
      // SSE2: A's upper triangle and b alone (on two-lane vectors the
      // lower triangle and the pads would cost more than they save).
      double z[M] = {1.0,
                     double(q.reg[0]) - p.reg[0],
                     double(q.reg[1]) - p.reg[1],
                     double(q.reg[2]) - p.reg[2]};
      if constexpr (M > 4) {
        for (int c = 0; c < 3; ++c) z[4 + c] = double(q.dist[c]) - p.dist[c];
      }
      for (int r = 0; r < m; ++r) {
        const double wz = weight * z[r];
        for (int s = r; s < m; ++s) a(r, s) += wz * z[s];
        for (int c = 0; c < 3; ++c) b(r, c) += wz * double(q.t[c]);
      }
    } else {
      // AVX2: whole rows, (w z_r) (z, 0..., t, 0), in vectors of 4. Each
      // vector is made from 4 floats of Packed converted at once, not from
      // scalars: built lane by lane, it went through the stack, and reading
      // it back as a whole waited on four stores (store forwarding fails).
      // Before 90f4249 a profile put most of the loop's samples on those
      // reads; widening alone gained 3%, so most of it was the latency of
      // the per-neighbour expf then behind them (docs/benchmarks.md,
      // session 27). The lanes' values, and so the bits, are those of the
      // scalar form.
      const Lanes one{1.0, 1.0, 1.0, 1.0}, zero{};
      Lanes qv, pv, v[kVectors];
      Widen<offsetof(Packed, reg)>(q, &qv);
      Widen<offsetof(Packed, reg)>(p, &pv);
      v[0] = __builtin_shufflevector(qv - pv, one, 4, 0, 1, 2);  // (1, z_1, z_2, z_3)
      if constexpr (M > 4) {
        Widen<offsetof(Packed, dist)>(q, &qv);
        Widen<offsetof(Packed, dist)>(p, &pv);
        v[1] = __builtin_shufflevector(qv - pv, zero, 0, 1, 2, 4);  // (z_4, z_5, z_6, 0)
      }
      Widen<offsetof(Packed, t)>(q, &qv);
      v[kVectors - 1] = __builtin_shufflevector(qv, zero, 0, 1, 2, 4);  // (t, 0)
      for (int r = 0; r < m; ++r) {
        const double wz = weight * v[r / 4][r % 4];
        // From the vector holding column r on: those before it are all in
        // the lower triangle (rows 4-6 of the 7 unknowns skip A's first 4
        // columns).
        for (int k = r / 4; k < kVectors; ++k) {
          Lanes sum;  // memcpy: row is doubles, read and written as vectors
          std::memcpy(&sum, &row[r][4 * k], sizeof(sum));
          sum += wz * v[k];
          std::memcpy(&row[r][4 * k], &sum, sizeof(sum));
        }
      }
    }
    w += weight;
    w2 += weight * weight;
    noise += weight * q.noise;
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min({lo[c], q.t[c], q.x[c]});
      hi[c] = std::max({hi[c], q.t[c], q.x[c]});
    }
    c_min = std::min(c_min, q.c_min);
  }

  // beta_0 of each channel by Cholesky with the ridges (lambda_x on the
  // slopes of X', lambda on the others); false when singular.
  bool Solve(double ridge, double ridge_x, double out[3]) {
    for (int r = 1; r < m; ++r) a(r, r) += (r <= 3 ? ridge_x : ridge) * w;
    for (int j = 0; j < m; ++j) {  // a(j, i) becomes L(i, j)
      double d = a(j, j);
      for (int k = 0; k < j; ++k) d -= a(k, j) * a(k, j);
      if (!(d > 1e-12 * a(j, j)) || !(d > 0)) return false;
      a(j, j) = std::sqrt(d);
      for (int i = j + 1; i < m; ++i) {
        double s = a(j, i);
        for (int k = 0; k < j; ++k) s -= a(k, j) * a(k, i);
        a(j, i) = s / a(j, j);
      }
    }
    for (int c = 0; c < 3; ++c) {
      double y[M];
      for (int i = 0; i < m; ++i) {
        double s = b(i, c);
        for (int k = 0; k < i; ++k) s -= a(k, i) * y[k];
        y[i] = s / a(i, i);
      }
      for (int i = m - 1; i >= 0; --i) {
        double s = y[i];
        for (int k = i + 1; k < m; ++k) s -= a(i, k) * y[k];
        y[i] = s / a(i, i);
      }
      if (!std::isfinite(y[0])) return false;
      out[c] = y[0];
    }
    return true;
  }
};

// The largest squared albedo distance (in the weights' units, a / s_a) from
// pixel (px, py) to its 8 neighbours: how much the surface changes within a
// pixel's reach, which is where a few camera samples leave coverage noise in
// C and in the answer X. (The normal is left out: with it the Cornell box's
// relMSE and flicker are worse, docs/reconstruction.md.)
float FeatureEdge(const std::vector<Packed>& frame, int width, int height, int px, int py) {
  const Packed& p = frame[size_t(int64_t(py) * width + px)];
  float edge = 0;
  for (int y = std::max(0, py - 1); y <= std::min(height - 1, py + 1); ++y) {
    for (int x = std::max(0, px - 1); x <= std::min(width - 1, px + 1); ++x) {
      const Packed& q = frame[size_t(int64_t(y) * width + x)];
      float d2 = 0;
      for (int k = 0; k < 3; ++k) d2 += (q.dist[k] - p.dist[k]) * (q.dist[k] - p.dist[k]);
      edge = std::max(edge, d2);
    }
  }
  return edge;
}

// The (2r+1)^2 box of a frame's packed pixels around (cx, cy), clipped to
// the image.
struct Box {
  const std::vector<Packed>& frame;
  int width, height, cx, cy, r;
};

// The squared distance between two pixels' weight features.
[[gnu::always_inline]] inline float Distance2(const Packed& p, const Packed& q) {
  float d2 = 0;
  for (int k = 0; k < 7; ++k) {
    const float d = p.dist[k] - q.dist[k];
    d2 += d * d;
  }
  return d2;
}

// Adds the box's pixels to the fit of `centre`, 8 neighbours of a row at a
// time: their distances, their weights (NeighbourWeights, in vectors with
// AVX2), then those within kMaxDistance2. Inlined into one function per
// instruction set (below).
template <bool kAvx2, typename Fit>
[[gnu::always_inline]] inline void AddBoxRows(const Box& box, const Packed& centre, Fit* fit) {
  const int y0 = std::max(0, box.cy - box.r), y1 = std::min(box.height - 1, box.cy + box.r);
  const int x0 = std::max(0, box.cx - box.r), x1 = std::min(box.width - 1, box.cx + box.r);
  for (int y = y0; y <= y1; ++y) {
    const Packed* row = box.frame.data() + int64_t(y) * box.width;
    for (int x = x0; x <= x1; x += kWeightLanes) {
      const int n = std::min(kWeightLanes, x1 + 1 - x);
      alignas(32) float d2[kWeightLanes] = {}, weight[kWeightLanes];
      for (int j = 0; j < n; ++j) d2[j] = Distance2(centre, row[x + j]);
      NeighbourWeights<kAvx2>(d2, n, weight);
      for (int j = 0; j < n; ++j) {
        if (d2[j] <= kMaxDistance2) fit->template Add<kAvx2>(centre, row[x + j], weight[j]);
      }
    }
  }
}

#if defined(__x86_64__)
// The same code for AVX2 (4 doubles a vector, against SSE2's 2), without
// FMA (target "avx2" does not enable it, and -ffp-contract=off, CMakeLists.txt):
// contracting a product and a sum would round once where the baseline
// rounds twice, and the two would no longer give the same bits.
template <typename Fit>
[[gnu::target("avx2")]] void AddBoxAvx2(const Box& box, const Packed& centre, Fit* fit) {
  AddBoxRows<true>(box, centre, fit);
}
#endif

template <typename Fit>
void AddBox(const Box& box, const Packed& centre, internal::FitKernel kernel, Fit* fit) {
#if defined(__x86_64__)
  if (kernel == internal::FitKernel::kAvx2) {
    AddBoxAvx2(box, centre, fit);
    return;
  }
#endif
  AddBoxRows<false>(box, centre, fit);
}

// Follows pixel (px, py) of frame k into frames k + s, k + 2s, ... (s = +1
// or -1, `reach` frames at most) along the motion, one frame at a time
// (forward for s = +1, backward for s = -1) from the pixel nearest the
// surface's place, and calls visit(j, x, y) with each frame j and the pixel
// (x, y) nearest the place there, which may lie up to `margin` pixels outside
// the image. The track ends where the motion is missing, not finite or
// leaves that margin.
template <typename Visit>
void FollowTrack(std::span<const FeatureFrame> frames,
                 int width,
                 int height,
                 int k,
                 int s,
                 int reach,
                 int px,
                 int py,
                 int margin,
                 const Visit& visit) {
  float x = float(px), y = float(py);
  for (int step = 0, j = k; step < reach; ++step) {
    const FeatureFrame& f = frames[size_t(j)];
    const std::span<const float> u = s > 0 ? f.forward_u : f.backward_u;
    const std::span<const float> v = s > 0 ? f.forward_v : f.backward_v;
    const int ix = int(std::lround(x)), iy = int(std::lround(y));
    j += s;
    if (u.empty() || j < 0 || j >= int(frames.size()) || ix < 0 || iy < 0 || ix >= width ||
        iy >= height) {
      return;
    }
    x += u[size_t(iy) * width + ix];
    y += v[size_t(iy) * width + ix];
    const float m = float(margin) + 0.5f;
    if (!std::isfinite(x) || !std::isfinite(y) || x < -m || y < -m || x > float(width - 1) + m ||
        y > float(height - 1) + m) {
      return;
    }
    visit(j, int(std::lround(x)), int(std::lround(y)));
  }
}

// Adds the (2r+1)^2 boxes around pixel (px, py)'s place in frames k -/+ 1 ...
// `reach` (FollowTrack), clipped to the image.
template <typename Fit>
void AddTracks(std::span<const FeatureFrame> frames,
               const std::vector<std::vector<Packed>>& packed,
               const Packed& centre,
               int width,
               int height,
               int k,
               int reach,
               int px,
               int py,
               int r,
               internal::FitKernel kernel,
               Fit* fit) {
  for (int s : {+1, -1}) {
    FollowTrack(frames, width, height, k, s, reach, px, py, r, [&](int j, int x, int y) {
      AddBox(Box{packed[size_t(j)], width, height, x, y, r}, centre, kernel, fit);
    });
  }
}

// T = the clipped colour + the clipped energy spread over its box, averaged
// over the frames k - reach ... k + reach along the motion (FollowTrack;
// reach 0: frame k's alone). A firefly's glow then has the same place and
// brightness in consecutive frames, instead of appearing where that frame's
// fireflies happened to fall: the flicker of caustics that the answer lacks
// (measured on mirror_glass_pan: see docs/reconstruction.md).
void SpreadOverTime(std::span<const FeatureFrame> frames,
                    int width,
                    int height,
                    int reach,
                    const std::vector<std::array<std::vector<float>, 3>>& excess,
                    std::vector<std::vector<Packed>>* packed) {
  for (int k = 0; k < int(frames.size()); ++k) {
    ForEachRow(height, [&](int y) {
      for (int px = 0; px < width; ++px) {
        const size_t i = size_t(int64_t(y) * width + px);
        double sum[3] = {excess[size_t(k)][0][i], excess[size_t(k)][1][i], excess[size_t(k)][2][i]};
        int count = 1;
        for (int s : {+1, -1}) {
          FollowTrack(frames, width, height, k, s, reach, px, y, 0, [&](int j, int x, int yy) {
            if (x < 0 || yy < 0 || x >= width || yy >= height) return;  // rounded from -0.5
            const size_t at = size_t(int64_t(yy) * width + x);
            for (int c = 0; c < 3; ++c) sum[c] += excess[size_t(j)][size_t(c)][at];
            ++count;
          });
        }
        Packed& q = (*packed)[size_t(k)][i];
        for (int c = 0; c < 3; ++c) q.t[c] = float(q.t[c] + sum[c] / count);
      }
    });
  }
}

// Scales frame k of each channel of x so that its sum is that of C: the fit
// keeps the energy of each neighbourhood, but the temporal boxes of a
// window's first and last frames reach one way only, which shifts those
// frames' means by up to 2%. Skipped where a sum is not positive or the gain
// would leave [1/2, 2] (signed or degenerate data). Returns |gain - 1|.
double KeepEnergy(const FeatureFrame& f, int k, int64_t n, std::span<std::vector<float>> x) {
  double change = 0;
  for (size_t c = 0; c < 3; ++c) {
    float* out = x[c].data() + int64_t(k) * n;
    double sum_out = 0, sum_c = 0;
    for (int64_t i = 0; i < n; ++i) {
      sum_out += out[i];
      sum_c += f.color[c][size_t(i)];
    }
    if (!(sum_out > 0) || !(sum_c > 0)) continue;
    const double gain = sum_c / sum_out;
    if (!(gain >= 0.5 && gain <= 2.0)) continue;
    for (int64_t i = 0; i < n; ++i) out[i] = float(out[i] * gain);
    change = std::max(change, std::abs(gain - 1));
  }
  return change;
}

Status CheckSizes(int width,
                  int height,
                  std::span<const FeatureFrame> frames,
                  std::span<const std::vector<float>> x) {
  const int64_t n = int64_t(width) * height;
  const int64_t k = int64_t(frames.size());
  if (width < 1 || height < 1 || k < 1 || x.size() != 3) {
    return Errorf("feature regression: {}x{}, {} frames, {} channels", width, height, k, x.size());
  }
  for (size_t c = 0; c < 3; ++c) {
    if (int64_t(x[c].size()) != n * k) {
      return Errorf("feature regression: channel {} has {} values, not {}", c, x[c].size(), n * k);
    }
  }
  auto fits = [n](std::span<const float> s, bool optional) {
    return int64_t(s.size()) == n || (optional && s.empty());
  };
  for (const FeatureFrame& f : frames) {
    bool ok = fits(f.depth, false);
    for (size_t c = 0; c < 3; ++c) {
      ok = ok && fits(f.color[c], false) && fits(f.albedo[c], false) && fits(f.normal[c], false) &&
           fits(f.variance[c], true);
    }
    for (std::span<const float> m : {f.forward_u, f.forward_v, f.backward_u, f.backward_v}) {
      ok = ok && fits(m, true);
    }
    if (!ok) return Errorf("feature regression: a feature plane is not {}x{}", width, height);
    if (!f.variance[0].empty() && (f.variance[1].empty() || f.variance[2].empty())) {
      return Status::Error("feature regression: the colour's variance needs R, G and B, or none");
    }
  }
  return Status::Ok();
}

// A window's packed frames, with what the fits read besides.
struct PackedWindow {
  const FeatureRegressionOptions& options;
  int width, height;
  std::span<const FeatureFrame> frames;
  const std::vector<std::vector<Packed>>& packed;
  internal::FitKernel kernel;
};

// Fills `fit` with pixel (px, py) of frame k's neighbourhood: its box in
// frame k and, with a temporal radius, the boxes along its tracks.
template <int M>
void AccumulatePixel(const PackedWindow& w, int k, int px, int py, Fit<M>* fit) {
  const std::vector<Packed>& here = w.packed[size_t(k)];
  const Packed& p = here[size_t(int64_t(py) * w.width + px)];
  fit->Reset();
  AddBox(Box{here, w.width, w.height, px, py, w.options.radius}, p, w.kernel, fit);
  if (w.options.temporal_radius > 0) {
    AddTracks(w.frames,
              w.packed,
              p,
              w.width,
              w.height,
              k,
              w.options.temporal_frames,
              px,
              py,
              w.options.temporal_radius,
              w.kernel,
              fit);
  }
}

// Fits every pixel of frame k (RegressOnFeatures' loop body), with M
// unknowns, and adds the per-row counts.
template <int M>
void FitFrame(const FeatureRegressionOptions& options,
              int width,
              int height,
              std::span<const FeatureFrame> frames,
              const std::vector<std::vector<Packed>>& packed,
              int k,
              std::span<std::vector<float>> x,
              std::vector<int64_t>* fallbacks,
              std::vector<int64_t>* clamps,
              std::vector<double>* effective,
              internal::FitKernel kernel) {
  const int64_t n = int64_t(width) * height;
  const std::vector<Packed>& here = packed[size_t(k)];
  const PackedWindow window{options, width, height, frames, packed, kernel};
  ForEachRow(height, [&](int y) {
    const size_t row = size_t(k) * size_t(height) + size_t(y);
    Fit<M> fit;
    for (int px = 0; px < width; ++px) {
      const size_t i = size_t(int64_t(y) * width + px);
      AccumulatePixel(window, k, px, y, &fit);
      (*effective)[row] += fit.w * fit.w / fit.w2;
      double value[3];
      const double ridge_x =
          (M == 7
               ? options.ridge * (1 + options.edge_ridge * FeatureEdge(here, width, height, px, y))
               : options.ridge) +
          options.noise_ridge * fit.noise / fit.w;
      if (!fit.Solve(options.ridge, ridge_x, value)) {
        ++(*fallbacks)[row];
        for (int c = 0; c < 3; ++c) value[c] = fit.b(0, c) / fit.w;
      }
      bool clamped = false;
      for (int c = 0; c < 3; ++c) {
        // Where every sample's colour is non-negative so is the output,
        // even if the answer went negative there (an L2 blotch).
        const double lo = fit.c_min >= 0 ? std::max(0.0, double(fit.lo[c])) : double(fit.lo[c]);
        const double v = std::clamp(value[c], lo, std::max(lo, double(fit.hi[c])));
        clamped = clamped || v != value[c];
        x[size_t(c)][size_t(int64_t(k) * n) + i] = float(v);
      }
      (*clamps)[row] += clamped;
    }
  });
}

// Packs every frame of the window (Prepare, Pack, SpreadOverTime) and
// returns sum |C - clamped C| / sum |C| (RegressionSummary::moved_energy).
double PackFrames(const FeatureRegressionOptions& options,
                  int width,
                  int height,
                  std::span<const FeatureFrame> frames,
                  std::span<const std::vector<float>> x,
                  std::vector<std::vector<Packed>>* packed) {
  const int64_t n = int64_t(width) * height;
  const int frame_count = int(frames.size());
  packed->assign(static_cast<size_t>(frame_count), {});
  std::vector<std::array<std::vector<float>, 3>> excess(static_cast<size_t>(frame_count));
  double moved = 0, energy = 0;
  for (int k = 0; k < frame_count; ++k) {
    Prepared p;
    Prepare(options, width, height, frames[size_t(k)], x.data(), int64_t(k) * n, &p);
    Pack(options, width, height, frames[size_t(k)], p, &(*packed)[size_t(k)]);
    for (int c = 0; c < 3; ++c) excess[size_t(k)][size_t(c)] = std::move(p.excess[c]);
    moved += p.moved;
    energy += p.energy;
  }
  const int rt = options.temporal_radius;
  SpreadOverTime(frames, width, height, rt > 0 ? options.temporal_frames : 0, excess, packed);
  return energy > 0 ? moved / energy : 0;
}

// Appends pixel (px, py) of frame k's normal equations as Fit<M> holds them
// before the solve: A's upper triangle row by row, b, then w, w2 and noise.
template <int M>
void AppendEquations(const PackedWindow& w, int k, int px, int py, std::vector<double>* out) {
  Fit<M> fit;
  AccumulatePixel(w, k, px, py, &fit);
  for (int r = 0; r < M; ++r) {
    for (int s = r; s < M; ++s) out->push_back(fit.a(r, s));
  }
  for (int r = 0; r < M; ++r) {
    for (int c = 0; c < 3; ++c) out->push_back(fit.b(r, c));
  }
  out->insert(out->end(), {fit.w, fit.w2, fit.noise});
}

}  // namespace

std::string FeatureRegressionOptions::Fingerprint(std::string_view p) const {
  return fmt::format(
      " {0}radius={1},{2} {0}frames={3} {0}sigmas={4},{5},{6} {0}ridge={7} {0}outliers={8},{9} "
      "{0}edge_ridge={10} {0}noise_ridge={11} {0}noise_clamp={12}",
      p,
      radius,
      temporal_radius,
      temporal_frames,
      sigma_albedo,
      sigma_normal,
      sigma_depth,
      ridge,
      outlier_scale,
      spread_radius,
      edge_ridge,
      noise_ridge,
      noise_clamp);
}

Status FeatureRegressionOptions::Validate() const {
  if (radius < 0 || radius > 64) return Errorf("feature radius {}: must be in 0..64", radius);
  if (temporal_radius < 0 || temporal_radius > 64) {
    return Errorf("feature temporal radius {}: must be in 0..64", temporal_radius);
  }
  if (temporal_frames < 0 || temporal_frames > 64) {
    return Errorf("feature temporal frames {}: must be in 0..64", temporal_frames);
  }
  const double sigmas[] = {sigma_albedo, sigma_normal, sigma_depth};
  const char* names[] = {"albedo", "normal", "depth"};
  for (int k = 0; k < 3; ++k) {
    if (!(sigmas[k] > 0) || !std::isfinite(sigmas[k])) {
      return Errorf("feature {} bandwidth {}: must be > 0", names[k], sigmas[k]);
    }
  }
  if (!(ridge > 0) || !std::isfinite(ridge)) return Errorf("feature ridge {}: must be > 0", ridge);
  if (!(edge_ridge >= 0) || !std::isfinite(edge_ridge)) {
    return Errorf("feature edge ridge {}: must be >= 0", edge_ridge);
  }
  if (!(noise_ridge >= 0) || !std::isfinite(noise_ridge)) {
    return Errorf("feature noise ridge {}: must be >= 0", noise_ridge);
  }
  if (!(noise_clamp >= 1)) return Errorf("feature noise clamp {}: must be >= 1", noise_clamp);
  if (!(outlier_scale > 0)) return Errorf("feature outlier scale {}: must be > 0", outlier_scale);
  if (spread_radius < 0 || spread_radius > 4096) {
    return Errorf("feature spread radius {}: must be in 0..4096", spread_radius);
  }
  return Status::Ok();
}

Status RegressOnFeatures(const FeatureRegressionOptions& options,
                         int width,
                         int height,
                         std::span<const FeatureFrame> frames,
                         std::span<std::vector<float>> x,
                         RegressionSummary* summary) {
  return internal::RegressOnFeatures(
      options, width, height, frames, x, summary, internal::BestFitKernel());
}

namespace internal {

bool Supported(FitKernel kernel) {
#if defined(__x86_64__)
  static const bool avx2 = __builtin_cpu_supports("avx2");
  return kernel == FitKernel::kBaseline || avx2;
#else
  return kernel == FitKernel::kBaseline;
#endif
}

FitKernel BestFitKernel() {
  return Supported(FitKernel::kAvx2) ? FitKernel::kAvx2 : FitKernel::kBaseline;
}

float NeighbourWeight(float d2) {
  float w;
  ExpMinusHalf<float, int32_t>(d2, &w);
  return w;
}

namespace {

// What RegressOnFeatures and FitEquations check before they start.
Status CheckInputs(const FeatureRegressionOptions& options,
                   int width,
                   int height,
                   std::span<const FeatureFrame> frames,
                   std::span<const std::vector<float>> x,
                   FitKernel kernel) {
  if (!Supported(kernel)) return Status::Error("feature regression: this CPU has no AVX2");
  TGPT_RETURN_IF_ERROR(options.Validate());
  return CheckSizes(width, height, frames, x);
}

}  // namespace

Status RegressOnFeatures(const FeatureRegressionOptions& options,
                         int width,
                         int height,
                         std::span<const FeatureFrame> frames,
                         std::span<std::vector<float>> x,
                         RegressionSummary* summary,
                         FitKernel kernel) {
  TGPT_RETURN_IF_ERROR(CheckInputs(options, width, height, frames, x, kernel));
  const Stopwatch clock;
  const int64_t n = int64_t(width) * height;
  const int frame_count = int(frames.size());
  RegressionSummary s;
  s.pixels = n * frame_count;
  s.albedo_regressors = options.albedo_regressors;
  std::vector<std::vector<Packed>> packed;
  s.moved_energy = PackFrames(options, width, height, frames, x, &packed);
  // Per-row counts, summed in row order afterwards (the same for any thread count).
  std::vector<int64_t> fallbacks(size_t(height) * frame_count),
      clamps(size_t(height) * frame_count);
  std::vector<double> effective(size_t(height) * frame_count);
  for (int k = 0; k < frame_count; ++k) {
    if (options.albedo_regressors) {
      FitFrame<7>(
          options, width, height, frames, packed, k, x, &fallbacks, &clamps, &effective, kernel);
    } else {
      FitFrame<4>(
          options, width, height, frames, packed, k, x, &fallbacks, &clamps, &effective, kernel);
    }
    s.max_gain_change = std::max(s.max_gain_change, KeepEnergy(frames[size_t(k)], k, n, x));
  }
  for (size_t row = 0; row < fallbacks.size(); ++row) {
    s.fallbacks += fallbacks[row];
    s.clamped += clamps[row];
    s.effective_neighbours += effective[row];
  }
  s.effective_neighbours /= double(s.pixels);
  s.seconds = clock.Seconds();
  *summary = s;
  return Status::Ok();
}

Status FitEquations(const FeatureRegressionOptions& options,
                    int width,
                    int height,
                    std::span<const FeatureFrame> frames,
                    std::span<const std::vector<float>> x,
                    FitKernel kernel,
                    std::vector<double>* equations) {
  TGPT_RETURN_IF_ERROR(CheckInputs(options, width, height, frames, x, kernel));
  std::vector<std::vector<Packed>> packed;
  PackFrames(options, width, height, frames, x, &packed);
  equations->clear();
  const PackedWindow window{options, width, height, frames, packed, kernel};
  for (int k = 0; k < int(frames.size()); ++k) {
    for (int py = 0; py < height; ++py) {
      for (int px = 0; px < width; ++px) {
        if (options.albedo_regressors) {
          AppendEquations<7>(window, k, px, py, equations);
        } else {
          AppendEquations<4>(window, k, px, py, equations);
        }
      }
    }
  }
  return Status::Ok();
}

}  // namespace internal

}  // namespace tgpt
