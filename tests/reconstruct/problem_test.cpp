// BuildProblem on frames with and without gradient layers: which terms a
// frame gets, the target-0 temporal terms and their motion-derived mask, and
// the solve of such a problem against the SimplicialLDLT oracle.
#include "reconstruct/problem.h"

#include <gtest/gtest.h>

#include <cmath>

#include "reconstruct/reconstruct_frame.h"
#include "tests/reconstruct/problem_factory.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

constexpr int kW = 12, kH = 9;

// Frame k of a sequence where everything moves one pixel right per frame:
// colour, albedo/N/depth and the motion both ways, no gradients, no dt.
FrameBuffers ColourAndMotion(int k) {
  FrameBuffers f(kW, kH);
  for (Layer l : {Layer::kColor, Layer::kForward, Layer::kBackward, Layer::kDepth}) f.AddLayer(l);
  const std::vector<float> img = testing::RandomImage(kW, kH, 1, 40 + k);
  for (int c = 0; c < 3; ++c) {
    std::span<float> p = f.LayerPlanes(Layer::kColor)[size_t(c)];
    std::copy(img.begin(), img.end(), p.begin());
  }
  for (float& u : f.Channel("forward.u")) u = 1.0f;
  for (float& u : f.Channel("backward.u")) u = -1.0f;
  for (float& d : f.Channel("depth.Z")) d = 2.0f;
  return f;
}

TEST(BuildProblem, FramesWithoutGradientsGetTargetZeroTermsMaskedByTheMotion) {
  std::vector<FrameBuffers> frames = {ColourAndMotion(0), ColourAndMotion(1), ColourAndMotion(2)};
  // A depth jump in frame 1 at x = 4: the surface seen at x = 3 in frame 0
  // lands on another depth there, so that link is masked.
  for (int y = 0; y < kH; ++y) frames[1].Channel("depth.Z")[size_t(y) * kW + 4] = 5.0f;
  ProblemOptions options;
  options.temporal = true;
  options.beta = 0.5;
  options.beta_zero = 0.15;
  ScreenedPoissonProblem p;
  ASSERT_TRUE(BuildProblem({&frames[0], &frames[1], &frames[2]}, options, &p).ok());
  EXPECT_EQ(p.terms, (std::vector<std::string>{"data", "dt=0"}));
  const size_t n = size_t(kW) * kH;
  for (const ChannelTerms& t : p.channels) {
    ASSERT_EQ(t.w_gx.size(), 3 * n);
    for (float w : t.w_gx) EXPECT_EQ(w, 0.0f);
    for (float w : t.w_gy) EXPECT_EQ(w, 0.0f);
    for (float v : t.dt) EXPECT_EQ(v, 0.0f);
    ASSERT_EQ(t.w_dt.size(), 2 * n);
    for (float w : t.w_dt) EXPECT_FLOAT_EQ(w, 0.15f);  // beta_zero, whatever beta is
  }
  EXPECT_EQ(p.beta, 1.0);  // the links carry their own weights
  // The mask, independently: on screen after the move and at the same depth.
  for (int k = 0; k < 2; ++k) {
    for (int y = 0; y < kH; ++y) {
      for (int x = 0; x < kW; ++x) {
        const bool on_screen = x + 1 < kW;
        const bool depth_jump = (k == 0 && x + 1 == 4) || (k == 1 && x == 4);
        EXPECT_EQ(p.dt_valid[size_t(k) * n + size_t(y) * kW + x], on_screen && !depth_jump ? 1 : 0)
            << k << " " << x << "," << y;
      }
    }
  }
  // The solve of this problem (no spatial coupling at all) is the oracle's.
  ReconstructResult r;
  SolverOptions solver;
  solver.solver = "cg";
  solver.cg.tolerance = 1e-10;
  ASSERT_TRUE(SolveProblem(p, solver, &r).ok());
  EXPECT_EQ(r.terms, p.terms);
  EXPECT_LT(testing::RelativeMaxError(r.channels[0], testing::OracleSolve(p, 0)), 1e-5);
  // beta = 0 turns off dt terms only; variance weights give target-0 terms
  // the colour's weight.
  options.beta = 0;
  options.weights = WeightMode::kVariance;
  for (FrameBuffers& f : frames) {
    f.AddLayer(Layer::kVariance);
    for (float& v : f.Channel("Variance.G")) v = 0.04f;
  }
  ASSERT_TRUE(BuildProblem({&frames[0], &frames[1], &frames[2]}, options, &p).ok());
  EXPECT_FLOAT_EQ(p.channels[1].w_color[7], 5.0f);
  EXPECT_FLOAT_EQ(p.channels[1].w_dt[7], 0.15f * 5.0f);
}

