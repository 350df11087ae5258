#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>

#include "io/exr_io.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

using testing::RunTgpt;

// Frames whose colour and gradients are consistent: the reconstruction is C.
// As the renderer writes them with --very-direct, the gradients are those of
// C - emitted.
void WriteConsistentFrames(const testing::ScratchDir& dir, int count) {
  for (int f = 1; f <= count; ++f) {
    FrameBuffers frame = testing::RandomFrame(12, 9, uint32_t(f));
    frame.metadata().gradients = std::string(kGradientsOfIndirect);
    for (int c = 0; c < 3; ++c) {
      std::span<float> img = frame.LayerPlanes(Layer::kColor)[c];
      std::span<float> e = frame.LayerPlanes(Layer::kEmitted)[c];
      std::span<float> gx = frame.LayerPlanes(Layer::kDx)[c];
      std::span<float> gy = frame.LayerPlanes(Layer::kDy)[c];
      auto g = [&](int i) { return img[i] - e[i]; };
      for (int y = 0; y < 9; ++y) {
        for (int x = 0; x < 12; ++x) {
          const int i = y * 12 + x;
          gx[i] = x + 1 < 12 ? g(i + 1) - g(i) : 0.0f;
          gy[i] = y + 1 < 9 ? g(i + 12) - g(i) : 0.0f;
        }
      }
    }
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("in.{:04d}.exr", f)), frame).ok());
  }
}

TEST(ReconstructCommand, EverySolverReproducesConsistentFrames) {
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 2);
  for (const std::string solver : {"dct", "cg", "irls", "ceres --loss huber:0.5"}) {
    const std::string json = dir.File("summary.json");
    auto r =
        RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver {} --json '{}' --tol 1e-6",
                            dir.File("in.%04d.exr"),
                            dir.File("out.####.exr"),
                            solver,
                            json));
    ASSERT_EQ(r.exit_code, 0) << solver << ": " << r.err;
    EXPECT_TRUE(r.err.empty()) << r.err;  // no progress bar without a TTY
    for (int f = 1; f <= 2; ++f) {
      FrameBuffers in, out;
      ASSERT_TRUE(ReadFrame(dir.File(fmt::format("in.{:04d}.exr", f)), &in).ok());
      ASSERT_TRUE(ReadFrame(dir.File(fmt::format("out.{:04d}.exr", f)), &out).ok());
      for (const char* c : {"R", "G", "B"}) {
        for (size_t i = 0; i < in.Channel(c).size(); ++i) {
          ASSERT_NEAR(out.Channel(c)[i], in.Channel(c)[i], 1e-3 * (1 + std::abs(in.Channel(c)[i])))
              << solver;
        }
      }
      // Aux and motion layers pass through; the gradients do not.
      EXPECT_TRUE(out.HasLayer(Layer::kAlbedo));
      EXPECT_TRUE(out.HasLayer(Layer::kForward));
      EXPECT_FALSE(out.HasLayer(Layer::kDx));
      EXPECT_EQ(
          0,
          std::memcmp(out.Channel("N.Y").data(), in.Channel("N.Y").data(), 12 * 9 * sizeof(float)));
      EXPECT_EQ(out.metadata().frame, in.metadata().frame);
    }
    std::ifstream js(json);
    const nlohmann::json j = nlohmann::json::parse(js);
    ASSERT_EQ(j["windows"].size(), 2u);
    ASSERT_EQ(j["outputs"].size(), 2u);
    EXPECT_EQ(j["windows"][0]["channels"].size(), 3u);
    EXPECT_EQ(j["windows"][1]["first_frame"], 2);
    EXPECT_EQ(j["outputs"][1]["frame"], 2);
    EXPECT_EQ(j["windows"][0]["terms"], nlohmann::json({"data", "dx", "dy"}));
    EXPECT_FALSE(j["windows"][0]["channels"][0]["termination"].get<std::string>().empty());
    if (solver.rfind("ceres", 0) == 0) {
      EXPECT_NE(
          j["windows"][0]["channels"][0]["full_report"].get<std::string>().find("Solver Summary"),
          std::string::npos);
    }
  }
}

TEST(ReconstructCommand, MissingLayerIsNamed) {
  testing::ScratchDir dir;
  FrameBuffers frame(4, 4);
  frame.AddLayer(Layer::kColor);
  frame.AddLayer(Layer::kDx);
  ASSERT_TRUE(WriteFrame(dir.File("pt.0001.exr"), frame).ok());
  auto r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg",
                               dir.File("pt.%04d.exr"),
                               dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("pt.0001.exr: missing layer 'dy' (the frame has dx), needed by --solver cg"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1);
  EXPECT_FALSE(std::filesystem::exists(dir.File("o.0001.exr")));
}

