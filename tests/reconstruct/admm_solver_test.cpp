// ADMM: it reaches the group L1 optimum (against a long run of the
// reference's L1Q IRLS and the minimum-over-a-line optimality check), keeps
// fireflies from spreading, reproduces consistent data exactly, handles
// variance weights and moving temporal terms by its cg x-update, and
// reports its primal and dual residuals.
#include "reconstruct/admm_solver.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "reconstruct/reconstruct_frame.h"
#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

// sum_i ||e_i||_2 over the channels: the objective admm minimises.
double GroupL1(const ScreenedPoissonProblem& p, const std::vector<std::vector<float>>& x) {
  const PoissonOperator op(p);
  std::vector<LeastSquaresSystem> s(p.channels.size());
  std::vector<std::vector<float>> r(p.channels.size(), std::vector<float>(size_t(op.residuals())));
  for (size_t c = 0; c < p.channels.size(); ++c) {
    BuildSystem(p, int(c), op, &s[c]);
    Residuals(op, s[c], x[c].data(), r[c].data());
  }
  double total = 0;
  for (int64_t i = 0; i < op.residuals(); ++i) {
    double e2 = 0;
    for (size_t c = 0; c < p.channels.size(); ++c) {
      e2 += double(s[c].w2[size_t(i)]) * double(r[c][size_t(i)]) * r[c][size_t(i)];
    }
    total += std::sqrt(e2);
  }
  return total;
}

ReconstructResult SolveWith(const ScreenedPoissonProblem& p, const SolverOptions& o) {
  ReconstructResult r;
  const Status s = SolveProblem(p, o, &r);
  EXPECT_TRUE(s.ok()) << s.message();
  return r;
}

SolverOptions Admm() {
  SolverOptions o;
  o.solver = "admm";
  return o;
}

// Consistent smooth data plus firefly outliers in the colour and gradients.
ScreenedPoissonProblem FireflyProblem(std::vector<std::vector<float>>* truth) {
  ScreenedPoissonProblem p;
  p.width = 40;
  p.height = 32;
  p.channels.resize(3);
  for (int c = 0; c < 3; ++c) {
    ChannelTerms& t = p.channels[size_t(c)];
    t.color = testing::RandomImage(p.width, p.height, 1, 70 + c);
    testing::Gradients(t.color, p.width, p.height, 1, &t.gx, &t.gy);
    truth->push_back(t.color);
  }
  for (int64_t i : {45, 300, 611, 900}) {
    for (ChannelTerms& t : p.channels) {
      t.gx[size_t(i)] += 30.0f;
      t.gx[size_t(i - 1)] -= 30.0f;
      t.color[size_t(i)] += 30.0f;
    }
  }
  return p;
}