TEST(BuildProblem, GradientsAndDtAreUsedWhereAFrameHasThem) {
  FrameBuffers a = testing::RandomFrame(kW, kH, 3), b = ColourAndMotion(1), c = ColourAndMotion(2);
  ProblemOptions options;
  options.temporal = true;
  ScreenedPoissonProblem p;
  ASSERT_TRUE(BuildProblem({&a, &b, &c}, options, &p).ok());
  EXPECT_EQ(p.terms, (std::vector<std::string>{"data", "dx", "dy", "dt", "dt=0"}));
  const size_t n = size_t(kW) * kH;
  const ChannelTerms& t = p.channels[1];
  EXPECT_EQ(t.gx[5], a.Channel("dx.G")[5]);
  EXPECT_EQ(t.w_gx[5], 1.0f);
  EXPECT_EQ(t.w_gx[n + 5], 0.0f);
  EXPECT_EQ(t.dt[5], a.Channel("dt.G")[5]);  // frame 0's link: its own dt and dt.valid
  EXPECT_EQ(p.dt_valid[5], a.Channel("dt.valid")[5]);
  EXPECT_EQ(t.w_dt[5], 1.0f);
  EXPECT_FLOAT_EQ(t.w_dt[n + 5], 0.15f);  // frame 1's link: target 0
  // tgpt's own gpt frames keep uniform weights empty (the dct's fast path).
  FrameBuffers d = testing::RandomFrame(kW, kH, 4);
  ASSERT_TRUE(BuildProblem({&a, &d}, options, &p).ok());
  EXPECT_TRUE(p.channels[0].w_gx.empty() && p.channels[0].w_dt.empty());
  EXPECT_EQ(p.terms, (std::vector<std::string>{"data", "dx", "dy", "dt"}));
}

// A frame whose header says dt pairs whole pixels (tgpt:dtMotion, tgpt's
// renderer) gets temporal rows at p + round(forward), halves away from zero;
// without the attribute the rows keep the sub-pixel motion (bilinear).
TEST(BuildProblem, DtOnWholePixelsRoundsTheMotionOfItsRows) {
  FrameBuffers a = testing::RandomFrame(kW, kH, 3), b = testing::RandomFrame(kW, kH, 4);
  const std::vector<float> u = {0.4f, 0.5f, -0.5f, -0.6f, 1.49f, 2.5f};
  for (size_t i = 0; i < u.size(); ++i) {
    a.Channel("forward.u")[i] = u[i];
    a.Channel("forward.v")[i] = -u[i];
  }
  ProblemOptions options;
  options.temporal = true;
  ScreenedPoissonProblem p;
  ASSERT_TRUE(BuildProblem({&a, &b}, options, &p).ok());
  for (size_t i = 0; i < u.size(); ++i) EXPECT_EQ(p.forward_u[i], u[i]);
  a.metadata().dt_motion = std::string(kDtMotionWholePixels);
  ASSERT_TRUE(BuildProblem({&a, &b}, options, &p).ok());
  const std::vector<float> rounded = {0, 1, -1, -1, 1, 3};
  for (size_t i = 0; i < u.size(); ++i) {
    EXPECT_EQ(p.forward_u[i], rounded[i]) << u[i];
    EXPECT_EQ(p.forward_v[i], -rounded[i]) << u[i];
  }
}

TEST(FrameLayers, NamesWhatAFrameLacksAndWhy) {
  ProblemOptions options;
  std::vector<Layer> layers;
  Status s = FrameLayers(options, {Layer::kColor, Layer::kDx}, &layers);
  EXPECT_EQ(s.message(), "missing layer 'dy' (the frame has dx)");
  options.weights = WeightMode::kVariance;
  s = FrameLayers(options, {Layer::kColor, Layer::kVariance, Layer::kDx, Layer::kDy}, &layers);
  EXPECT_EQ(s.message(), "missing layer 'dxVariance' (variance weights with dx)");
  options.weights = WeightMode::kUniform;
  options.temporal = true;
  s = FrameLayers(options, {Layer::kColor, Layer::kForward}, &layers);
  EXPECT_EQ(s.message(),
            "missing layer 'backward' (temporal terms without dt.valid take their mask from the "
            "motion)");
  s = FrameLayers(options, {Layer::kColor, Layer::kForward, Layer::kDt}, &layers);
  EXPECT_EQ(s.message(), "missing layer 'dt.valid' (the frame has dt)");
  ASSERT_TRUE(
      FrameLayers(
          options,
          {Layer::kColor, Layer::kForward, Layer::kBackward, Layer::kDepth, Layer::kEmitted},
          &layers)
          .ok());
  EXPECT_EQ(layers,
            (std::vector<Layer>{
                Layer::kColor, Layer::kForward, Layer::kBackward, Layer::kDepth, Layer::kEmitted}));
}

