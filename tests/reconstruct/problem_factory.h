// Synthetic screened Poisson problems for the solver tests, and an
// independent oracle: the normal equations assembled from the formulas of
// docs/reconstruction.md (not from PoissonOperator) and solved with Eigen's
// SimplicialLDLT in double.
#pragma once

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <cmath>
#include <random>
#include <vector>

#include "reconstruct/problem.h"

namespace tgpt::testing {

/// n standard normal values from `seed`.
inline std::vector<float> RandomVector(int64_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> v(static_cast<size_t>(n));
  for (float& x : v) x = g(rng);
  return v;
}

/// <a, b> accumulated in double, in order.
inline double DotD(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return s;
}

/// A smooth-plus-noise image, frame-major over `frames` frames.
inline std::vector<float> RandomImage(int w, int h, int frames, uint32_t seed, double scale = 1.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<float> img(size_t(w) * h * frames);
  for (size_t i = 0; i < img.size(); ++i) {
    const int x = int(i % w), y = int((i / w) % h);
    img[i] = float(scale * (0.5 + 0.3 * std::sin(0.3 * x + 0.2 * y) + 0.2 * u(rng)));
  }
  return img;
}

/// Forward differences of `img` as docs/format.md defines them.
inline void Gradients(const std::vector<float>& img,
                      int w,
                      int h,
                      int frames,
                      std::vector<float>* gx,
                      std::vector<float>* gy) {
  gx->assign(img.size(), 0.0f);
  gy->assign(img.size(), 0.0f);
  for (int k = 0; k < frames; ++k) {
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = size_t(k) * w * h + size_t(y) * w + x;
        if (x + 1 < w) (*gx)[i] = img[i + 1] - img[i];
        if (y + 1 < h) (*gy)[i] = img[i + w] - img[i];
      }
    }
  }
}

/// 2 trials copies of x, moved by +step and -step in turn, each along a
/// direction of its own (normal entries, seed `seed`): an L1 solver's
/// optimality check asks that none of them lowers its objective.
inline std::vector<std::vector<std::vector<float>>> RandomSteps(
    const std::vector<std::vector<float>>& x, int trials, float step, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<std::vector<std::vector<float>>> steps;
  for (int trial = 0; trial < trials; ++trial) {
    for (float s : {step, -step}) {
      std::vector<std::vector<float>> y = x;
      for (auto& ch : y) {
        for (float& v : ch) v += s * g(rng);
      }
      steps.push_back(std::move(y));
    }
  }
  return steps;
}

/// A one-channel problem whose data is consistent: C = I and G = grad I.
inline ScreenedPoissonProblem ConsistentProblem(int w, int h, uint32_t seed, double scale = 1.0) {
  ScreenedPoissonProblem p;
  p.width = w;
  p.height = h;
  p.channels.resize(1);
  ChannelTerms& c = p.channels[0];
  c.color = RandomImage(w, h, 1, seed, scale);
  Gradients(c.color, w, h, 1, &c.gx, &c.gy);
  return p;
}

/// A one-channel problem with independent random C and G (inconsistent data).
inline ScreenedPoissonProblem RandomProblem(
    int w, int h, uint32_t seed, int channels = 1, double scale = 1.0) {
  ScreenedPoissonProblem p;
  p.width = w;
  p.height = h;
  p.channels.resize(size_t(channels));
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 0.2);
  for (int ch = 0; ch < channels; ++ch) {
    ChannelTerms& c = p.channels[size_t(ch)];
    c.color = RandomImage(w, h, 1, seed + 17 * ch, scale);
    std::vector<float> truth = RandomImage(w, h, 1, seed + 1000 + ch, scale);
    Gradients(truth, w, h, 1, &c.gx, &c.gy);
    for (float& g : c.gx) g += float(scale * n(rng));
    for (float& g : c.gy) g += float(scale * n(rng));
  }
  return p;
}

/// Adds random positive weights to every term.
inline void AddRandomWeights(ScreenedPoissonProblem* p, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.2f, 5.0f);
  for (ChannelTerms& c : p->channels) {
    for (std::vector<float>* w : {&c.w_color, &c.w_gx, &c.w_gy}) {
      w->resize(c.color.size());
      for (float& v : *w) v = u(rng);
    }
    if (!c.dt.empty()) {
      c.w_dt.resize(c.dt.size());
      for (float& v : c.w_dt) v = u(rng);
    }
  }
}

