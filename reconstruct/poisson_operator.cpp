#include "reconstruct/poisson_operator.h"

#include <cmath>

#include "io/check.h"
#include "reconstruct/parallel.h"

namespace tgpt {

using internal::DeterministicSum;
using internal::kChunk;
using internal::ParallelFor;

PoissonOperator::PoissonOperator(const ScreenedPoissonProblem& problem)
    : width_(problem.width),
      height_(problem.height),
      frames_(problem.frames),
      has_temporal_(problem.has_temporal() && problem.frames > 1) {
  if (!has_temporal_) return;
  const int64_t n = pixels_per_frame();
  const int64_t rows = temporal_rows();
  TGPT_CHECK(rows <= kMaxTemporalRows)
      << rows << " temporal rows (ScreenedPoissonProblem::Validate)";
  step_x_ = width_ > 1 ? 1 : 0;
  step_y_ = height_ > 1 ? width_ : 0;
  tap_delta_.assign(size_t(rows), 0);
  tap_fx_.assign(size_t(rows), 0.0f);
  tap_fy_.assign(size_t(rows), 0.0f);
  for (int64_t i = 0; i < rows; ++i) {
    if (!(problem.dt_valid[i] > 0.5f)) continue;
    const int64_t p = i % n;
    // Bilinear sample of X_{k+1} at p + forward_k(p); off screen means no row.
    BilinearTap tap;
    if (!BilinearTapAt(int(p % width_) + double(problem.forward_u[i]),
                       int(p / width_) + double(problem.forward_v[i]),
                       width_,
                       height_,
                       &tap)) {
      continue;
    }
    const int x0 = tap.x0, y0 = tap.y0;
    tap_fx_[size_t(i)] = tap.fx;
    tap_fy_[size_t(i)] = tap.fy;
    tap_delta_[size_t(i)] = int32_t(n + int64_t(y0) * width_ + x0 - p);
    ++valid_rows_;
    if (problem.forward_u[i] != 0.0f || problem.forward_v[i] != 0.0f) ++moving_rows_;
  }
  if (valid_rows_ == 0) {
    // Nothing links the frames: model no temporal term at all.
    has_temporal_ = false;
    tap_delta_ = {};
    tap_fx_ = {};
    tap_fy_ = {};
    return;
  }
  // Transpose, for a gather-only adjoint.
  const int64_t targets = rows;  // unknowns of frames 1..K-1
  auto for_each_tap = [&](auto&& visit) {
    for (int64_t i = 0; i < rows; ++i) {
      const int32_t delta = tap_delta_[size_t(i)];
      if (delta == 0) continue;
      for (int corner = 0; corner < 4; ++corner) {
        if (TapWeight(tap_fx_[size_t(i)], tap_fy_[size_t(i)], corner) == 0.0f) continue;
        visit(i + delta + TapOffset(corner) - n, uint32_t(4 * i + corner));
      }
    }
  };
  t_begin_.assign(size_t(targets + 1), 0);
  for_each_tap([&](int64_t j, uint32_t) { ++t_begin_[size_t(j + 1)]; });
  for (int64_t j = 0; j < targets; ++j) t_begin_[size_t(j + 1)] += t_begin_[size_t(j)];
  t_entry_.resize(t_begin_[size_t(targets)]);
  std::vector<uint32_t> fill(t_begin_.begin(), t_begin_.end() - 1);
  for_each_tap([&](int64_t j, uint32_t entry) { t_entry_[fill[size_t(j)]++] = entry; });
}

float PoissonOperator::Sample(int64_t i, const float* x) const {
  const int32_t delta = tap_delta_[size_t(i)];
  if (delta == 0) return 0.0f;
  const float fx = tap_fx_[size_t(i)], fy = tap_fy_[size_t(i)];
  const float* t = x + i + delta;
  return TapWeight(fx, fy, 0) * t[TapOffset(0)] + TapWeight(fx, fy, 1) * t[TapOffset(1)] +
         TapWeight(fx, fy, 2) * t[TapOffset(2)] + TapWeight(fx, fy, 3) * t[TapOffset(3)];
}

void PoissonOperator::Apply(const float* x, float* r) const {
  const int64_t kn = unknowns();
  const int w = width_, h = height_;
  float* rd = r;
  float* rx = r + kn;
  float* ry = r + 2 * kn;
  ParallelFor(
      int64_t(frames_) * h, std::max<int64_t>(1, kChunk / w), [&](int64_t begin, int64_t end) {
        for (int64_t row = begin; row < end; ++row) {
          const int yy = int(row % h);
          const int64_t base = row * w;
          for (int xx = 0; xx < w; ++xx) {
            const int64_t i = base + xx;
            rd[i] = x[i];
            rx[i] = xx + 1 < w ? x[i + 1] - x[i] : 0.0f;
            ry[i] = yy + 1 < h ? x[i + w] - x[i] : 0.0f;
          }
        }
      });
  if (!has_temporal_) return;
  float* rt = r + 3 * kn;
  ParallelFor(temporal_rows(), kChunk, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      rt[i] = Sample(i, x) - x[i];
    }
  });
}