TEST(ScreenedPoissonProblem, MoreTemporalRowsThanAnOperatorIndexesIsAnError) {
  // 32768^2 pixels over 3 frames: 2^31 temporal rows; Validate says so
  // before it looks at the planes (here one value each).
  ScreenedPoissonProblem p;
  p.width = p.height = 32768;
  p.frames = 3;
  p.channels.resize(1);
  p.dt_valid = p.forward_u = p.forward_v = {1.0f};
  const Status s = p.Validate();
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("temporal rows"), std::string::npos) << s.message();
}

TEST(ScreenedPoissonProblem, TermWeightsStayWhereTheirSquaresFitAFloat) {
  // alpha^2 w^2 is stored in float: 1e150 would be inf, which the DCT (a
  // solver, or cg's preconditioner) used to report in its own words.
  ScreenedPoissonProblem p = testing::ConsistentProblem(6, 5, 3);
  testing::AddTemporal(&p, 2, 4, 0.5);
  for (double ok : {0.0, 0.2, kMaxTermWeight}) {
    p.alpha = p.beta = ok;
    EXPECT_TRUE(p.Validate().ok()) << ok;
  }
  p.alpha = 1e150;
  EXPECT_EQ(p.Validate().message(), "problem: alpha 1e+150: must be in [0, 1e+06]");
  p.alpha = 0.2;
  for (double bad : {-1e-9, 1.0000001e6, std::nan(""), HUGE_VAL}) {
    p.beta = bad;
    EXPECT_NE(p.Validate().message().find("problem: beta"), std::string::npos) << bad;
  }
}

TEST(ScreenedPoissonProblem, SquaredRowWeightsStayWellInsideFloat) {
  // alpha <= 1e6 is not enough: variance weights of a tiny floor multiply
  // it (admm's CG broke down near 1e25), so each term's largest squared
  // weight is bounded by kMaxSquaredWeight, named by term.
  ScreenedPoissonProblem p = testing::ConsistentProblem(6, 5, 3);
  testing::AddTemporal(&p, 2, 4, 0.5);
  testing::AddRandomWeights(&p, 5);
  EXPECT_TRUE(p.Validate().ok());
  ChannelTerms& c = p.channels[0];
  const auto set_max = [](std::vector<float>* w, float value) {
    if (w->empty()) w->assign(30 * 2, 1.0f);
    (*w)[7] = value;
  };
  // Exactly at the bound passes: (1e6 * 1e4)^2 = 1e20.
  p.alpha = 1e6;
  set_max(&c.w_color, 1e4f);
  EXPECT_TRUE(p.Validate().ok()) << p.Validate().message();
  set_max(&c.w_color, 1.1e4f);
  EXPECT_NE(p.Validate().message().find("the colour term's largest squared weight, 1.21e+20, is "
                                        "beyond 1e+20"),
            std::string::npos)
      << p.Validate().message();
  EXPECT_NE(p.Validate().message().find("lower alpha or raise the variance floor"),
            std::string::npos);
  p.alpha = 0.2;
  EXPECT_TRUE(p.Validate().ok());
  set_max(&c.w_gy, 1.1e10f);
  EXPECT_NE(p.Validate().message().find("the dy term's"), std::string::npos)
      << p.Validate().message();
  set_max(&c.w_gy, 1.0f);
  set_max(&c.w_gx, 1.1e10f);
  EXPECT_NE(p.Validate().message().find("the dx term's"), std::string::npos);
  set_max(&c.w_gx, 1.0f);
  p.beta = 1e4;
  c.w_dt.assign(30, 1.0f);
  c.w_dt[3] = 1.1e6f;
  EXPECT_NE(p.Validate().message().find("the dt term's"), std::string::npos)
      << p.Validate().message();
  EXPECT_NE(p.Validate().message().find("lower beta (or beta_zero)"), std::string::npos);
  p.beta = 1;
  EXPECT_TRUE(p.Validate().ok()) << p.Validate().message();
}

}  // namespace
}  // namespace tgpt
