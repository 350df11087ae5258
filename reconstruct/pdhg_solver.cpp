#include "reconstruct/pdhg_solver.h"

#include <fmt/format.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/partitioner.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "io/stopwatch.h"
#include "io/uninitialised.h"
#include "reconstruct/dct_solver.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {

using internal::DeterministicSum;
using internal::DeterministicSums;
using internal::kChunk;
using internal::kPdhgMaxChannels;
using internal::LaneSum;
using internal::ParallelFor;
using internal::PdhgPlanes;

std::string PdhgOptions::Fingerprint(std::string_view p) const {
  return fmt::format(
             " {0}max_iterations={1} {0}tolerance={2} {0}check_interval={3} "
             "{0}relaxation={4} {0}step_balance={5}",
             p,
             max_iterations,
             tolerance,
             check_interval,
             relaxation,
             step_balance) +
         l2_start.Fingerprint(std::string(p) + "l2_start.");
}

Status PdhgOptions::Validate() const {
  if (max_iterations < 1) return Errorf("pdhg max_iterations {} is not >= 1", max_iterations);
  if (!(tolerance >= 0) || !std::isfinite(tolerance)) {
    return Errorf("pdhg tolerance {} is not >= 0", tolerance);
  }
  if (check_interval < 1) return Errorf("pdhg check_interval {} is not >= 1", check_interval);
  if (!(relaxation > 0 && relaxation < 2)) {
    return Errorf("pdhg relaxation {} is not in (0, 2)", relaxation);
  }
  if (!(step_balance > 0) || !std::isfinite(step_balance)) {
    return Errorf("pdhg step_balance {} is not > 0", step_balance);
  }
  return l2_start.Validate();
}

