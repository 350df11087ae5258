// The sequence reconstructor: windows solved alone, written, read back and
// blended give the very bytes of one run; window files of another window or
// configuration are refused; pass-through layers come from the inputs.
#include "reconstruct/sequence_reconstructor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>

#include "io/exr_io.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

void WriteSequence(const testing::ScratchDir& dir, int count) {
  testing::WriteMovingSequence(dir.File("in.{:04d}.exr"), count, 10, 8, 40);
}

SequenceOptions TemporalOptions(const std::string& solver) {
  SequenceOptions o;
  o.solver.solver = solver;
  o.solver.cg.tolerance = 1e-6;
  o.problem.temporal = true;
  o.problem.weights = WeightMode::kVariance;
  o.window = 4;
  o.step = 2;
  return o;
}

Status OpenAll(const testing::ScratchDir& dir,
               int count,
               const SequenceOptions& options,
               SequenceReconstructor* r) {
  SequencePattern pattern;
  TGPT_RETURN_IF_ERROR(SequencePattern::Parse(dir.File("in.%04d.exr"), &pattern));
  std::vector<int> frames(static_cast<size_t>(count));
  for (int i = 0; i < count; ++i) frames[size_t(i)] = i;
  return SequenceReconstructor::Open(pattern, frames, options, r);
}

using Frames = std::map<int, FrameBuffers>;

SequenceReconstructor::FrameSink Collect(Frames* frames) {
  return [frames](int index, FrameBuffers&& frame) {
    EXPECT_EQ(frames->count(index), 0u) << "frame " << index << " twice";
    (*frames)[index] = std::move(frame);
    return Status::Ok();
  };
}

void ExpectSameFrames(const Frames& a, const Frames& b) {
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [index, fa] : a) {
    const FrameBuffers& fb = b.at(index);
    ASSERT_EQ(fa.ChannelNames(), fb.ChannelNames());
    for (const std::string& c : fa.ChannelNames()) {
      ASSERT_EQ(
          0,
          std::memcmp(
              fa.Channel(c).data(), fb.Channel(c).data(), fa.Channel(c).size() * sizeof(float)))
          << "frame " << index << " channel " << c;
    }
    EXPECT_EQ(fa.metadata().reconstruction, fb.metadata().reconstruction);
  }
}

TEST(SequenceReconstructor, WindowsWrittenAndBlendedLaterAreBitIdentical) {
  testing::ScratchDir dir;
  const int count = 9;  // windows [0,4) [2,6) [4,8) [5,9)
  WriteSequence(dir, count);
  for (const std::string solver : {"cg", "irls"}) {
    const SequenceOptions options = TemporalOptions(solver);
    SequenceReconstructor one;
    ASSERT_TRUE(OpenAll(dir, count, options, &one).ok());
    ASSERT_EQ(one.windows().size(), 4u);
    Frames whole;
    int windows_seen = 0;
    ASSERT_TRUE(one.Run(Collect(&whole), [&](const WindowSolution&) { ++windows_seen; }).ok());
    EXPECT_EQ(windows_seen, 4);
    ASSERT_EQ(whole.size(), size_t(count));

    // Each window by its own reconstructor, as separate processes would, in
    // reverse order; then one more reconstructor blends the files.
    for (int w = 3; w >= 0; --w) {
      SequenceReconstructor part;
      ASSERT_TRUE(OpenAll(dir, count, options, &part).ok());
      WindowSolution solution;
      ASSERT_TRUE(part.SolveWindow(w, &solution).ok());
      ASSERT_TRUE(part.WriteWindow(solution, dir.File(fmt::format("w{}.exr", w))).ok());
    }
    SequenceReconstructor blend;
    ASSERT_TRUE(OpenAll(dir, count, options, &blend).ok());
    Frames split;
    for (int w = 0; w < 4; ++w) {
      WindowSolution solution;
      ASSERT_TRUE(blend.ReadWindow(dir.File(fmt::format("w{}.exr", w)), w, &solution).ok());
      ASSERT_TRUE(blend.Blend(solution, Collect(&split)).ok());
    }
    ExpectSameFrames(whole, split);
    // Pass-through layers are the inputs' own.
    FrameBuffers in;
    ASSERT_TRUE(ReadFrame(dir.File("in.0003.exr"), &in).ok());
    EXPECT_EQ(0,
              std::memcmp(whole[3].Channel("albedo.G").data(),
                          in.Channel("albedo.G").data(),
                          in.Channel("albedo.G").size() * sizeof(float)));
    EXPECT_FALSE(whole[3].HasLayer(Layer::kDt));
    EXPECT_EQ(whole[3].metadata().frame, 3);
    EXPECT_EQ(whole[3].metadata().reconstruction, options.Fingerprint());
  }
}