// ADMM transcribed from admm_solver.h, unfused and in double: each
// iteration sets the targets, solves the x-update with a dense LDLT of the
// assembled normal matrix, and forms W (A x - b), the relaxed shrinkage, u,
// and the residuals and bounds with their own transposes, then balances
// rho. Returns x per channel after `iterations` (or at convergence) and
// the iterations run.
std::vector<Eigen::VectorXd> TranscribedAdmm(const ScreenedPoissonProblem& p,
                                             const AdmmOptions& o,
                                             int* iterations) {
  const PoissonOperator op(p);
  const size_t channels = p.channels.size();
  const int64_t n = op.unknowns(), m = op.residuals();
  Eigen::MatrixXd a(m, n);
  std::vector<float> e(size_t(n), 0.0f);
  std::vector<float> col(static_cast<size_t>(m));
  for (int64_t j = 0; j < n; ++j) {
    e[size_t(j)] = 1;
    op.Apply(e.data(), col.data());
    for (int64_t i = 0; i < m; ++i) a(i, j) = col[size_t(i)];
    e[size_t(j)] = 0;
  }
  std::vector<LeastSquaresSystem> s(channels);
  for (size_t c = 0; c < channels; ++c) BuildSystem(p, int(c), op, &s[c]);
  Eigen::VectorXd w(m), b[8];
  for (int64_t i = 0; i < m; ++i) w(i) = std::sqrt(double(s[0].w2[size_t(i)]));
  for (size_t c = 0; c < channels; ++c) {
    b[c] = Eigen::Map<const Eigen::VectorXf>(s[c].b.data(), m).cast<double>();
  }
  const Eigen::MatrixXd wa = w.asDiagonal() * a;
  const Eigen::LDLT<Eigen::MatrixXd> normal(wa.transpose() * wa);
  auto solve = [&](const Eigen::VectorXd& t) -> Eigen::VectorXd {
    return normal.solve(wa.transpose() * (w.asDiagonal() * t));
  };
  std::vector<Eigen::VectorXd> x(channels), v(channels), z(channels), u(channels);
  for (size_t c = 0; c < channels; ++c) {
    x[c] = solve(b[c]);
    v[c] = w.asDiagonal() * (a * x[c] - b[c]);
    z[c] = v[c];
    u[c] = Eigen::VectorXd::Zero(m);
  }
  double objective = 0;
  int64_t existing = 0;
  for (int64_t i = 0; i < m; ++i) {
    double s2 = 0;
    for (size_t c = 0; c < channels; ++c) s2 += v[c](i) * v[c](i);
    objective += std::sqrt(s2);
    existing += w(i) > 0;
  }
  double rho = o.rho > 0 ? o.rho : double(existing) / objective;
  int k = 0;
  for (; k < o.max_iterations; ++k) {
    double r2 = 0, v2 = 0, z2 = 0, s2 = 0, q2 = 0;
    std::vector<Eigen::VectorXd> h(channels), zn(channels, Eigen::VectorXd::Zero(m));
    for (size_t c = 0; c < channels; ++c) {
      Eigen::VectorXd t = b[c];
      for (int64_t i = 0; i < m; ++i) {
        if (w(i) > 0) t(i) += (z[c](i) - u[c](i)) / w(i);
      }
      x[c] = solve(t);
      v[c] = w.asDiagonal() * (a * x[c] - b[c]);
      h[c] = o.relaxation * v[c] + (1 - o.relaxation) * z[c];
    }
    for (int64_t i = 0; i < m; ++i) {
      double g2 = 0;
      for (size_t c = 0; c < channels; ++c) g2 += std::pow(h[c](i) + u[c](i), 2);
      const double norm = std::sqrt(g2);
      const double scale = norm > 1 / rho ? 1 - 1 / (rho * norm) : 0;
      for (size_t c = 0; c < channels; ++c) {
        zn[c](i) = scale * (h[c](i) + u[c](i));
      }
    }
    for (size_t c = 0; c < channels; ++c) {
      u[c] += h[c] - zn[c];
      r2 += (v[c] - zn[c]).squaredNorm();
      v2 += v[c].squaredNorm();
      z2 += zn[c].squaredNorm();
      s2 += (wa.transpose() * (zn[c] - z[c])).squaredNorm();
      q2 += (wa.transpose() * zn[c]).squaredNorm();
      z[c] = zn[c];
    }
    const double primal = std::sqrt(r2), dual = rho * std::sqrt(s2);
    const double eps_pri = o.rel_tolerance * std::sqrt(std::max(v2, z2));
    const double eps_dual = o.rel_tolerance * rho * std::sqrt(q2);
    if (primal <= eps_pri && dual <= eps_dual) {
      ++k;
      break;
    }
    double factor = 1;
    if (primal / eps_pri > 10 * (dual / eps_dual)) factor = 2;
    if (dual / eps_dual > 10 * (primal / eps_pri)) factor = 0.5;
    rho *= factor;
    for (size_t c = 0; c < channels; ++c) u[c] /= factor;
  }
  *iterations = k;
  return x;
}

// The fused, float iteration of admm_solver.cpp against the transcription,
// with rho a hundred times too large, so that residual balancing rescales
// u (and the targets made from it) within the first iterations.
TEST(Admm, EveryIterationIsTheTranscribedOneWithBalancing) {
  const ScreenedPoissonProblem p = testing::RandomProblem(12, 10, 41, 3);
  AdmmOptions o;
  o.max_iterations = 40;
  int runs_to = 0;
  SolverOptions so = Admm();
  so.admm = o;
  so.admm.rho = 100;
  ReconstructResult r = SolveWith(p, so);
  o.rho = 100;
  const std::vector<Eigen::VectorXd> x = TranscribedAdmm(p, o, &runs_to);
  ASSERT_EQ(r.summaries[0].iterations, runs_to) << r.summaries[0].message;
  EXPECT_EQ(r.summaries[0].message.find("rho 100;"), std::string::npos)
      << "balancing never changed rho: " << r.summaries[0].message;
  double worst = 0, size = 0;
  for (size_t c = 0; c < x.size(); ++c) {
    for (int64_t i = 0; i < x[c].size(); ++i) {
      worst = std::max(worst, std::abs(double(r.channels[c][size_t(i)]) - x[c](i)));
      size = std::max(size, std::abs(x[c](i)));
    }
  }
  EXPECT_LT(worst, 1e-4 * size) << "largest difference " << worst << " of " << size;
}