namespace {

// ---------------------------------------------------------------------------
// The plane path's kernel (internal::PdhgKernel). Its loops are functions
// of unaliased pointers so that GCC vectorises them; the rows of x and of y
// are done in blocks of kBlock columns, whose scratch stays in the L1 cache.

constexpr int kBlock = 256;
// Rows of a band's neighbours it iterates on privately, beyond the sweep's.
constexpr int kGhostMargin = 2;

// The rows of one band: pointers into the planes for the rows it owns and
// into its private copies for its neighbours' (PdhgKernel).
struct BandRows {
  int width = 0, height = 0, channels = 0;
  float alpha = 0;
  std::vector<float*> x[kPdhgMaxChannels], xb[kPdhgMaxChannels], yh[kPdhgMaxChannels],
      yv[kPdhgMaxChannels];
  std::vector<const float*> color[kPdhgMaxChannels], gx[kPdhgMaxChannels], gy[kPdhgMaxChannels];
  // Shared by the bands, read only in a sweep (PdhgKernel's): a row of
  // zeros, the duals that do not exist (left of the first column, above the
  // first row); and T of a row's pixels, `width` floats each for rows with
  // 0, 1 and 2 dy rows through them (Iterate sets them from s).
  const float* zeros = nullptr;
  const float* steps = nullptr;
};

// v = x - t K^T y on n pixels of one channel's row, with K^T y = -yh +
// yh_left - yv + yv_up (the gradient rows'), and e = v - C's squares added
// to the pixels' group norms ne; t is the pixels' T.
[[gnu::noinline, gnu::target_clones("avx2", "default")]] void PrimalLoop(
    int n,
    const float* __restrict t,
    const float* __restrict x,
    const float* __restrict color,
    const float* __restrict yh,
    const float* __restrict yh_left,
    const float* __restrict yv,
    const float* __restrict yv_up,
    float* __restrict v,
    float* __restrict ne) {
  for (int i = 0; i < n; ++i) {
    const float kty = -yh[i] + yh_left[i] - yv[i] + yv_up[i];
    const float vi = x[i] - t[i] * kty;
    const float e = vi - color[i];
    v[i] = vi;
    ne[i] += e * e;
  }
}

// The data term's shrink min(1, alpha t / ||e||) from the group norms'
// squares, in place: 0 with alpha = 0 or t = 0, 1 where ||e|| = 0 < alpha
// t. In two loops, as ProjectionFactors.
[[gnu::noinline, gnu::target_clones("avx2", "default")]] void ShrinkFactors(
    int n, float alpha, const float* __restrict t, float* __restrict ne) {
  constexpr float kTiny = std::numeric_limits<float>::min();
  for (int i = 0; i < n; ++i) ne[i] = std::max(std::sqrt(ne[i]), kTiny);
  for (int i = 0; i < n; ++i) ne[i] = std::min(alpha * t[i] / ne[i], 1.0f);
}

// x' = v - f (v - C) with the shrink f, xb = 2 x' - x, x <- x + rho (x' - x),
// on one channel's n pixels.
[[gnu::noinline, gnu::target_clones("avx2", "default")]] void PrimalUpdate(
    int n,
    float rho,
    const float* __restrict v,
    const float* __restrict color,
    const float* __restrict f,
    float* __restrict x,
    float* __restrict xb) {
  const float keep = 1 - rho;
  for (int i = 0; i < n; ++i) {
    const float xn = v[i] - f[i] * (v[i] - color[i]);
    xb[i] = 2 * xn - x[i];
    x[i] = keep * x[i] + rho * xn;
  }
}

// The x-update of row r; reads the duals of rows r and r - 1. `scratch`
// holds (1 + channels) kBlock floats.
void PrimalRow(const BandRows& rows, float rho, int r, float* scratch) {
  const int w = rows.width;
  const size_t row = size_t(r);
  const float* t = rows.steps + size_t(int(r > 0) + int(r + 1 < rows.height)) * size_t(w);
  const float* zeros = rows.zeros;
  float* ne = scratch;
  for (int b = 0; b < w; b += kBlock) {
    const int n = std::min(kBlock, w - b);
    std::fill(ne, ne + n, 0.0f);
    for (int c = 0; c < rows.channels; ++c) {
      const float* x = rows.x[c][row] + b;
      const float* color = rows.color[c][row] + b;
      const float* yh = rows.yh[c][row] + b;
      const float* yv = rows.yv[c][row] + b;
      const float* up = r > 0 ? rows.yv[c][row - 1] + b : zeros + b;
      float* v = scratch + size_t(1 + c) * kBlock;
      if (b > 0) {
        PrimalLoop(n, t + b, x, color, yh, yh - 1, yv, up, v, ne);
      } else {  // the first column has no dx row on its left
        PrimalLoop(1, t, x, color, yh, zeros, yv, up, v, ne);
        PrimalLoop(n - 1, t + 1, x + 1, color + 1, yh + 1, yh, yv + 1, up + 1, v + 1, ne + 1);
      }
    }
    ShrinkFactors(n, rows.alpha, t + b, ne);
    for (int c = 0; c < rows.channels; ++c) {
      PrimalUpdate(n,
                   rho,
                   scratch + size_t(1 + c) * kBlock,
                   rows.color[c][row] + b,
                   ne,
                   rows.x[c][row] + b,
                   rows.xb[c][row] + b);
    }
  }
}

// g = y + S (K xb - G) for one channel's n pixels of a row, S = s / 2: the
// dy row (`below` = 0 in the last row, where it does not exist) and, for
// the first nh of them, the dx row; their squares are added to the group
// norms.
[[gnu::noinline, gnu::target_clones("avx2", "default")]] void DualLoop(
    int n,
    int nh,
    float sg,
    float below,
    const float* __restrict xb,
    const float* __restrict xb_down,
    const float* __restrict gx,
    const float* __restrict gy,
    const float* __restrict yh,
    const float* __restrict yv,
    float* __restrict gh,
    float* __restrict gv,
    float* __restrict nh2,
    float* __restrict nv) {
  const float sv = below * sg;
  // One loop over the pixels with a dx row, so that xb is read once for
  // both rows; then the last column's dy row.
  for (int i = 0; i < nh; ++i) {
    const float v = below * yv[i] + sv * (xb_down[i] - xb[i] - gy[i]);
    const float h = yh[i] + sg * (xb[i + 1] - xb[i] - gx[i]);
    gv[i] = v;
    gh[i] = h;
    nv[i] += v * v;
    nh2[i] += h * h;
  }
  for (int i = nh; i < n; ++i) {
    const float v = below * yv[i] + sv * (xb_down[i] - xb[i] - gy[i]);
    gv[i] = v;
    gh[i] = 0;
    nv[i] += v * v;
  }
}

// The group norms' projection factors rho / max(1, ||g||), in two loops:
// GCC 12 does not vectorise a division by a std::max.
[[gnu::noinline, gnu::target_clones("avx2", "default")]] void ProjectionFactors(
    int n, float rho, float* __restrict nh, float* __restrict nv) {
  for (int i = 0; i < n; ++i) {
    nh[i] = std::max(std::sqrt(nh[i]), 1.0f);
    nv[i] = std::max(std::sqrt(nv[i]), 1.0f);
  }
  for (int i = 0; i < n; ++i) {
    nh[i] = rho / nh[i];
    nv[i] = rho / nv[i];
  }
}

// y <- (1 - rho) y + rho proj(g), with f = rho / max(1, ||g||).
[[gnu::noinline, gnu::target_clones("avx2", "default")]] void RelaxDuals(
    int n,
    float keep,
    float* __restrict yh,
    float* __restrict yv,
    const float* __restrict gh,
    const float* __restrict gv,
    const float* __restrict fh,
    const float* __restrict fv) {
  for (int i = 0; i < n; ++i) {
    yh[i] = keep * yh[i] + fh[i] * gh[i];
    yv[i] = keep * yv[i] + fv[i] * gv[i];
  }
}

// The y-update of row r; reads xb of rows r and r + 1. `scratch` holds
// (2 + 2 channels) kBlock floats.
void DualRow(const BandRows& rows, float s, float rho, int r, float* scratch) {
  const int w = rows.width;
  const float sg = 0.5f * s;
  const bool has_below = r + 1 < rows.height;
  float* nh = scratch;
  float* nv = scratch + kBlock;
  float* g = scratch + 2 * kBlock;  // per channel: gh, gv
  const size_t row = size_t(r);
  for (int b = 0; b < w; b += kBlock) {
    const int n = std::min(kBlock, w - b);
    const int nh_count = b + n == w ? n - 1 : n;  // the last column has no dx row
    std::fill(nh, nh + 2 * kBlock, 0.0f);
    for (int c = 0; c < rows.channels; ++c) {
      const float* xb = rows.xb[c][row] + b;
      const float* down = has_below ? rows.xb[c][row + 1] + b : xb;
      float* gc = g + size_t(2 * c) * kBlock;
      DualLoop(n,
               nh_count,
               sg,
               float(has_below),
               xb,
               down,
               rows.gx[c][row] + b,
               rows.gy[c][row] + b,
               rows.yh[c][row] + b,
               rows.yv[c][row] + b,
               gc,
               gc + kBlock,
               nh,
               nv);
    }
    ProjectionFactors(n, rho, nh, nv);
    for (int c = 0; c < rows.channels; ++c) {
      const float* gc = g + size_t(2 * c) * kBlock;
      RelaxDuals(n, 1 - rho, rows.yh[c][row] + b, rows.yv[c][row] + b, gc, gc + kBlock, nh, nv);
    }
  }
}

// `sweep` iterations over rows [begin, end) of `rows`: at step k, iteration
// t updates x in row k - t, then y in row k - t - 1. Row r's x in iteration
// t reads y of rows r and r - 1 from iteration t - 1, which that iteration
// wrote at this step and the one before, and which iteration t overwrites
// only later; row r's y reads xb of rows r and r + 1 from iteration t,
// written at this step and the one before, and overwritten by iteration
// t + 1 only after. So each row sees what the plain order (all x, then all
// y, iteration by iteration) gives it.
void Sweep(
    const BandRows& rows, float s, float rho, int sweep, int begin, int end, float* scratch) {
  for (int k = begin; k < end + sweep; ++k) {
    for (int t = 0; t < sweep; ++t) {
      const int rx = k - t, ry = rx - 1;
      if (rx >= begin && rx < end) PrimalRow(rows, rho, rx, scratch);
      if (ry >= begin && ry < end) DualRow(rows, s, rho, ry, scratch);
    }
  }
}

}  // namespace