TEST(ReconstructCommand, NonFiniteInputIsRejectedUnlessSanitized) {
  testing::ScratchDir dir;
  FrameBuffers frame = testing::RandomFrame(6, 5, 2);
  frame.Channel("G")[3] = std::nanf("");
  frame.Channel("dx.B")[4] = INFINITY;
  frame.Channel("dx.B")[5] = -INFINITY;
  ASSERT_TRUE(WriteFrame(dir.File("n.0001.exr"), frame).ok());
  const std::string args = fmt::format("reconstruct --in '{}' --out '{}' --solver dct",
                                       dir.File("n.%04d.exr"),
                                       dir.File("o.%04d.exr"));
  auto r = RunTgpt(args);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("3 non-finite values (G 1 NaN 0 Inf, dx.B 0 NaN 2 Inf)"), std::string::npos)
      << r.err;
  r = RunTgpt(args + " --sanitize");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("set 3 non-finite values to 0"), std::string::npos) << r.err;
  FrameBuffers out;
  ASSERT_TRUE(ReadFrame(dir.File("o.0001.exr"), &out).ok());
  for (float v : out.Channel("G")) EXPECT_TRUE(std::isfinite(v));
  // The layers passed through to the output are cleaned too, those the
  // solve reads (albedo, with --features) and those it does not (depth):
  // the output holds no NaN the run said it set to 0.
  for (const char* c : {"albedo.R", "albedo.G", "albedo.B", "N.X", "N.Y", "N.Z", "depth.Z"}) {
    std::span<float> plane = frame.AddChannel(c);
    std::fill(plane.begin(), plane.end(), 0.5f);
  }
  frame.Channel("albedo.G")[2] = std::nanf("");
  frame.Channel("depth.Z")[7] = INFINITY;
  ASSERT_TRUE(WriteFrame(dir.File("n.0001.exr"), frame).ok());
  for (const std::string& extra : {std::string(), std::string(" --features")}) {
    r = RunTgpt(args + " --sanitize" + extra);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    ASSERT_TRUE(ReadFrame(dir.File("o.0001.exr"), &out).ok());
    for (const std::string& c : out.ChannelNames()) {
      for (float v : out.Channel(c)) EXPECT_TRUE(std::isfinite(v)) << c << extra;
    }
    EXPECT_EQ(out.Channel("albedo.G")[2], 0.0f);
    EXPECT_EQ(out.Channel("depth.Z")[7], 0.0f);
  }
}

TEST(ReconstructCommand, FeaturesNeedTheAuxLayersAndRejectNaNInThem) {
  testing::ScratchDir dir;
  FrameBuffers frame = testing::RandomFrame(8, 6, 4);
  frame.RemoveChannel("N.X");
  frame.RemoveChannel("N.Y");
  frame.RemoveChannel("N.Z");
  ASSERT_TRUE(WriteFrame(dir.File("a.0001.exr"), frame).ok());
  auto r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg --features",
                               dir.File("a.%04d.exr"),
                               dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("missing layer 'N' (channels N.X N.Y N.Z) (needed by --solver cg "
                       "--features)"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1);
  EXPECT_FALSE(std::filesystem::exists(dir.File("o.0001.exr")));

  FrameBuffers nan = testing::RandomFrame(8, 6, 5);
  nan.Channel("depth.Z")[7] = std::nanf("");
  ASSERT_TRUE(WriteFrame(dir.File("b.0001.exr"), nan).ok());
  const std::string args = fmt::format("reconstruct --in '{}' --out '{}' --solver cg --features",
                                       dir.File("b.%04d.exr"),
                                       dir.File("p.%04d.exr"));
  r = RunTgpt(args);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("depth.Z 1 NaN"), std::string::npos) << r.err;
  r = RunTgpt(args + " --sanitize");
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

TEST(ReconstructCommand, FeaturesReportTheirTermAndFingerprint) {
  // (The regression's answers are tested in feature_regression_test.cpp;
  // this is the CLI: the summary, the fingerprint, finite output.)
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 2);
  const std::string json = dir.File("summary.json");
  auto r =
      RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg --features --json '{}'",
                          dir.File("in.%04d.exr"),
                          dir.File("out.####.exr"),
                          json));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (int f = 1; f <= 2; ++f) {
    FrameBuffers out;
    ASSERT_TRUE(ReadFrame(dir.File(fmt::format("out.{:04d}.exr", f)), &out).ok());
    for (const char* c : {"R", "G", "B"}) {
      for (float v : out.Channel(c)) EXPECT_TRUE(std::isfinite(v));
    }
    EXPECT_NE(out.metadata().reconstruction->find("features.radius=5,3"), std::string::npos);
  }
  std::ifstream file(json);
  const nlohmann::json j = nlohmann::json::parse(file);
  const nlohmann::json& w = j["windows"][0];
  EXPECT_EQ(w["terms"].back(), "features");
  EXPECT_EQ(w["features"]["pixels"], 12 * 9);
  EXPECT_EQ(w["features"]["fallbacks"], 0);
}

