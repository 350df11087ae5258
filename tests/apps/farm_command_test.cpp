// tgpt farm: the job graph it writes, run by a stand-in sbatch that executes
// each job at once (arrays task by task), gives the very bytes of one
// machine's tgpt render + tgpt reconstruct --temporal; windows wait for
// exactly the render tasks of their frames; a rerun task rewrites the same
// bytes; bad input is a one-line error. (A real Slurm cluster is the next
// step: scripts/slurm-local.sh is not written yet.)
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include "tests/test_util.h"

namespace tgpt {
namespace {

namespace fs = std::filesystem;
using testing::RunCommand;
using testing::RunTgpt;

// The Cornell box at 40 x 30 pixels.
std::string SmallScene(const testing::ScratchDir& dir) {
  std::string json =
      testing::ReadFileBytes(std::string(TGPT_SOURCE_DIR) + "/data/scenes/cornell.json");
  json = std::regex_replace(
      json, std::regex(R"("width": 256, "height": 256)"), R"("width": 40, "height": 30)");
  const std::string path = dir.File("cornell_small.json");
  std::ofstream(path) << json;
  return path;
}

// A stand-in for sbatch: logs its arguments, runs the script now (an array
// task by task, with SLURM_ARRAY_TASK_ID), prints a job id.
void WriteFakeSbatch(const testing::ScratchDir& dir) {
  fs::create_directories(dir.File("bin"));
  const std::string path = dir.File("bin/sbatch");
  std::ofstream(path) << R"(#!/bin/bash
set -euo pipefail
echo "$*" >> "$FAKE_SBATCH_LOG"
args=()
for a in "$@"; do case "$a" in --parsable|--dependency=*) ;; *) args+=("$a");; esac; done
script="${args[0]}"
n=$(cat "$FAKE_SBATCH_LOG" | wc -l); id=$((100 + n))
array=$(sed -n '/^[^#]/q; s/^#SBATCH --array=//p' "$script")  # as Slurm: directives before the first command
if [ -n "$array" ]; then
  for t in $(seq "${array%-*}" "${array#*-}"); do SLURM_ARRAY_TASK_ID=$t bash "$script" "${args[@]:1}" >/dev/null; done
else
  bash "$script" "${args[@]:1}" >/dev/null
fi
echo "$id"
)";
  fs::permissions(path, fs::perms::owner_all);
}