namespace internal {

// Band b owns rows [own_begin, own_end) and iterates rows [lo, hi), the
// longest sweep + kGhostMargin more on each side: row errors from the band's
// cut (its first row reads no y above, its last no xb below) travel a row per
// iteration, so they stay in the extra rows. It also reads, never writes,
// the rows just outside [lo, hi) (read_lo, read_hi). Its neighbours' rows
// are private copies.
struct PdhgKernel::Band {
  int own_begin = 0, own_end = 0, lo = 0, hi = 0, read_lo = 0, read_hi = 0;
  BandRows rows;
  UninitialisedVector<float> copies;
  std::vector<float> scratch;
};

PdhgKernel::PdhgKernel(const PdhgPlanes& planes, int sweep, int bands)
    : planes_(planes), sweep_(std::max(1, sweep)) {
  const int w = planes.width, h = planes.height, channels = planes.channels;
  TGPT_CHECK(channels >= 1 && channels <= kPdhgMaxChannels) << channels << " channels";
  bands = std::max(1, std::min(bands, h));
  const int margin = sweep_ + kGhostMargin;
  zeros_.assign(size_t(w), 0.0f);
  steps_.resize(3 * size_t(w));
  bands_.resize(static_cast<size_t>(bands));
  for (int b = 0; b < bands; ++b) {
    Band& d = bands_[size_t(b)];
    d.own_begin = int(int64_t(h) * b / bands);
    d.own_end = int(int64_t(h) * (b + 1) / bands);
    d.lo = std::max(0, d.own_begin - margin);
    d.hi = std::min(h, d.own_end + margin);
    d.read_lo = std::max(0, d.lo - 1);
    d.read_hi = std::min(h, d.hi + 1);
    BandRows& rows = d.rows;
    rows.width = w, rows.height = h, rows.channels = channels, rows.alpha = planes.alpha;
    rows.zeros = zeros_.data(), rows.steps = steps_.data();
    const int foreign = (d.own_begin - d.read_lo) + (d.read_hi - d.own_end);
    d.copies.resize(size_t(foreign) * size_t(w) * 4 * size_t(channels));
    d.scratch.assign(size_t(2 + 2 * channels) * kBlock, 0.0f);
    size_t next = 0;
    for (int c = 0; c < channels; ++c) {
      auto bind = [&](auto* v, auto* plane) {
        v->resize(size_t(h));
        for (int r = 0; r < h; ++r) (*v)[size_t(r)] = plane + size_t(r) * size_t(w);
      };
      bind(&rows.x[c], planes.x[c]);
      bind(&rows.xb[c], planes.xb[c]);
      bind(&rows.yh[c], planes.yh[c]);
      bind(&rows.yv[c], planes.yv[c]);
      bind(&rows.color[c], planes.color[c]);
      bind(&rows.gx[c], planes.gx[c]);
      bind(&rows.gy[c], planes.gy[c]);
      for (int r = d.read_lo; r < d.read_hi; ++r) {
        if (r >= d.own_begin && r < d.own_end) continue;
        for (std::vector<float*>* v : {&rows.x[c], &rows.xb[c], &rows.yh[c], &rows.yv[c]}) {
          (*v)[size_t(r)] = d.copies.data() + next;
          next += size_t(w);
        }
      }
    }
  }
}

PdhgKernel::~PdhgKernel() = default;

void PdhgKernel::Iterate(float s, float rho, int iterations) {
  const int w = planes_.width, channels = planes_.channels;
  const int bands = int(bands_.size());
  // T = 1 / (s sum_i |K_ij|): 1 per gradient row through pixel j (0 for a
  // pixel no row touches: a 1 x 1 frame, which SolvePlanes returns without
  // iterating).
  for (int vertical = 0; vertical < 3; ++vertical) {
    for (int i = 0; i < w; ++i) {
      const float sum = float(vertical) + float(i > 0) + float(i + 1 < w);
      steps_[size_t(vertical) * size_t(w) + size_t(i)] = sum > 0 ? 1 / (sum * s) : 0.0f;
    }
  }
  for (int done = 0; done < iterations; done += sweep_) {
    const int now = std::min(sweep_, iterations - done);
    // The copies are taken before any band writes its rows of this sweep.
    tbb::parallel_for(0, bands, [&](int b) {
      Band& d = bands_[size_t(b)];
      for (int c = 0; c < channels; ++c) {
        for (int r = d.read_lo; r < d.read_hi; ++r) {
          if (r >= d.own_begin && r < d.own_end) continue;
          const size_t at = size_t(r) * size_t(w);
          for (auto [copy, plane] : {std::pair{d.rows.x[c][size_t(r)], planes_.x[c]},
                                     std::pair{d.rows.xb[c][size_t(r)], planes_.xb[c]},
                                     std::pair{d.rows.yh[c][size_t(r)], planes_.yh[c]},
                                     std::pair{d.rows.yv[c][size_t(r)], planes_.yv[c]}}) {
            std::memcpy(copy, plane + at, size_t(w) * sizeof(float));
          }
        }
      }
    });
    tbb::parallel_for(
        0,
        bands,
        [&](int b) {
          Band& d = bands_[size_t(b)];
          Sweep(d.rows, s, rho, now, d.lo, d.hi, d.scratch.data());
        },
        tbb::static_partitioner());
  }
}

}  // namespace internal