// Writes DIR/to.NNNN.exr for frames 0 .. count-1: DIR/from.NNNN.exr with
// `edit` applied.
void EditedCopy(const testing::ScratchDir& dir,
                const std::string& from,
                const std::string& to,
                int count,
                const std::function<void(FrameBuffers*)>& edit) {
  for (int f = 0; f < count; ++f) {
    FrameBuffers frame;
    ASSERT_TRUE(ReadFrame(dir.File(fmt::format("{}.{:04d}.exr", from, f)), &frame).ok());
    edit(&frame);
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("{}.{:04d}.exr", to, f)), frame).ok());
  }
}

TEST(ReconstructCommand, WithoutSolverFlagsTheDefaultFollowsTheLayers) {
  testing::ScratchDir dir;
  testing::WriteMovingSequence(dir.File("m.{:04d}.exr"), 3, 10, 8, 21);
  const std::string json = dir.File("summary.json");
  auto r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --json '{}'",
                               dir.File("m.%04d.exr"),
                               dir.File("o.%04d.exr"),
                               json));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(
      r.err.find("tgpt: default configuration: --solver irls --temporal --features "
                 "--max-iter 8 --beta 2 --weights variance --variance-floor 3 (the frames "
                 "have: gradients, dt, motion both ways, albedo/N/depth, variances; lack: -)"),
      std::string::npos)
      << r.err;
  {
    std::ifstream file(json);
    const nlohmann::json j = nlohmann::json::parse(file);
    EXPECT_EQ(j["solver"], "irls");
    EXPECT_EQ(j["temporal"], true);
    EXPECT_EQ(j["features"], true);
    EXPECT_EQ(j["windows"][0]["terms"].back(), "features");
    EXPECT_EQ(j["windows"][0]["channels"][0]["iterations"], 8);
    EXPECT_EQ(j["weights"], "variance");
  }
  // It is exactly what it says: the same bytes as those flags given.
  r = RunTgpt(fmt::format(
      "reconstruct --in '{}' --out '{}' --quiet --solver irls --temporal --features --max-iter 8 "
      "--beta 2 --weights variance --variance-floor 3",
      dir.File("m.%04d.exr"),
      dir.File("e.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (int f = 0; f < 3; ++f) {
    EXPECT_EQ(testing::ReadFileBytes(dir.File(fmt::format("o.{:04d}.exr", f))),
              testing::ReadFileBytes(dir.File(fmt::format("e.{:04d}.exr", f))));
  }
  // A --max-iter and a --beta of the user's are kept.
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --max-iter 3 --beta 0.5",
                          dir.File("m.%04d.exr"),
                          dir.File("e.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--features --max-iter 3 --beta 0.5 --weights variance --variance-floor 3 "
                       "(the frames have"),
            std::string::npos)
      << r.err;
  // So are a --weights and a --variance-floor of the user's.
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --weights uniform --json '{}'",
                          dir.File("m.%04d.exr"),
                          dir.File("e.%04d.exr"),
                          json));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--features --max-iter 8 --beta 2 (the frames have"), std::string::npos)
      << r.err;
  EXPECT_EQ(nlohmann::json::parse(std::ifstream(json))["weights"], "uniform");
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --variance-floor 0.5",
                          dir.File("m.%04d.exr"),
                          dir.File("e.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--beta 2 --weights variance --variance-floor 0.5 (the frames have"),
            std::string::npos)
      << r.err;
  // The colour's variance reaches the regression (its noise ridge) with
  // uniform weights too: the same frames without it give other pixels.
  EditedCopy(dir, "m", "n", 3, [](FrameBuffers* frame) {
    for (const char* c : {"Variance.R", "Variance.G", "Variance.B"}) frame->RemoveChannel(c);
  });
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --quiet --weights uniform",
                          dir.File("m.%04d.exr"),
                          dir.File("u.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --quiet --weights uniform",
                          dir.File("n.%04d.exr"),
                          dir.File("w.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (int f = 0; f < 3; ++f) {
    FrameBuffers with, without;
    ASSERT_TRUE(ReadFrame(dir.File(fmt::format("u.{:04d}.exr", f)), &with).ok());
    ASSERT_TRUE(ReadFrame(dir.File(fmt::format("w.{:04d}.exr", f)), &without).ok());
    const auto a = with.Channel("G"), b = without.Channel("G");
    EXPECT_FALSE(std::equal(a.begin(), a.end(), b.begin())) << "frame " << f;
  }
  // A --weights variance alone gets the default's floor.
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --weights variance",
                          dir.File("m.%04d.exr"),
                          dir.File("e.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--beta 2 --weights variance --variance-floor 3 (the frames have"),
            std::string::npos)
      << r.err;
  // A NaN in the colour's variance, read only for the noise ridge (which
  // skips it), is no error with uniform weights; with variance weights it is.
  EditedCopy(dir, "m", "x", 3, [](FrameBuffers* frame) {
    frame->Channel("Variance.R")[5] = std::nanf("");
  });
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --quiet --weights uniform",
                          dir.File("x.%04d.exr"),
                          dir.File("e.%04d.exr")));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  r = RunTgpt(fmt::format(
      "reconstruct --in '{}' --out '{}' --quiet", dir.File("x.%04d.exr"), dir.File("e.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("Variance.R 1 NaN"), std::string::npos) << r.err;
  // Frames that lack a variance layer of one of their terms keep uniform weights.
  EditedCopy(dir, "m", "v", 3, [](FrameBuffers* frame) {
    for (const char* c : {"dtVariance.R", "dtVariance.G", "dtVariance.B"}) frame->RemoveChannel(c);
  });
  r = RunTgpt(fmt::format(
      "reconstruct --in '{}' --out '{}'", dir.File("v.%04d.exr"), dir.File("e.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--features --max-iter 8 --beta 2 (the frames have: gradients, dt, motion "
                       "both ways, albedo/N/depth; lack: variances)"),
            std::string::npos)
      << r.err;
  // Without the aux layers and motion: plain irls, said so; --quiet silences it.
  EditedCopy(dir, "m", "p", 3, [](FrameBuffers* frame) {
    for (const char* c : {"albedo.R", "albedo.G", "albedo.B", "backward.u", "backward.v"}) {
      frame->RemoveChannel(c);
    }
  });
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --json '{}'",
                          dir.File("p.%04d.exr"),
                          dir.File("q.%04d.exr"),
                          json));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("--solver irls (the frames have: gradients, dt, variances; lack: motion "
                       "both ways, albedo/N/depth)"),
            std::string::npos)
      << r.err;
  std::ifstream file(json);
  const nlohmann::json j = nlohmann::json::parse(file);
  EXPECT_EQ(j["temporal"], false);
  EXPECT_EQ(j["features"], false);
  r = RunTgpt(fmt::format(
      "reconstruct --in '{}' --out '{}' --quiet", dir.File("p.%04d.exr"), dir.File("q.%04d.exr")));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
}

