#include "reconstruct/irls_solver.h"

#include <gtest/gtest.h>

#include "reconstruct/reconstruct_frame.h"
#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

double L1Of(const ScreenedPoissonProblem& p, const std::vector<std::vector<float>>& x) {
  const PoissonOperator op(p);
  double total = 0;
  for (size_t c = 0; c < p.channels.size(); ++c) {
    LeastSquaresSystem s;
    BuildSystem(p, int(c), op, &s);
    std::vector<float> r(size_t(op.residuals()));
    total += L1Objective(op, s, x[c].data(), r.data());
  }
  return total;
}

// Consistent data plus sparse firefly outliers in the gradients.
ScreenedPoissonProblem FireflyProblem(std::vector<std::vector<float>>* truth,
                                      std::vector<int64_t>* spots) {
  ScreenedPoissonProblem p;
  p.width = 48;
  p.height = 40;
  p.channels.resize(3);
  std::mt19937 rng(5);
  for (int c = 0; c < 3; ++c) {
    ChannelTerms& t = p.channels[size_t(c)];
    t.color = testing::RandomImage(p.width, p.height, 1, 40 + c);
    testing::Gradients(t.color, p.width, p.height, 1, &t.gx, &t.gy);
    truth->push_back(t.color);
  }
  for (int s = 0; s < 12; ++s) {
    const int64_t i = int64_t(rng() % uint32_t(p.width - 2)) + 1 +
                      int64_t(rng() % uint32_t(p.height - 2) + 1) * p.width;
    spots->push_back(i);
    for (ChannelTerms& t : p.channels) {
      t.gx[size_t(i)] += 40.0f;  // a firefly's gradient pair
      t.gx[size_t(i - 1)] -= 40.0f;
      t.color[size_t(i)] += 40.0f;
    }
  }
  return p;
}

TEST(Irls, L1ObjectiveBeatsTheL2SolutionAndOutliersDoNotSpread) {
  std::vector<std::vector<float>> truth;
  std::vector<int64_t> spots;
  const ScreenedPoissonProblem p = FireflyProblem(&truth, &spots);
  SolverOptions l2;
  l2.solver = "dct";
  ReconstructResult l2_result;
  ASSERT_TRUE(SolveProblem(p, l2, &l2_result).ok());
  for (const std::string preset : {"default", "L1D", "converged"}) {
    SolverOptions o;
    o.solver = "irls";
    ASSERT_TRUE(IrlsPreset(preset, &o.irls));
    ReconstructResult r;
    Status s = SolveProblem(p, o, &r);
    ASSERT_TRUE(s.ok()) << s.message();
    const double l1_irls = L1Of(p, r.channels);
    const double l1_l2 = L1Of(p, l2_result.channels);
    EXPECT_LE(l1_irls, l1_l2) << preset;
    // Away from the fireflies the L1 answer stays at the truth; the L2 answer
    // smears each firefly over its neighbourhood.
    double err_l1 = 0, err_l2 = 0;
    for (int c = 0; c < 3; ++c) {
      for (int64_t i = 0; i < p.pixels_per_frame(); ++i) {
        bool near = false;
        for (int64_t spot : spots) {
          near = near || (std::abs(i % p.width - spot % p.width) <= 2 &&
                          std::abs(i / p.width - spot / p.width) <= 2);
        }
        if (near) continue;
        err_l1 = std::max(
            err_l1,
            double(std::abs(r.channels[size_t(c)][size_t(i)] - truth[size_t(c)][size_t(i)])));
        err_l2 = std::max(err_l2,
                          double(std::abs(l2_result.channels[size_t(c)][size_t(i)] -
                                          truth[size_t(c)][size_t(i)])));
      }
    }
    EXPECT_LT(err_l1, 0.05) << preset;
    EXPECT_LT(err_l1, 0.25 * err_l2) << preset;
  }
}

TEST(Irls, ExactlyZeroResidualsKeepFiniteWeights) {
  // Consistent data: every residual is exactly 0 at the start, where an
  // unregularised 1/|r| weight would be infinite.
  const ScreenedPoissonProblem p = testing::ConsistentProblem(16, 16, 3);
  SolverOptions o;
  o.solver = "irls";
  ReconstructResult r;
  ASSERT_TRUE(SolveProblem(p, o, &r).ok());
  for (float v : r.channels[0]) ASSERT_TRUE(std::isfinite(v));
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], p.channels[0].color), 1e-4);
}

TEST(Irls, ConvergedPresetStopsOnTheObjective) {
  const ScreenedPoissonProblem p = testing::RandomProblem(24, 20, 3, 3);
  SolverOptions o;
  o.solver = "irls";
  ASSERT_TRUE(IrlsPreset("converged", &o.irls));
  ReconstructResult r;
  ASSERT_TRUE(SolveProblem(p, o, &r).ok());
  EXPECT_EQ(r.summaries[0].termination, Termination::kConverged) << r.summaries[0].message;
  EXPECT_LT(r.summaries[0].iterations, o.irls.outer_iterations);
  EXPECT_LT(r.summaries[0].objective, r.summaries[0].initial_objective);
}

TEST(Irls, PresetsAndBadOptions) {
  IrlsOptions o;
  for (const std::string& name : IrlsPresetNames()) EXPECT_TRUE(IrlsPreset(name, &o)) << name;
  EXPECT_FALSE(IrlsPreset("L1X", &o));
  ASSERT_TRUE(IrlsPreset("L1Q", &o));
  EXPECT_EQ(o.outer_iterations, 64);
  EXPECT_EQ(o.inner_iterations, 1000);
  EXPECT_EQ(o.reg_decay, 0.7);
  o.p = 0.5;
  const Status s = o.Validate();
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("[1, 2]"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace tgpt