TEST(SequenceReconstructor, FeatureGuidanceSplitsIntoWindowsAndSurvivesExtremeAlpha) {
  testing::ScratchDir dir;
  const int count = 6;  // windows [0,4) [2,6)
  WriteSequence(dir, count);
  for (double alpha : {1e-6, 0.2, 1e6}) {
    SequenceOptions options = TemporalOptions("cg");
    options.problem.alpha = alpha;
    options.features = FeatureRegressionOptions{};
    SequenceReconstructor one;
    ASSERT_TRUE(OpenAll(dir, count, options, &one).ok());
    Frames whole;
    std::vector<std::string> terms;
    ASSERT_TRUE(one.Run(Collect(&whole),
                        [&](const WindowSolution& w) {
                          terms = w.result.terms;
                          ASSERT_TRUE(w.result.regression.has_value());
                          EXPECT_EQ(w.result.regression->pixels, 4 * 10 * 8);
                        })
                    .ok());
    EXPECT_EQ(terms.back(), "features");
    for (const auto& [index, frame] : whole) {
      for (const char* c : {"R", "G", "B"}) {
        for (float v : frame.Channel(c)) ASSERT_TRUE(std::isfinite(v)) << "alpha " << alpha;
      }
    }
    // The regression runs inside each window's solve, so separate windows
    // blend to the same bytes.
    Frames split;
    SequenceReconstructor blend;
    ASSERT_TRUE(OpenAll(dir, count, options, &blend).ok());
    for (int w = 0; w < 2; ++w) {
      SequenceReconstructor part;
      ASSERT_TRUE(OpenAll(dir, count, options, &part).ok());
      WindowSolution solution;
      ASSERT_TRUE(part.SolveWindow(w, &solution).ok());
      ASSERT_TRUE(part.WriteWindow(solution, dir.File(fmt::format("f{}.exr", w))).ok());
      WindowSolution read;
      ASSERT_TRUE(blend.ReadWindow(dir.File(fmt::format("f{}.exr", w)), w, &read).ok());
      ASSERT_TRUE(blend.Blend(read, Collect(&split)).ok());
    }
    ExpectSameFrames(whole, split);
  }
}

TEST(SequenceReconstructor, WrongWindowFilesAreRefusedByName) {
  testing::ScratchDir dir;
  WriteSequence(dir, 6);
  const SequenceOptions options = TemporalOptions("cg");
  SequenceReconstructor r;
  ASSERT_TRUE(OpenAll(dir, 6, options, &r).ok());
  WindowSolution w0;
  ASSERT_TRUE(r.SolveWindow(0, &w0).ok());
  ASSERT_TRUE(r.WriteWindow(w0, dir.File("w0.exr")).ok());

  WindowSolution read;
  Status s = r.ReadWindow(dir.File("nowhere.exr"), 0, &read);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("nowhere.exr: missing"), std::string::npos) << s.message();
  s = r.ReadWindow(dir.File("w0.exr"), 1, &read);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("holds window 0, not window 1"), std::string::npos) << s.message();

  SequenceOptions other = options;
  other.problem.beta = 2;
  SequenceReconstructor r2;
  ASSERT_TRUE(OpenAll(dir, 6, other, &r2).ok());
  s = r2.ReadWindow(dir.File("w0.exr"), 0, &read);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("another configuration"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("w0.exr"), std::string::npos) << s.message();

  // The same options on other files (a copy of the sequence elsewhere, of
  // the same sizes): the blend would have mixed two sequences silently.
  testing::ScratchDir elsewhere;
  WriteSequence(elsewhere, 6);
  SequenceReconstructor r3;
  ASSERT_TRUE(OpenAll(elsewhere, 6, options, &r3).ok());
  s = r3.CheckWindowFile(dir.File("w0.exr"), 0);
  EXPECT_EQ(s.message(),
            dir.File("w0.exr") +
                ": solved from other input files than window 0's (their paths "
                "or sizes differ from those of frames 0-3 of this run)");

  // The blend takes windows in plan order only.
  Frames frames;
  WindowSolution w1;
  ASSERT_TRUE(r.SolveWindow(1, &w1).ok());
  s = r.Blend(w1, Collect(&frames));
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("out of order"), std::string::npos) << s.message();

  // A window file of a tgpt before tgpt:inputs says so.
  FrameBuffers old;
  ASSERT_TRUE(ReadFrame(dir.File("w0.exr"), &old).ok());
  old.metadata().inputs.reset();
  ASSERT_TRUE(WriteFrame(dir.File("w0old.exr"), old).ok());
  EXPECT_EQ(r.CheckWindowFile(dir.File("w0old.exr"), 0).message(),
            dir.File("w0old.exr") +
                ": has no tgpt:inputs (written by an older tgpt): solve window 0 again");
  // Last (it alters an input): the files themselves, as a frame rewritten with another
  // size (re-rendered at other settings, say) is refused too.
  ASSERT_TRUE(r.CheckWindowFile(dir.File("w0.exr"), 0).ok());
  std::ofstream(dir.File("in.0002.exr"), std::ios::app) << "tail";
  EXPECT_FALSE(r.CheckWindowFile(dir.File("w0.exr"), 0).ok());
}

