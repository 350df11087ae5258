#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "io/exr_io.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

using testing::RunTgpt;

// Frames whose colour and gradients are consistent: the reconstruction is C.
void WriteConsistentFrames(const testing::ScratchDir& dir, int count) {
  for (int f = 1; f <= count; ++f) {
    FrameBuffers frame = testing::RandomFrame(12, 9, uint32_t(f));
    for (int c = 0; c < 3; ++c) {
      std::span<float> img = frame.LayerPlanes(Layer::kColor)[c];
      std::span<float> gx = frame.LayerPlanes(Layer::kDx)[c];
      std::span<float> gy = frame.LayerPlanes(Layer::kDy)[c];
      for (int y = 0; y < 9; ++y) {
        for (int x = 0; x < 12; ++x) {
          const int i = y * 12 + x;
          gx[i] = x + 1 < 12 ? img[i + 1] - img[i] : 0.0f;
          gy[i] = y + 1 < 9 ? img[i + 12] - img[i] : 0.0f;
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
    auto r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver {} --json '{}' --tol 1e-6",
                                 dir.File("in.%04d.exr"), dir.File("out.####.exr"), solver, json));
    ASSERT_EQ(r.exit_code, 0) << solver << ": " << r.err;
    EXPECT_TRUE(r.err.empty()) << r.err;  // no progress bar without a TTY
    for (int f = 1; f <= 2; ++f) {
      FrameBuffers in, out;
      ASSERT_TRUE(ReadFrame(dir.File(fmt::format("in.{:04d}.exr", f)), &in).ok());
      ASSERT_TRUE(ReadFrame(dir.File(fmt::format("out.{:04d}.exr", f)), &out).ok());
      for (const char* c : {"R", "G", "B"}) {
        for (size_t i = 0; i < in.Channel(c).size(); ++i) {
          ASSERT_NEAR(out.Channel(c)[i], in.Channel(c)[i], 1e-3 * (1 + std::abs(in.Channel(c)[i]))) << solver;
        }
      }
      // Aux and motion layers pass through; the gradients do not.
      EXPECT_TRUE(out.HasLayer(Layer::kAlbedo));
      EXPECT_TRUE(out.HasLayer(Layer::kForward));
      EXPECT_FALSE(out.HasLayer(Layer::kDx));
      EXPECT_EQ(0, std::memcmp(out.Channel("N.Y").data(), in.Channel("N.Y").data(), 12 * 9 * sizeof(float)));
      EXPECT_EQ(out.metadata().frame, in.metadata().frame);
    }
    std::ifstream js(json);
    const nlohmann::json j = nlohmann::json::parse(js);
    ASSERT_EQ(j["frames"].size(), 2u);
    EXPECT_EQ(j["frames"][0]["channels"].size(), 3u);
    EXPECT_EQ(j["frames"][1]["frame"], 2);
    EXPECT_FALSE(j["frames"][0]["channels"][0]["termination"].get<std::string>().empty());
    if (solver.rfind("ceres", 0) == 0) {
      EXPECT_NE(j["frames"][0]["channels"][0]["full_report"].get<std::string>().find("Solver Summary"),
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
  auto r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver cg", dir.File("pt.%04d.exr"),
                               dir.File("o.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("missing layer 'dy' (channels dy.R dy.G dy.B) (needed by --solver cg)"), std::string::npos)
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
  const std::string args = fmt::format("reconstruct --in '{}' --out '{}' --solver dct", dir.File("n.%04d.exr"),
                                       dir.File("o.%04d.exr"));
  auto r = RunTgpt(args);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("3 non-finite values (G 1 NaN 0 Inf, dx.B 0 NaN 2 Inf)"), std::string::npos) << r.err;
  r = RunTgpt(args + " --sanitize");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("set 3 non-finite values to 0"), std::string::npos) << r.err;
  FrameBuffers out;
  ASSERT_TRUE(ReadFrame(dir.File("o.0001.exr"), &out).ok());
  for (float v : out.Channel("G")) EXPECT_TRUE(std::isfinite(v));
}

TEST(ReconstructCommand, BadArgumentsAndOverwritingInputs) {
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 1);
  const std::string in = dir.File("in.%04d.exr");
  struct Case {
    std::string args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {fmt::format("--in '{}' --out '{}' --solver fft", in, dir.File("o.%04d.exr")), "--solver 'fft'"},
      {fmt::format("--in '{}' --out '{}' --solver cg", in, in), "refusing to overwrite an input"},
      {fmt::format("--in '{}' --out '{}' --solver irls --preset L9", in, dir.File("o.%04d.exr")), "--preset 'L9'"},
      {fmt::format("--in '{}' --out '{}' --solver ceres --loss hubber", in, dir.File("o.%04d.exr")), "--loss 'hubber'"},
      {fmt::format("--in '{}' --out '{}' --solver cg --tol 2", in, dir.File("o.%04d.exr")), "tolerance"},
      {fmt::format("--in '{}' --out '{}' --solver cg --alpha -1", in, dir.File("o.%04d.exr")), "--alpha"},
      {fmt::format("--in '{}' --out '{}' --solver cg --frames 1-3", in, dir.File("o.%04d.exr")), "in.0002.exr: no such file"},
      {fmt::format("--in '{}' --out '{}' --solver cg --frames 3-1", in, dir.File("o.%04d.exr")), "descending"},
      {fmt::format("--in '{}' --out '{}' --solver dct --weights variance --variance-floor 0", in, dir.File("o.%04d.exr")), "--variance-floor"},
      {fmt::format("--in '{}' --solver dct", in), "--out"},
  };
  for (const Case& c : cases) {
    auto r = RunTgpt("reconstruct " + c.args);
    EXPECT_EQ(r.exit_code, 1) << c.args;
    EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.args << "\n" << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
}

TEST(ReconstructCommand, VarianceWeightsNeedCgAndRunWithIt) {
  testing::ScratchDir dir;
  WriteConsistentFrames(dir, 1);
  const std::string base = fmt::format("reconstruct --in '{}' --out '{}' --weights variance", dir.File("in.%04d.exr"),
                                       dir.File("o.%04d.exr"));
  auto r = RunTgpt(base + " --solver dct");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("uniform weights"), std::string::npos) << r.err;
  r = RunTgpt(base + " --solver cg --json -");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["weights"], "variance");
  EXPECT_EQ(j["frames"][0]["channels"][0]["termination"], "converged");
}

}  // namespace
}  // namespace tgpt
