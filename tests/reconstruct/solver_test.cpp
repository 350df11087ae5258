// The solver table: every registered solver is made by name, solves, is
// documented and offered by the CLI; settings become validated options.
#include "reconstruct/solver.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <sstream>

#include "reconstruct/irls_solver.h"
#include "reconstruct/reconstruct_frame.h"
#include "tests/reconstruct/problem_factory.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

TEST(Solver, EveryRegisteredSolverIsMadeByNameAndSolves) {
  ASSERT_GE(Solvers().size(), 4u);
  const ScreenedPoissonProblem p = testing::ConsistentProblem(11, 7, 3);
  for (const SolverInfo& info : Solvers()) {
    EXPECT_EQ(FindSolver(info.name), &info);
    SolverOptions o;
    o.solver = std::string(info.name);
    std::unique_ptr<Solver> solver;
    ASSERT_TRUE(Solver::Create(o, &solver).ok()) << info.name;
    ASSERT_NE(solver, nullptr);
    ReconstructResult r;
    ASSERT_TRUE(SolveProblem(p, o, &r).ok()) << info.name;
    EXPECT_EQ(r.summaries[0].solver, info.name);
    EXPECT_LT(testing::RelativeMaxError(r.channels[0], p.channels[0].color), 1e-3) << info.name;
  }
}

TEST(Solver, ChannelsSolvedInSequenceUnderAMemoryLimitGiveTheSameBits) {
  // A 3-channel temporal problem with motion and weights (for dct static
  // temporal rows with uniform weights, which it solves from systems by the
  // 3D DCT; a frame alone goes by the plane path, which builds no systems):
  // solved with no limit (channels at once) and with
  // a limit of 1 byte (one channel after another), each solver whose
  // channels can be apart gives the same bits (irls: its cg solves in turn
  // through one weight buffer, with tgpt's weights and the reference's); the
  // releasing solve gives them too and keeps only the colour of its problem,
  // or nothing.
  ScreenedPoissonProblem p = testing::RandomProblem(13, 9, 5, 3);
  testing::AddTemporal(&p, 3, 6, 1.5);
  for (const char* name : {"cg", "dct", "ceres", "irls", "irls L1D"}) {
    ScreenedPoissonProblem problem = p;
    if (std::string(name) == "dct") {
      problem = testing::RandomProblem(13, 9, 5, 3);
      testing::AddTemporal(&problem, 3, 6, 0.0);
      std::fill(problem.dt_valid.begin(), problem.dt_valid.end(), 1.0f);
    } else {
      testing::AddRandomWeights(&problem, 7);
    }
    SolverOptions o;
    o.solver = std::string(name).substr(0, std::string(name).find(' '));
    if (std::string(name) == "irls L1D") {
      ASSERT_TRUE(IrlsPreset("L1D", &o.irls));
    }
    ReconstructResult together, apart, released;
    ASSERT_TRUE(SolveProblem(problem, o, &together).ok()) << name;
    EXPECT_FALSE(together.channels_in_sequence) << name;
    o.memory_limit = 1;
    ASSERT_TRUE(SolveProblem(problem, o, &apart).ok()) << name;
    EXPECT_TRUE(apart.channels_in_sequence) << name;
    // In turn and at once, keeping the colour for feature guidance or not.
    for (auto [limit, keep] : {std::pair{int64_t(1), true},
                               std::pair{int64_t(0), false},
                               std::pair{int64_t(1), false}}) {
      o.memory_limit = limit;
      ScreenedPoissonProblem consumed = problem;
      ASSERT_TRUE(SolveProblemReleasing(&consumed, o, &released, keep).ok()) << name;
      EXPECT_EQ(released.channels_in_sequence, limit == 1) << name;
      for (size_t c = 0; c < 3; ++c) {
        ASSERT_EQ(together.channels[c], apart.channels[c]) << name << " channel " << c;
        ASSERT_EQ(together.channels[c], released.channels[c]) << name << " channel " << c;
        if (keep) {
          EXPECT_EQ(consumed.channels[c].color, problem.channels[c].color);
        } else {
          EXPECT_TRUE(consumed.channels[c].color.empty());
        }
        EXPECT_TRUE(consumed.channels[c].gx.empty() && consumed.channels[c].dt.empty() &&
                    consumed.channels[c].w_gx.empty());
      }
      EXPECT_TRUE(consumed.dt_valid.empty() && consumed.forward_u.empty());
      EXPECT_EQ(consumed.has_temporal(), false);
    }
  }
}

