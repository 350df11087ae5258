// The G-PT reference presets against an independent transcription of the
// reference's algorithm (mmanzi/gradientdomain-mitsuba,
// src/integrators/poisson_solver: Solver::solveIndirect, Backend::calc_w2),
// written here from its description in double precision on plain arrays,
// sharing nothing with reconstruct/ but the problem's data:
//
//   x = C; b = [alpha C; G_x; G_y]; P x = [alpha x; D_x x; D_y x] (zero rows
//   at the borders)
//   for k = 0 .. irls - 1:
//     e = b - P x (an RGB triplet per row)
//     w2 = 1 if k = 0, else w2_i = 1 / (||e_i||_2 + reg), reg = reg_init reg_iter^(k-1),
//          rescaled so that the mean of w2 over all 3N rows is 1
//     per channel: r = P^T W2 e, p = r, then `cg` iterations of plain CG on
//          P^T W2 P x = P^T W2 b from the current x
#include <gtest/gtest.h>

#include <cmath>

#include "reconstruct/reconstruct_frame.h"
#include "reconstruct/solver.h"
#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

struct Preset {
  const char* name;
  int irls, cg;
  double reg_init, reg_iter;
};

// x[c] for each channel, as the reference computes it, and the objective
// sum_i ||e_i||_2 at the end.
std::vector<std::vector<double>> Transcription(const ScreenedPoissonProblem& p,
                                               const Preset& s,
                                               double* objective) {
  const int w = p.width, h = p.height, n = w * h;
  const double alpha = p.alpha;
  const int channels = int(p.channels.size());
  auto apply = [&](const std::vector<double>& x, std::vector<double>* px) {  // P x
    px->assign(size_t(3 * n), 0.0);
    for (int y = 0; y < h; ++y) {
      for (int xx = 0; xx < w; ++xx) {
        const int i = y * w + xx;
        (*px)[size_t(i)] = alpha * x[size_t(i)];
        if (xx + 1 < w) (*px)[size_t(n + i)] = x[size_t(i + 1)] - x[size_t(i)];
        if (y + 1 < h) (*px)[size_t(2 * n + i)] = x[size_t(i + w)] - x[size_t(i)];
      }
    }
  };
  auto apply_t = [&](const std::vector<double>& r, std::vector<double>* out) {  // P^T r
    out->assign(size_t(n), 0.0);
    for (int y = 0; y < h; ++y) {
      for (int xx = 0; xx < w; ++xx) {
        const int i = y * w + xx;
        (*out)[size_t(i)] += alpha * r[size_t(i)];
        if (xx + 1 < w) {
          (*out)[size_t(i + 1)] += r[size_t(n + i)];
          (*out)[size_t(i)] -= r[size_t(n + i)];
        }
        if (y + 1 < h) {
          (*out)[size_t(i + w)] += r[size_t(2 * n + i)];
          (*out)[size_t(i)] -= r[size_t(2 * n + i)];
        }
      }
    }
  };
  std::vector<std::vector<double>> x(static_cast<size_t>(channels)),
      b(static_cast<size_t>(channels));
  for (int c = 0; c < channels; ++c) {
    const ChannelTerms& t = p.channels[size_t(c)];
    x[size_t(c)].assign(t.color.begin(), t.color.end());
    b[size_t(c)].resize(size_t(3 * n));
    for (int i = 0; i < n; ++i) {
      b[size_t(c)][size_t(i)] = alpha * t.color[size_t(i)];
      b[size_t(c)][size_t(n + i)] = t.gx[size_t(i)];
      b[size_t(c)][size_t(2 * n + i)] = t.gy[size_t(i)];
    }
  }
  std::vector<std::vector<double>> e(static_cast<size_t>(channels));
  std::vector<double> w2(size_t(3 * n)), tmp, px;
  auto dot = [](const std::vector<double>& a, const std::vector<double>& v) {
    double sum = 0;
    for (size_t i = 0; i < a.size(); ++i) sum += a[i] * v[i];
    return sum;
  };
  for (int k = 0; k < s.irls; ++k) {
    for (int c = 0; c < channels; ++c) {
      apply(x[size_t(c)], &px);
      e[size_t(c)].resize(size_t(3 * n));
      for (int i = 0; i < 3 * n; ++i)
        e[size_t(c)][size_t(i)] = b[size_t(c)][size_t(i)] - px[size_t(i)];
    }
    if (k == 0) {
      std::fill(w2.begin(), w2.end(), 1.0);
    } else {
      const double reg = s.reg_init * std::pow(s.reg_iter, k - 1);
      double sum = 0;
      for (int i = 0; i < 3 * n; ++i) {
        double len2 = 0;
        for (int c = 0; c < channels; ++c)
          len2 += e[size_t(c)][size_t(i)] * e[size_t(c)][size_t(i)];
        w2[size_t(i)] = 1.0 / (std::sqrt(len2) + reg);
        sum += w2[size_t(i)];
      }
      for (double& v : w2) v *= double(3 * n) / sum;
    }
    for (int c = 0; c < channels; ++c) {
      std::vector<double> we(size_t(3 * n)), r, q;
      for (int i = 0; i < 3 * n; ++i) we[size_t(i)] = w2[size_t(i)] * e[size_t(c)][size_t(i)];
      apply_t(we, &r);
      std::vector<double> d = r;
      double rz = dot(r, r);
      for (int it = 0; it < s.cg && rz > 0; ++it) {
        apply(d, &px);
        for (int i = 0; i < 3 * n; ++i) px[size_t(i)] *= w2[size_t(i)];
        apply_t(px, &q);
        const double a = rz / std::max(dot(d, q), 1e-300);  // the reference: max(pAp, FLT_MIN)
        for (int i = 0; i < n; ++i) {
          x[size_t(c)][size_t(i)] += a * d[size_t(i)];
          r[size_t(i)] -= a * q[size_t(i)];
        }
        const double rz_new = dot(r, r);
        const double beta = rz_new / std::max(rz, 1e-300);
        for (int i = 0; i < n; ++i) d[size_t(i)] = r[size_t(i)] + beta * d[size_t(i)];
        rz = rz_new;
      }
    }
  }
  *objective = 0;
  std::vector<std::vector<double>> pxs(static_cast<size_t>(channels));
  for (int c = 0; c < channels; ++c) apply(x[size_t(c)], &pxs[size_t(c)]);
  for (int i = 0; i < 3 * n; ++i) {
    double len2 = 0;
    for (int c = 0; c < channels; ++c) {
      const double r = b[size_t(c)][size_t(i)] - pxs[size_t(c)][size_t(i)];
      len2 += r * r;
    }
    *objective += std::sqrt(len2);
  }
  return x;
}