TEST(Admm, ReachesTheGroupL1OptimumOfALongReferenceRun) {
  ScreenedPoissonProblem p = testing::RandomProblem(24, 18, 9, 3);
  for (int i : {30, 77, 200}) p.channels[1].gx[size_t(i)] += 4.0f;
  SolverOptions o = Admm();
  o.admm.abs_tolerance = 0;
  o.admm.rel_tolerance = 1e-5;
  o.admm.max_iterations = 5000;
  const ReconstructResult admm = SolveWith(p, o);
  EXPECT_EQ(admm.summaries[0].termination, Termination::kConverged) << admm.summaries[0].message;
  SolverOptions l1q;
  l1q.solver = "irls";
  ASSERT_TRUE(IrlsPreset("L1Q", &l1q.irls));
  const ReconstructResult irls = SolveWith(p, l1q);
  const double f_admm = GroupL1(p, admm.channels), f_irls = GroupL1(p, irls.channels);
  std::printf("group L1: admm %.9g (%d iterations: %s), L1Q %.9g\n",
              f_admm,
              admm.summaries[0].iterations,
              admm.summaries[0].message.c_str(),
              f_irls);
  EXPECT_LE(f_admm, f_irls * (1 + 1e-5));
  EXPECT_NEAR(admm.summaries[0].objective, f_admm, 1e-4 * f_admm);
  // Optimality: no step along a few random directions lowers the objective.
  for (const auto& y : testing::RandomSteps(admm.channels, 6, 1e-3f, 3)) {
    EXPECT_GE(GroupL1(p, y), f_admm * (1 - 1e-6));
  }
}

TEST(Admm, FirefliesDoNotSpreadAndTheDefaultBeatsL1D) {
  std::vector<std::vector<float>> truth;
  const ScreenedPoissonProblem p = FireflyProblem(&truth);
  const ReconstructResult admm = SolveWith(p, Admm());
  SolverOptions l1d;
  l1d.solver = "irls";
  ASSERT_TRUE(IrlsPreset("L1D", &l1d.irls));
  const ReconstructResult irls = SolveWith(p, l1d);
  EXPECT_LE(GroupL1(p, admm.channels), GroupL1(p, irls.channels) * (1 + 1e-4));
  double err = 0;
  for (int c = 0; c < 3; ++c) {
    for (int64_t i = 0; i < p.pixels_per_frame(); ++i) {
      bool near = false;
      for (int64_t s : {45, 300, 611, 900}) {
        near = near || (std::abs(i % p.width - s % p.width) <= 2 &&
                        std::abs(i / p.width - s / p.width) <= 2);
      }
      if (!near) {
        err = std::max(
            err,
            double(std::abs(admm.channels[size_t(c)][size_t(i)] - truth[size_t(c)][size_t(i)])));
      }
    }
  }
  EXPECT_LT(err, 0.05);
}

TEST(Admm, ConsistentDataIsReproducedWithUniformAndVaryingWeights) {
  // Uniform weights: exact DCT x-updates. Varying weights: the fixed-matrix
  // cg x-update. Either way the data's own image is the answer (zero energy).
  ScreenedPoissonProblem p = testing::ConsistentProblem(20, 14, 5);
  ReconstructResult r = SolveWith(p, Admm());
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], p.channels[0].color), 1e-4);
  EXPECT_EQ(r.summaries[0].termination, Termination::kConverged);
  EXPECT_NE(r.summaries[0].message.find("L2 answer fits"), std::string::npos)
      << r.summaries[0].message;
  testing::AddRandomWeights(&p, 8);
  r = SolveWith(p, Admm());
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], p.channels[0].color), 1e-4);
  EXPECT_EQ(r.summaries[0].termination, Termination::kConverged) << r.summaries[0].message;
}

TEST(Admm, MovingTemporalTermsUseTheCgXUpdateAndLowerTheObjective) {
  ScreenedPoissonProblem moving = testing::RandomProblem(14, 10, 6, 3);
  testing::AddTemporal(&moving, 3, 4, 1.5);
  testing::AddRandomWeights(&moving, 8);
  const ReconstructResult m = SolveWith(moving, Admm());
  const SolverSummary& s = m.summaries[0];
  EXPECT_NE(s.termination, Termination::kFailure) << s.message;
  EXPECT_NE(s.message.find("warm-started cg"), std::string::npos) << s.message;
  EXPECT_GT(s.inner_iterations, 0);
  EXPECT_LT(s.objective, s.initial_objective);
  EXPECT_EQ(m.terms.back(), "dt");
  EXPECT_GT(m.moving_temporal_rows, 0);
}

TEST(Admm, SummaryReportsResidualsAndBadOptionsAreNamed) {
  const ScreenedPoissonProblem p = testing::RandomProblem(16, 12, 2, 3);
  SolverOptions o = Admm();
  o.admm.max_iterations = 3;
  const ReconstructResult r = SolveWith(p, o);
  const SolverSummary& s = r.summaries[0];
  EXPECT_EQ(s.termination, Termination::kMaxIterations);
  EXPECT_EQ(s.iterations, 3);
  EXPECT_GT(s.primal_residual + s.dual_residual, 1.0);  // not within both bounds
  EXPECT_NE(s.BriefReport().find("primal/dual residual"), std::string::npos);
  o.admm.relaxation = 2.5;
  ReconstructResult bad;
  const Status st = SolveProblem(p, o, &bad);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("admm relaxation 2.5"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace tgpt