namespace {

// Iterations per pass over the rows on the plane path (PdhgKernel): 3
// already makes an iteration compute bound at 720p (docs/benchmarks.md);
// more only add extra rows per band.
constexpr int kSweep = 10;

// Square roots of the group norms' squares, in place.
[[gnu::noinline]] void Roots(int n,
                             float* __restrict nd,
                             float* __restrict nh,
                             float* __restrict nv) {
  for (int i = 0; i < n; ++i) {
    nd[i] = std::sqrt(nd[i]);
    nh[i] = std::sqrt(nh[i]);
    nv[i] = std::sqrt(nv[i]);
  }
}

// The data rows' residuals alpha x - alpha C for one channel's n pixels of
// a row: their squares added to the group norms nd.
[[gnu::noinline]] void DataResiduals(int n,
                                     float alpha,
                                     const float* __restrict x,
                                     const float* __restrict color,
                                     float* __restrict nd) {
  for (int i = 0; i < n; ++i) {
    const float d = alpha * x[i] - alpha * color[i];
    nd[i] += d * d;
  }
}

// The squares of one channel's W b on n pixels of a row, added to the
// group norms' (the data rows alpha C, dx G_x for the first nh, dy G_y
// unless it is the last row).
[[gnu::noinline]] void DataLoop(int n,
                                int nh,
                                float alpha,
                                float below,
                                const float* __restrict color,
                                const float* __restrict gx,
                                const float* __restrict gy,
                                float* __restrict nd,
                                float* __restrict nh2,
                                float* __restrict nv) {
  for (int i = 0; i < n; ++i) {
    const float d = alpha * color[i], v = below * gy[i];
    nd[i] += d * d;
    nv[i] += v * v;
  }
  for (int i = 0; i < nh; ++i) nh2[i] += gx[i] * gx[i];
}

// f = 1 / ||r|| from the dx and dy rows' group norms, 0 where ||r|| = 0,
// in place (in two loops, as ProjectionFactors).
[[gnu::noinline]] void StartFactors(int n,
                                    float* __restrict nh,
                                    float* __restrict nv,
                                    float* __restrict m) {
  constexpr float kTiny = std::numeric_limits<float>::min();
  for (int i = 0; i < n; ++i) {
    m[2 * i] = std::max(nh[i], kTiny);
    m[2 * i + 1] = std::max(nv[i], kTiny);
  }
  for (int i = 0; i < n; ++i) {
    nh[i] = float(nh[i] > 0) / m[2 * i];
    nv[i] = float(nv[i] > 0) / m[2 * i + 1];
  }
}

// y = f r for one channel, with StartFactors' f: r's direction per row.
[[gnu::noinline]] void DualStart(int n,
                                 const float* __restrict rh,
                                 const float* __restrict rv,
                                 const float* __restrict fh,
                                 const float* __restrict fv,
                                 float* __restrict yh,
                                 float* __restrict yv) {
  for (int i = 0; i < n; ++i) {
    yh[i] = fh[i] * rh[i];
    yv[i] = fv[i] * rv[i];
  }
}

// One block's squared norms of n pixels at `at` in the caller's row
// (below: that row has one under it; nh: the pixels with a dx residual):
// per pixel, summed over the channels, the data residuals' (norms[0]) and
// the dx and dy residuals' (norms[1], norms[2]), whose vectors are kept in
// `residuals`; with `start` also the data's own, (W b) against 0
// (data[0..2]).
void SumBlockNorms(const PdhgPlanes& p,
                   size_t at,
                   int n,
                   int nh,
                   bool below,
                   bool start,
                   float (&norms)[3][kBlock],
                   float (&data)[3][kBlock],
                   float (&residuals)[kPdhgMaxChannels][2][kBlock]) {
  static constexpr float kZeros[kBlock] = {};
  const int w = p.width;
  std::fill(&norms[0][0], &norms[0][0] + 3 * kBlock, 0.0f);
  std::fill(&data[0][0], &data[0][0] + 3 * kBlock, 0.0f);
  for (int c = 0; c < p.channels; ++c) {
    const float* x = p.x[c] + at;
    DataResiduals(n, p.alpha, x, p.color[c] + at, norms[0]);
    // DualLoop with y = 0 and a unit step: g = K x - G, the same
    // arithmetic (0 + a and 1 a are a).
    DualLoop(n,
             nh,
             1.0f,
             float(below),
             x,
             below ? x + w : x,
             p.gx[c] + at,
             p.gy[c] + at,
             kZeros,
             kZeros,
             residuals[c][0],
             residuals[c][1],
             norms[1],
             norms[2]);
    if (start) {
      DataLoop(n,
               nh,
               p.alpha,
               float(below),
               p.color[c] + at,
               p.gx[c] + at,
               p.gy[c] + at,
               data[0],
               data[1],
               data[2]);
    }
  }
}

// Row r's terms at x, each summed over the row in a fixed order (float
// residuals and norms, double sums): the objective's, sum ||.|| over the
// channels of the data, dx and dy residuals r; with `start` also the data's
// own size sum ||(W b)_i|| and the dx and dy rows' sum ||r_i||^2 (else 0),
// and it sets the dual start y = r / ||r|| (0 where r is) and xb = 0.
std::array<double, 3> RowTerms(const PdhgPlanes& p, int r, bool start) {
  const int w = p.width;
  const bool below = r + 1 < p.height;
  float norms[3][kBlock], data[3][kBlock], scratch[2 * kBlock];
  float residuals[kPdhgMaxChannels][2][kBlock];
  std::array<double, 3> sums{0, 0, 0};
  const size_t row = size_t(r) * size_t(w);
  for (int b = 0; b < w; b += kBlock) {
    const int n = std::min(kBlock, w - b);
    const int nh = b + n == w ? n - 1 : n;
    const size_t at = row + size_t(b);
    SumBlockNorms(p, at, n, nh, below, start, norms, data, residuals);
    if (start) {
      sums[2] +=
          LaneSum(0, n, [&](int64_t i) { return double(norms[1][i]) + double(norms[2][i]); });
    }
    Roots(n, norms[0], norms[1], norms[2]);
    sums[0] += LaneSum(0, n, [&](int64_t i) {
      return double(norms[0][i]) + double(norms[1][i]) + double(norms[2][i]);
    });
    if (!start) continue;
    Roots(n, data[0], data[1], data[2]);
    sums[1] += LaneSum(0, n, [&](int64_t i) {
      return double(data[0][i]) + double(data[1][i]) + double(data[2][i]);
    });
    StartFactors(n, norms[1], norms[2], scratch);
    for (int c = 0; c < p.channels; ++c) {
      DualStart(
          n, residuals[c][0], residuals[c][1], norms[1], norms[2], p.yh[c] + at, p.yv[c] + at);
      std::fill(p.xb[c] + at, p.xb[c] + at + n, 0.0f);
    }
  }
  return sums;
}

// An L2 answer whose objective is below this fraction of the data's own
// size fits the data to float rounding (consistent data): it is the L1
// answer too, and iterating would only move the rounding (admm's rule).
constexpr double kFits = 1e-6;

// RowTerms summed over the frame, rows in parallel, row by row in a fixed order.
std::array<double, 3> PlaneTerms(const PdhgPlanes& p, bool start) {
  return DeterministicSums<3>(p.height, 1, [&](int64_t b, int64_t e) {
    std::array<double, 3> sums{0, 0, 0};
    for (int64_t r = b; r < e; ++r) {
      const std::array<double, 3> t = RowTerms(p, int(r), start);
      for (size_t k = 0; k < 3; ++k) sums[k] += t[k];
    }
    return sums;
  });
}

// The stopping rule and summary both paths share (pdhg_solver.h).
class Checks {
 public:
  explicit Checks(const PdhgOptions& options) : options_(options) {}
  // Iterations to run before the next check: all that are left when the
  // tolerance is 0 (there is nothing to check).
  int Next(int done) const {
    const int left = options_.max_iterations - done;
    return options_.tolerance > 0 ? std::min(options_.check_interval, left) : left;
  }
  // After a check with objective o at `done` iterations: true to stop.
  bool Stop(double o, int done) {
    // A rise (PDHG's objective is not monotone) is not convergence.
    converged_ =
        options_.tolerance > 0 && o <= previous_ && previous_ - o <= options_.tolerance * o;
    previous_ = o;
    return converged_ || done >= options_.max_iterations || !std::isfinite(o);
  }
  void Start(double o) { previous_ = o; }
  bool converged() const { return converged_; }

