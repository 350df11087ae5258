// PDHG: both paths (the plane kernel and the operator path) are, iteration
// for iteration, an independent dense transcription of pdhg_solver.h; the
// plane kernel's sweeps and bands give the same bits as the plain order;
// a long run reaches admm's group L1 optimum; the summary says what ran.
#include "reconstruct/pdhg_solver.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cstring>
#include <limits>
#include <random>

#include "reconstruct/reconstruct_frame.h"
#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

ReconstructResult SolveWith(const ScreenedPoissonProblem& p, const SolverOptions& o) {
  ReconstructResult r;
  const Status s = SolveProblem(p, o, &r);
  EXPECT_TRUE(s.ok()) << s.message();
  return r;
}

SolverOptions Pdhg(int iterations, double tolerance) {
  SolverOptions o;
  o.solver = "pdhg";
  o.pdhg.max_iterations = iterations;
  o.pdhg.tolerance = tolerance;
  return o;
}

// The dense W A of a problem, column by column from PoissonOperator, and
// per channel W, W b and the exact L2 answer (LDLT of the assembled normal
// matrix).
struct DenseProblem {
  Eigen::MatrixXd a;
  std::vector<Eigen::VectorXd> w, wb, x;
  Eigen::VectorXd wmax;  // max_c w_ic
};

DenseProblem Densify(const ScreenedPoissonProblem& p) {
  const PoissonOperator op(p);
  const int64_t n = op.unknowns(), m = op.residuals();
  DenseProblem d;
  d.a.resize(m, n);
  std::vector<float> e(size_t(n), 0.0f), col(static_cast<size_t>(m));
  for (int64_t j = 0; j < n; ++j) {
    e[size_t(j)] = 1;
    op.Apply(e.data(), col.data());
    for (int64_t i = 0; i < m; ++i) d.a(i, j) = col[size_t(i)];
    e[size_t(j)] = 0;
  }
  d.wmax = Eigen::VectorXd::Zero(m);
  for (size_t c = 0; c < p.channels.size(); ++c) {
    LeastSquaresSystem s;
    BuildSystem(p, int(c), op, &s);
    Eigen::VectorXd w(m);
    for (int64_t i = 0; i < m; ++i) w(i) = std::sqrt(double(s.w2[size_t(i)]));
    d.wmax = d.wmax.cwiseMax(w);
    const Eigen::MatrixXd k = w.asDiagonal() * d.a;
    d.wb.push_back(w.cwiseProduct(Eigen::Map<const Eigen::VectorXf>(s.b.data(), m).cast<double>()));
    d.x.push_back((k.transpose() * k).ldlt().solve(k.transpose() * d.wb.back()));
    d.w.push_back(w);
  }
  return d;
}

// ||v_i|| over the channels, per row.
Eigen::VectorXd GroupNorms(const std::vector<Eigen::VectorXd>& v) {
  Eigen::VectorXd out = Eigen::VectorXd::Zero(v[0].size());
  for (const Eigen::VectorXd& vc : v) out += vc.cwiseAbs2();
  return out.cwiseSqrt();
}

// y = r / ||r|| per row (0 where r is), and s = balance / m with m^2 =
// sum ||r_i||^2 / sum wmax_i^2.
double DualStart(const std::vector<Eigen::VectorXd>& r,
                 const Eigen::VectorXd& wmax,
                 double balance,
                 std::vector<Eigen::VectorXd>* y) {
  const Eigen::VectorXd norm = GroupNorms(r);
  y->clear();
  for (const Eigen::VectorXd& rc : r) {
    y->push_back(Eigen::VectorXd::Zero(rc.size()));
    for (int64_t i = 0; i < rc.size(); ++i) {
      if (norm(i) > 0) y->back()(i) = rc(i) / norm(i);
    }
  }
  return balance / std::sqrt(norm.squaredNorm() / wmax.squaredNorm());
}

