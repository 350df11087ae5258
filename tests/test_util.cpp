#include "tests/test_util.h"

#include <fmt/format.h>
#include <poll.h>
#include <pty.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>

#include "io/check.h"
#include "io/exr_io.h"

namespace tgpt::testing {

namespace fs = std::filesystem;

ScratchDir::ScratchDir() {
  static std::atomic<int> counter{0};
  path_ = fs::temp_directory_path() /
          fmt::format("tgpt-test-{}-{}-{}", ::getpid(), counter.fetch_add(1), std::rand());
  fs::create_directories(path_);
}

ScratchDir::~ScratchDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

FrameBuffers RandomFrame(int width, int height, uint32_t seed) {
  FrameBuffers frame(width, height);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> value(-2.0f, 5.0f);
  for (Layer layer : AllLayers()) {
    frame.AddLayer(layer);
    for (std::span<float> plane : frame.LayerPlanes(layer)) {
      for (float& v : plane) v = layer == Layer::kDtValid ? float(rng() % 2) : value(rng);
    }
  }
  FrameMetadata& m = frame.metadata();
  m.format_version = FrameMetadata::kCurrentFormatVersion;
  m.frame = 7;
  m.spp = 16;
  m.seed = int(seed);
  m.scene = "test.json";
  m.mode = "gpt";
  m.world_to_camera = std::array<float, 16>{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, -5, 0, 0, 0, 1};
  m.world_to_ndc = std::array<float, 16>{2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 1, 1, 0, 0, 1, 0};
  m.motion_convention = std::string(kMotionConvention);
  return frame;
}

std::string WriteFarScene(const ScratchDir& dir, const std::string& scene) {
  std::ofstream(dir.File("far.obj")) << "v 1e10 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  std::ofstream(dir.File(scene)) << R"({"width": 4, "height": 4, "frames": 1,
    "camera": [{"position": [0, 0, 3], "look_at": [0, 0, 0], "fov": 40}],
    "materials": {"m": {"type": "diffuse"}},
    "objects": [{"name": "far", "shape": "mesh", "file": "far.obj", "material": "m",
                 "transform": [{"scale": [1e10, 1, 1]}]}]})";
  return dir.File(scene);
}

void WriteMovingSequence(
    const std::string& pattern, int count, int width, int height, uint32_t seed) {
  for (int f = 0; f < count; ++f) {
    FrameBuffers frame = RandomFrame(width, height, seed + uint32_t(f));
    frame.metadata().frame = f;
    for (std::string_view c : LayerChannels(Layer::kForward)) {
      for (float& v : frame.Channel(c)) v = 0.4f * (v - 1.5f);
    }
    const Status s = WriteFrame(fmt::format(fmt::runtime(pattern), f), frame);
    TGPT_CHECK(s.ok()) << s.message();
  }
}

namespace {

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

CommandResult RunCommand(const std::string& command) {
  ScratchDir dir;
  const std::string out = dir.File("out.txt");
  const std::string err = dir.File("err.txt");
  const std::string full = fmt::format("{} >'{}' 2>'{}' </dev/null", command, out, err);
  const int status = std::system(full.c_str());
  CommandResult result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  result.out = Slurp(out);
  result.err = Slurp(err);
  return result;
}

CommandResult RunTgpt(const std::string& arguments) {
  return RunCommand(fmt::format("'{}' {}", TGPT_BINARY, arguments));
}

CommandResult RunTgptOnTerminal(const std::string& arguments, int timeout_seconds) {
  const std::string command = fmt::format("exec '{}' {} </dev/null", TGPT_BINARY, arguments);
  CommandResult result;
  int master = -1;
  const pid_t pid = ::forkpty(&master, nullptr, nullptr, nullptr);
  if (pid < 0) {
    result.err = fmt::format("forkpty: {}", std::strerror(errno));
    return result;
  }
  if (pid == 0) {
    ::execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Until every holder of the terminal has closed it (EOF, or EIO on Linux),
  // or the deadline, after which the command is killed: a hang fails the
  // test instead of blocking it.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(timeout_seconds);
  char buffer[4096];
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    pollfd p = {master, POLLIN, 0};
    const int ready = left.count() > 0 ? ::poll(&p, 1, int(left.count())) : 0;
    if (ready < 0 && errno == EINTR) continue;
    TGPT_CHECK(ready >= 0) << "poll: " << std::strerror(errno);
    if (ready == 0) {
      // The child leads its own session and process group: kill it all
      // (tgpt video's ffmpeg too).
      ::kill(-pid, SIGKILL);
      result.err = fmt::format("killed after {} s", timeout_seconds);
      break;
    }
    const ssize_t n = ::read(master, buffer, sizeof(buffer));
    if (n > 0) {
      result.out.append(buffer, size_t(n));
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else {
      break;
    }
  }
  ::close(master);
  int status = 0;
  pid_t waited;
  do {
    waited = ::waitpid(pid, &status, 0);
  } while (waited < 0 && errno == EINTR);
  TGPT_CHECK(waited == pid) << "waitpid: " << std::strerror(errno);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

CommandResult RunTgptWithAddressLimit(int64_t bytes, const std::string& arguments) {
  return RunCommand(
      fmt::format("ulimit -v {} && exec '{}' {}", (bytes + 1023) / 1024, TGPT_BINARY, arguments));
}

std::string ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

int64_t ProcField(const std::string& file, const std::string& key) {
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0 && line.size() > key.size() &&
        (line[key.size()] == ':' || line[key.size()] == ' ')) {
      return std::stoll(line.substr(key.size() + 1));
    }
  }
  return -1;
}

bool HaveProgram(const std::string& program) {
  return RunCommand(fmt::format("command -v {}", program)).exit_code == 0;
}

fs::path SharedDataDir() {
  const fs::path data = fs::path(TGPT_SOURCE_DIR).parent_path() / "shared" / "data";
  std::error_code ec;
  return fs::is_directory(data, ec) ? data : fs::path();
}

}  // namespace tgpt::testing