TEST(Solver, ChannelsWithEqualWeightsShareOneW2AndGiveTheSameBits) {
  // Equal weight planes in every channel: SolveProblem builds one w2 for
  // all. A copy whose channel 1 differs only on the last column of its dx
  // weights (rows that do not exist) has the same systems but is not shared;
  // both give the same bits, at once and in turn, for the solvers that see
  // the channels together (irls, admm) and the independent ones.
  ScreenedPoissonProblem shared = testing::RandomProblem(13, 9, 5, 3);
  testing::AddTemporal(&shared, 3, 6, 1.5);
  testing::AddRandomWeights(&shared, 7);
  for (size_t c = 1; c < 3; ++c) {
    ChannelTerms& t = shared.channels[c];
    const ChannelTerms& first = shared.channels[0];
    t.w_color = first.w_color;
    t.w_gx = first.w_gx;
    t.w_gy = first.w_gy;
    t.w_dt = first.w_dt;
  }
  ScreenedPoissonProblem apart = shared;
  for (size_t i = size_t(shared.width) - 1; i < apart.channels[1].w_gx.size();
       i += size_t(shared.width)) {
    apart.channels[1].w_gx[i] *= 2.0f;
  }
  EXPECT_TRUE(ChannelsShareWeights(shared));
  EXPECT_FALSE(ChannelsShareWeights(apart));
  EXPECT_TRUE(ChannelsShareWeights(testing::RandomProblem(13, 9, 5, 3)));  // uniform

  for (const char* name : {"irls", "irls L1D", "admm", "cg"}) {
    SolverOptions o;
    o.solver = std::string(name).substr(0, std::string(name).find(' '));
    if (std::string(name) == "irls L1D") {
      ASSERT_TRUE(IrlsPreset("L1D", &o.irls));
    }
    for (int64_t limit : {int64_t(0), int64_t(1)}) {
      o.memory_limit = limit;
      ReconstructResult a, b;
      ASSERT_TRUE(SolveProblem(shared, o, &a).ok()) << name;
      ASSERT_TRUE(SolveProblem(apart, o, &b).ok()) << name;
      for (size_t c = 0; c < 3; ++c) {
        ASSERT_EQ(a.channels[c], b.channels[c]) << name << " limit " << limit << " channel " << c;
      }
    }
    // The estimate counts one w2 for the shared channels solved together.
    const ProblemSize size = SizeOf(shared);
    ProblemSize unshared = size;
    unshared.shared_weights = false;
    o.memory_limit = 0;
    const int64_t rows = size.residuals();
    const SolveMemory one = EstimateSolveMemory(o, size, 0);
    const SolveMemory each = EstimateSolveMemory(o, unshared, 0);
    EXPECT_TRUE(size.shared_weights);
    EXPECT_EQ(each.systems - one.systems, one.in_sequence && o.solver == "cg" ? 0 : 4 * rows * 2)
        << name;
    // irls' reweighted w2 and admm's W: one for the shared channels too.
    const bool weight_scratch = o.solver == "irls" || o.solver == "admm";
    EXPECT_EQ(each.scratch - one.scratch, weight_scratch && !one.in_sequence ? 4 * rows * 2 : 0)
        << name;
  }
}