TEST(SequenceReconstructor, FingerprintNamesEveryOptionThatChangesPixels) {
  const SequenceOptions base = TemporalOptions("irls");
  const std::string f = base.Fingerprint();
  EXPECT_EQ(f, TemporalOptions("irls").Fingerprint());
  std::vector<SequenceOptions> changed(11, base);
  changed[0].problem.alpha = 0.25;
  changed[1].problem.beta = 0.5;
  changed[2].window = 6;
  changed[3].step = 3;
  changed[4].solver.irls.reg_decay = 0.61;
  changed[5].solver.cg.preconditioner = PreconditionerType::kMultigrid;
  changed[6].problem.variance_floor = 2e-3;
  changed[7].sanitize = true;
  changed[8].solver.irls.weighting = IrlsWeighting::kReference;
  changed[9].solver.cg.correct_level = false;
  changed[10].solver.cg.warm_start = false;
  for (size_t i = 0; i < changed.size(); ++i) {
    EXPECT_NE(changed[i].Fingerprint(), f) << i;
  }
  // And every option of the feature regression.
  SequenceOptions guided = base;
  guided.features = FeatureRegressionOptions{};
  EXPECT_NE(guided.Fingerprint(), f);
  std::vector<SequenceOptions> regression(5, guided);
  regression[0].features->noise_ridge = 2;
  regression[1].features->edge_ridge = 30;
  regression[2].features->outlier_scale = 4;
  regression[3].features->ridge = 2e-3;
  regression[4].features->noise_clamp = 10;
  for (size_t i = 0; i < regression.size(); ++i) {
    EXPECT_NE(regression[i].Fingerprint(), guided.Fingerprint()) << "regression " << i;
  }
  // And every option of the solvers that run without cg or irls: admm (its
  // x-update's cg too), pdhg (its L2 start's cg too) and ceres.
  for (const char* name : {"admm", "pdhg", "ceres"}) {
    SequenceOptions own = base;
    own.solver.solver = name;
    std::vector<SequenceOptions> v(11, own);
    CgOptions* inner[5] = {};
    if (own.solver.solver == "admm") {
      v[0].solver.admm.max_iterations = 77;
      v[1].solver.admm.rel_tolerance = 2e-3;
      v[2].solver.admm.relaxation = 1.5;
      v[3].solver.admm.rho = 0.5;
      v[4].solver.admm.abs_tolerance = 1e-5;
      v[5].solver.admm.residual_balancing = false;
      for (int k = 0; k < 5; ++k) inner[k] = &v[size_t(6 + k)].solver.admm.x_update;
    } else if (own.solver.solver == "pdhg") {
      v[0].solver.pdhg.max_iterations = 77;
      v[1].solver.pdhg.tolerance = 2e-4;
      v[2].solver.pdhg.relaxation = 1.5;
      v[3].solver.pdhg.step_balance = 0.5;
      v[4].solver.pdhg.check_interval = 5;
      v[5].solver.pdhg.l2_start.max_iterations = 42;
      for (int k = 0; k < 5; ++k) inner[k] = &v[size_t(6 + k)].solver.pdhg.l2_start;
    } else {
      v[0].solver.ceres.max_iterations = 77;
      v[1].solver.ceres.loss_scale = 0.2;
      v[2].solver.ceres.function_tolerance = 1e-5;
      v[3].solver.ceres.linear_solver = CeresLinearSolver::kSparseNormalCholesky;
      v[4].solver.ceres.loss = CeresLoss::kCauchy;
      v[5].solver.tile_memory = int64_t(1) << 30;
      v[6].solver.ceres.gradient_tolerance = 1e-9;
      v[7].solver.ceres.parameter_tolerance = 1e-7;
      v.resize(8);
    }
    // The inner cg of admm's x-update and of pdhg's L2 start, each option.
    if (inner[0] != nullptr) {
      inner[0]->tolerance = 2e-4;
      inner[1]->max_iterations = 33;
      inner[2]->preconditioner = PreconditionerType::kJacobi;
      inner[3]->warm_start = !inner[3]->warm_start;
      inner[4]->correct_level = !inner[4]->correct_level;
    }
    for (size_t i = 0; i < v.size(); ++i)
      EXPECT_NE(v[i].Fingerprint(), own.Fingerprint()) << name << " " << i;
  }
  // Numbers print to round-trip: 0.1 + 0.2 is not 0.3.
  SequenceOptions a = base, b = base;
  a.problem.alpha = 0.1 + 0.2;
  b.problem.alpha = 0.3;
  EXPECT_NE(a.Fingerprint(), b.Fingerprint());
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

// The very-direct split: a light's hard edge lives in the emitted layer, the
// gradients describe only C - E (as the renderer samples them). Solving for
// C - E and adding E back reproduces the edge exactly; a file whose header
// does not declare the split is solved for C, and with these gradients that
// spreads the edge.
TEST(SequenceReconstructor, EmittedLightIsLeftOutOfTheSolveAndAddedBack) {
  testing::ScratchDir dir;
  const int w = 16, h = 12;
  FrameBuffers frame(w, h);
  frame.metadata().gradients = std::string(kGradientsOfIndirect);
  for (Layer l : {Layer::kColor, Layer::kDx, Layer::kDy, Layer::kEmitted, Layer::kAlbedo}) {
    frame.AddLayer(l);
  }
  for (int c = 0; c < 3; ++c) {
    auto img = frame.LayerPlanes(Layer::kColor)[c], e = frame.LayerPlanes(Layer::kEmitted)[c];
    auto gx = frame.LayerPlanes(Layer::kDx)[c], gy = frame.LayerPlanes(Layer::kDy)[c];
    auto indirect = [&](int x, int y) { return 0.3f + 0.01f * x * (c + 1) + 0.02f * y; };
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const int i = y * w + x;
        e[i] = (x >= 5 && x < 11 && y < 4) ? 8.0f : 0.0f;  // a light panel
        img[i] = indirect(x, y) + e[i];
        gx[i] = x + 1 < w ? indirect(x + 1, y) - indirect(x, y) : 0.0f;
        gy[i] = y + 1 < h ? indirect(x, y + 1) - indirect(x, y) : 0.0f;
      }
    }
  }
  auto solve = [&](const FrameBuffers& input) {
    EXPECT_TRUE(WriteFrame(dir.File("in.0000.exr"), input).ok());
    SequenceOptions o;
    o.solver.solver = "dct";
    SequenceReconstructor r;
    EXPECT_TRUE(OpenAll(dir, 1, o, &r).ok());
    Frames out;
    EXPECT_TRUE(r.Run(Collect(&out), nullptr).ok());
    return std::move(out[0]);
  };
  // The same frame whose header does not say its gradients leave E out is
  // solved for C, with gradients that do not describe the light.
  FrameBuffers no_split = frame;
  no_split.metadata().gradients = std::string(kGradientsOfRadiance);
  const FrameBuffers with = solve(frame), without = solve(no_split);
  double err_with = 0, err_without = 0;
  for (const char* c : {"R", "G", "B"}) {
    for (size_t i = 0; i < size_t(w * h); ++i) {
      err_with = std::max(err_with, double(std::abs(with.Channel(c)[i] - frame.Channel(c)[i])));
      err_without =
          std::max(err_without, double(std::abs(without.Channel(c)[i] - frame.Channel(c)[i])));
    }
  }
  EXPECT_LT(err_with, 1e-4);
  EXPECT_GT(err_without, 1.0);  // the edge of a light of 8 is smeared by whole units
  EXPECT_TRUE(with.HasLayer(Layer::kEmitted));          // passed through for compositing
  EXPECT_FALSE(with.metadata().gradients.has_value());  // outputs have no gradients
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