// The operator path transcribed from pdhg_solver.h in double, on the dense
// W A: the exact L2 start, the steps from |W A| itself, then `iterations`
// relaxed iterations, each with its own products.
std::vector<Eigen::VectorXd> TranscribedPdhg(const ScreenedPoissonProblem& p,
                                             const PdhgOptions& o,
                                             int iterations) {
  DenseProblem d = Densify(p);
  const size_t channels = p.channels.size();
  const int64_t m = d.a.rows(), n = d.a.cols();
  std::vector<Eigen::MatrixXd> k(channels);
  std::vector<Eigen::VectorXd> r(channels), y;
  for (size_t c = 0; c < channels; ++c) {
    k[c] = d.w[c].asDiagonal() * d.a;
    r[c] = k[c] * d.x[c] - d.wb[c];
  }
  const double s = DualStart(r, d.wmax, o.step_balance, &y), rho = o.relaxation;
  const Eigen::VectorXd row_abs = d.a.cwiseAbs().rowwise().sum();
  Eigen::VectorXd sigma(m);
  for (int64_t i = 0; i < m; ++i) {
    sigma(i) = d.wmax(i) > 0 && row_abs(i) > 0 ? s / (d.wmax(i) * row_abs(i)) : 0;
  }
  std::vector<Eigen::VectorXd> tau(channels);
  for (size_t c = 0; c < channels; ++c) {
    const Eigen::VectorXd sums = k[c].cwiseAbs().colwise().sum().transpose();
    tau[c] = Eigen::VectorXd(n);
    for (int64_t j = 0; j < n; ++j) tau[c](j) = sums(j) > 0 ? 1 / (s * sums(j)) : 0;
  }
  std::vector<Eigen::VectorXd>& x = d.x;
  for (int it = 0; it < iterations; ++it) {
    std::vector<Eigen::VectorXd> xn(channels), g(channels);
    for (size_t c = 0; c < channels; ++c) {
      xn[c] = x[c] - tau[c].cwiseProduct(k[c].transpose() * y[c]);
      g[c] = y[c] + sigma.cwiseProduct(k[c] * (2 * xn[c] - x[c]) - d.wb[c]);
    }
    const Eigen::VectorXd g_norm = GroupNorms(g).cwiseMax(1.0);
    for (size_t c = 0; c < channels; ++c) {
      x[c] += rho * (xn[c] - x[c]);
      y[c] += rho * (g[c].cwiseQuotient(g_norm) - y[c]);
    }
  }
  return x;
}

// The plane path transcribed the same way: the rows of A with one entry
// that exist (w > 0) are the data rows (pixel j, target C_j = b_i, weight
// alpha), those with two the gradient rows (K_g, targets G), whose duals
// alone iterate; the data term's prox is the shrink toward C.
std::vector<Eigen::VectorXd> TranscribedPlanePdhg(const ScreenedPoissonProblem& p,
                                                  const PdhgOptions& o,
                                                  int iterations) {
  DenseProblem d = Densify(p);
  const size_t channels = p.channels.size();
  const int64_t n = d.a.cols();
  std::vector<int64_t> gradient_rows;
  std::vector<Eigen::VectorXd> color(channels, Eigen::VectorXd::Zero(n)), targets(channels);
  for (int64_t i = 0; i < d.a.rows(); ++i) {
    const int64_t entries = d.wmax(i) > 0 ? (d.a.row(i).array() != 0).count() : 0;
    if (entries == 2) gradient_rows.push_back(i);
    if (entries != 1) continue;
    int64_t j = 0;
    d.a.row(i).cwiseAbs().maxCoeff(&j);
    for (size_t c = 0; c < channels; ++c) color[c](j) = d.wb[c](i) / d.w[c](i);
  }
  const int64_t m = int64_t(gradient_rows.size());
  Eigen::MatrixXd k(m, n);
  for (int64_t i = 0; i < m; ++i) k.row(i) = d.a.row(gradient_rows[size_t(i)]);
  std::vector<Eigen::VectorXd> r(channels), y;
  for (size_t c = 0; c < channels; ++c) {
    targets[c] = Eigen::VectorXd(m);
    for (int64_t i = 0; i < m; ++i) targets[c](i) = d.wb[c](gradient_rows[size_t(i)]);
    r[c] = k * d.x[c] - targets[c];
  }
  const double s = DualStart(r, Eigen::VectorXd::Ones(m), o.step_balance, &y);
  const double rho = o.relaxation, alpha = p.alpha;
  const Eigen::VectorXd sigma = s * k.cwiseAbs().rowwise().sum().cwiseInverse();
  const Eigen::VectorXd sums = k.cwiseAbs().colwise().sum().transpose();
  Eigen::VectorXd tau(n);
  for (int64_t j = 0; j < n; ++j) tau(j) = sums(j) > 0 ? 1 / (s * sums(j)) : 0;
  std::vector<Eigen::VectorXd>& x = d.x;
  for (int it = 0; it < iterations; ++it) {
    std::vector<Eigen::VectorXd> v(channels), e(channels), xn(channels), g(channels);
    for (size_t c = 0; c < channels; ++c) {
      v[c] = x[c] - tau.cwiseProduct(k.transpose() * y[c]);
      e[c] = v[c] - color[c];
    }
    const Eigen::VectorXd e_norm = GroupNorms(e);
    Eigen::VectorXd shrink(n);
    for (int64_t j = 0; j < n; ++j) {
      shrink(j) = alpha * tau(j) == 0 ? 0 : std::min(1.0, alpha * tau(j) / e_norm(j));
    }
    for (size_t c = 0; c < channels; ++c) {
      xn[c] = v[c] - shrink.cwiseProduct(e[c]);
      g[c] = y[c] + sigma.cwiseProduct(k * (2 * xn[c] - x[c]) - targets[c]);
    }
    const Eigen::VectorXd g_norm = GroupNorms(g).cwiseMax(1.0);
    for (size_t c = 0; c < channels; ++c) {
      x[c] += rho * (xn[c] - x[c]);
      y[c] += rho * (g[c].cwiseQuotient(g_norm) - y[c]);
    }
  }
  return x;
}