template <typename Residual>
void PoissonOperator::Transpose(const Residual& r, float* y) const {
  const int64_t kn = unknowns();
  const int64_t n = pixels_per_frame();
  const int w = width_, h = height_;
  const int64_t x0 = kn, y0 = 2 * kn, t0 = 3 * kn;  // the blocks' first rows
  const int64_t t_rows = temporal_rows();
  ParallelFor(
      int64_t(frames_) * h, std::max<int64_t>(1, kChunk / w), [&](int64_t begin, int64_t end) {
        for (int64_t row = begin; row < end; ++row) {
          const int yy = int(row % h);
          const int64_t base = row * w;
          for (int xx = 0; xx < w; ++xx) {
            const int64_t i = base + xx;
            double v = r(i);
            if (xx > 0) v += r(x0 + i - 1);
            if (xx + 1 < w) v -= r(x0 + i);
            if (yy > 0) v += r(y0 + i - w);
            if (yy + 1 < h) v -= r(y0 + i);
            if (has_temporal_) {
              if (i < t_rows) v -= r(t0 + i);
              if (i >= n) {
                ForEachTapOf(i - n, [&](uint32_t t_row, float tw) { v += tw * r(t0 + t_row); });
              }
            }
            y[i] = float(v);
          }
        }
      });
}

void PoissonOperator::ApplyTranspose(const float* r, float* y) const {
  Transpose([r](int64_t i) { return r[i]; }, y);
}

void PoissonOperator::ApplyWeightedTranspose(const float* w2, const float* b, float* y) const {
  Transpose([w2, b](int64_t i) { return w2[i] * b[i]; }, y);
}

double PoissonOperator::ApplyNormal(const float* w2,
                                    const float* x,
                                    float* y,
                                    float* scratch) const {
  const int64_t kn = unknowns();
  const int64_t n = pixels_per_frame();
  const int w = width_, h = height_;
  const float* wd = w2;
  const float* wx = w2 + kn;
  const float* wy = w2 + 2 * kn;
  const float* wt = w2 + 3 * kn;
  const int64_t t_rows = temporal_rows();
  if (has_temporal_) {
    // s = W_t A_t x, then gathered back through A_t^T below.
    ParallelFor(t_rows, kChunk, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        scratch[i] = wt[i] * (Sample(i, x) - x[i]);
      }
    });
  }
  return DeterministicSum(
      int64_t(frames_) * h, std::max<int64_t>(1, kChunk / w), [&](int64_t begin, int64_t end) {
        double xy = 0;
        for (int64_t row = begin; row < end; ++row) {
          const int yy = int(row % h);
          const int64_t base = row * w;
          const float* xr = x + base;
          const float* wdr = wd + base;
          const float* wxr = wx + base;
          float* yr = y + base;
          // Data and dx terms; w2 is 0 on the dx rows of the last column.
          for (int xx = 0; xx < w; ++xx) yr[xx] = wdr[xx] * xr[xx];
          for (int xx = 0; xx + 1 < w; ++xx) {
            const float f = wxr[xx] * (xr[xx] - xr[xx + 1]);
            yr[xx] += f;
            yr[xx + 1] -= f;
          }
          // dy terms with the rows below and above.
          if (yy + 1 < h) {
            const float* wyr = wy + base;
            const float* xd = xr + w;
            for (int xx = 0; xx < w; ++xx) yr[xx] += wyr[xx] * (xr[xx] - xd[xx]);
          }
          if (yy > 0) {
            const float* wyu = wy + base - w;
            const float* xu = xr - w;
            for (int xx = 0; xx < w; ++xx) yr[xx] += wyu[xx] * (xr[xx] - xu[xx]);
          }
          if (has_temporal_) {
            for (int xx = 0; xx < w; ++xx) {
              const int64_t i = base + xx;
              float v = 0;
              if (i < t_rows) v -= scratch[i];
              if (i >= n) {
                ForEachTapOf(i - n, [&](uint32_t t_row, float tw) { v += tw * scratch[t_row]; });
              }
              yr[xx] += v;
            }
          }
          xy += internal::LaneSum(0, w, [&](int64_t xx) { return double(xr[xx]) * yr[xx]; });
        }
        return xy;
      });
}