// Inconsistent random RGB data with outliers, small enough for the
// transcription's CG to settle within the presets' iteration counts.
// The border rows' targets are 0, as in frames (the rows do not exist).
ScreenedPoissonProblem Problem() {
  ScreenedPoissonProblem p = testing::RandomProblem(7, 5, 12, 3);
  p.channels[1].gx[9] += 3.0f;
  p.channels[2].color[17] -= 2.0f;
  for (ChannelTerms& t : p.channels) {
    for (int y = 0; y < p.height; ++y) t.gx[size_t(y * p.width + p.width - 1)] = 0;
    for (int x = 0; x < p.width; ++x) t.gy[size_t((p.height - 1) * p.width + x)] = 0;
  }
  return p;
}

// The IRLS iterations whose reg is at least 1e-3 (all of them for L2).
int IterationsAboveFloatNoise(const Preset& s) {
  int k = 1;
  while (k < s.irls && s.reg_init * std::pow(s.reg_iter, k - 1) >= 1e-3) ++k;
  return k;
}

// Runs tgpt's preset `name`, with its first `irls` IRLS iterations only when
// irls > 0.
ReconstructResult RunPreset(const ScreenedPoissonProblem& p, const char* name, int irls = 0) {
  SolverOptions o;
  o.solver = "irls";
  EXPECT_TRUE(IrlsPreset(name, &o.irls));
  if (irls > 0) o.irls.outer_iterations = irls;
  ReconstructResult r;
  EXPECT_TRUE(SolveProblem(p, o, &r).ok());
  return r;
}

class ReferencePreset : public ::testing::TestWithParam<Preset> {};

// The weights, their rescaling, the unweighted first solve, the reg schedule
// and the CG iterations: the IRLS iterations with reg >= 1e-3 agree to float
// rounding. (Further on, rows that the L1 answer fits exactly, with float
// residuals of 1e-7, get weights of 1 / (1e-7 + reg): float storage, tgpt's
// and the reference's alike, then sets how far x agrees.)
TEST_P(ReferencePreset, FirstIterationsAgreeWithTheTranscription) {
  const Preset& preset = GetParam();
  const ScreenedPoissonProblem p = Problem();
  Preset first = preset;
  first.irls = IterationsAboveFloatNoise(preset);
  double objective = 0;
  const std::vector<std::vector<double>> expected = Transcription(p, first, &objective);
  const ReconstructResult r = RunPreset(p, preset.name, first.irls);
  for (int c = 0; c < 3; ++c) {
    EXPECT_LT(testing::RelativeMaxError(r.channels[size_t(c)], expected[size_t(c)]), 1e-5)
        << preset.name << " channel " << c;
  }
  EXPECT_NEAR(r.summaries[0].objective, objective, 1e-5 * objective);
}

// The whole preset: its schedule, and an L1 objective equal to the
// transcription's to 1e-5 (x to 5e-3, as above).
TEST_P(ReferencePreset, WholePresetReachesTheTranscriptionsObjective) {
  const Preset& preset = GetParam();
  const ScreenedPoissonProblem p = Problem();
  SolverOptions o;
  ASSERT_TRUE(IrlsPreset(preset.name, &o.irls));
  EXPECT_EQ(o.irls.outer_iterations, preset.irls);
  EXPECT_EQ(o.irls.inner_iterations, preset.cg);
  EXPECT_EQ(o.irls.weighting, IrlsWeighting::kReference);
  double objective = 0;
  const std::vector<std::vector<double>> expected = Transcription(p, preset, &objective);
  const ReconstructResult r = RunPreset(p, preset.name);
  const double x_bound = IterationsAboveFloatNoise(preset) < preset.irls ? 5e-3 : 1e-5;
  for (int c = 0; c < 3; ++c) {
    EXPECT_LT(testing::RelativeMaxError(r.channels[size_t(c)], expected[size_t(c)]), x_bound)
        << preset.name << " channel " << c;
  }
  EXPECT_NEAR(r.summaries[0].objective, objective, 1e-5 * objective) << preset.name;
  EXPECT_EQ(r.summaries[0].iterations, preset.irls);
  EXPECT_EQ(r.summaries[0].termination, Termination::kMaxIterations);
}

INSTANTIATE_TEST_SUITE_P(GptReference,
                         ReferencePreset,
                         ::testing::Values(Preset{"L1D", 20, 50, 0.05, 0.5},
                                           Preset{"L1Q", 64, 1000, 1.0, 0.7},
                                           Preset{"L1L", 7, 20000, 1e-4, 0.1},
                                           Preset{"L2D", 1, 50, 0, 0},
                                           Preset{"L2Q", 1, 500, 0, 0}),
                         [](const auto& info) { return std::string(info.param.name); });

}  // namespace
}  // namespace tgpt