// One machine's tgpt render (gpt, 2 spp, 8 aux spp, seed 1, and `render`)
// and tgpt reconstruct of `frames` into DIR/one/f.%04d.exr and DIR/one/r.%04d.exr.
void RenderAndReconstructOnOneMachine(const testing::ScratchDir& dir,
                                      const std::string& scene,
                                      const std::string& frames,
                                      const std::string& recon,
                                      const std::string& render = "") {
  fs::create_directories(dir.File("one"));
  auto r =
      RunTgpt(fmt::format("render '{}' --frames {} --mode gpt --spp 2 --aux-spp 8 --seed 1 {} "
                          "--out '{}' --quiet",
                          scene,
                          frames,
                          render,
                          dir.File("one/f.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' {} --quiet",
                          dir.File("one/f.%04d.exr"),
                          dir.File("one/r.%04d.exr"),
                          recon));
  ASSERT_EQ(r.exit_code, 0) << r.err;
}

// Frames 0..n-1 of DIR/one/ (RenderAndReconstructOnOneMachine) against the
// farm job DIR/job's rendered and reconstructed frames, byte for byte.
void ExpectTheBytesOfOneMachine(const testing::ScratchDir& dir, int n) {
  for (int f = 0; f < n; ++f) {
    const std::string one = testing::ReadFileBytes(dir.File(fmt::format("one/f.{:04d}.exr", f)));
    ASSERT_FALSE(one.empty());
    EXPECT_TRUE(one == testing::ReadFileBytes(dir.File(fmt::format("job/frames/f.{:04d}.exr", f))))
        << "render " << f;
    EXPECT_TRUE(testing::ReadFileBytes(dir.File(fmt::format("one/r.{:04d}.exr", f))) ==
                testing::ReadFileBytes(dir.File(fmt::format("job/reconstructed/f.{:04d}.exr", f))))
        << "reconstruction " << f;
  }
}

TEST(FarmCommand, TheJobGraphGivesTheBytesOfOneMachine) {
  testing::ScratchDir dir;
  const std::string scene = SmallScene(dir);
  WriteFakeSbatch(dir);
  const std::string recon = "--solver cg --temporal --features --window 4 --step 2";
  RenderAndReconstructOnOneMachine(dir, scene, "0-5", recon);
  testing::CommandResult r;
  // The farm: 3 render tasks of 2 frames, windows [0,4) and [2,6), a blend.
  const std::string log = dir.File("sbatch.log");
  r = RunCommand(
      fmt::format("PATH='{}':\"$PATH\" FAKE_SBATCH_LOG='{}' '{}' farm '{}' --job '{}' --frames 0-5 "
                  "--chunk 2 --spp 2 --aux-spp 8 --seed 1 {} --submit",
                  dir.File("bin"),
                  log,
                  TGPT_BINARY,
                  scene,
                  dir.File("job"),
                  recon));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("3 render tasks of up to 2 frames, 2 windows"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("blend "), std::string::npos) << r.out;
  ExpectTheBytesOfOneMachine(dir, 6);
  // Each window waits for exactly the render tasks of its frames.
  const std::string calls = testing::ReadFileBytes(log);
  EXPECT_NE(calls.find("--dependency=afterok:101_0:101_1 window.sbatch 0"), std::string::npos)
      << calls;
  EXPECT_NE(calls.find("--dependency=afterok:101_1:101_2 window.sbatch 1"), std::string::npos)
      << calls;
  EXPECT_NE(calls.find("--dependency=afterok:102:103 blend.sbatch"), std::string::npos) << calls;
  // A requeued window and blend rewrite the same bytes.
  const std::string window1 = testing::ReadFileBytes(dir.File("job/parts/window.0001.exr"));
  const std::string frame3 = testing::ReadFileBytes(dir.File("job/reconstructed/f.0003.exr"));
  r = RunCommand(fmt::format(
      "bash '{}' 1 && bash '{}'", dir.File("job/window.sbatch"), dir.File("job/blend.sbatch")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(window1 == testing::ReadFileBytes(dir.File("job/parts/window.0001.exr")));
  EXPECT_TRUE(frame3 == testing::ReadFileBytes(dir.File("job/reconstructed/f.0003.exr")));
  // From the rendered sequence instead of the scene: no render jobs, the
  // same frames, and the blend job also writes the video.
  r = RunCommand(
      fmt::format("PATH='{}':\"$PATH\" FAKE_SBATCH_LOG='{}' '{}' farm --in '{}' --job '{}' "
                  "--frames 0-5 {} --video '{}' --submit",
                  dir.File("bin"),
                  dir.File("sbatch2.log"),
                  TGPT_BINARY,
                  dir.File("job/frames/f.%04d.exr"),
                  dir.File("job3"),
                  recon,
                  dir.File("job3/out.mp4")));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("0 render tasks"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir.File("job3/render.sbatch")));
  for (int f = 0; f < 6; ++f) {
    EXPECT_TRUE(testing::ReadFileBytes(dir.File(fmt::format("one/r.{:04d}.exr", f))) ==
                testing::ReadFileBytes(dir.File(fmt::format("job3/reconstructed/f.{:04d}.exr", f))))
        << "reconstruction from --in, frame " << f;
  }
  if (testing::HaveProgram("ffmpeg")) {
    EXPECT_GT(fs::file_size(dir.File("job3/out.mp4")), 0u);
  }
  EXPECT_EQ(testing::ReadFileBytes(dir.File("sbatch2.log")).find("render.sbatch"),
            std::string::npos);
  // Slurm's options reach every script.
  r = RunTgpt(fmt::format(
      "farm '{}' --job '{}' --frames 0-5 --partition gpu --account lab --time 1:00:00 --mem 8G "
      "--cpus-per-task 4",
      scene,
      dir.File("job2")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* script : {"render.sbatch", "window.sbatch", "blend.sbatch"}) {
    const std::string text = testing::ReadFileBytes(dir.File(fmt::format("job2/{}", script)));
    EXPECT_NE(text.find("--threads 4"), std::string::npos) << script;  // the task's share of cores
    if (std::string(script) != "render.sbatch") {                      // and of memory
      EXPECT_NE(text.find("--memory-limit 8G"), std::string::npos) << script;
    }
    for (const char* line : {"#SBATCH --partition=gpu",
                             "#SBATCH --account=lab",
                             "#SBATCH --time=1:00:00",
                             "#SBATCH --mem=8G",
                             "#SBATCH --cpus-per-task=4",
                             "#SBATCH --requeue"}) {
      EXPECT_NE(text.find(line), std::string::npos) << script << ": " << line;
    }
  }
  // Slurm's --mem without a unit is in megabytes.
  r = RunTgpt(fmt::format("farm '{}' --job '{}' --frames 0-5 --mem 8000", scene, dir.File("job4")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(testing::ReadFileBytes(dir.File("job4/window.sbatch")).find("--memory-limit 8000M"),
            std::string::npos);
}

// With --dt replay a frame's samples replay the previous frame's: the first
// frame of each render task, whose predecessor another task renders, traces
// those replays itself (render/path_tracer.h). The farm's frames are still
// one machine's, bit for bit, and so are their reconstructions.
TEST(FarmCommand, ReplayedDtGivesTheBytesOfOneMachine) {
  testing::ScratchDir dir;
  const std::string scene = SmallScene(dir);
  WriteFakeSbatch(dir);
  const std::string recon = "--solver cg --temporal --window 4 --step 2";
  RenderAndReconstructOnOneMachine(dir, scene, "0-5", recon, "--dt replay");
  const auto r = RunCommand(
      fmt::format("PATH='{}':\"$PATH\" FAKE_SBATCH_LOG='{}' '{}' farm '{}' --job '{}' --frames 0-5 "
                  "--chunk 2 --spp 2 --aux-spp 8 --seed 1 --dt replay {} --submit",
                  dir.File("bin"),
                  dir.File("sbatch.log"),
                  TGPT_BINARY,
                  scene,
                  dir.File("job"),
                  recon));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(testing::ReadFileBytes(dir.File("job/render.sbatch")).find("--dt replay"),
            std::string::npos);
  const auto info = RunTgpt(fmt::format("info '{}'", dir.File("job/frames/f.0002.exr")));
  EXPECT_NE(info.out.find("whole pixels"), std::string::npos) << info.out;  // tgpt:dtMotion
  for (int f = 0; f < 6; ++f) {
    ASSERT_FALSE(testing::ReadFileBytes(dir.File(fmt::format("one/r.{:04d}.exr", f))).empty());
  }
  ExpectTheBytesOfOneMachine(dir, 6);
}

TEST(FarmCommand, WithoutSolverFlagsItRunsTheDefaultConfigurationOfOneMachine) {
  // No --solver, --temporal or --features: every window and the blend run
  // tgpt reconstruct's default configuration (irls, temporal, features,
  // variance weights on these gpt frames), chosen from the layers the render
  // tasks will write, and the frames are those of one machine's tgpt
  // reconstruct without flags. 12 frames: windows [0, 10) and [2, 12).
  testing::ScratchDir dir;
  const std::string scene = SmallScene(dir);
  WriteFakeSbatch(dir);
  RenderAndReconstructOnOneMachine(dir, scene, "0-11", "");
  auto r = RunCommand(fmt::format(
      "PATH='{}':\"$PATH\" FAKE_SBATCH_LOG='{}' '{}' farm '{}' --job '{}' --frames 0-11 "
      "--chunk 4 --spp 2 --aux-spp 8 --seed 1 --submit",
      dir.File("bin"),
      dir.File("sbatch.log"),
      TGPT_BINARY,
      scene,
      dir.File("job")));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("3 render tasks of up to 4 frames, 2 windows"), std::string::npos) << r.out;
  // The line tgpt reconstruct prints for the same frames.
  const auto one = RunTgpt(fmt::format("reconstruct --in '{}' --out '{}' --frames 0-11",
                                       dir.File("one/f.%04d.exr"),
                                       dir.File("one/again.%04d.exr")));
  ASSERT_EQ(one.exit_code, 0) << one.err;
  const std::string line = one.err.substr(0, one.err.find('\n'));
  ASSERT_EQ(line.rfind("tgpt: default configuration: ", 0), 0u) << one.err;
  EXPECT_NE(r.out.find("tgpt farm: " + line.substr(6)), std::string::npos) << r.out << "\n" << line;
  // The windows get the choices as flags: none reads a frame outside its own.
  const std::string window = testing::ReadFileBytes(dir.File("job/window.sbatch"));
  EXPECT_NE(window.find("--solver irls"), std::string::npos) << window;
  EXPECT_NE(window.find("--temporal"), std::string::npos) << window;
  EXPECT_NE(window.find("--features"), std::string::npos) << window;
  for (int f = 0; f < 12; ++f) {
    EXPECT_TRUE(testing::ReadFileBytes(dir.File(fmt::format("one/r.{:04d}.exr", f))) ==
                testing::ReadFileBytes(dir.File(fmt::format("job/reconstructed/f.{:04d}.exr", f))))
        << "reconstruction " << f;
  }
  // From the rendered frames (--in): the configuration from the first frame's header.
  r = RunCommand(
      fmt::format("PATH='{}':\"$PATH\" FAKE_SBATCH_LOG='{}' '{}' farm --in '{}' --job '{}' "
                  "--frames 0-11 --submit",
                  dir.File("bin"),
                  dir.File("sbatch2.log"),
                  TGPT_BINARY,
                  dir.File("one/f.%04d.exr"),
                  dir.File("job2")));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  for (int f = 0; f < 12; ++f) {
    EXPECT_TRUE(testing::ReadFileBytes(dir.File(fmt::format("one/r.{:04d}.exr", f))) ==
                testing::ReadFileBytes(dir.File(fmt::format("job2/reconstructed/f.{:04d}.exr", f))))
        << "reconstruction from --in, frame " << f;
  }
  // Strided frames get no temporal terms (one window per frame), as in
  // tgpt reconstruct, rather than an error about a --temporal nobody gave;
  // a layer map with a scene needs --solver.
  r = RunTgpt(fmt::format("farm '{}' --job '{}' --frames 0-10x2", scene, dir.File("job3")));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("6 windows"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("lack: consecutive frames"), std::string::npos) << r.out;
  r = RunTgpt(fmt::format("farm '{}' --job '{}' --layers nuke", scene, dir.File("job4")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--layers nuke"), std::string::npos) << r.err;
}

TEST(FarmCommand, BadInputIsAOneLineError) {
  testing::ScratchDir dir;
  const std::string scene = SmallScene(dir);
  std::ofstream(dir.File("file")) << "x";
  const std::string in = dir.File("f.%04d.exr");
  fs::create_directory(dir.File("d"));
  const std::vector<std::pair<std::string, std::string>> cases = {
      {fmt::format("farm '{}' --job '{}'", dir.File("none.json"), dir.File("j")), "none.json"},
      {fmt::format("farm '{}' --job '{}' --frames 20-30", scene, dir.File("j")), "has frames 0-23"},
      {fmt::format("farm '{}' --job '{}' --frames 0-5 --temporal --window 8", scene, dir.File("j")),
       "--window 8: larger than the sequence's 6 frames"},
      {fmt::format("farm '{}' --job '{}/sub'", scene, dir.File("file")), "--job"},
      {fmt::format("farm '{}' --job '{}' --chunk 0", scene, dir.File("j")), "--chunk 0"},
      {fmt::format("farm '{}' --job '{}' --mem lots", scene, dir.File("j")),
       "--mem 'lots': not a Slurm memory size"},
      {fmt::format("farm '{}' --job '{}' --mem 1.5G", scene, dir.File("j")), "--mem '1.5G'"},
      {fmt::format("farm '{}' --job '{}' --solver fft", scene, dir.File("j")), "--solver 'fft'"},
      // The term weights, by the options' names.
      {fmt::format("farm '{}' --job '{}' --alpha 2e6", scene, dir.File("j")),
       "--alpha 2000000: must be in [0, 1e+06]"},
      {fmt::format("farm '{}' --job '{}' --temporal --beta -1", scene, dir.File("j")),
       "--beta -1: must be in [0, 1e+06]"},
      {fmt::format("farm '{}' --job '{}' --temporal --beta-zero nan", scene, dir.File("j")),
       "--beta-zero nan: must be in [0, 1e+06]"},
      {fmt::format("farm '{}' --job '{}' --primal 'mis; rm -rf x'", scene, dir.File("j")),
       "--primal 'mis; rm -rf x': use mis or base"},
      {fmt::format("farm --job '{}'", dir.File("j")), "give a scene to render, or --in"},
      {fmt::format("farm --in '{}' --job '{}'", dir.File("missing.%04d.exr"), dir.File("j")),
       "missing"},
      // Render options with --in would be ignored.
      {fmt::format("farm --in '{}' --job '{}' --spp 8", in, dir.File("j")),
       "--spp: a render option, and --in renders nothing"},
      {fmt::format("farm --in '{}' --job '{}' --very-direct", in, dir.File("j")),
       "--very-direct: a render option"},
      {fmt::format("farm --in '{}' --job '{}' --chunk 8", in, dir.File("j")),
       "--chunk: a render option"},
      {fmt::format("farm '{}' --job '{}' --mode pt --very-direct", scene, dir.File("j")),
       "--very-direct: needs --mode gpt"},
      {fmt::format("farm '{}' --job '{}' --spp 1 --dt replay", scene, dir.File("j")),
       "--spp 1: --dt replay needs >= 2"},
      {fmt::format("farm '{}' --job '{}' --dt 'replay; rm -rf x'", scene, dir.File("j")),
       "--dt 'replay; rm -rf x': use offsets or replay"},
      {fmt::format("farm '{}' --job '{}' --spp 2 --dt replay --no-dt", scene, dir.File("j")),
       "--dt replay: needs --mode gpt with dt layers (not --no-dt)"},
      // Values copied into #SBATCH lines: a newline would start a line of shell.
      {fmt::format(
           "farm '{}' --job '{}' --time \"$(printf '1:00\\nrm -rf x')\"", scene, dir.File("j")),
       "--time '1:00 rm -rf x': must be one word"},
      {fmt::format("farm '{}' --job '{}' --partition 'a b'", scene, dir.File("j")),
       "--partition 'a b': must be one word"},
      {fmt::format("farm '{}' --job '{}' --account \"$(printf 'x\\n#SBATCH --uid=0')\"",
                   scene,
                   dir.File("j")),
       "--account 'x #SBATCH --uid=0': must be one word"},
      {fmt::format("farm '{}' --job '{}'", scene, dir.File("j k")),
       "the #SBATCH lines cannot carry a path with spaces"},
      {fmt::format("farm '{}' --job '{}'", scene, dir.File("j\"k")), "cannot carry a path"},
      // Slurm would expand %j in the log paths.
      {fmt::format("farm '{}' --job '{}'", scene, dir.File("j%j")), "cannot carry a path"},
      // The files the scene reads are inputs too: the blend would overwrite
      // the mesh long after farm returned.
      {fmt::format("farm '{}/data/scenes/textured.json' --job '{}' --video "
                   "'{}/data/scenes/textured/torus.obj'",
                   TGPT_SOURCE_DIR,
                   dir.File("j"),
                   TGPT_SOURCE_DIR),
       "torus.obj: refusing to overwrite an input"},
      {fmt::format(
           "farm '{}' --job '{}' --video '{}'", scene, dir.File("j"), dir.File("j/submit.sh")),
       "also one of the job's own files"},
      {fmt::format("farm '{}' --job '{}' --video '{}'", scene, dir.File("j"), dir.File("no/v.mp4")),
       "v.mp4: folder '"},
      // A video that is a folder: the blend would fail long after submit.
      {fmt::format("farm '{}' --job '{}' --video '{}'", scene, dir.File("j"), dir.File("j")),
       "': a folder, not a file"},
      {fmt::format("farm '{}' --job '{}' --video '{}'", scene, dir.File("j"), dir.File("j/logs/")),
       "': a folder, not a file"},
      {fmt::format("farm '{}' --job '{}' --video '{}'", scene, dir.File("j"), dir.path().string()),
       "': a folder, not a file"},
      {fmt::format("farm '{}' --job '{}' --video '{}'", scene, dir.File("j"), dir.File("d")),
       "d': a folder, not a file"},
  };
  for (const auto& [args, expected] : cases) {
    const auto r = RunTgpt(args);
    EXPECT_EQ(r.exit_code, 1) << args;
    EXPECT_NE(r.err.find(expected), std::string::npos) << args << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  EXPECT_FALSE(fs::exists(dir.File("j")));  // nothing written for a refused job
  // A video in the job folder or one of the folders farm makes is fine,
  // however the job folder is written; so is one in a missing folder that
  // farm makes on the way to the job folder.
  for (const auto& [job, video] : {std::pair{"jv", "jv/v.mp4"},
                                   {"jw/", "jw/v.mp4"},
                                   {"jx/./", "jx/reconstructed/v.mp4"},
                                   {"up/jy", "up/v.mp4"}}) {
    const auto r = RunTgpt(fmt::format(
        "farm '{}' --job '{}' --frames 0-1 --video '{}'", scene, dir.File(job), dir.File(video)));
    EXPECT_EQ(r.exit_code, 0) << job << " " << video << ": " << r.err;
  }
  // Without dt one sample per pixel is enough, as for tgpt render.
  const auto one = RunTgpt(
      fmt::format("farm '{}' --job '{}' --frames 0-1 --spp 1 --no-dt", scene, dir.File("j1")));
  EXPECT_EQ(one.exit_code, 0) << one.err;
  // --submit without sbatch on PATH.
  const auto r =
      RunCommand(fmt::format("PATH=/nonexistent '{}' farm '{}' --job '{}' --frames 0-1 --submit",
                             TGPT_BINARY,
                             scene,
                             dir.File("j")));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("sbatch is not on PATH"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

// `scontrol show job ID`'s value of `key` ("JobState", "Restarts"), or "".
std::string JobField(const std::string& id, const std::string& key) {
  const auto r = testing::RunCommand("scontrol show job " + id);
  const std::regex re(key + "=([^ \\n]+)");
  std::smatch m;
  return std::regex_search(r.out, m, re) ? m[1].str() : "";
}

// Polls until job `id` is in `state` (or a final state), for at most `seconds`.
std::string WaitForState(const std::string& id, const std::string& state, int seconds) {
  std::string s;
  for (int i = 0; i < 10 * seconds; ++i) {
    s = JobField(id, "JobState");
    if (s == state || s == "FAILED" || s == "CANCELLED" || s == "TIMEOUT" || s == "NODE_FAIL") {
      return s;
    }
    testing::RunCommand("sleep 0.1");
  }
  return s;
}

// A real one-node Slurm cluster (scripts/slurm-local.sh): the farm's job
// graph gives the bytes of one machine, also when a window task is killed
// mid-run and requeued.
class LocalSlurm : public ::testing::Test {
 protected:
  void SetUp() override {
    // Ports of this process's own, so another cluster on the machine does not clash.
    const int base = 20000 + 2 * int(::getpid() % 10000);
    const auto r = RunCommand(fmt::format(
        "TGPT_SLURMCTLD_PORT={} TGPT_SLURMD_PORT={} bash '{}/scripts/slurm-local.sh' start '{}'",
        base,
        base + 1,
        TGPT_SOURCE_DIR,
        dir_.File("slurm")));
    ASSERT_EQ(r.exit_code, 0) << "the local Slurm cluster did not start (scripts/slurm-local.sh, "
                                 "Debian's slurm-wlm and munge, run as root):\n"
                              << r.out << r.err;
    ::setenv("SLURM_CONF", dir_.File("slurm/slurm.conf").c_str(), 1);
    started_ = true;
  }
  void TearDown() override {
    if (started_)
      RunCommand(fmt::format(
          "bash '{}/scripts/slurm-local.sh' stop '{}'", TGPT_SOURCE_DIR, dir_.File("slurm")));
    ::unsetenv("SLURM_CONF");
  }
  testing::ScratchDir dir_;
  bool started_ = false;
};

TEST_F(LocalSlurm, FarmGivesTheBytesOfOneMachineWithAWindowKilledAndRequeued) {
  const std::string scene = SmallScene(dir_);
  // L1Q makes a window task run for seconds, long enough to kill it mid-run.
  const std::string recon = "--solver irls --preset L1Q --temporal --window 6 --step 3";
  RenderAndReconstructOnOneMachine(dir_, scene, "0-11", recon);
  testing::CommandResult r;

  r = RunTgpt(
      fmt::format("farm '{}' --job '{}' --frames 0-11 --chunk 4 --spp 2 --aux-spp 8 --seed 1 {} "
                  "--submit",
                  scene,
                  dir_.File("job"),
                  recon));
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex("window 1 ([0-9]+)"))) << r.out;
  const std::string window = m[1].str();
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex("blend ([0-9]+)"))) << r.out;
  const std::string blend = m[1].str();

  // Kill window 1 while it runs; Slurm requeues it and the blend waits.
  ASSERT_EQ(WaitForState(window, "RUNNING", 120), "RUNNING") << "window job " << window;
  r = RunCommand("scontrol requeue " + window);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Slurm holds a requeued job back for about two minutes (its BeginTime,
  // set once the killed run has ended); let it start again now.
  EXPECT_EQ(WaitForState(window, "PENDING", 60), "PENDING");
  r = RunCommand(fmt::format("scontrol update JobId={} StartTime=now", window));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  ASSERT_EQ(WaitForState(blend, "COMPLETED", 300), "COMPLETED")
      << "blend job " << blend << "\n"
      << RunCommand("squeue; cat " + dir_.File("job/logs/*.log")).out;
  EXPECT_EQ(JobField(window, "Restarts"), "1");
  EXPECT_EQ(JobField(window, "JobState"), "COMPLETED");
  for (int f = 0; f < 12; ++f) {
    const std::string one = testing::ReadFileBytes(dir_.File(fmt::format("one/r.{:04d}.exr", f)));
    ASSERT_FALSE(one.empty());
    EXPECT_TRUE(one ==
                testing::ReadFileBytes(dir_.File(fmt::format("job/reconstructed/f.{:04d}.exr", f))))
        << "frame " << f;
  }
}

}  // namespace
}  // namespace tgpt
