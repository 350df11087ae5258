// The shared harness every solver passes (Eigen's test/sparse_solver.h
// pattern): the same exactness, oracle and extreme problems for dct, cg with
// each preconditioner, irls with p = 2 and ceres with a squared loss; and,
// where no L2 oracle applies, for the L1 solvers (admm, pdhg, irls L1D): exact
// data, extreme alpha, scale equivariance, zeros, degenerate shapes, thread
// counts and summaries (their optimality is tested in admm_solver_test.cpp,
// pdhg_solver_test.cpp and irls_reference_test.cpp).
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <oneapi/tbb/global_control.h>

#include <cmath>
#include <tuple>

#include "reconstruct/dct_solver.h"
#include "reconstruct/reconstruct_frame.h"
#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

struct SolverCase {
  std::string name;
  SolverOptions options;
  bool handles_weights;   // dct needs uniform weights (the solver table's flag)
  bool handles_temporal;  // dct solves frames independently (the table's flag)
  bool l2 = true;         // minimises the weighted L2 energy (the oracles' answer)
};

void PrintTo(const SolverCase& c, std::ostream* os) { *os << c.name; }

std::vector<SolverCase> Cases() {
  std::vector<SolverCase> cases;
  SolverOptions o;
  o.solver = "dct";
  cases.push_back({"dct", o, false, false});
  for (PreconditionerType pc : {PreconditionerType::kNone,
                                PreconditionerType::kJacobi,
                                PreconditionerType::kDct,
                                PreconditionerType::kMultigrid}) {
    SolverOptions c;
    c.solver = "cg";
    c.cg.tolerance = 1e-6;
    c.cg.max_iterations = 5000;
    c.cg.preconditioner = pc;
    cases.push_back({std::string("cg_") + PreconditionerName(pc), c, true, true});
  }
  SolverOptions irls;
  irls.solver = "irls";
  irls.irls.p = 2.0;
  irls.irls.outer_iterations = 3;
  irls.irls.inner_iterations = 2000;
  irls.irls.inner_tolerance = 1e-6;
  irls.cg.tolerance = 1e-6;
  irls.cg.max_iterations = 5000;
  cases.push_back({"irls_p2", irls, true, true});
  SolverOptions admm;
  admm.solver = "admm";
  admm.admm.rel_tolerance = 1e-4;
  admm.admm.max_iterations = 5000;
  cases.push_back({"admm", admm, true, true, false});
  SolverOptions pdhg;
  pdhg.solver = "pdhg";
  pdhg.pdhg.tolerance = 1e-7;
  pdhg.pdhg.max_iterations = 20000;
  cases.push_back({"pdhg", pdhg, true, true, false});
  SolverOptions l1d;
  l1d.solver = "irls";
  IrlsPreset("L1D", &l1d.irls);
  cases.push_back({"irls_L1D", l1d, true, true, false});
  for (CeresLinearSolver ls :
       {CeresLinearSolver::kSparseNormalCholesky, CeresLinearSolver::kCgnr}) {
    SolverOptions c;
    c.solver = "ceres";
    c.ceres.loss = CeresLoss::kSquared;
    c.ceres.linear_solver = ls;
    c.ceres.function_tolerance = 1e-12;
    c.ceres.gradient_tolerance = 1e-14;
    c.ceres.parameter_tolerance = 1e-12;
    c.ceres.max_iterations = 100;
    cases.push_back({std::string("ceres_") + CeresLinearSolverName(ls), c, true, true});
  }
  return cases;
}

// The table's capabilities are what the cases assume.
TEST(SolverTable, CapabilitiesAreTheHarnessCases) {
  for (const SolverCase& c : Cases()) {
    const SolverInfo* info = FindSolver(c.options.solver);
    ASSERT_NE(info, nullptr) << c.name;
    EXPECT_EQ(info->handles_weights, c.handles_weights) << c.name;
    EXPECT_EQ(info->handles_motion, c.handles_temporal) << c.name;
  }
  // dct's refusal of temporal rows that are not static, valid and uniform
  // names the solvers that handle motion: they must take weights too.
  for (const SolverInfo& info : Solvers()) {
    EXPECT_TRUE(!info.handles_motion || info.handles_weights) << info.name;
  }
  EXPECT_EQ(SolverNameList(&SolverInfo::handles_motion), "cg, irls, ceres, admm or pdhg");
  EXPECT_EQ(SolverNameList(&SolverInfo::handles_weights), "cg, irls, ceres, admm or pdhg");
}