// Solver::Compute and Solve on `p`'s systems (w2 shared by the channels
// when `shared`), from x = C; the answer's bits per channel.
std::vector<std::vector<uint32_t>> ComputeAndSolve(Solver* solver,
                                                   const ScreenedPoissonProblem& p,
                                                   bool shared) {
  const PoissonOperator op(p);
  std::vector<LeastSquaresSystem> systems(p.channels.size());
  std::vector<SystemView> views;
  std::vector<std::vector<float>> x;
  for (size_t c = 0; c < p.channels.size(); ++c) {
    BuildSystem(p, int(c), op, &systems[c]);
    x.push_back(p.channels[c].color);
  }
  for (size_t c = 0; c < p.channels.size(); ++c) {
    views.emplace_back(systems[c].b, systems[shared ? 0 : c].w2);
  }
  const Status s = solver->Compute(op, views);
  EXPECT_TRUE(s.ok()) << s.message();
  for (const SolverSummary& summary : solver->Solve(x)) {
    EXPECT_NE(summary.termination, Termination::kFailure) << summary.message;
  }
  std::vector<std::vector<uint32_t>> bits(x.size());
  for (size_t c = 0; c < x.size(); ++c) {
    bits[c].resize(x[c].size());
    std::memcpy(bits[c].data(), x[c].data(), 4 * x[c].size());
  }
  return bits;
}

TEST(Solver, ASolverComputedAgainGivesAFreshOnesBits) {
  // A solver keeps its buffers from one Compute to the next, and some are
  // not zeroed when made (admm's planes, io/uninitialised.h): computed again
  // for another problem, of the same size with per-channel weights or
  // shared uniform ones in either order, or after a smaller one (its
  // buffers grow), every solver must give the bits of a fresh one (dct,
  // which takes uniform weights only: uniform problems).
  ScreenedPoissonProblem weighted = testing::RandomProblem(14, 11, 21, 3, 3.0);
  testing::AddRandomWeights(&weighted, 22);
  ScreenedPoissonProblem small = testing::RandomProblem(9, 7, 25, 3, 2.0);
  testing::AddRandomWeights(&small, 26);
  const ScreenedPoissonProblem uniform = testing::RandomProblem(14, 11, 23, 3);
  const ScreenedPoissonProblem other = testing::RandomProblem(14, 11, 24, 3, 3.0);
  const ScreenedPoissonProblem small_uniform = testing::RandomProblem(9, 7, 27, 3, 2.0);
  for (const SolverInfo& info : Solvers()) {
    SolverOptions o;
    o.solver = std::string(info.name);
    const bool weights = info.handles_weights;
    const ScreenedPoissonProblem& second = weights ? weighted : other;
    const ScreenedPoissonProblem& before = weights ? small : small_uniform;
    for (auto [a, b] : {std::pair{&uniform, &second},
                        std::pair{&second, &uniform},
                        std::pair{&before, &uniform}}) {
      std::unique_ptr<Solver> reused, fresh;
      ASSERT_TRUE(Solver::Create(o, &reused).ok());
      ASSERT_TRUE(Solver::Create(o, &fresh).ok());
      const bool a_shared = a == &uniform || !weights;
      const bool b_shared = b == &uniform || !weights;
      ComputeAndSolve(reused.get(), *a, a_shared);
      EXPECT_EQ(ComputeAndSolve(reused.get(), *b, b_shared),
                ComputeAndSolve(fresh.get(), *b, b_shared))
          << info.name << (a == &uniform ? ", uniform first" : ", uniform second");
    }
  }
}