double LargestDifference(const ReconstructResult& r, const std::vector<Eigen::VectorXd>& x) {
  double worst = 0, size = 0;
  for (size_t c = 0; c < x.size(); ++c) {
    for (int64_t i = 0; i < x[c].size(); ++i) {
      worst = std::max(worst, std::abs(double(r.channels[c][size_t(i)]) - x[c](i)));
      size = std::max(size, std::abs(x[c](i)));
    }
  }
  return worst / size;
}

TEST(Pdhg, ThePlanePathIsTheTranscribedIteration) {
  // Uniform weights, one frame: the plane kernel. 15 x 11 has a partial
  // block of the kernel (256 columns); 260 x 3 has a full one and a partial one.
  for (auto [w, h] : {std::pair{15, 11}, std::pair{260, 3}, std::pair{1, 7}, std::pair{9, 1}}) {
    ScreenedPoissonProblem p = testing::RandomProblem(w, h, 31, 3);
    for (ChannelTerms& t : p.channels) t.gx[size_t(w * h / 2)] += 3.0f;  // an outlier
    const SolverOptions o = Pdhg(25, 0);
    const ReconstructResult r = SolveWith(p, o);
    ASSERT_NE(r.summaries[0].message.find("plane path"), std::string::npos)
        << r.summaries[0].message;
    EXPECT_EQ(r.summaries[0].iterations, 25);
    EXPECT_LT(LargestDifference(r, TranscribedPlanePdhg(p, o.pdhg, 25)), 2e-5) << w << "x" << h;
  }
}

TEST(Pdhg, TheOperatorPathIsTheTranscribedIteration) {
  // Varying weights, and moving temporal rows with them: the operator path.
  ScreenedPoissonProblem weighted = testing::RandomProblem(13, 9, 32, 3);
  testing::AddRandomWeights(&weighted, 5);
  ScreenedPoissonProblem moving = testing::RandomProblem(8, 6, 33, 3);
  testing::AddTemporal(&moving, 3, 7, 1.5);
  testing::AddRandomWeights(&moving, 6);
  // Uniform weights with static temporal rows: the 3D DCT start.
  ScreenedPoissonProblem still = testing::RandomProblem(7, 5, 34, 3);
  testing::AddTemporal(&still, 3, 8, 0.0);
  std::fill(still.dt_valid.begin(), still.dt_valid.end(), 1.0f);
  for (const ScreenedPoissonProblem* p : {&weighted, &moving, &still}) {
    SolverOptions o = Pdhg(25, 0);
    o.pdhg.l2_start.tolerance = 1e-7;  // the transcription starts from the exact L2 answer
    o.pdhg.l2_start.max_iterations = 2000;
    const ReconstructResult r = SolveWith(*p, o);
    ASSERT_NE(r.summaries[0].message.find("operator path"), std::string::npos)
        << r.summaries[0].message;
    EXPECT_LT(LargestDifference(r, TranscribedPdhg(*p, o.pdhg, 25)), 2e-5) << p->frames;
  }
}