class SolverHarness : public ::testing::TestWithParam<SolverCase> {
 protected:
  ReconstructResult Solve(const ScreenedPoissonProblem& p) {
    ReconstructResult r;
    Status s = SolveProblem(p, GetParam().options, &r);
    EXPECT_TRUE(s.ok()) << GetParam().name << ": " << s.message();
    return r;
  }
  static void ExpectFinite(const ReconstructResult& r) {
    for (const auto& ch : r.channels) {
      for (float v : ch) ASSERT_TRUE(std::isfinite(v));
    }
  }
};

std::vector<float> DctAnswer(const ScreenedPoissonProblem& p, int channel) {
  SolverOptions o;
  o.solver = "dct";
  ReconstructResult r;
  EXPECT_TRUE(SolveProblem(p, o, &r).ok());
  return r.channels[size_t(channel)];
}

TEST_P(SolverHarness, ConsistentDataIsReproduced) {
  // C = I, G = grad I: I is the exact minimiser (zero energy).
  for (auto [w, h] : {std::pair{32, 24}, std::pair{17, 9}}) {
    const ScreenedPoissonProblem p = testing::ConsistentProblem(w, h, 7);
    const ReconstructResult r = Solve(p);
    ASSERT_EQ(r.channels.size(), 1u);
    EXPECT_LT(testing::RelativeMaxError(r.channels[0], p.channels[0].color), 1e-4) << w << "x" << h;
    EXPECT_NE(r.summaries[0].termination, Termination::kFailure);
  }
}

TEST_P(SolverHarness, AgreesWithDctOnRandomData) {
  if (!GetParam().l2) GTEST_SKIP() << "an L1 solver: the L2 oracle does not apply";
  const ScreenedPoissonProblem p = testing::RandomProblem(40, 30, 21, 3);
  const ReconstructResult r = Solve(p);
  for (int c = 0; c < 3; ++c) {
    EXPECT_LT(testing::RelativeMaxError(r.channels[size_t(c)], DctAnswer(p, c)), 1e-4)
        << "channel " << c;
  }
}

TEST_P(SolverHarness, MatchesSimplicialLdltOracle) {
  if (!GetParam().l2) GTEST_SKIP() << "an L1 solver: the L2 oracle does not apply";
  for (auto [w, h] : {std::pair{12, 10}, std::pair{9, 5}, std::pair{1, 6}, std::pair{6, 1}}) {
    const ScreenedPoissonProblem p = testing::RandomProblem(w, h, 5);
    const ReconstructResult r = Solve(p);
    EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(p, 0)), 1e-4)
        << w << "x" << h;
  }
}

TEST_P(SolverHarness, WeightedProblemMatchesOracleOrIsRefused) {
  if (!GetParam().l2) GTEST_SKIP() << "an L1 solver: the L2 oracle does not apply";
  ScreenedPoissonProblem p = testing::RandomProblem(14, 11, 8);
  testing::AddRandomWeights(&p, 3);
  ReconstructResult r;
  Status s = SolveProblem(p, GetParam().options, &r);
  if (!GetParam().handles_weights) {
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find("uniform weights"), std::string::npos) << s.message();
    // The refusal names the solvers that take the problem, from the table.
    EXPECT_NE(s.message().find(SolverNameList(&SolverInfo::handles_weights)), std::string::npos)
        << s.message();
    return;
  }
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(p, 0)), 1e-4);
}

TEST_P(SolverHarness, TemporalProblemMatchesOracleOrIsRefused) {
  if (!GetParam().l2) GTEST_SKIP() << "an L1 solver: the L2 oracle does not apply";
  ScreenedPoissonProblem p = testing::RandomProblem(10, 8, 4);
  testing::AddTemporal(&p, 3, 6, 1.5);
  testing::AddRandomWeights(&p, 1);
  ReconstructResult r;
  Status s = SolveProblem(p, GetParam().options, &r);
  if (!GetParam().handles_temporal) {
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find(SolverNameList(&SolverInfo::handles_motion)), std::string::npos)
        << s.message();
    return;
  }
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(r.terms.back(), "dt");
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(p, 0)), 1e-4);
}