 private:
  const PdhgOptions& options_;
  double previous_ = 0;
  bool converged_ = false;
};

// PDHG as a Solver (pdhg_solver.h). Compute sets up the operator path;
// SolvePlanes runs the plane path when the problem allows it.
class PdhgMethod final : public Solver {
 public:
  explicit PdhgMethod(const PdhgOptions& options) : options_(options) {}

  bool SolvePlanes(const ScreenedPoissonProblem& problem,
                   const PoissonOperator& op,
                   std::span<std::vector<float>> x,
                   std::vector<SolverSummary>* summaries) override {
    const size_t channels = problem.channels.size();
    if (!options_.Validate().ok() || channels < 1 || channels > size_t(kPdhgMaxChannels)) {
      return false;
    }
    std::vector<DctSolver> dct(channels);
    for (DctSolver& d : dct) {
      d.set_diagnostics(false);  // pdhg scores its start itself
      if (!d.ComputePlanes(problem, op)) return false;
    }
    const Stopwatch stopwatch;
    std::vector<SolverSummary> start(channels);
    internal::ForEachChannel(channels, [&](size_t c) {
      start[c] = dct[c].SolvePlanes(problem.channels[c], x[c].data());
    });
    dct.clear();
    SolverSummary summary;
    summary.solver = "pdhg";
    for (const SolverSummary& s : start) {
      if (s.termination == Termination::kFailure) {
        summary.termination = Termination::kFailure;
        summary.message = "L2 start failed: " + s.message;
        summaries->assign(channels, summary);
        return true;
      }
    }
    const int64_t n = problem.pixels_per_frame();
    // xb, yh, yv per channel in one block. Why: a block is advised onto
    // huge pages (io/large_pages.h) only where it spans whole 2 MiB stretches,
    // and the first touch of these planes (4 KiB faults for the rest) cost a
    // fifth of a 10-iteration solve at 720p with one block per plane. The
    // planes start 64 bytes apart modulo 4 KiB, so that the streams of a row
    // do not alias in the cache.
    const size_t stride = (size_t(n) + 1023) / 1024 * 1024 + 16;
    UninitialisedVector<float> planes(3 * channels * stride);
    auto plane = [&](size_t c, size_t k) { return planes.data() + (3 * c + k) * stride; };
    const int bands = std::max(1, tbb::this_task_arena::max_concurrency());
    double objective = 0, initial = 0;
    int iterations = 0;
    bool converged = true;
    for (int f = 0; f < problem.frames; ++f) {
      PdhgPlanes p;
      p.width = problem.width, p.height = problem.height, p.channels = int(channels);
      p.alpha = float(problem.alpha);
      for (size_t c = 0; c < channels; ++c) {
        const ChannelTerms& t = problem.channels[c];
        const size_t at = size_t(f) * size_t(n);
        p.color[c] = t.color.data() + at;
        p.gx[c] = t.gx.data() + at;
        p.gy[c] = t.gy.data() + at;
        p.x[c] = x[c].data() + at;
        p.xb[c] = plane(c, 0), p.yh[c] = plane(c, 1), p.yv[c] = plane(c, 2);
      }
      // Each frame is its own problem (no temporal rows): its own s, checks
      // and stop; the summary sums the objectives and reports the most
      // iterations.
      const FrameSolve one = SolveFrame(p, bands);
      initial += one.initial;
      objective += one.objective;
      iterations = std::max(iterations, one.iterations);
      converged = converged && one.converged;
    }
    summary.iterations = iterations;
    summary.initial_objective = initial;
    summary.objective = objective;
    Finish(converged, "plane path", x, op.unknowns(), &summary);
    if (iterations == 0 && summary.termination == Termination::kConverged) {
      summary.message = "The L2 answer fits every row: it is the L1 answer.";
    }
    summary.seconds = stopwatch.Seconds();
    summaries->assign(channels, summary);
    return true;
  }