TEST(ReconstructCommand, BadArgumentsAndOverwritingInputs) {
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 1);
  const std::string in = dir.File("in.%04d.exr");
  // A layer map is read by the run, so no output may land on it either.
  const std::string map = dir.File("map.json");
  const std::string map_text =
      R"({"color": ["R", "G", "B"], "dx": ["dx.R", "dx.G", "dx.B"], "dy": ["dy.R", "dy.G", "dy.B"]})";
  std::ofstream(map) << map_text;
  struct Case {
    std::string args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {fmt::format("--in '{}' --out '{}' --solver fft", in, dir.File("o.%04d.exr")),
       "--solver 'fft'"},
      {fmt::format("--in '{}' --out '{}' --solver cg", in, in), "refusing to overwrite an input"},
      {fmt::format("--in '{}' --out '{}' --solver cg --layers '{}'", in, map, map),
       "map.json: refusing to overwrite an input"},
      {fmt::format("--in '{}' --out '{}' --solver irls --preset L9", in, dir.File("o.%04d.exr")),
       "--preset 'L9'"},
      {fmt::format("--in '{}' --out '{}' --solver ceres --loss hubber", in, dir.File("o.%04d.exr")),
       "--loss 'hubber'"},
      {fmt::format("--in '{}' --out '{}' --solver cg --tol 2", in, dir.File("o.%04d.exr")),
       "tolerance"},
      {fmt::format("--in '{}' --out '{}' --solver cg --alpha -1", in, dir.File("o.%04d.exr")),
       "--alpha -1: must be in [0, 1e+06]"},
      // A weight whose square (times a per-pixel weight) would overflow the
      // solver's float: refused by name, not by the solver's preconditioner.
      {fmt::format("--in '{}' --out '{}' --solver cg --alpha 1e150", in, dir.File("o.%04d.exr")),
       "--alpha 1e+150: must be in [0, 1e+06]"},
      {fmt::format(
           "--in '{}' --out '{}' --solver cg --temporal --beta 2e6", in, dir.File("o.%04d.exr")),
       "--beta 2000000: must be in [0, 1e+06]"},
      {fmt::format("--in '{}' --out '{}' --solver cg --temporal --beta-zero inf",
                   in,
                   dir.File("o.%04d.exr")),
       "--beta-zero inf: must be in [0, 1e+06]"},
      {fmt::format("--in '{}' --out '{}' --solver cg --frames 1-3", in, dir.File("o.%04d.exr")),
       // The whole line: "(needed by --solver cg)" ends a missing layer's
       // error, not a missing file's.
       fmt::format("in.0002.exr: no such file (frame 2 of sequence {})\n", in)},
      {fmt::format("--in '{}' --out '{}' --solver cg --frames 3-1", in, dir.File("o.%04d.exr")),
       "descending"},
      {fmt::format("--in '{}' --out '{}' --solver dct --weights variance --variance-floor 0",
                   in,
                   dir.File("o.%04d.exr")),
       "--variance-floor"},
      {fmt::format(
           "--in '{}' --out '{}' --solver cg --memory-limit 8X", in, dir.File("o.%04d.exr")),
       "--memory-limit '8X': not a size"},
      {fmt::format("--in '{}' --solver dct", in), "--out"},
      // Checked before any frame is written, not after the work.
      {fmt::format("--in '{}' --out '{}' --solver dct --json '{}'",
                   in,
                   dir.File("o.%04d.exr"),
                   dir.File("none/s.json")),
       "s.json: folder '"},
      {fmt::format("--in '{}' --out /dev/stdout --frames 1 --solver dct --json -", in),
       "--json -: stdout is also the output '/dev/stdout'"},
      // Without solver flags the default configuration is chosen, and its
      // line is not printed before a refusal (one line in all).
      {fmt::format("--in '{}' --out '{}'", in, in), "refusing to overwrite an input"},
  };
  for (const Case& c : cases) {
    auto r = RunTgpt("reconstruct " + c.args);
    EXPECT_EQ(r.exit_code, 1) << c.args;
    EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.args << "\n" << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  std::ifstream kept(map);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(kept), {}), map_text);
  EXPECT_FALSE(std::filesystem::exists(dir.File("o.0001.exr")));
  // --json - where stdout is redirected to the output file: the report and
  // the frame would share it. To /dev/null both may go.
  const std::string tgpt = TGPT_BINARY;
  auto r = testing::RunCommand(
      fmt::format("( '{}' reconstruct --in '{}' --out '{}' --solver dct --json - > '{}' )",
                  tgpt,
                  in,
                  dir.File("same.%04d.exr"),
                  dir.File("same.0001.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--json -: stdout is also the output"), std::string::npos) << r.err;
  r = testing::RunCommand(fmt::format(
      "( '{}' reconstruct --in '{}' --out /dev/null --solver dct --json - > /dev/null )",
      tgpt,
      in));
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

TEST(ReconstructCommand, AWindowOverTheMemoryLimitIsRefusedBeforeItStarts) {
  // A small problem fits and solves its channels at once (the bit-identical
  // in-turn path is tested in solver_test); a limit below what the process
  // holds refuses the plan in one line, before any output is written.
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 1);
  const std::string base =
      fmt::format("reconstruct --in '{}' --solver cg --json -", dir.File("in.%04d.exr"));
  auto r = RunTgpt(base + fmt::format(" --out '{}'", dir.File("a.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["windows"][0]["channels_in_sequence"], false);
  EXPECT_GT(j["memory"]["window_estimate_bytes"].get<int64_t>(), 0);
  r = RunTgpt(base + fmt::format(" --out '{}' --memory-limit 1K", dir.File("b.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find("--memory-limit"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir.File("b.0001.exr")));
}

TEST(ReconstructCommand, ATemporalWindowRunsJustAboveItsAddressSpaceBudgetAndNotBelow) {
  // The default configuration (irls, temporal, features) on a 10-frame
  // window. Unconstrained, its peak resident growth stays within the
  // window's estimate (and is not far below it). Under ulimit -v just
  // above the address space it reports needing, it gives the same bytes;
  // below, the one-line error says which --window fits, and nothing is
  // written.
  testing::ScratchDir dir;
  testing::WriteMovingSequence(dir.File("in.{:04d}.exr"), 10, 160, 120, 5);
  const std::string base = fmt::format(
      "reconstruct --in '{}' --frames 0-9 --threads 2 --quiet --json -", dir.File("in.%04d.exr"));
  auto r = RunTgpt(base + fmt::format(" --out '{}'", dir.File("a.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json memory = nlohmann::json::parse(r.out)["memory"];
  const int64_t estimate = memory["window_estimate_bytes"];
  const int64_t needed = memory["address_space_needed_bytes"];
  const int64_t growth = memory["peak_resident_bytes"].get<int64_t>() -
                         memory["resident_at_open_bytes"].get<int64_t>();
  EXPECT_LE(growth, estimate);
  EXPECT_GE(growth, estimate / 2);

  r = testing::RunTgptWithAddressLimit(needed + estimate / 20,
                                       base + fmt::format(" --out '{}'", dir.File("b.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (int f = 0; f < 10; ++f) {
    const std::string a = testing::ReadFileBytes(dir.File(fmt::format("a.{:04d}.exr", f)));
    ASSERT_FALSE(a.empty());
    EXPECT_EQ(a, testing::ReadFileBytes(dir.File(fmt::format("b.{:04d}.exr", f)))) << f;
  }

  r = testing::RunTgptWithAddressLimit(needed - estimate / 2,
                                       base + fmt::format(" --out '{}'", dir.File("c.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find("ulimit -v"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--window "), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir.File("c.0000.exr")));
}

TEST(ReconstructCommand, VarianceWeightsNeedCgAndRunWithIt) {
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 1);
  const std::string base = fmt::format("reconstruct --in '{}' --out '{}' --weights variance",
                                       dir.File("in.%04d.exr"),
                                       dir.File("o.%04d.exr"));
  auto r = RunTgpt(base + " --solver dct");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("uniform weights"), std::string::npos) << r.err;
  r = RunTgpt(base + " --solver cg --json -");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["weights"], "variance");
  EXPECT_EQ(j["windows"][0]["channels"][0]["termination"], "converged");
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

// A static scene: every frame is the same image I with its own colour noise;
// dt = 0 and valid everywhere, forward = 0, gradients exact.
void WriteStaticNoisySequence(const testing::ScratchDir& dir, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.2f);
  const int w = 16, h = 12;
  for (int f = 0; f < count; ++f) {
    FrameBuffers frame(w, h);
    for (Layer l :
         {Layer::kColor, Layer::kDx, Layer::kDy, Layer::kDt, Layer::kDtValid, Layer::kForward}) {
      frame.AddLayer(l);
    }
    for (int c = 0; c < 3; ++c) {
      auto img = frame.LayerPlanes(Layer::kColor)[c];
      auto gx = frame.LayerPlanes(Layer::kDx)[c];
      auto gy = frame.LayerPlanes(Layer::kDy)[c];
      for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
          const float truth = 0.5f + 0.02f * x * (c + 1) + 0.03f * y;
          img[y * w + x] = truth + noise(rng);
          gx[y * w + x] = x + 1 < w ? 0.02f * (c + 1) : 0.0f;
          gy[y * w + x] = y + 1 < h ? 0.03f : 0.0f;
        }
      }
    }
    auto valid = frame.Channel("dt.valid");
    std::fill(valid.begin(), valid.end(), f + 1 < count ? 1.0f : 0.0f);
    ASSERT_TRUE(WriteFrame(dir.File(fmt::format("s.{:04d}.exr", f)), frame).ok());
  }
}

// Mean over pixels and channels of (X_{k+1} - X_k)^2.
double Flicker(const testing::ScratchDir& dir, const std::string& prefix, int count) {
  double sum = 0;
  int64_t n = 0;
  FrameBuffers prev, cur;
  for (int f = 0; f < count; ++f) {
    EXPECT_TRUE(ReadFrame(dir.File(fmt::format("{}.{:04d}.exr", prefix, f)), &cur).ok());
    if (f > 0) {
      for (const char* c : {"R", "G", "B"}) {
        for (size_t i = 0; i < cur.Channel(c).size(); ++i) {
          const double d = cur.Channel(c)[i] - prev.Channel(c)[i];
          sum += d * d;
          ++n;
        }
      }
    }
    prev = std::move(cur);
    cur = FrameBuffers();
  }
  return sum / double(n);
}

TEST(ReconstructCommand, TemporalWindowsReduceFlickerOnAStaticScene) {
  testing::ScratchDir dir;
  WriteStaticNoisySequence(dir, 12, 3);
  const std::string in = dir.File("s.%04d.exr");
  auto r = RunTgpt(fmt::format(
      "reconstruct --in '{}' --out '{}' --solver cg --tol 1e-6", in, dir.File("p.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunTgpt(fmt::format(
      "reconstruct --in '{}' --out '{}' --solver cg --tol 1e-6 --temporal --window 6 --step 3 "
      "--json -",
      in,
      dir.File("t.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  // 12 frames, windows of 6 every 3: [0,6) [3,9) [6,12).
  ASSERT_EQ(j["windows"].size(), 3u);
  EXPECT_EQ(j["windows"][2]["first_frame"], 6);
  EXPECT_EQ(j["outputs"].size(), 12u);
  EXPECT_EQ(j["windows"][0]["terms"].back(), "dt");
  EXPECT_EQ(j["windows"][0]["temporal_rows"], 5 * 16 * 12);
  EXPECT_EQ(j["windows"][0]["motion_compensated_rows"], 0);  // no motion, no warping
  const double per_frame = Flicker(dir, "p", 12);
  const double temporal = Flicker(dir, "t", 12);
  std::printf("flicker: per-frame %.3g, temporal %.3g, ratio %.1f\n",
              per_frame,
              temporal,
              per_frame / temporal);
  // Temporal terms tie consecutive frames together: with beta = 1 and
  // independent colour noise the frame-to-frame difference drops well below
  // the per-frame solve's (the ratio is printed; 4x is the bound).
  EXPECT_LT(temporal, per_frame / 4) << temporal << " vs " << per_frame;
}

TEST(ReconstructCommand, TemporalNeedsItsLayersAndConsecutiveFrames) {
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 3);
  auto r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal",
                               dir.File("in.%04d.exr"),
                               dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 0) << r.err;  // RandomFrame has every layer
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal --frames 1,3",
                          dir.File("in.%04d.exr"),
                          dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("consecutive frames"), std::string::npos) << r.err;
  r = RunTgpt(
      fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal --window 4 --step 5",
                  dir.File("in.%04d.exr"),
                  dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--step 5"), std::string::npos) << r.err;
  FrameBuffers frame(4, 4);
  for (Layer l : {Layer::kColor, Layer::kDx, Layer::kDy}) frame.AddLayer(l);
  ASSERT_TRUE(WriteFrame(dir.File("pt.0001.exr"), frame).ok());
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal",
                          dir.File("pt.%04d.exr"),
                          dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("missing layer 'forward'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--temporal"), std::string::npos) << r.err;
  // Motion but neither dt.valid nor backward: the mask cannot be computed.
  frame.AddLayer(Layer::kForward);
  ASSERT_TRUE(WriteFrame(dir.File("pt.0001.exr"), frame).ok());
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal",
                          dir.File("pt.%04d.exr"),
                          dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("missing layer 'backward' (temporal terms without dt.valid take their "
                       "mask from the motion)"),
            std::string::npos)
      << r.err;
  // Neither gradients nor temporal terms nor features: nothing to solve.
  FrameBuffers color(4, 4);
  color.AddLayer(Layer::kColor);
  ASSERT_TRUE(WriteFrame(dir.File("c.0001.exr"), color).ok());
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg",
                          dir.File("c.%04d.exr"),
                          dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("c.0001.exr: missing layer 'dx' (without gradients a reconstruction needs "
                       "--temporal or --features"),
            std::string::npos)
      << r.err;
  // A frame with dt after one without: the link between them takes its mask
  // from the later frame's backward motion, which it lacks.
  FrameBuffers plain(4, 4), with_dt(4, 4);
  for (Layer l : {Layer::kColor, Layer::kDx, Layer::kDy, Layer::kForward, Layer::kBackward})
    plain.AddLayer(l);
  for (Layer l :
       {Layer::kColor, Layer::kDx, Layer::kDy, Layer::kForward, Layer::kDt, Layer::kDtValid})
    with_dt.AddLayer(l);
  ASSERT_TRUE(WriteFrame(dir.File("mixed.0000.exr"), plain).ok());
  ASSERT_TRUE(WriteFrame(dir.File("mixed.0001.exr"), with_dt).ok());
  r = RunTgpt(
      fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal --window 2 --step 1",
                  dir.File("mixed.%04d.exr"),
                  dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(fmt::format("mixed.0001.exr: missing layer 'backward' ({} has no "
                                   "dt.valid, so its temporal mask comes from this frame's "
                                   "backward motion), needed by --solver cg --temporal",
                                   dir.File("mixed.0000.exr"))),
            std::string::npos)
      << r.err;
  // With it, the pair solves.
  with_dt.AddLayer(Layer::kBackward);
  ASSERT_TRUE(WriteFrame(dir.File("mixed.0001.exr"), with_dt).ok());
  r = RunTgpt(
      fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal --window 2 --step 1",
                  dir.File("mixed.%04d.exr"),
                  dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

void WriteMovingSequence(const testing::ScratchDir& dir, int count) {
  testing::WriteMovingSequence(dir.File("m.{:04d}.exr"), count, 14, 10, 90);
}

// What a cluster does: one process per window, then a blend.
TEST(ReconstructCommand, WindowsSolvedInSeparateProcessesBlendToTheSameBytes) {
  testing::ScratchDir dir;
  WriteMovingSequence(dir, 12);
  int run = 0;
  for (const std::string solver : {"cg --weights variance", "irls"}) {
    ++run;
    const std::string common =
        fmt::format("reconstruct --in '{}' --solver {} --temporal --window 6 --step 3",
                    dir.File("m.%04d.exr"),
                    solver);
    const std::string one = fmt::format("one{}", run), split = fmt::format("split{}", run);
    auto r = RunTgpt(fmt::format("{} --out '{}'", common, dir.File(one + ".%04d.exr")));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const std::string parts = dir.File("parts");
    const std::string split_out = dir.File(split + ".%04d.exr");
    for (int w : {2, 0, 1}) {
      r = RunTgpt(
          fmt::format("{} --out '{}' --parts '{}' --solve-window {}", common, split_out, parts, w));
      ASSERT_EQ(r.exit_code, 0) << r.err;
    }
    EXPECT_FALSE(
        std::filesystem::exists(dir.File(split + ".0000.exr")));  // windows write no frames
    // A requeued task rewrites the same bytes.
    const std::string w1 = testing::ReadFileBytes(parts + "/window.0001.exr");
    r = RunTgpt(
        fmt::format("{} --out '{}' --parts '{}' --solve-window 1", common, split_out, parts));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(testing::ReadFileBytes(parts + "/window.0001.exr"), w1);

    r = RunTgpt(
        fmt::format("{} --out '{}' --parts '{}' --blend --json -", common, split_out, parts));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["windows"].size(), 3u);
    EXPECT_EQ(j["outputs"].size(), 12u);
    for (int f = 0; f < 12; ++f) {
      const std::string a = testing::ReadFileBytes(dir.File(fmt::format("{}.{:04d}.exr", one, f)));
      ASSERT_FALSE(a.empty());
      EXPECT_TRUE(a == testing::ReadFileBytes(dir.File(fmt::format("{}.{:04d}.exr", split, f))))
          << solver << ": frame " << f << " differs";
    }

    // A blend with other options, or with a window missing, names the file.
    r = RunTgpt(fmt::format(
        "{} --beta 2 --out '{}' --parts '{}' --blend", common, dir.File("x.%04d.exr"), parts));
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_NE(r.err.find("window.0000.exr: solved with another configuration"), std::string::npos)
        << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    std::filesystem::remove(parts + "/window.0002.exr");
    r = RunTgpt(
        fmt::format("{} --out '{}' --parts '{}' --blend", common, dir.File("y.%04d.exr"), parts));
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_NE(r.err.find("window.0002.exr: missing"), std::string::npos) << r.err;
    // Every window is checked before a frame is written.
    EXPECT_FALSE(std::filesystem::exists(dir.File("y.0000.exr")));
    // Windows solved from other --frames: named as such, not as a channel.
    r = RunTgpt(fmt::format(
        "{} --frames 1-11 --out '{}' --parts '{}' --blend", common, dir.File("z.%04d.exr"), parts));
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_NE(r.err.find("window.0000.exr: holds other frames than window 0 (frames 1-6)"),
              std::string::npos)
        << r.err;
    std::filesystem::remove_all(parts);
  }
}

TEST(ReconstructCommand, WindowFlagsAreChecked) {
  testing::ScratchDir dir;
  WriteMovingSequence(dir, 4);
  const std::string common = fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal",
                                         dir.File("m.%04d.exr"),
                                         dir.File("o.%04d.exr"));
  auto r = RunTgpt(common + " --solve-window 0");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--solve-window needs --parts DIR"), std::string::npos) << r.err;
  r = RunTgpt(fmt::format("{} --parts '{}' --solve-window 1", common, dir.File("p")));
  EXPECT_EQ(r.exit_code, 1);  // 4 frames in one window of 10
  EXPECT_NE(r.err.find("--solve-window 1: the plan has windows 0-0"), std::string::npos) << r.err;
  r = RunTgpt(fmt::format("{} --parts '{}' --blend --solve-window 0", common, dir.File("p")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("exclude each other"), std::string::npos) << r.err;
  r = RunTgpt(fmt::format("{} --parts '{}' --blend", common, dir.File("none")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--parts '"), std::string::npos) << r.err;
  // Frames never land on window files, which a blend reads and a solve writes.
  std::filesystem::create_directories(dir.File("w"));
  const std::string onto_windows =
      fmt::format("reconstruct --in '{}' --out '{}' --solver cg --temporal --parts '{}'",
                  dir.File("m.%04d.exr"),
                  dir.File("w/window.%04d.exr"),
                  dir.File("w"));
  for (const std::string mode : {" --blend", " --solve-window 0", ""}) {
    r = RunTgpt(onto_windows + mode);
    EXPECT_EQ(r.exit_code, 1) << mode;
    EXPECT_NE(r.err.find("refusing to overwrite"), std::string::npos) << mode << ": " << r.err;
  }
}

}  // namespace
}  // namespace tgpt