TEST_P(SolverHarness, StaticTemporalProblemMatchesOracle) {
  if (!GetParam().l2) GTEST_SKIP() << "an L1 solver: the L2 oracle does not apply";
  // Zero motion, every row valid, uniform weights: dct solves it by the 3D DCT.
  for (auto [w, h, frames] : {std::tuple{9, 7, 4}, std::tuple{8, 6, 3}, std::tuple{1, 5, 2}}) {
    ScreenedPoissonProblem p = testing::RandomProblem(w, h, 4);
    testing::AddTemporal(&p, frames, 6, 0.0);
    std::fill(p.dt_valid.begin(), p.dt_valid.end(), 1.0f);
    p.beta = 0.7;
    const ReconstructResult r = Solve(p);
    ASSERT_EQ(r.terms.back(), "dt");
    EXPECT_EQ(r.moving_temporal_rows, 0);
    EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(p, 0)), 1e-4)
        << w << "x" << h << "x" << frames;
  }
}

TEST_P(SolverHarness, LargeAlphaGivesTheColour) {
  ScreenedPoissonProblem p = testing::RandomProblem(16, 12, 2);
  p.alpha = 1e6;
  const ReconstructResult r = Solve(p);
  ExpectFinite(r);
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], p.channels[0].color), 1e-4);
}

TEST_P(SolverHarness, TinyAlphaIntegratesTheGradients) {
  // alpha -> 0: X = I + const, with the level fixed by mean(C).
  ScreenedPoissonProblem p = testing::ConsistentProblem(16, 12, 4);
  std::vector<float> truth = p.channels[0].color;
  for (float& c : p.channels[0].color) c += 0.75f;  // shifts the level only
  p.alpha = 1e-6;
  const ReconstructResult r = Solve(p);
  ExpectFinite(r);
  std::vector<float> expected = truth;
  for (float& v : expected) v += 0.75f;
  const double tolerance = GetParam().options.solver == "dct" ? 1e-5 : 2e-3;
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], expected), tolerance);
}

TEST_P(SolverHarness, TinyAlphaOnInconsistentDataKeepsTheLevel) {
  if (!GetParam().l2) GTEST_SKIP() << "an L1 solver: the L2 oracle does not apply";
  // Regression: with alpha = 1e-6 the DCT preconditioner amplified float
  // rounding in the constant mode by 1/alpha^2 and cg returned an answer
  // 1e3 times off; now the level is set from the data as in dct.
  ScreenedPoissonProblem p = testing::RandomProblem(64, 64, 17);
  p.alpha = 1e-6;
  const ReconstructResult r = Solve(p);
  ExpectFinite(r);
  // The problem's condition number is ~1e13: iterative solvers stop on the
  // residual, so they are compared with dct to 1e-2, not to their tolerance.
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], DctAnswer(p, 0)), 1e-2);
}

TEST_P(SolverHarness, HugeAndTinyValues) {
  // L2: against the oracle. admm and pdhg: the objective scales with the
  // data (their tolerances, rho and steps are relative; an L1 minimiser need not be unique, so
  // the objective, not x, is compared). The reference's irls reg is
  // absolute, so L1D is only required to stay finite.
  const ReconstructResult unit = Solve(testing::RandomProblem(12, 10, 3, 1, 1.0));
  for (double scale : {1e8, 1e-8}) {
    const ScreenedPoissonProblem p = testing::RandomProblem(12, 10, 3, 1, scale);
    const ReconstructResult r = Solve(p);
    ExpectFinite(r);
    if (GetParam().l2) {
      EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(p, 0)), 1e-3)
          << scale;
    } else if (GetParam().options.solver == "admm" || GetParam().options.solver == "pdhg") {
      EXPECT_NEAR(r.summaries[0].objective / scale,
                  unit.summaries[0].objective,
                  1e-3 * unit.summaries[0].objective)
          << scale;
    }
  }
}