TEST(Solver, CeresInTilesAgreesWithOneSolveEverywhereSeamsIncluded) {
  // 224x160 frames in tiles of 64 (4 x 3 tiles, each with 64 pixels of
  // context, cut at the frame's edges).
  // - With the squared loss ceres solves the L2 problem to its tolerance, so
  //   the tiled answer differs from the one-piece answer only by what the
  //   margin leaves of the tiles' borders: 1e-4 on every pixel, the seams
  //   (columns and rows 63/64 and 127/128) included.
  // - With the default Huber loss, per frame and over 3 frames with motion,
  //   it is within how far ceres's default tolerances leave the one-piece
  //   answer from a tighter solve's.
  auto compare = [](const ReconstructResult& a, const ReconstructResult& b, double* seam) {
    double worst = 0;
    *seam = 0;
    for (size_t c = 0; c < a.channels.size(); ++c) {
      for (size_t i = 0; i < a.channels[c].size(); ++i) {
        const double d = std::abs(double(a.channels[c][i]) - b.channels[c][i]);
        worst = std::max(worst, d);
        const int x = int(i % 224), y = int((i / 224) % 160);
        const bool on_seam =
            x % 64 == 63 || (x % 64 == 0 && x > 0) || y % 64 == 63 || (y % 64 == 0 && y > 0);
        if (on_seam) *seam = std::max(*seam, d);
      }
    }
    return worst;
  };
  SolverOptions o;
  o.solver = "ceres";
  SolverOptions tight = o;
  tight.ceres.function_tolerance = 1e-12;
  tight.ceres.gradient_tolerance = 1e-14;
  tight.ceres.parameter_tolerance = 1e-12;
  tight.ceres.max_iterations = 60;
  for (const int frames : {1, 3}) {
    ScreenedPoissonProblem p = testing::RandomProblem(224, 160, 21, 3);
    if (frames > 1) testing::AddTemporal(&p, frames, 22, 1.5);
    ReconstructResult whole, tiled, whole_tight;
    ASSERT_TRUE(SolveProblem(p, o, &whole).ok());
    EXPECT_EQ(whole.tiles, 0);
    ASSERT_TRUE(SolveProblem(p, o, &tiled, 64).ok());
    EXPECT_EQ(tiled.tiles, 12);
    EXPECT_EQ(tiled.tile_size, 64);
    EXPECT_EQ(tiled.temporal_rows, whole.temporal_rows);
    ASSERT_TRUE(SolveProblem(p, tight, &whole_tight).ok());
    double seam = 0;
    const double tolerance = compare(whole, whole_tight, &seam);
    EXPECT_GT(tolerance, 0) << frames;
    EXPECT_LE(compare(whole, tiled, &seam), tolerance) << frames << " frames; seams " << seam;
    if (frames == 1) {
      SolverOptions l2 = tight;
      ASSERT_TRUE(ParseCeresLoss("squared", &l2.ceres).ok());
      ReconstructResult whole_l2, tiled_l2;
      ASSERT_TRUE(SolveProblem(p, l2, &whole_l2).ok());
      ASSERT_TRUE(SolveProblem(p, l2, &tiled_l2, 64).ok());
      EXPECT_LE(compare(whole_l2, tiled_l2, &seam), 1e-4) << "seams " << seam;
      EXPECT_GT(seam, 0);  // the seams were looked at
    }
  }
}

TEST(Solver, UnknownNamesAndBadOptionsAreErrors) {
  SolverOptions o;
  o.solver = "fft";
  std::unique_ptr<Solver> solver;
  Status s = Solver::Create(o, &solver);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("'fft'"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(SolverNameList()), std::string::npos) << s.message();
  EXPECT_EQ(solver, nullptr);
  o.solver = "cg";
  o.cg.tolerance = 2;
  s = Solver::Create(o, &solver);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("cg tolerance 2"), std::string::npos) << s.message();
  EXPECT_EQ(SolverNameList(), "dct, cg, irls, ceres, admm or pdhg");
}

