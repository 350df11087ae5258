#include "reconstruct/multigrid.h"

#include <algorithm>

#include "reconstruct/parallel.h"

namespace tgpt {

using internal::kChunk;
using internal::ParallelFor;

namespace {

// Coarsen until a level has at most this many cells; it is then smoothed to
// near-convergence instead of being solved exactly.
constexpr int64_t kCoarsest = 64;
constexpr int kPreSweeps = 2;
constexpr int kPostSweeps = 2;
constexpr int kCoarsestSweeps = 30;

}  // namespace

void MultigridPreconditioner::Compute(const PoissonOperator& op, const float* w2) {
  AllocateLevels(op.width(), op.height() * op.frames());  // frames stacked vertically
  FillFinest(op, w2);
  for (size_t l = 1; l < levels_.size(); ++l) Coarsen(levels_[l - 1], &levels_[l]);
}

void MultigridPreconditioner::AllocateLevels(int w, int h) {
  std::vector<std::pair<int, int>> sizes = {{w, h}};
  while (int64_t(sizes.back().first) * sizes.back().second > kCoarsest &&
         (sizes.back().first > 1 || sizes.back().second > 1)) {
    sizes.push_back({(sizes.back().first + 1) / 2, (sizes.back().second + 1) / 2});
  }
  levels_.resize(sizes.size());
  for (size_t l = 0; l < sizes.size(); ++l) {
    Level& level = levels_[l];
    level.w = sizes[l].first;
    level.h = sizes[l].second;
    const size_t cells = size_t(level.w) * level.h;
    for (std::vector<float>* v : {&level.d, &level.ex, &level.ey, &level.u, &level.f, &level.res}) {
      v->assign(cells, 0.0f);
    }
  }
}

void MultigridPreconditioner::FillFinest(const PoissonOperator& op, const float* w2) {
  const int w = op.width();
  const int fh = op.height();
  const int64_t kn = op.unknowns();
  const int64_t n = op.pixels_per_frame();
  Level& fine = levels_[0];
  const float* wd = w2;
  const float* wx = w2 + kn;
  const float* wy = w2 + 2 * kn;
  const float* wt = w2 + 3 * kn;
  const int64_t t_rows = op.temporal_rows();
  ParallelFor(kn, kChunk, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const int xx = int(i % w);
      const int yy = int((i / w) % fh);
      float d = wd[i];
      if (op.has_temporal()) {
        if (i < t_rows) d += wt[i];
        if (i >= n) d += wt[i - n];
      }
      fine.d[size_t(i)] = d;
      fine.ex[size_t(i)] = xx + 1 < w ? wx[i] : 0.0f;
      fine.ey[size_t(i)] = yy + 1 < fh ? wy[i] : 0.0f;  // no edge between frames
    }
  });
}

void MultigridPreconditioner::Coarsen(const Level& f, Level* coarse) {
  Level& c = *coarse;
  ParallelFor(c.h, 1, [&](int64_t b, int64_t e) {
    for (int64_t cy = b; cy < e; ++cy) {
      for (int cx = 0; cx < c.w; ++cx) {
        float d = 0, ex = 0, ey = 0;
        for (int dy = 0; dy < 2; ++dy) {
          const int fy = int(2 * cy) + dy;
          if (fy >= f.h) continue;
          for (int dx = 0; dx < 2; ++dx) {
            const int fx = 2 * cx + dx;
            if (fx >= f.w) continue;
            const size_t i = size_t(fy) * f.w + fx;
            d += f.d[i];
            // Fine edges leaving the aggregate to the right and below.
            if (dx == 1 || fx + 1 == f.w) ex += (fx + 1 < f.w) ? f.ex[i] : 0.0f;
            if (dy == 1 || fy + 1 == f.h) ey += (fy + 1 < f.h) ? f.ey[i] : 0.0f;
          }
        }
        const size_t ci = size_t(cy) * c.w + cx;
        c.d[ci] = d;
        c.ex[ci] = cx + 1 < c.w ? ex : 0.0f;
        c.ey[ci] = cy + 1 < c.h ? ey : 0.0f;
      }
    }
  });
}

