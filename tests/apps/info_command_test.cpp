#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "io/exr_io.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

using testing::RunTgpt;

TEST(InfoCommand, PrintsLayersOfALibraryFile) {
  testing::ScratchDir dir;
  const std::string path = dir.File("f.0001.exr");
  FrameBuffers frame = testing::RandomFrame(8, 4, 3);
  frame.metadata().dt_motion = std::string(kDtMotionWholePixels);
  frame.metadata().primal = std::string(kPrimalMis);
  ASSERT_TRUE(WriteFrame(path, frame).ok());
  auto r = RunTgpt(fmt::format("info '{}'", path));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("8x4, 39 channels, zip"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("layers: color dx dy dt dt.valid forward backward albedo N depth Variance"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("tgpt:spp = 16"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tgpt:dtMotion = whole pixels"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tgpt:primal = mis"), std::string::npos) << r.out;

  r = RunTgpt(fmt::format("info --json - '{}'", path));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0]["width"], 8);
  EXPECT_EQ(j[0]["layers"].size(), 15u);
  EXPECT_EQ(j[0]["attributes"]["tgpt:mode"], "gpt");
  EXPECT_EQ(j[0]["stats"].size(), 39u);
}

TEST(InfoCommand, PrintsAFileWrittenByOiiotool) {
  if (!testing::HaveProgram("oiiotool")) GTEST_SKIP() << "oiiotool is not installed";
  testing::ScratchDir dir;
  const std::string path = dir.File("o.exr");
  auto made = testing::RunCommand(fmt::format(
      "oiiotool --pattern constant:color=1,2,3 6x5 3 -d half --attrib tgpt:spp 4 -o '{}'", path));
  ASSERT_EQ(made.exit_code, 0) << made.err;
  auto r = RunTgpt(fmt::format("info '{}'", path));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("6x5, 3 channels"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("layers: color"), std::string::npos) << r.out;
}