// Regression: with the split, the emitted layer added back to the answer is
// the one the solve used: --sanitize cleans it there too, and without it a
// NaN is an error naming the file, never a NaN in the output.
TEST(SequenceReconstructor, NonFiniteEmittedLightIsSanitizedOrRefused) {
  testing::ScratchDir dir;
  FrameBuffers frame = testing::RandomFrame(8, 6, 5);
  frame.metadata().gradients = std::string(kGradientsOfIndirect);
  frame.Channel("emitted.G")[10] = std::numeric_limits<float>::quiet_NaN();
  ASSERT_TRUE(WriteFrame(dir.File("in.0000.exr"), frame).ok());
  for (bool sanitize : {true, false}) {
    SequenceOptions o;
    o.sanitize = sanitize;
    SequenceReconstructor r;
    ASSERT_TRUE(OpenAll(dir, 1, o, &r).ok());
    Frames out;
    const Status s = r.Run(Collect(&out), nullptr);
    if (!sanitize) {
      ASSERT_FALSE(s.ok());
      EXPECT_NE(s.message().find("in.0000.exr"), std::string::npos) << s.message();
      continue;
    }
    ASSERT_TRUE(s.ok()) << s.message();
    for (const char* c : {"R", "G", "B", "emitted.G"}) {
      for (float v : out[0].Channel(c)) ASSERT_TRUE(std::isfinite(v)) << c;
    }
  }
}

}  // namespace
}  // namespace tgpt
