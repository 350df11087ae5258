// Helpers shared by the tests: scratch folders, random frames, running tgpt.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "io/frame_buffers.h"

namespace tgpt::testing {

/// A fresh empty folder under the system temp folder, removed on destruction.
class ScratchDir {
 public:
  ScratchDir();
  ~ScratchDir();
  const std::filesystem::path& path() const { return path_; }
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

/// A frame with every layer of the format filled with seeded random values.
FrameBuffers RandomFrame(int width, int height, uint32_t seed);

/// Writes frames 0..count-1 of RandomFrame(width, height, seed + f) to
/// `pattern` (fmt syntax: "dir/m.{:04d}.exr"), each with tgpt:frame f and its forward motion
/// scaled to about a pixel, some of it off the film.
void WriteMovingSequence(
    const std::string& pattern, int count, int width, int height, uint32_t seed);

/// Writes `dir`/far.obj and `dir`/`scene` (a JSON scene file): a mesh at
/// 1e10 scaled by 1e10, each value allowed and their product beyond
/// kMaxWorldCoordinate, so the scene loads and its render fails only once
/// frame 0's geometry is placed. Returns the scene's path.
std::string WriteFarScene(const ScratchDir& dir, const std::string& scene);

/// The result of running a command.
struct CommandResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

/// Runs `command` through the shell, capturing stdout and stderr.
CommandResult RunCommand(const std::string& command);

/// Runs the tgpt binary built with the tests, with `arguments` (shell syntax).
CommandResult RunTgpt(const std::string& arguments);

/// As RunTgpt, with stdout and stderr on a pseudo-terminal, as a user
/// typing the command sees them: `out` holds both as the terminal received
/// them (its line discipline turns "\n" into "\r\n"). The command is killed
/// after `timeout_seconds` (`err` says so). Without a pseudo-terminal
/// (forkpty fails), exit_code is -1 and `err` says why.
CommandResult RunTgptOnTerminal(const std::string& arguments, int timeout_seconds = 120);

/// As RunTgpt, under an address-space limit of `bytes` (ulimit -v).
CommandResult RunTgptWithAddressLimit(int64_t bytes, const std::string& arguments);

/// The bytes of the file at `path` (empty when it cannot be read).
std::string ReadFileBytes(const std::string& path);

/// True when `program` is on the PATH.
bool HaveProgram(const std::string& program);

/// The first number of the line of a /proc-style file (`/proc/meminfo`,
/// `/proc/self/status` "Key:   N kB", `/proc/vmstat` "key N") that starts
/// with `key` followed by ':' or ' ', unit not applied; -1 when absent.
int64_t ProcField(const std::string& file, const std::string& key);

/// The shared folder beside the project (../shared), empty when absent.
std::filesystem::path SharedDataDir();

}  // namespace tgpt::testing
