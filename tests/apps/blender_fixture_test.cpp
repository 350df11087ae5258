// The committed Cycles fixture (tests/data/blender, scripts/blender_fixture.py):
// another renderer's frames, with no gradients, reconstructed end to end by
// the CLI, against the 4096-spp reference. The bounds are issue 18's; the
// measured values are in docs/reconstruction.md ("Frames without gradients").
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/test_util.h"

namespace tgpt {
namespace {

using testing::RunTgpt;

const std::string kFixture = std::string(TGPT_SOURCE_DIR) + "/tests/data/blender";

nlohmann::json Metrics(const testing::ScratchDir& dir, const std::string& test) {
  const std::string json = dir.File("metrics.json");
  auto r =
      RunTgpt(fmt::format("metrics --ref '{}/reference/frame_####.exr' --test '{}' --json "
                          "'{}' --quiet",
                          kFixture,
                          test,
                          json));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(json);
  return nlohmann::json::parse(in)["mean"];
}

nlohmann::json Reconstruct(const testing::ScratchDir& dir,
                           const std::string& name,
                           const std::string& flags) {
  const std::string out = dir.File(name + ".####.exr");
  auto r = RunTgpt(fmt::format(
      "reconstruct --in '{}/noisy/frame_####.exr' --out '{}' {} --quiet", kFixture, out, flags));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return Metrics(dir, out);
}

TEST(BlenderFixture, TemporalTermsHalveTheFlickerAndTheDefaultHalvesTheError) {
  testing::ScratchDir dir;
  const nlohmann::json raw = Metrics(dir, kFixture + "/noisy/frame_####.exr");
  const double raw_rel = raw["relMSE"], raw_flicker = raw["temporal_relMSE"];
  // Temporal terms only (target 0 along Cycles' Vector pass): flicker down
  // at least 2x, relMSE no worse.
  const nlohmann::json temporal = Reconstruct(dir, "t", "--solver irls --temporal");
  EXPECT_LE(temporal["temporal_relMSE"].get<double>(), raw_flicker / 2) << temporal.dump();
  EXPECT_LE(temporal["relMSE"].get<double>(), raw_rel) << temporal.dump();
  // The default: irls --temporal --features with the Denoising passes.
  const nlohmann::json best = Reconstruct(dir, "d", "");
  EXPECT_LE(best["relMSE"].get<double>(), raw_rel / 2) << best.dump();
  EXPECT_LE(best["temporal_relMSE"].get<double>(), raw_flicker / 2) << best.dump();
}

TEST(BlenderFixture, InfoShowsHowTheFileIsRead) {
  auto r = RunTgpt(fmt::format("info --no-stats '{}/noisy/frame_0003.exr'", kFixture));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("read as: Blender/Cycles multilayer (view layer 'ViewLayer')"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("forward <- -ViewLayer.Vector.Z, ViewLayer.Vector.W"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("albedo <- ViewLayer.Denoising Albedo.R"), std::string::npos) << r.out;
}

TEST(BlenderFixture, VideoAndFarmReadTheFramesAsTheyAre) {
  testing::ScratchDir dir;
  if (testing::HaveProgram("ffmpeg")) {
    auto r = RunTgpt(fmt::format(
        "video --in '{}/noisy/frame_####.exr' --out '{}' --quiet", kFixture, dir.File("v.mp4")));
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(std::filesystem::exists(dir.File("v.mp4")));
  }
  // A farm job over the Cycles frames: the window tasks read them the same way.
  auto r = RunTgpt(fmt::format(
      "farm --in '{}/noisy/frame_####.exr' --job '{}' --temporal --layers blender:ViewLayer",
      kFixture,
      dir.File("job")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string text = testing::ReadFileBytes(dir.File("job/window.sbatch"));
  EXPECT_NE(text.find("--layers 'blender:ViewLayer'"), std::string::npos) << text;
  // The farm checks each frame's layers as a window would, before any job:
  // per-frame cg on frames without gradients has nothing to solve.
  r = RunTgpt(fmt::format(
      "farm --in '{}/noisy/frame_####.exr' --job '{}' --solver cg", kFixture, dir.File("job2")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("frame_0001.exr: missing layer 'dx' (without gradients"), std::string::npos)
      << r.err;
  // A relative JSON layer map is passed to the tasks as an absolute path.
  {
    std::ofstream(dir.File("map.json")) << R"({"color": ["ViewLayer.Combined.R",
        "ViewLayer.Combined.G", "ViewLayer.Combined.B"], "vector": ["ViewLayer.Vector.X",
        "ViewLayer.Vector.Y", "ViewLayer.Vector.Z", "ViewLayer.Vector.W"]})";
  }
  r = testing::RunCommand(fmt::format(
      "cd '{}' && '{}' farm --in '{}/noisy/frame_####.exr' --job job3 --temporal --layers map.json",
      dir.path().string(),
      TGPT_BINARY,
      kFixture));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string text3 = testing::ReadFileBytes(dir.File("job3/window.sbatch"));
  EXPECT_NE(text3.find(fmt::format("--layers '{}'", dir.File("map.json"))), std::string::npos)
      << text3;
}

}  // namespace
}  // namespace tgpt