  Status Compute(const PoissonOperator& op, std::span<const SystemView> systems) override {
    TGPT_RETURN_IF_ERROR(options_.Validate());
    if (systems.empty() || systems.size() > size_t(kPdhgMaxChannels)) {
      return Errorf("pdhg: {} channels (1 to {} are supported)", systems.size(), kPdhgMaxChannels);
    }
    op_ = &op;
    base_.assign(systems.begin(), systems.end());
    const size_t channels = systems.size();
    const int64_t rows = op.residuals(), unknowns = op.unknowns();
    for (auto* v : {&w_, &y_, &r_}) {
      v->resize(channels);
      for (UninitialisedVector<float>& plane : *v) plane.resize(size_t(rows));
    }
    for (auto* v : {&colsum_, &tau_, &xb_}) {
      v->resize(channels);
      for (UninitialisedVector<float>& plane : *v) plane.resize(size_t(unknowns));
    }
    q_.resize(size_t(unknowns));
    sigma_.resize(size_t(rows));
    for (size_t c = 0; c < channels; ++c) {
      const float* w2 = systems[c].w2.data();
      float* w = w_[c].data();
      ParallelFor(rows, kChunk, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) w[i] = std::sqrt(w2[i]);
      });
    }
    // sum_j |A_ij| per row and sum_i w_ic |A_ij| per column, from the
    // operator's own rows; serial, since columns gather from several rows.
    for (auto& t : colsum_) std::fill(t.begin(), t.end(), 0.0f);
    std::array<int64_t, 5> cols;
    std::array<float, 5> coeffs;
    for (int64_t i = 0; i < rows; ++i) {
      const int entries = op.RowEntries(i, &cols, &coeffs);
      float row_abs = 0, w_max = 0;
      for (int e = 0; e < entries; ++e) row_abs += std::abs(coeffs[size_t(e)]);
      for (size_t c = 0; c < channels; ++c) {
        const float w = w_[c][size_t(i)];
        w_max = std::max(w_max, w);
        for (int e = 0; e < entries; ++e) {
          colsum_[c][size_t(cols[size_t(e)])] += w * std::abs(coeffs[size_t(e)]);
        }
      }
      // S_i / s; 0 removes a row that does not exist.
      sigma_[size_t(i)] = w_max > 0 && row_abs > 0 ? 1 / (w_max * row_abs) : 0.0f;
    }
    uniform_ = true;
    for (size_t c = 0; c < channels; ++c) {
      double d = 0, gx = 0, gy = 0, gt = 0;
      uniform_ = uniform_ && UniformWeights(op, systems[c], &d, &gx, &gy, &gt);
    }
    return Status::Ok();
  }

  std::vector<SolverSummary> Solve(std::span<std::vector<float>> x) override {
    const Stopwatch stopwatch;
    SolverSummary summary;
    summary.solver = "pdhg";
    const size_t channels = base_.size();
    auto done = [&](Termination t, std::string message) {
      summary.termination = t;
      summary.message = std::move(message);
      summary.seconds = stopwatch.Seconds();
      return std::vector<SolverSummary>(channels, summary);
    };
    if (std::string failure; !L2Start(x, &failure)) {
      return done(Termination::kFailure, "L2 start failed: " + failure);
    }
    // r = W (A x - b) at the start, and m^2 = sum_i ||r_i||^2 / sum_i w_i^2
    // with w_i = max_c w_ic: the residuals' root mean square norm in b's
    // units, whatever the weights' scale (the iteration does not depend on
    // it).
    for (size_t c = 0; c < channels; ++c) op_->Apply(x[c].data(), r_[c].data());
    // y = r / ||r|| in the same pass (see SolvePlanes).
    const std::array<double, 4> start = GroupNorms(/*weigh=*/true, /*start=*/true);
    const double o0 = start[0], m = start[3] > 0 ? std::sqrt(start[2] / start[3]) : 0;
    summary.initial_objective = o0;
    summary.iterations = 0;
    if (!(o0 > kFits * start[1]) || !std::isfinite(m)) {
      summary.objective = o0;
      if (!std::isfinite(m)) return done(Termination::kFailure, "The L2 start is not finite.");
      return done(Termination::kConverged, "The L2 answer fits every row: it is the L1 answer.");
    }
    const double s = options_.step_balance / m;
    x_.clear();
    for (size_t c = 0; c < channels; ++c) {
      x_.push_back(x[c].data());
      const float* sum = colsum_[c].data();
      float* t = tau_[c].data();
      ParallelFor(op_->unknowns(), kChunk, [&](int64_t b, int64_t e) {
        for (int64_t j = b; j < e; ++j) t[j] = sum[j] > 0 ? float(1 / (s * sum[j])) : 0.0f;
      });
    }
    Checks checks(options_);
    checks.Start(o0);
    int k = 0;
    double o = o0;
    for (;;) {
      const int now = checks.Next(k);
      for (int i = 0; i < now; ++i) Iterate(float(s));
      k += now;
      for (size_t c = 0; c < channels; ++c) op_->Apply(x[c].data(), r_[c].data());
      o = GroupNorms(/*weigh=*/true, /*start=*/false)[0];
      if (checks.Stop(o, k)) break;
    }
    summary.iterations = k;
    summary.objective = o;
    Finish(checks.converged(), "operator path", x, op_->unknowns(), &summary);
    summary.seconds = stopwatch.Seconds();
    return std::vector<SolverSummary>(channels, summary);
  }

 private:
  struct FrameSolve {
    double initial = 0, objective = 0;
    int iterations = 0;
    bool converged = true;
  };

  // The plane path on one frame's planes, from the L2 answer in p.x.
  FrameSolve SolveFrame(const PdhgPlanes& p, int bands) const {
    const int w = p.width, h = p.height;
    const double rows = double(w - 1) * h + double(w) * (h - 1);  // dx and dy
    // The start's objective and y = r / ||r||, the dual start, in one pass
    // with the sums that set s (the dual start's scale does not matter
    // much, docs/benchmarks.md). It also zeroes xb, which the iterations
    // write before they read it, but which the rows past a band's cut read
    // before (their errors stay in the band's extra rows).
    const std::array<double, 3> terms = PlaneTerms(p, /*start=*/true);
    FrameSolve r;
    r.initial = r.objective = terms[0];
    if (!std::isfinite(r.initial)) {
      r.converged = false;
      return r;
    }
    // The dx and dy rows' root mean square residual norm.
    const double m = std::sqrt(terms[2] / rows);
    // The L2 answer fits (to rounding), or there are no gradient rows (a 1 x
    // 1 frame: the L2 answer is C, the L1 answer too). m = 0 is a fit as
    // well: at the L2 optimum, alpha^2 (x - C) = grad^T (G - grad x), so
    // gradient rows that all fit force x = C.
    if (!(r.initial > kFits * terms[1]) || rows == 0 || !(m > 0)) return r;
    const float s = float(options_.step_balance / m), rho = float(options_.relaxation);
    Checks checks(options_);
    checks.Start(r.initial);
    internal::PdhgKernel kernel(p, kSweep, bands);
    for (;;) {
      const int now = checks.Next(r.iterations);
      kernel.Iterate(s, rho, now);
      r.iterations += now;
      r.objective = PlaneTerms(p, /*start=*/false)[0];
      if (checks.Stop(r.objective, r.iterations)) break;
    }
    r.converged = checks.converged();
    return r;
  }

  // The termination and message of both paths, once x is final.
  void Finish(bool converged,
              const char* path,
              std::span<std::vector<float>> x,
              int64_t unknowns,
              SolverSummary* summary) const {
    for (const std::vector<float>& xc : x) {
      if (!std::isfinite(summary->objective) || !internal::AllFinite(xc.data(), unknowns)) {
        summary->termination = Termination::kFailure;
        summary->message = "PDHG produced non-finite values.";
        return;
      }
    }
    const std::string state = fmt::format("group L1 {:.6g} (L2 start {:.6g}), {}, relaxation {}",
                                          summary->objective,
                                          summary->initial_objective,
                                          path,
                                          options_.relaxation);
    if (converged) {
      summary->termination = Termination::kConverged;
      summary->message = fmt::format(
          "Converged: the objective fell by <= {} of itself in {} "
          "iterations; {}.",
          options_.tolerance,
          options_.check_interval,
          state);
    } else {
      summary->termination = Termination::kMaxIterations;
      summary->message = fmt::format("Reached {} iterations: {}.", summary->iterations, state);
    }
  }

  // x = the L2 answer: dct for uniform weights, cg otherwise.
  bool L2Start(std::span<std::vector<float>> x, std::string* failure) {
    const size_t channels = base_.size();
    std::vector<SolverSummary> s(channels);
    std::vector<Status> statuses(channels);
    internal::ForEachChannel(channels, [&](size_t c) {
      if (uniform_) {
        DctSolver dct;
        dct.set_diagnostics(false);
        statuses[c] = dct.Compute(*op_, base_[c]);
        if (statuses[c].ok()) s[c] = dct.Solve(base_[c], x[c].data());
      } else {
        CgSolver cg(options_.l2_start);
        statuses[c] = cg.Compute(*op_, base_[c]);
        if (statuses[c].ok()) s[c] = cg.Solve(base_[c], x[c].data());
      }
    });
    for (size_t c = 0; c < channels; ++c) {
      if (!statuses[c].ok()) {
        *failure = statuses[c].message();
        return false;
      }
      if (s[c].termination == Termination::kFailure) {
        *failure = s[c].message;
        return false;
      }
    }
    return true;
  }

  // With r = A x on entry and weigh: r = W (A x - b), and returns the
  // objective sum_i ||r_i||, the data's size sum_i ||(W b)_i||, sum_i
  // ||r_i||^2 and sum_i w_i^2 (w_i = max_c w_ic). With start: y = r / ||r|| (0 where r is).
  std::array<double, 4> GroupNorms(bool weigh, bool start) {
    const size_t channels = base_.size();
    return DeterministicSums<4>(op_->residuals(), [&](int64_t begin, int64_t end) {
      double objective = 0, data = 0, squares = 0, weights = 0;
      for (int64_t first = begin; first < end; first += kBlock) {
        const int n = int(std::min<int64_t>(kBlock, end - first));
        double n2[kBlock] = {}, b2[kBlock] = {};
        float wmax[kBlock] = {};  // max_c w_ic
        for (size_t c = 0; c < channels; ++c) {
          const float* b = base_[c].b.data() + first;
          const float* w = w_[c].data() + first;
          float* r = r_[c].data() + first;
          for (int j = 0; j < n; ++j) {
            if (weigh) r[j] = w[j] * (r[j] - b[j]);
            n2[j] += double(r[j]) * r[j];
            const double wb = double(w[j]) * b[j];
            b2[j] += wb * wb;
            wmax[j] = std::max(wmax[j], w[j]);
          }
        }
        objective += LaneSum(0, n, [&](int64_t j) { return std::sqrt(n2[j]); });
        data += LaneSum(0, n, [&](int64_t j) { return std::sqrt(b2[j]); });
        squares += LaneSum(0, n, [&](int64_t j) { return n2[j]; });
        weights += LaneSum(0, n, [&](int64_t j) { return double(wmax[j]) * wmax[j]; });
        if (start) {
          for (int j = 0; j < n; ++j) n2[j] = n2[j] > 0 ? 1 / std::sqrt(n2[j]) : 0.0;
          for (size_t c = 0; c < channels; ++c) {
            const float* r = r_[c].data() + first;
            float* y = y_[c].data() + first;
            for (int j = 0; j < n; ++j) y[j] = float(n2[j] * r[j]);
          }
        }
      }
      return std::array<double, 4>{objective, data, squares, weights};
    });
  }

  // One iteration of the operator path (pdhg_solver.h); x is base_'s caller's.
  void Iterate(float s) {
    const size_t channels = base_.size();
    const float rho = float(options_.relaxation), keep = 1 - rho;
    for (size_t c = 0; c < channels; ++c) {
      // q = K^T y = A^T (W y); then x', xb = 2 x' - x, x <- x + rho (x' - x).
      const float* w = w_[c].data();
      const float* y = y_[c].data();
      float* r = r_[c].data();
      ParallelFor(op_->residuals(), kChunk, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) r[i] = w[i] * y[i];
      });
      op_->ApplyTranspose(r, q_.data());
      float* x = x_[c];
      float* xb = xb_[c].data();
      const float* t = tau_[c].data();
      const float* q = q_.data();
      ParallelFor(op_->unknowns(), kChunk, [&](int64_t b, int64_t e) {
        for (int64_t j = b; j < e; ++j) {
          const float xn = x[j] - t[j] * q[j];
          xb[j] = 2 * xn - x[j];
          x[j] = keep * x[j] + rho * xn;
        }
      });
      op_->Apply(xb, r);
    }
    // g = y + S (W (A xb - b)), y <- (1 - rho) y + rho proj(g).
    ParallelFor(op_->residuals(), kChunk, [&](int64_t begin, int64_t end) {
      for (int64_t start = begin; start < end; start += kBlock) {
        const int n = int(std::min<int64_t>(kBlock, end - start));
        float n2[kBlock] = {};
        const float* sigma = sigma_.data() + start;
        for (size_t c = 0; c < channels; ++c) {
          const float* b = base_[c].b.data() + start;
          const float* w = w_[c].data() + start;
          const float* y = y_[c].data() + start;
          float* r = r_[c].data() + start;
          for (int j = 0; j < n; ++j) {
            r[j] = y[j] + s * sigma[j] * (w[j] * (r[j] - b[j]));
            n2[j] += r[j] * r[j];
          }
        }
        for (int j = 0; j < n; ++j) n2[j] = rho / std::max(std::sqrt(n2[j]), 1.0f);
        for (size_t c = 0; c < channels; ++c) {
          const float* r = r_[c].data() + start;
          float* y = y_[c].data() + start;
          for (int j = 0; j < n; ++j) y[j] = keep * y[j] + n2[j] * r[j];
        }
      }
    });
  }

  PdhgOptions options_;
  const PoissonOperator* op_ = nullptr;
  std::vector<SystemView> base_;
  // Per channel: w = sqrt(w2), y and scratch r (rows); the column sums
  // sum_i w |A_ij|, T and xb (columns).
  std::vector<UninitialisedVector<float>> w_, y_, r_, colsum_, tau_, xb_;
  UninitialisedVector<float> q_, sigma_;  // K^T y of one channel; S_i / s
  std::vector<float*> x_;                 // Solve's x, for Iterate
  bool uniform_ = true;
};

}  // namespace

std::unique_ptr<Solver> NewPdhgSolver(const SolverOptions& options) {
  return std::make_unique<PdhgMethod>(options.pdhg);
}

}  // namespace tgpt