TEST(Solver, SettingsBecomeOptionsOfTheChosenSolver) {
  SolverSettings s;
  s.solver = "irls";
  s.preset = "converged";
  s.tolerance = 1e-5;
  s.max_iterations = 7;
  s.p = 1.5;
  SolverOptions o;
  ASSERT_TRUE(MakeSolverOptions(s, &o).ok());
  EXPECT_EQ(o.solver, "irls");
  EXPECT_EQ(o.irls.inner_iterations, 20);  // converged
  EXPECT_EQ(o.irls.outer_iterations, 7);
  EXPECT_EQ(o.irls.inner_tolerance, 1e-5);
  EXPECT_EQ(o.irls.p, 1.5);
  EXPECT_EQ(o.cg.tolerance, 1e-5);

  auto error = [](SolverSettings settings) {
    SolverOptions out;
    const Status st = MakeSolverOptions(settings, &out);
    EXPECT_FALSE(st.ok());
    return st.message();
  };
  SolverSettings bad;
  bad.solver = "cg";
  bad.preset = "L1D";
  EXPECT_NE(error(bad).find("--preset applies to --solver irls only"), std::string::npos);
  bad = SolverSettings();
  bad.solver = "irls";
  bad.loss = "huber";
  EXPECT_NE(error(bad).find("--loss applies to --solver ceres only"), std::string::npos);
  bad = SolverSettings();
  bad.preconditioner = "ilu";
  EXPECT_NE(error(bad).find("--preconditioner 'ilu'"), std::string::npos);
  bad = SolverSettings();
  bad.solver = "irls";
  bad.preset = "L1D";
  bad.p = 1.5;
  EXPECT_NE(error(bad).find("the reference presets are L1"), std::string::npos);
  bad = SolverSettings();
  bad.solver = "nope";
  EXPECT_NE(error(bad).find("--solver 'nope': use dct, cg, irls, ceres, admm or pdhg"),
            std::string::npos);
  bad = SolverSettings();
  bad.max_iterations = 0;
  EXPECT_NE(error(bad).find("max_iterations 0"), std::string::npos);
  // A preconditioner for a solver that runs no cg.
  for (const char* solver : {"dct", "ceres"}) {
    bad = SolverSettings();
    bad.solver = solver;
    bad.preconditioner = "jacobi";
    EXPECT_NE(error(bad).find("--preconditioner applies to --solver cg, irls, admm or pdhg only"),
              std::string::npos)
        << solver;
  }
  for (const char* solver : {"cg", "irls", "admm", "pdhg"}) {
    SolverSettings good;
    good.solver = solver;
    good.preconditioner = "none";  // no solver's default
    good.tolerance = 1e-4;
    good.max_iterations = 9;
    ASSERT_TRUE(MakeSolverOptions(good, &o).ok()) << solver;
    EXPECT_EQ(o.cg.preconditioner, PreconditionerType::kNone);
    EXPECT_EQ(o.irls.preconditioner, PreconditionerType::kNone);
    EXPECT_EQ(o.admm.x_update.preconditioner, PreconditionerType::kNone);
    EXPECT_EQ(o.pdhg.l2_start.preconditioner, PreconditionerType::kNone);
  }
  SolverSettings with_ceres;
  with_ceres.solver = "ceres";
  with_ceres.tolerance = 1e-4;
  with_ceres.max_iterations = 9;
  EXPECT_TRUE(MakeSolverOptions(with_ceres, &o).ok());
}

// The table feeds the docs and the CLI: a solver added to it without a docs
// section or a help line fails here.
TEST(Solver, EverySolverIsDocumentedAndOfferedByTheCli) {
  const std::string docs =
      testing::ReadFileBytes(std::string(TGPT_SOURCE_DIR) + "/docs/reconstruction.md");
  ASSERT_FALSE(docs.empty());
  const testing::CommandResult help = testing::RunTgpt("reconstruct --help");
  ASSERT_EQ(help.exit_code, 0) << help.err;
  for (const SolverInfo& info : Solvers()) {
    EXPECT_NE(docs.find(fmt::format("\n### {}\n", info.name)), std::string::npos)
        << info.name << " has no section in docs/reconstruction.md";
    EXPECT_NE(help.out.find(std::string(info.description)), std::string::npos)
        << info.name << " is not in tgpt reconstruct --help:\n"
        << help.out;
  }
}

}  // namespace
}  // namespace tgpt