// The kernel on random planes, with every schedule of sweeps and bands,
// against the plain order (sweep 1, one band), bit for bit.
// 37 columns fit in one of the kernel's blocks (256), 300 need two.
void ExpectTheSameBitsWhateverTheSweepAndBands(int w) {
  const int h = 29, channels = 3;
  const size_t n = size_t(w) * h;
  std::mt19937 rng(4);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<std::vector<float>> c(channels), gx(channels), gy(channels), start(channels);
  for (int k = 0; k < channels; ++k) {
    for (auto* v : {&c[size_t(k)], &gx[size_t(k)], &gy[size_t(k)], &start[size_t(k)]}) {
      v->resize(n);
      for (float& e : *v) e = g(rng);
    }
  }
  auto run = [&](int sweep, int bands, float xb_start) {
    std::vector<std::vector<float>> state(4 * channels);
    internal::PdhgPlanes p;
    p.width = w, p.height = h, p.channels = channels, p.alpha = 0.2f;
    for (int k = 0; k < channels; ++k) {
      p.color[k] = c[size_t(k)].data(), p.gx[k] = gx[size_t(k)].data();
      p.gy[k] = gy[size_t(k)].data();
      float** planes[4] = {&p.x[k], &p.xb[k], &p.yh[k], &p.yv[k]};
      for (int f = 0; f < 4; ++f) {
        std::vector<float>& v = state[size_t(4 * k + f)];
        v = f == 1 ? std::vector<float>(n, xb_start) : start[size_t(k)];
        for (float& e : v) e *= f >= 2 ? 0.5f : 1.0f;  // duals inside the unit ball
        for (int r = 0; r < h && f == 2; ++r) v[size_t(r * w + w - 1)] = 0;    // no dx row
        for (int i = 0; i < w && f == 3; ++i) v[size_t((h - 1) * w + i)] = 0;  // no dy row
        *planes[f] = v.data();
      }
    }
    internal::PdhgKernel kernel(p, sweep, bands);
    kernel.Iterate(3.0f, 1.8f, 9);  // in two calls: the second reuses the bands
    kernel.Iterate(3.0f, 1.8f, 14);
    return state;
  };
  const auto plain = run(1, 1, 0.0f);
  // xb's contents before the first iteration do not matter (NaN included).
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (auto [sweep, bands, xb] : {std::tuple{10, 1, 0.0f},
                                  std::tuple{3, 2, nan},
                                  std::tuple{10, 4, 0.0f},
                                  std::tuple{23, 3, nan},
                                  std::tuple{5, 29, 0.0f},
                                  std::tuple{40, 7, nan}}) {
    const auto other = run(sweep, bands, xb);
    for (size_t f = 0; f < plain.size(); ++f) {
      if (f % 4 == 1) continue;  // xb is scratch
      ASSERT_EQ(0, std::memcmp(plain[f].data(), other[f].data(), n * sizeof(float)))
          << w << " columns, sweep " << sweep << ", bands " << bands << ", plane " << f;
    }
  }
}

TEST(Pdhg, ThePlaneKernelGivesTheSameBitsWhateverTheSweepAndBands) {
  ExpectTheSameBitsWhateverTheSweepAndBands(37);
  ExpectTheSameBitsWhateverTheSweepAndBands(300);
}

TEST(Pdhg, AScaleOfTheWeightsChangesNothing) {
  // The minimiser does not depend on the weights' scale, nor does the
  // iteration (s included), so the answers agree (a power of two keeps the
  // arithmetic exact but for the L2 start's cg).
  ScreenedPoissonProblem p = testing::RandomProblem(13, 9, 32, 3);
  testing::AddRandomWeights(&p, 5);
  ScreenedPoissonProblem scaled = p;
  for (ChannelTerms& t : scaled.channels) {
    for (std::vector<float>* w : {&t.w_color, &t.w_gx, &t.w_gy}) {
      for (float& v : *w) v *= 16.0f;
    }
  }
  SolverOptions o = Pdhg(25, 0);
  o.pdhg.l2_start.tolerance = 1e-7;
  o.pdhg.l2_start.max_iterations = 2000;
  const ReconstructResult a = SolveWith(p, o), b = SolveWith(scaled, o);
  ASSERT_NE(b.summaries[0].message.find("operator path"), std::string::npos);
  std::vector<Eigen::VectorXd> x;
  for (const std::vector<float>& c : a.channels) {
    x.push_back(Eigen::Map<const Eigen::VectorXf>(c.data(), int64_t(c.size())).cast<double>());
  }
  EXPECT_LT(LargestDifference(b, x), 1e-5);
}