TEST_P(SolverHarness, ZeroInputAndZeroGradients) {
  ScreenedPoissonProblem zero = testing::RandomProblem(8, 8, 1);
  for (float* v :
       {zero.channels[0].color.data(), zero.channels[0].gx.data(), zero.channels[0].gy.data()}) {
    std::fill(v, v + 64, 0.0f);
  }
  ReconstructResult r = Solve(zero);
  ExpectFinite(r);
  for (float v : r.channels[0]) EXPECT_EQ(v, 0.0f);

  // Zero gradients: the answer is the smoothing of C, with the mean of C.
  ScreenedPoissonProblem flat = testing::RandomProblem(8, 8, 2);
  std::fill(flat.channels[0].gx.begin(), flat.channels[0].gx.end(), 0.0f);
  std::fill(flat.channels[0].gy.begin(), flat.channels[0].gy.end(), 0.0f);
  r = Solve(flat);
  ExpectFinite(r);
  if (GetParam().l2) {
    EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(flat, 0)), 1e-4);
  }
}

TEST_P(SolverHarness, DegenerateShapes) {
  for (auto [w, h] : {std::pair{1, 1}, std::pair{1, 13}, std::pair{13, 1}, std::pair{2, 1}}) {
    const ScreenedPoissonProblem p = testing::RandomProblem(w, h, 9);
    const ReconstructResult r = Solve(p);
    ExpectFinite(r);
    if (!GetParam().l2) continue;  // finite, and see ConsistentDataIsReproduced
    EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(p, 0)), 1e-4)
        << w << "x" << h;
  }
}

TEST_P(SolverHarness, SameOutputWhateverTheThreadCount) {
  const ScreenedPoissonProblem p = testing::RandomProblem(70, 50, 13, 3);
  ReconstructResult one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = Solve(p);
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = Solve(p);
  }
  for (size_t c = 0; c < 3; ++c) {
    ASSERT_EQ(
        0,
        std::memcmp(
            one.channels[c].data(), two.channels[c].data(), one.channels[c].size() * sizeof(float)))
        << "channel " << c;
  }
}

TEST_P(SolverHarness, SummaryReportsWhatItDid) {
  const ScreenedPoissonProblem p = testing::RandomProblem(20, 16, 2);
  const ReconstructResult r = Solve(p);
  const SolverSummary& s = r.summaries[0];
  EXPECT_EQ(s.solver, GetParam().options.solver);
  // irls runs a fixed schedule here (no objective tolerance): it ends on its
  // iteration count, which is kMaxIterations, not a claim of convergence.
  const Termination expected =
      GetParam().options.solver == "irls" ? Termination::kMaxIterations : Termination::kConverged;
  if (GetParam().options.solver == "admm") {
    EXPECT_GE(s.primal_residual, 0);
    EXPECT_LE(s.primal_residual, 1.0);  // converged: within its bound
    EXPECT_LE(s.dual_residual, 1.0);
  }
  EXPECT_EQ(s.termination, expected) << s.message;
  EXPECT_GE(s.iterations, 0);
  EXPECT_GE(s.seconds, 0);
  EXPECT_TRUE(std::isfinite(s.objective));
  EXPECT_NE(s.BriefReport().find(s.solver), std::string::npos);
}

INSTANTIATE_TEST_SUITE_P(AllSolvers,
                         SolverHarness,
                         ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<SolverCase>& info) {
                           return info.param.name;
                         });

TEST(DctSolver, StaticTemporalIsExactAndMovingTemporalIsRefused) {
  ScreenedPoissonProblem p = testing::RandomProblem(12, 10, 8);
  testing::AddTemporal(&p, 5, 3, 0.0);
  std::fill(p.dt_valid.begin(), p.dt_valid.end(), 1.0f);
  EXPECT_LT(testing::RelativeMaxError(DctAnswer(p, 0), testing::OracleSolve(p, 0)), 1e-6);
  p.dt_valid[7] = 0.0f;  // one missing correspondence breaks the diagonalisation
  SolverOptions o;
  o.solver = "dct";
  ReconstructResult r;
  Status s = SolveProblem(p, o, &r);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("temporal terms with motion, invalid rows"), std::string::npos)
      << s.message();
}