// Red-black Gauss-Seidel sweeps; colour (x + y) % 2 == color_first goes first.
void MultigridPreconditioner::Smooth(Level& l, int color_first, int sweeps) {
  const int w = l.w, h = l.h;
  float* u = l.u.data();
  const float* f = l.f.data();
  const float* d = l.d.data();
  const float* ex = l.ex.data();
  const float* ey = l.ey.data();
  for (int s = 0; s < sweeps; ++s) {
    for (int half = 0; half < 2; ++half) {
      const int color = (color_first + half) % 2;
      ParallelFor(h, std::max<int64_t>(1, kChunk / std::max(w, 1)), [&](int64_t b, int64_t e) {
        for (int64_t y = b; y < e; ++y) {
          for (int x = int((y + color) % 2); x < w; x += 2) {
            const size_t i = size_t(y) * w + x;
            double num = f[i], den = d[i];
            if (x + 1 < w) num += ex[i] * u[i + 1], den += ex[i];
            if (x > 0) num += ex[i - 1] * u[i - 1], den += ex[i - 1];
            if (y + 1 < h) num += ey[i] * u[i + w], den += ey[i];
            if (y > 0) num += ey[i - w] * u[i - w], den += ey[i - w];
            u[i] = den > 0 ? float(num / den) : 0.0f;
          }
        }
      });
    }
  }
}

void MultigridPreconditioner::Cycle(int li) {
  Level& l = levels_[size_t(li)];
  std::fill(l.u.begin(), l.u.end(), 0.0f);
  if (li + 1 == int(levels_.size())) {
    // A palindromic sequence of sweeps keeps the cycle symmetric.
    Smooth(l, 0, kCoarsestSweeps);
    Smooth(l, 1, kCoarsestSweeps);
    return;
  }
  Smooth(l, 0, kPreSweeps);
  const int w = l.w, h = l.h;
  // res = f - N u
  ParallelFor(h, std::max<int64_t>(1, kChunk / std::max(w, 1)), [&](int64_t b, int64_t e) {
    for (int64_t y = b; y < e; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = size_t(y) * w + x;
        double v = l.d[i] * l.u[i];
        if (x + 1 < w) v += l.ex[i] * (l.u[i] - l.u[i + 1]);
        if (x > 0) v += l.ex[i - 1] * (l.u[i] - l.u[i - 1]);
        if (y + 1 < h) v += l.ey[i] * (l.u[i] - l.u[i + w]);
        if (y > 0) v += l.ey[i - w] * (l.u[i] - l.u[i - w]);
        l.res[i] = float(l.f[i] - v);
      }
    }
  });
  Level& c = levels_[size_t(li) + 1];
  // f_c = P^T res
  ParallelFor(c.h, 1, [&](int64_t b, int64_t e) {
    for (int64_t cy = b; cy < e; ++cy) {
      for (int cx = 0; cx < c.w; ++cx) {
        double s = 0;
        for (int dy = 0; dy < 2; ++dy) {
          const int fy = int(2 * cy) + dy;
          if (fy >= h) continue;
          for (int dx = 0; dx < 2; ++dx) {
            const int fx = 2 * cx + dx;
            if (fx < w) s += l.res[size_t(fy) * w + fx];
          }
        }
        c.f[size_t(cy) * c.w + cx] = float(s);
      }
    }
  });
  Cycle(li + 1);
  // u += P u_c
  ParallelFor(h, std::max<int64_t>(1, kChunk / std::max(w, 1)), [&](int64_t b, int64_t e) {
    for (int64_t y = b; y < e; ++y) {
      for (int x = 0; x < w; ++x) l.u[size_t(y) * w + x] += c.u[size_t(y / 2) * c.w + x / 2];
    }
  });
  Smooth(l, 1, kPostSweeps);
}

void MultigridPreconditioner::Apply(const float* r, float* z) {
  Level& fine = levels_[0];
  std::copy(r, r + fine.f.size(), fine.f.begin());
  Cycle(0);
  std::copy(fine.u.begin(), fine.u.end(), z);
}

}  // namespace tgpt