/// Adds temporal terms linking K frames with random sub-pixel motion, some
/// rows invalid and some motion off screen.
inline void AddTemporal(ScreenedPoissonProblem* p, int frames, uint32_t seed, double max_motion) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-max_motion, max_motion);
  std::uniform_real_distribution<double> coin(0.0, 1.0);
  const int64_t n = p->pixels_per_frame();
  p->frames = frames;
  const int64_t nt = n * (frames - 1);
  p->dt_valid.resize(size_t(nt));
  p->forward_u.resize(size_t(nt));
  p->forward_v.resize(size_t(nt));
  for (int64_t i = 0; i < nt; ++i) {
    p->dt_valid[size_t(i)] = coin(rng) < 0.85 ? 1.0f : 0.0f;
    p->forward_u[size_t(i)] = float(u(rng));
    p->forward_v[size_t(i)] = float(u(rng));
  }
  for (size_t ch = 0; ch < p->channels.size(); ++ch) {
    ChannelTerms& c = p->channels[ch];
    c.color = RandomImage(p->width, p->height, frames, seed + 5 + uint32_t(ch));
    Gradients(RandomImage(p->width, p->height, frames, seed + 9 + uint32_t(ch)),
              p->width,
              p->height,
              frames,
              &c.gx,
              &c.gy);
    c.dt.resize(size_t(nt));
    std::normal_distribution<double> g(0.0, 0.1);
    for (float& v : c.dt) v = float(g(rng));
  }
}

/// The L2 answer of channel `ch`, from the normal equations assembled
/// directly from the problem's definition, solved with SimplicialLDLT.
inline std::vector<double> OracleSolve(const ScreenedPoissonProblem& p, int ch) {
  const int w = p.width, h = p.height, K = p.frames;
  const int64_t n = int64_t(w) * h;
  const int64_t unknowns = n * K;
  const ChannelTerms& c = p.channels[size_t(ch)];
  std::vector<Eigen::Triplet<double>> triplets;
  std::vector<double> b;
  int64_t row = 0;
  auto weight = [](const std::vector<float>& wv, int64_t i) {
    return wv.empty() ? 1.0 : double(wv[size_t(i)]);
  };
  auto add =
      [&](std::initializer_list<std::pair<int64_t, double>> entries, double s, double target) {
        for (const auto& [col, a] : entries) triplets.emplace_back(row, col, s * a);
        b.push_back(s * target);
        ++row;
      };
  for (int k = 0; k < K; ++k) {
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const int64_t i = k * n + int64_t(y) * w + x;
        add({{i, 1.0}}, p.alpha * weight(c.w_color, i), c.color[size_t(i)]);
        if (x + 1 < w) add({{i + 1, 1.0}, {i, -1.0}}, weight(c.w_gx, i), c.gx[size_t(i)]);
        if (y + 1 < h) add({{i + w, 1.0}, {i, -1.0}}, weight(c.w_gy, i), c.gy[size_t(i)]);
      }
    }
  }
  if (p.has_temporal()) {
    for (int k = 0; k + 1 < K; ++k) {
      for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
          const int64_t i = k * n + int64_t(y) * w + x;
          if (p.dt_valid[size_t(i)] < 0.5f) continue;
          const double sx = x + double(p.forward_u[size_t(i)]);
          const double sy = y + double(p.forward_v[size_t(i)]);
          if (sx < 0 || sy < 0 || sx > w - 1 || sy > h - 1) continue;
          const int x0 = std::min(int(std::floor(sx)), w - 1),
                    y0 = std::min(int(std::floor(sy)), h - 1);
          const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
          const double fx = sx - x0, fy = sy - y0;
          const int64_t next = (k + 1) * n;
          const double s = p.beta * weight(c.w_dt, i);
          for (const auto& [col, a] : std::initializer_list<std::pair<int64_t, double>>{
                   {next + int64_t(y0) * w + x0, (1 - fx) * (1 - fy)},
                   {next + int64_t(y0) * w + x1, fx * (1 - fy)},
                   {next + int64_t(y1) * w + x0, (1 - fx) * fy},
                   {next + int64_t(y1) * w + x1, fx * fy},
                   {i, -1.0}}) {
            triplets.emplace_back(row, col, s * a);
          }
          b.push_back(s * c.dt[size_t(i)]);
          ++row;
        }
      }
    }
  }
  Eigen::SparseMatrix<double> A(row, unknowns);
  A.setFromTriplets(triplets.begin(), triplets.end());
  const Eigen::Map<const Eigen::VectorXd> bv(b.data(), Eigen::Index(b.size()));
  const Eigen::SparseMatrix<double> N = A.transpose() * A;
  const Eigen::VectorXd rhs = A.transpose() * bv;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(N);
  const Eigen::VectorXd x = ldlt.solve(rhs);
  return std::vector<double>(x.data(), x.data() + x.size());
}

/// max_i |a_i - b_i| / max_i |b_i|.
template <typename A, typename B>
double RelativeMaxError(const A& a, const B& b) {
  double err = 0, ref = 0;
  for (size_t i = 0; i < b.size(); ++i) {
    err = std::max(err, std::abs(double(a[i]) - double(b[i])));
    ref = std::max(ref, std::abs(double(b[i])));
  }
  return ref > 0 ? err / ref : err;
}

}  // namespace tgpt::testing