TEST(InfoCommand, BadFilesGiveOneErrorLineEachAndExitOne) {
  testing::ScratchDir dir;
  const std::string good = dir.File("good.exr");
  ASSERT_TRUE(WriteFrame(good, testing::RandomFrame(4, 4, 1)).ok());
  auto r = RunTgpt(fmt::format("info '{}' '{}'", good, dir.File("missing.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err, fmt::format("tgpt: error: {}: no such file\n", dir.File("missing.exr")));
  EXPECT_NE(r.out.find("good.exr"), std::string::npos);
}

TEST(Cli, JsonSummariesAreUtf8WhereAPathOrAnAttributeIsNot) {
  // Paths are bytes, and another tool may write Latin-1 attributes. The
  // --json text is UTF-8 with such bytes replaced by U+FFFD; it used to fail
  // the command, after its work, as an internal error.
  testing::ScratchDir dir;
  const std::string folder = dir.File("caf\xe9");
  ASSERT_TRUE(std::filesystem::create_directory(folder));
  const std::string path = folder + "/f.0000.exr";
  FrameBuffers frame = testing::RandomFrame(8, 4, 1);
  frame.metadata().scene = std::string("sc\xe8ne.json");
  ASSERT_TRUE(WriteFrame(path, frame).ok());
  auto r = RunTgpt(fmt::format("info --json - '{}'", path));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j[0]["attributes"]["tgpt:scene"], "sc\xef\xbf\xbdne.json");
  EXPECT_EQ(j[0]["file"], dir.File("caf\xef\xbf\xbd") + "/f.0000.exr");
  const std::string summary = dir.File("m.json");
  r = RunTgpt(fmt::format("metrics --ref '{0}' --test '{0}' --json '{1}' --quiet", path, summary));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = nlohmann::json::parse(testing::ReadFileBytes(summary));
  EXPECT_EQ(j["mean"]["relMSE"], 0.0);
  EXPECT_EQ(j["test"], dir.File("caf\xef\xbf\xbd") + "/f.0000.exr");
}

TEST(Cli, NoCommandWritesItsJsonOrOutputsOverAnInput) {
  // --json is an output like --out: over an input it is refused, in one
  // line, before anything is written, and the input keeps its bytes.
  testing::ScratchDir dir;
  const std::string frame = dir.File("f.0000.exr");
  ASSERT_TRUE(WriteFrame(frame, testing::RandomFrame(8, 4, 1)).ok());
  const std::string frame_bytes = testing::ReadFileBytes(frame);
  const std::string scene = dir.File("s.0001.json");
  const std::string scene_bytes =
      testing::ReadFileBytes(std::string(TGPT_SOURCE_DIR) + "/data/scenes/cornell.json");
  std::ofstream(scene, std::ios::binary) << scene_bytes;
  // A scene with a mesh: the files it reads are inputs too.
  nlohmann::json with_mesh = nlohmann::json::parse(scene_bytes);
  with_mesh["objects"].push_back({{"shape", "mesh"},
                                  {"file", "m.0000.obj"},
                                  {"material", with_mesh["materials"].begin().key()}});
  std::ofstream(dir.File("mesh.json")) << with_mesh.dump();
  const std::string mesh = dir.File("m.0000.obj");
  const std::string mesh_bytes = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  std::ofstream(mesh, std::ios::binary) << mesh_bytes;
  const std::string pattern = dir.File("f.%04d.exr");
  // A layer map is an input of the commands that read it.
  const std::string map = dir.File("map.json");
  const std::string map_text = R"({"color": ["R", "G", "B"]})";
  std::ofstream(map) << map_text;
  // A farm job's tasks would write its outputs long after farm returns.
  std::filesystem::create_directories(dir.File("job/reconstructed"));
  std::filesystem::copy_file(frame, dir.File("job/reconstructed/f.0000.exr"));
  const std::vector<std::string> commands = {
      fmt::format("info '{}' --json '{}'", frame, frame),
      fmt::format("info '{}' --layers '{}' --json '{}'", frame, map, map),
      fmt::format(
          "farm --in '{}' --job '{}' --solver dct --video '{}'", pattern, dir.File("j1"), frame),
      fmt::format("farm --in '{}' --job '{}' --solver dct",
                  dir.File("job/reconstructed/f.%04d.exr"),
                  dir.File("job")),
      fmt::format("metrics --ref '{}' --test '{}' --json '{}'", frame, frame, frame),
      fmt::format("video --in '{}' --out '{}'", pattern, frame),
      fmt::format("reconstruct --in '{}' --out '{}' --solver dct --json '{}'",
                  pattern,
                  dir.File("o.%04d.exr"),
                  frame),
      // Every frame's output, not just the first one's.
      fmt::format("render '{}' --frames 0-1 --spp 1 --width 8 --height 8 --out '{}'",
                  scene,
                  dir.File("s.%04d.json")),
      fmt::format("render '{}' --frames 0 --spp 1 --width 8 --height 8 --out '{}' --json '{}'",
                  scene,
                  dir.File("r.%04d.exr"),
                  scene),
      fmt::format("render '{}' --frames 0 --spp 1 --width 8 --height 8 --out '{}'",
                  dir.File("mesh.json"),
                  dir.File("m.%04d.obj")),
  };
  for (const std::string& c : commands) {
    auto r = RunTgpt(c);
    EXPECT_EQ(r.exit_code, 1) << c;
    EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << c << "\n" << r.err;
    EXPECT_NE(r.err.find("refusing to overwrite an input"), std::string::npos) << c << "\n"
                                                                               << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  EXPECT_EQ(testing::ReadFileBytes(frame), frame_bytes);
  EXPECT_EQ(testing::ReadFileBytes(scene), scene_bytes);
  EXPECT_EQ(testing::ReadFileBytes(mesh), mesh_bytes);
  EXPECT_EQ(testing::ReadFileBytes(map), map_text);
  EXPECT_FALSE(std::filesystem::exists(dir.File("j1")));
  // --json on one of the command's own outputs is refused too.
  auto r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --solver dct --json '{}'",
                               pattern,
                               dir.File("o.%04d.exr"),
                               dir.File("o.0000.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("also one of the command's outputs"), std::string::npos) << r.err;
}

TEST(Cli, AFileIsWrittenOnlyUnderItsFormatsName) {
  // Frames are OpenEXR and videos MP4 whatever the name, so another name
  // (x.%04d.jpg, o.txt) is refused before any work, in one line naming the
  // file; the extension's case does not matter, and a device has none.
  // The inputs of the refused commands would fail only in the work (a
  // vertex beyond float once placed, a NaN once read), so the name's error
  // shows that it came first.
  testing::ScratchDir dir;
  ASSERT_TRUE(WriteFrame(dir.File("f.0000.exr"), testing::RandomFrame(8, 4, 1)).ok());
  FrameBuffers nan_frame = testing::RandomFrame(8, 4, 2);
  nan_frame.Channel("R")[3] = std::nanf("");
  ASSERT_TRUE(WriteFrame(dir.File("n.0000.exr"), nan_frame).ok());
  testing::WriteFarScene(dir, "far.json");
  const std::string scene = std::string(TGPT_SOURCE_DIR) + "/data/scenes/cornell.json";
  const std::string render =
      fmt::format("render '{}' --frames 0 --spp 1 --width 8 --height 8 --out ", scene);
  const std::string pattern = dir.File("f.%04d.exr");
  const std::vector<std::pair<std::string, std::string>> refused = {
      {fmt::format("render '{}' --spp 1 --out '{}'", dir.File("far.json"), dir.File("x.%04d.jpg")),
       dir.File("x.0000.jpg") + ": written as OpenEXR"},
      {fmt::format("reconstruct --in '{}' --out '{}' --solver dct",
                   dir.File("n.%04d.exr"),
                   dir.File("o.png")),
       dir.File("o.png") + ": written as OpenEXR, so the name must end in .exr"},
      // A blend writes frames too (its window files, missing here, are
      // read only after the check).
      {fmt::format("reconstruct --in '{}' --out '{}' --solver dct --temporal --parts '{}' --blend",
                   pattern,
                   dir.File("b.%04d.EXR.png"),
                   dir.path().string()),
       dir.File("b.0000.EXR.png") + ": written as OpenEXR"},
      {fmt::format("video --in '{}' --out '{}'", pattern, dir.File("v.txt")),
       dir.File("v.txt") + ": written as H.264 MP4, so the name must end in .mp4 or .m4v"},
      {fmt::format("farm --in '{}' --job '{}' --solver dct --video '{}'",
                   pattern,
                   dir.File("job"),
                   dir.File("v.mkv")),
       dir.File("v.mkv") + ": written as H.264 MP4"},
  };
  for (const auto& [command, expected] : refused) {
    auto r = RunTgpt(command);
    EXPECT_EQ(r.exit_code, 1) << command;
    EXPECT_EQ(r.err.rfind("tgpt: error: " + expected, 0), 0u) << command << "\n" << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  for (const char* name : {"x.0000.jpg", "o.png", "v.txt", "job", "v.mkv"})
    EXPECT_FALSE(std::filesystem::exists(dir.File(name))) << name;
  for (const std::string& command :
       {render + dir.File("X.%04d.EXR"),
        render + "/dev/null",
        fmt::format("video --in '{}' --out '{}' --quiet", pattern, dir.File("v.M4V"))}) {
    auto r = RunTgpt(command);
    EXPECT_EQ(r.exit_code, 0) << command << "\n" << r.err;
  }
  EXPECT_TRUE(std::filesystem::is_regular_file(dir.File("X.0000.EXR")));
  EXPECT_TRUE(std::filesystem::is_regular_file(dir.File("v.M4V")));
}

TEST(Cli, AnEmptyValueIsRefusedByName) {
  // An empty value means "not given" to the commands (--frames: all of
  // them, --json: no report), so `--frames "$UNSET"` would silently do the
  // default; it is refused, naming the option, and nothing is written.
  testing::ScratchDir dir;
  ASSERT_TRUE(WriteFrame(dir.File("f.0000.exr"), testing::RandomFrame(8, 4, 1)).ok());
  const std::string scene = std::string(TGPT_SOURCE_DIR) + "/data/scenes/cornell.json";
  const std::string pattern = dir.File("f.%04d.exr");
  const std::vector<std::pair<std::string, std::string>> refused = {
      {fmt::format("render '{}' --frames '' --spp 1 --width 8 --height 8 --out '{}'",
                   scene,
                   dir.File("r.%04d.exr")),
       "--frames"},
      {fmt::format("render '{}' --frames 0 --spp 1 --width 8 --height 8 --out '{}' --json ''",
                   scene,
                   dir.File("r.%04d.exr")),
       "--json"},
      {fmt::format("render '' --out '{}'", dir.File("r.%04d.exr")), "scene"},
      {fmt::format("reconstruct --in '{}' --out '{}' --layers ''", pattern, dir.File("o.%04d.exr")),
       "--layers"},
      {fmt::format("video --in '{}' --out '{}' --labels ''", pattern, dir.File("v.mp4")),
       "--labels"},
      // One empty name among several.
      {fmt::format("info '{}' ''", dir.File("f.0000.exr")), "files"},
  };
  for (const auto& [command, option] : refused) {
    auto r = RunTgpt(command);
    EXPECT_EQ(r.exit_code, 1) << command;
    EXPECT_EQ(r.err, "tgpt: error: " + option + ": empty value\n") << command;
  }
  // A flag given an empty value is the flag (CLI11 holds it as "true").
  auto r = RunTgpt(fmt::format("info '{}' --no-stats=", dir.File("f.0000.exr")));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.find("channel "), std::string::npos) << r.out;  // no stats table
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                          std::filesystem::directory_iterator()),
            1);  // f.0000.exr alone
}

TEST(Cli, AReportThatCannotReachStdoutIsAnError) {
  // A command whose stdout is full or closed did not deliver what it was
  // asked for: exit 1 and one line, as when --json names a full file.
  testing::ScratchDir dir;
  const std::string frame = dir.File("f.0000.exr");
  ASSERT_TRUE(WriteFrame(frame, testing::RandomFrame(8, 4, 1)).ok());
  const std::vector<std::pair<std::string, std::string>> cases = {
      {fmt::format("info '{}' --json - > /dev/full", frame), "--json -: cannot write to stdout"},
      {fmt::format("info '{}' > /dev/full", frame), "stdout: cannot write"},
      {fmt::format("info '{}' >&-", frame), "stdout: cannot write"},
      {fmt::format("metrics --ref '{}' --test '{}' > /dev/full", frame, frame),
       "stdout: cannot write"},
      {"--help > /dev/full", "stdout: cannot write"},
  };
  for (const auto& [args, expected] : cases) {
    // In a subshell, so that RunCommand's own redirections do not replace
    // the case's.
    const auto r = testing::RunCommand(fmt::format("( '{}' {} )", TGPT_BINARY, args));
    EXPECT_EQ(r.exit_code, 1) << args;
    EXPECT_NE(r.err.find("tgpt: error: " + expected), std::string::npos) << args << "\n" << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << "\n" << r.err;
  }
}

TEST(Cli, MetricsRefuseNonFinitePixels) {
  // A NaN score reads as a measurement; the file and the counts are named.
  testing::ScratchDir dir;
  FrameBuffers frame = testing::RandomFrame(8, 4, 1);
  ASSERT_TRUE(WriteFrame(dir.File("r.0000.exr"), frame).ok());
  frame.Channel("B")[3] = std::nanf("");
  frame.Channel("R")[1] = -INFINITY;
  ASSERT_TRUE(WriteFrame(dir.File("t.0000.exr"), frame).ok());
  for (const auto& [ref, test] : {std::pair{"r", "t"}, {"t", "r"}}) {
    const auto r = RunTgpt(fmt::format("metrics --ref '{}' --test '{}'",
                                       dir.File(std::string(ref) + ".0000.exr"),
                                       dir.File(std::string(test) + ".0000.exr")));
    EXPECT_EQ(r.exit_code, 1);
    // The damaged file, whether it is the reference or the test.
    EXPECT_NE(r.err.find("t.0000.exr: 2 non-finite values (R 0 NaN 1 Inf, B 1 NaN 0 Inf)"),
              std::string::npos)
        << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(r.out, "");
  }
  // The reference's variance only sets the noise floor, which skips a NaN.
  FrameBuffers ref = testing::RandomFrame(8, 4, 1);
  for (const char* c : {"Variance.R", "Variance.G", "Variance.B"}) {
    std::span<float> v = ref.AddChannel(c);
    std::fill(v.begin(), v.end(), 0.01f);
  }
  ref.Channel("Variance.G")[5] = std::nanf("");
  ref.Channel("Variance.B")[6] = INFINITY;
  ASSERT_TRUE(WriteFrame(dir.File("v.0000.exr"), ref).ok());
  const auto r = RunTgpt(fmt::format(
      "metrics --ref '{}' --test '{}' --json -", dir.File("v.0000.exr"), dir.File("r.0000.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // (A NaN floor would be written as null.)
  EXPECT_TRUE(nlohmann::json::parse(r.out)["mean"]["relMSE_reference_floor"].is_number()) << r.out;
}

TEST(Cli, MetricsRefuseOneTestFileAgainstAReferenceSequence) {
  // One file takes no --frames, so it would be scored against the
  // reference's frame 0 whatever frame it is; a single reference is a still,
  // scored against every test frame.
  testing::ScratchDir dir;
  for (int f : {0, 1}) {
    ASSERT_TRUE(
        WriteFrame(dir.File(fmt::format("r.{:04d}.exr", f)), testing::RandomFrame(8, 4, f)).ok());
  }
  auto r = RunTgpt(fmt::format(
      "metrics --ref '{}' --test '{}'", dir.File("r.%04d.exr"), dir.File("r.0001.exr")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("r.0001.exr: one file, and --ref '"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  r = RunTgpt(fmt::format("metrics --ref '{}' --test '{}' --json - --quiet",
                          dir.File("r.0001.exr"),
                          dir.File("r.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["frames"].size(), 2u);
  EXPECT_GT(j["frames"][0]["relMSE"].get<double>(), 0);
  EXPECT_EQ(j["frames"][1]["relMSE"].get<double>(), 0);  // the still itself
}

TEST(Cli, ThreadsBeyondTheCoresAreHeldToThem) {
  // OpenEXR starts every thread it is given: --threads 100000 would need
  // far more address space for their stacks than this limit allows.
  testing::ScratchDir dir;
  ASSERT_TRUE(WriteFrame(dir.File("f.0000.exr"), testing::RandomFrame(8, 4, 1)).ok());
  const std::string args = fmt::format("reconstruct --in '{}' --out '{}' --solver dct --quiet",
                                       dir.File("f.%04d.exr"),
                                       dir.File("o.%04d.exr"));
  auto r = RunTgpt(args + " --json -");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // What the run needs, and 1 GiB more: 100000 stacks would take far more.
  const int64_t needed = nlohmann::json::parse(r.out)["memory"]["address_space_needed_bytes"];
  r = testing::RunTgptWithAddressLimit(needed + (int64_t(1) << 30), args + " --threads 100000");
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

TEST(Cli, HelpAndBadArguments) {
  auto r = RunTgpt("--help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("info"), std::string::npos);
  r = RunTgpt("info --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("--json"), std::string::npos) << r.out;
  r = RunTgpt("frobnicate");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << r.err;
  r = RunTgpt("");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << r.err;
  r = RunTgpt("info");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

}  // namespace
}  // namespace tgpt