TEST(Pdhg, ALongRunReachesAdmmsOptimumOnBothPaths) {
  ScreenedPoissonProblem p = testing::RandomProblem(24, 18, 9, 3);
  for (int i : {30, 77, 200}) p.channels[1].gx[size_t(i)] += 4.0f;
  ScreenedPoissonProblem weighted = p;
  testing::AddRandomWeights(&weighted, 4);
  for (const ScreenedPoissonProblem* q : {&p, &weighted}) {
    SolverOptions admm;
    admm.solver = "admm";
    admm.admm.rel_tolerance = 1e-6;
    admm.admm.max_iterations = 20000;
    const double best = SolveWith(*q, admm).summaries[0].objective;
    SolverOptions o = Pdhg(20000, 1e-9);
    o.pdhg.check_interval = 100;
    const ReconstructResult r = SolveWith(*q, o);
    EXPECT_EQ(r.summaries[0].termination, Termination::kConverged) << r.summaries[0].message;
    EXPECT_LT(r.summaries[0].objective, r.summaries[0].initial_objective);
    EXPECT_LE(r.summaries[0].objective, best * (1 + 1e-6)) << r.summaries[0].message;
    // Optimality: no step along a few random directions lowers the objective.
    const PoissonOperator op(*q);
    std::vector<LeastSquaresSystem> systems(3);
    for (int c = 0; c < 3; ++c) BuildSystem(*q, c, op, &systems[size_t(c)]);
    const std::vector<SystemView> views = Views(systems);
    const double f = GroupL1Objective(op, views, r.channels);
    EXPECT_NEAR(f, r.summaries[0].objective, 1e-6 * f);
    for (const auto& y : testing::RandomSteps(r.channels, 6, 1e-3f, 3)) {
      EXPECT_GE(GroupL1Objective(op, views, y), f * (1 - 1e-7));
    }
  }
}

TEST(Pdhg, NoDataRowsAndFramesOfTheirOwn) {
  // alpha = 0: there is no data term (on the plane path its shrink is 0,
  // on the operator path its rows' steps are; a 1 x 1 frame has no row at
  // all). The answer stays finite and is the start's level
  // (mean C, from the dct start) plus what the gradients say.
  for (auto [w, h] : {std::pair{9, 7}, std::pair{1, 1}, std::pair{1, 5}}) {
    ScreenedPoissonProblem p = testing::RandomProblem(w, h, 35, 3);
    p.alpha = 0;
    const ReconstructResult r = SolveWith(p, Pdhg(30, 0));
    ASSERT_EQ(r.summaries.size(), 3u) << w << "x" << h;
    ASSERT_NE(r.summaries[0].termination, Termination::kFailure) << r.summaries[0].message;
    for (const std::vector<float>& c : r.channels) {
      for (float v : c) ASSERT_TRUE(std::isfinite(v)) << w << "x" << h;
    }
    EXPECT_LE(r.summaries[0].objective, r.summaries[0].initial_objective) << w << "x" << h;
  }
  // Frames without temporal rows are independent problems: two solved
  // together give each one's bits alone.
  ScreenedPoissonProblem both = testing::RandomProblem(11, 8, 36, 3);
  testing::AddTemporal(&both, 2, 9, 0.0);
  both.dt_valid.clear(), both.forward_u.clear(), both.forward_v.clear();
  for (ChannelTerms& t : both.channels) t.dt.clear();
  ASSERT_FALSE(both.has_temporal());
  const ReconstructResult together = SolveWith(both, Pdhg(20, 1e-4));
  ASSERT_NE(together.summaries[0].message.find("plane path"), std::string::npos);
  double objective = 0;
  for (int f = 0; f < 2; ++f) {
    ScreenedPoissonProblem one = both;
    one.frames = 1;
    const size_t n = size_t(one.pixels_per_frame());
    for (ChannelTerms& t : one.channels) {
      for (std::vector<float>* v : {&t.color, &t.gx, &t.gy}) {
        *v = std::vector<float>(v->begin() + f * n, v->begin() + (f + 1) * n);
      }
    }
    const ReconstructResult alone = SolveWith(one, Pdhg(20, 1e-4));
    objective += alone.summaries[0].objective;
    for (size_t c = 0; c < 3; ++c) {
      ASSERT_EQ(
          0,
          std::memcmp(
              together.channels[c].data() + f * n, alone.channels[c].data(), n * sizeof(float)))
          << "frame " << f << ", channel " << c;
    }
  }
  EXPECT_NEAR(together.summaries[0].objective, objective, 1e-9 * objective);
}