void PoissonOperator::NormalDiagonal(const float* w2, float* d) const {
  const int64_t kn = unknowns();
  const int64_t n = pixels_per_frame();
  const int w = width_, h = height_;
  const float* wd = w2;
  const float* wx = w2 + kn;
  const float* wy = w2 + 2 * kn;
  const float* wt = w2 + 3 * kn;
  const int64_t t_rows = temporal_rows();
  ParallelFor(
      int64_t(frames_) * h, std::max<int64_t>(1, kChunk / w), [&](int64_t begin, int64_t end) {
        for (int64_t row = begin; row < end; ++row) {
          const int yy = int(row % h);
          const int64_t base = row * w;
          for (int xx = 0; xx < w; ++xx) {
            const int64_t i = base + xx;
            double v = wd[i];
            if (xx + 1 < w) v += wx[i];
            if (xx > 0) v += wx[i - 1];
            if (yy + 1 < h) v += wy[i];
            if (yy > 0) v += wy[i - w];
            if (has_temporal_) {
              if (i < t_rows) v += wt[i];
              if (i >= n) {
                ForEachTapOf(i - n,
                             [&](uint32_t t_row, float tw) { v += double(wt[t_row]) * tw * tw; });
              }
            }
            d[i] = float(v);
          }
        }
      });
}

int PoissonOperator::RowEntries(int64_t row,
                                std::array<int64_t, 5>* cols,
                                std::array<float, 5>* coeffs) const {
  const int64_t kn = unknowns();
  TGPT_CHECK(row >= 0 && row < residuals()) << row;
  const int block = int(std::min<int64_t>(row / kn, 3));
  const int64_t i = row - block * kn;
  const int xx = int(i % width_);
  const int yy = int((i / width_) % height_);
  switch (static_cast<Block>(block)) {
    case Block::kData:
      (*cols)[0] = i, (*coeffs)[0] = 1.0f;
      return 1;
    case Block::kDx:
      if (xx + 1 >= width_) return 0;
      (*cols)[0] = i, (*coeffs)[0] = -1.0f;
      (*cols)[1] = i + 1, (*coeffs)[1] = 1.0f;
      return 2;
    case Block::kDy:
      if (yy + 1 >= height_) return 0;
      (*cols)[0] = i, (*coeffs)[0] = -1.0f;
      (*cols)[1] = i + width_, (*coeffs)[1] = 1.0f;
      return 2;
    case Block::kDt: {
      int count = 0;
      (*cols)[count] = i, (*coeffs)[count] = -1.0f, ++count;
      const int32_t delta = tap_delta_[size_t(i)];
      if (delta == 0) return count;
      const int64_t next = i + delta;
      for (int t = 0; t < 4; ++t) {
        const float tw = TapWeight(tap_fx_[size_t(i)], tap_fy_[size_t(i)], t);
        if (tw == 0.0f) continue;
        (*cols)[count] = next + TapOffset(t), (*coeffs)[count] = tw, ++count;
      }
      return count;
    }
  }
  return 0;
}

namespace {

// b and, unless w2 is null, w2 of channel `channel` (see BuildSystem); both
// hold op.residuals() zeros on entry.
void FillSystem(const ScreenedPoissonProblem& problem,
                int channel,
                const PoissonOperator& op,
                float* b,
                float* w2) {
  const ChannelTerms& c = problem.channels[size_t(channel)];
  const int64_t kn = op.unknowns();
  const int w = op.width(), h = op.height();
  const double a2 = problem.alpha * problem.alpha;
  auto sq = [](const std::vector<float>& wv, int64_t i) {
    return wv.empty() ? 1.0 : double(wv[size_t(i)]) * wv[size_t(i)];
  };
  for (int64_t i = 0; i < kn; ++i) {
    const int xx = int(i % w);
    const int yy = int((i / w) % h);
    b[i] = c.color[size_t(i)];
    if (w2) w2[i] = float(a2 * sq(c.w_color, i));
    if (xx + 1 < w) {
      b[kn + i] = c.gx[size_t(i)];
      if (w2) w2[kn + i] = float(sq(c.w_gx, i));
    }
    if (yy + 1 < h) {
      b[2 * kn + i] = c.gy[size_t(i)];
      if (w2) w2[2 * kn + i] = float(sq(c.w_gy, i));
    }
  }
  if (op.has_temporal()) {
    const double b2 = problem.beta * problem.beta;
    for (int64_t i = 0; i < op.temporal_rows(); ++i) {
      if (!op.temporal_row_valid(i)) continue;
      b[3 * kn + i] = c.dt[size_t(i)];
      if (w2) w2[3 * kn + i] = float(b2 * sq(c.w_dt, i));
    }
  }
}

}  // namespace

