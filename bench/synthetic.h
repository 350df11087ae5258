// Synthetic rendered-like frames for the solver benchmarks: a smooth image
// with edges, noisy colour (variance ~ intensity / spp), gradients with a
// quarter of that noise and a few fireflies, and the matching variances.
#pragma once

#include <cmath>
#include <random>

#include "reconstruct/problem.h"

namespace tgpt::bench {

inline ScreenedPoissonProblem SyntheticProblem(
    int w, int h, int frames, bool variance_weights, uint32_t seed = 1) {
  ScreenedPoissonProblem p;
  p.width = w;
  p.height = h;
  p.frames = frames;
  p.channels.resize(3);
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const int64_t n = int64_t(w) * h * frames;
  for (int c = 0; c < 3; ++c) {
    ChannelTerms& t = p.channels[size_t(c)];
    std::vector<float> truth(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
      const int x = int(i % w), y = int((i / w) % h);
      const float edge = (x * 7 + y * 3) % 97 < 40 ? 0.8f : 0.2f;
      truth[size_t(i)] = edge + 0.3f * std::sin(0.02f * x * (c + 1)) * std::cos(0.015f * y);
    }
    t.color.resize(size_t(n));
    t.gx.assign(size_t(n), 0.0f);
    t.gy.assign(size_t(n), 0.0f);
    if (variance_weights) {
      t.w_color.resize(size_t(n));
      t.w_gx.resize(size_t(n));
      t.w_gy.resize(size_t(n));
    }
    for (int64_t i = 0; i < n; ++i) {
      const int x = int(i % w), y = int((i / w) % h);
      const float sigma = 0.05f + 0.2f * truth[size_t(i)];
      const float firefly = u(rng) < 1e-4f ? 20.0f : 0.0f;
      t.color[size_t(i)] = truth[size_t(i)] + sigma * g(rng) + firefly;
      if (x + 1 < w)
        t.gx[size_t(i)] = truth[size_t(i + 1)] - truth[size_t(i)] + 0.25f * sigma * g(rng);
      if (y + 1 < h)
        t.gy[size_t(i)] = truth[size_t(i + w)] - truth[size_t(i)] + 0.25f * sigma * g(rng);
      if (variance_weights) {
        t.w_color[size_t(i)] = 1.0f / sigma;
        t.w_gx[size_t(i)] = 4.0f / sigma;
        t.w_gy[size_t(i)] = 4.0f / sigma;
      }
    }
  }
  return p;
}

}  // namespace tgpt::bench