TEST(Pdhg, ARiseOfTheObjectiveIsNotConvergence) {
  // With a small balance (small dual steps, large primal ones) the first
  // iterations raise the objective above the L2 start's. A check that sees a rise must
  // not stop, however loose the tolerance.
  ScreenedPoissonProblem p = testing::RandomProblem(24, 18, 9, 3);
  for (int i : {30, 77, 200}) p.channels[1].gx[size_t(i)] += 4.0f;
  SolverOptions o = Pdhg(2, 0);
  o.pdhg.step_balance = 0.01;
  const SolverSummary two = SolveWith(p, o).summaries[0];
  ASSERT_GT(two.objective, two.initial_objective) << "no rise to test with";
  o.pdhg.max_iterations = 40;
  o.pdhg.tolerance = 0.5;
  o.pdhg.check_interval = 2;
  const SolverSummary r = SolveWith(p, o).summaries[0];
  EXPECT_GT(r.iterations, 2) << r.message;
}

TEST(Pdhg, SummaryReportsWhatRanAndBadOptionsAreNamed) {
  const ScreenedPoissonProblem p = testing::RandomProblem(16, 12, 2, 3);
  ReconstructResult r = SolveWith(p, Pdhg(7, 0));
  const SolverSummary& s = r.summaries[0];
  EXPECT_EQ(s.solver, "pdhg");
  EXPECT_EQ(s.termination, Termination::kMaxIterations) << s.message;
  EXPECT_EQ(s.iterations, 7);
  EXPECT_LT(s.objective, s.initial_objective);
  EXPECT_NE(s.message.find("Reached 7 iterations"), std::string::npos) << s.message;
  // Consistent data: the L2 start is the answer, and no iteration runs.
  const ScreenedPoissonProblem consistent = testing::ConsistentProblem(12, 9, 3);
  r = SolveWith(consistent, Pdhg(30, 1e-4));
  EXPECT_EQ(r.summaries[0].termination, Termination::kConverged) << r.summaries[0].message;
  EXPECT_EQ(r.summaries[0].iterations, 0);
  EXPECT_NE(r.summaries[0].message.find("L2 answer fits"), std::string::npos);
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], consistent.channels[0].color), 1e-4);
  for (auto [field, value, name] : {std::tuple{0, 2.0, "pdhg relaxation 2"},
                                    std::tuple{0, 0.0, "pdhg relaxation 0"},
                                    std::tuple{1, 0.0, "pdhg step_balance 0"},
                                    std::tuple{2, -1.0, "pdhg tolerance -1"},
                                    std::tuple{3, 0.0, "pdhg max_iterations 0"},
                                    std::tuple{4, 0.0, "pdhg check_interval 0"}}) {
    SolverOptions o = Pdhg(5, 0);
    if (field == 0) o.pdhg.relaxation = value;
    if (field == 1) o.pdhg.step_balance = value;
    if (field == 2) o.pdhg.tolerance = value;
    if (field == 3) o.pdhg.max_iterations = int(value);
    if (field == 4) o.pdhg.check_interval = int(value);
    ReconstructResult bad;
    const Status st = SolveProblem(p, o, &bad);
    ASSERT_FALSE(st.ok()) << name;
    EXPECT_NE(st.message().find(name), std::string::npos) << st.message();
  }
}

}  // namespace
}  // namespace tgpt