void BuildSystem(const ScreenedPoissonProblem& problem,
                 int channel,
                 const PoissonOperator& op,
                 LeastSquaresSystem* system) {
  system->b.assign(size_t(op.residuals()), 0.0f);
  system->w2.assign(size_t(op.residuals()), 0.0f);
  FillSystem(problem, channel, op, system->b.data(), system->w2.data());
}

void BuildTargets(const ScreenedPoissonProblem& problem,
                  int channel,
                  const PoissonOperator& op,
                  std::vector<float>* b) {
  b->assign(size_t(op.residuals()), 0.0f);
  FillSystem(problem, channel, op, b->data(), nullptr);
}

std::vector<size_t> WeightGroups(std::span<const SystemView> systems) {
  std::vector<size_t> group(systems.size());
  size_t groups = 0;
  for (size_t c = 0; c < systems.size(); ++c) {
    group[c] = groups;
    for (size_t e = 0; e < c; ++e) {
      if (SameWeights(systems[e], systems[c])) {
        group[c] = group[e];
        break;
      }
    }
    if (group[c] == groups) ++groups;
  }
  return group;
}

std::vector<SystemView> Views(std::span<const LeastSquaresSystem> systems) {
  return {systems.begin(), systems.end()};
}

bool ChannelsShareWeights(const ScreenedPoissonProblem& problem) {
  const std::vector<ChannelTerms>& ch = problem.channels;
  for (size_t c = 1; c < ch.size(); ++c) {
    if (ch[c].w_color != ch[0].w_color || ch[c].w_gx != ch[0].w_gx || ch[c].w_gy != ch[0].w_gy ||
        ch[c].w_dt != ch[0].w_dt) {
      return false;
    }
  }
  return true;
}

void NormalRhs(const PoissonOperator& op, SystemView system, float* rhs) {
  op.ApplyWeightedTranspose(system.w2.data(), system.b.data(), rhs);
}

void Residuals(const PoissonOperator& op, SystemView system, const float* x, float* r) {
  op.Apply(x, r);
  const float* b = system.b.data();
  ParallelFor(op.residuals(), kChunk, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) r[i] -= b[i];
  });
}

double L2Objective(const PoissonOperator& op, SystemView system, const float* x, float* r) {
  Residuals(op, system, x, r);
  const float* w2 = system.w2.data();
  return DeterministicSum(op.residuals(), [&](int64_t begin, int64_t end) {
    double s = 0;
    for (int64_t i = begin; i < end; ++i) s += double(w2[i]) * double(r[i]) * double(r[i]);
    return s;
  });
}

double L1Objective(const PoissonOperator& op, SystemView system, const float* x, float* r) {
  Residuals(op, system, x, r);
  const float* w2 = system.w2.data();
  return DeterministicSum(op.residuals(), [&](int64_t begin, int64_t end) {
    double s = 0;
    for (int64_t i = begin; i < end; ++i) s += std::sqrt(double(w2[i])) * std::abs(double(r[i]));
    return s;
  });
}

double GroupL1Objective(const PoissonOperator& op,
                        std::span<const SystemView> systems,
                        std::span<const std::vector<float>> x) {
  std::vector<std::vector<float>> r(systems.size(), std::vector<float>(size_t(op.residuals())));
  for (size_t c = 0; c < systems.size(); ++c) Residuals(op, systems[c], x[c].data(), r[c].data());
  return internal::DeterministicSum(op.residuals(), [&](int64_t begin, int64_t end) {
    double acc = 0;
    for (int64_t i = begin; i < end; ++i) {
      double e2 = 0;
      for (size_t c = 0; c < systems.size(); ++c) {
        const double e = double(r[c][size_t(i)]);
        e2 += double(systems[c].w2[size_t(i)]) * e * e;
      }
      acc += std::sqrt(e2);
    }
    return acc;
  });
}

}  // namespace tgpt