TEST(DctSolver, ThePlanePathAgreesWithTheSystemPathAndReportsTheSameDiagnostics) {
  // SolveProblem's dct on uniform weights goes by the plane path (float
  // transforms, no systems); DctSolver::Solve on the built system is the
  // double path. Odd and even sizes (an odd side transforms by a matrix
  // product), several frames, and a large alpha and a tiny one.
  for (auto [w, h, frames, alpha] : {std::tuple{16, 12, 1, 0.2},
                                     std::tuple{15, 9, 2, 0.2},
                                     std::tuple{1, 7, 1, 0.2},
                                     std::tuple{64, 48, 1, 1e-6},
                                     std::tuple{33, 20, 1, 1e3},
                                     std::tuple{641, 359, 1, 1e-6}}) {
    ScreenedPoissonProblem p = testing::RandomProblem(w, h * frames, 9);
    p.height = h;
    p.frames = frames;
    p.alpha = alpha;
    SolverOptions o;
    o.solver = "dct";
    ReconstructResult planes;
    ASSERT_TRUE(SolveProblem(p, o, &planes).ok());
    EXPECT_EQ(planes.summaries[0].termination, Termination::kConverged);

    const PoissonOperator op(p);
    LeastSquaresSystem system;
    BuildSystem(p, 0, op, &system);
    DctSolver dct;
    ASSERT_TRUE(dct.Compute(op, system).ok());
    std::vector<float> x(size_t(op.unknowns()));
    const SolverSummary s = dct.Solve(system, x.data());
    const std::string at = fmt::format("{}x{}x{} alpha {}", w, h, frames, alpha);
    // SolveProblem took the plane path: its bits are those of DctSolver's.
    DctSolver direct;
    ASSERT_TRUE(direct.ComputePlanes(p, op)) << at;
    std::vector<float> xp(size_t(op.unknowns()));
    direct.SolvePlanes(p.channels[0], xp.data());
    EXPECT_EQ(planes.channels[0], xp) << at;
    EXPECT_LT(testing::RelativeMaxError(planes.channels[0], x), 2e-6) << at;
    EXPECT_NEAR(planes.summaries[0].objective, s.objective, 1e-5 * s.objective + 1e-12) << at;
    EXPECT_LT(planes.summaries[0].final_residual, 1e-5) << at;
    // The objective of the answer itself (L2Objective forms its residuals in
    // float, the plane path in double: a few float roundings apart).
    std::vector<float> r(size_t(op.residuals()));
    EXPECT_NEAR(planes.summaries[0].objective,
                L2Objective(op, system, planes.channels[0].data(), r.data()),
                1e-7 * s.objective + 1e-12)
        << at;
  }
}

TEST(DctSolver, OddAndEvenSizesMatchTheOracleClosely) {
  for (auto [w, h] :
       {std::pair{7, 5}, std::pair{8, 6}, std::pair{8, 5}, std::pair{7, 6}, std::pair{3, 1}}) {
    const ScreenedPoissonProblem p = testing::RandomProblem(w, h, 12);
    EXPECT_LT(testing::RelativeMaxError(DctAnswer(p, 0), testing::OracleSolve(p, 0)), 1e-6)
        << w << "x" << h;
  }
}

TEST(CgSolver, ReportsMaxIterationsHonestly) {
  ScreenedPoissonProblem p = testing::RandomProblem(64, 64, 3);
  testing::AddRandomWeights(&p, 2);
  SolverOptions o;
  o.solver = "cg";
  o.cg.preconditioner = PreconditionerType::kNone;
  o.cg.max_iterations = 3;
  o.cg.tolerance = 1e-8;
  ReconstructResult r;
  ASSERT_TRUE(SolveProblem(p, o, &r).ok());
  EXPECT_EQ(r.summaries[0].termination, Termination::kMaxIterations);
  EXPECT_EQ(r.summaries[0].iterations, 3);
  EXPECT_GT(r.summaries[0].final_residual, 1e-8);
  EXPECT_LT(r.summaries[0].final_residual, r.summaries[0].initial_residual);
}

TEST(CgSolver, FloatAgainstDoubleAccumulationAt4K) {
  // A 3840 x 2160 frame: float storage with double inner products still
  // reaches the default tolerance, and agrees with the dct (float transforms).
  const ScreenedPoissonProblem p = testing::RandomProblem(3840, 2160, 31);
  SolverOptions o;
  o.solver = "cg";
  o.cg.tolerance = 1e-5;
  ReconstructResult r;
  ASSERT_TRUE(SolveProblem(p, o, &r).ok());
  EXPECT_EQ(r.summaries[0].termination, Termination::kConverged) << r.summaries[0].message;
  EXPECT_LE(r.summaries[0].final_residual, 1e-5);
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], DctAnswer(p, 0)), 1e-3);
}

}  // namespace
}  // namespace tgpt
