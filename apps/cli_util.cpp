#include "apps/cli_util.h"

#include <fmt/format.h>
#include <oneapi/tbb/info.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "io/atomic_file.h"
#include "io/exr_io.h"
#include "io/sequence.h"

namespace tgpt {

Status CheckNoEmptyValues(const CLI::App& app) {
  for (const CLI::App* command : app.get_subcommands()) {
    for (const CLI::Option* option : command->get_options()) {
      // (A flag given as `--quiet=` holds "true": CLI11's get_flag_value.)
      for (const std::string& value : option->results()) {
        if (value.empty()) return Errorf("{}: empty value", option->get_name());
      }
    }
  }
  return Status::Ok();
}

int ReportError(const Status& status) {
  std::string message = status.message();
  for (char& c : message) {
    if (c == '\n') c = ' ';
  }
  std::fprintf(stderr, "tgpt: error: %s\n", message.c_str());
  return 1;
}

int ReportError(const Status& status, ProgressBar* progress) {
  progress->Finish();
  return ReportError(status);
}

Status ThreadLimit::Set(int threads) {
  if (threads < 0) return Errorf("--threads {}: must be >= 0", threads);
  // Held to the cores oneTBB would use (its arena never runs more): OpenEXR
  // starts every thread it is given, and the reconstruction's address-space
  // budget counts a stack and a malloc arena for each.
  threads = std::min(threads, tbb::info::default_concurrency());
  if (threads > 0) {
    control_ = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                     size_t(threads));
  }
  SetExrThreads(threads);
  return Status::Ok();
}

ProgressBar::ProgressBar(std::string label, int total, bool quiet)
    : label_(std::move(label)),
      total_(std::max(total, 1)),
      enabled_(!quiet && ::isatty(STDERR_FILENO)) {
  Update(0);
}

ProgressBar::~ProgressBar() { Finish(); }

void ProgressBar::Update(int done) {
  if (!enabled_ || finished_) return;
  constexpr int kWidth = 30;
  const int filled = int(int64_t(kWidth) * std::min(done, total_) / total_);
  const double seconds = stopwatch_.Seconds();
  std::fprintf(stderr,
               "\r%s [%s%s] %d/%d %.1fs",
               label_.c_str(),
               std::string(size_t(filled), '#').c_str(),
               std::string(size_t(kWidth - filled), '.').c_str(),
               done,
               total_,
               seconds);
  std::fflush(stderr);
}

void ProgressBar::Print(const std::string& text) {
  if (enabled_ && !finished_) std::fprintf(stderr, "\r\033[K");
  std::fputs(text.c_str(), stderr);
}

void ProgressBar::Finish() {
  if (!enabled_ || finished_) return;
  finished_ = true;
  std::fprintf(stderr, "\r\033[K");
  std::fflush(stderr);
}

std::string WindowPath(const std::string& dir, int index) {
  return (std::filesystem::path(dir) / fmt::format("window.{:04d}.exr", index)).string();
}

Status WriteTextFile(const std::string& path, const std::string& text) {
  AtomicFile file(path);
  {
    std::ofstream out(file.temp_path(), std::ios::binary | std::ios::trunc);
    if (!out) return Errorf("{}: cannot open for writing", path);
    out << text;
    out.close();
    if (!out) return Errorf("{}: write failed", path);
  }
  return file.Commit();
}

Status WriteJson(const std::string& path, const nlohmann::json& json) {
  // JSON text is UTF-8, and a path or an EXR attribute need not be: such
  // bytes become U+FFFD rather than failing the command after its work.
  const std::string text =
      json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  if (path == "-") {
    std::cout << text << std::flush;
    if (!std::cout) return Status::Error("--json -: cannot write to stdout");
    return Status::Ok();
  }
  return WriteTextFile(path, text);
}

namespace {

// Whether `path` names the regular file, pipe or socket that stdout writes to
// (/dev/stdout, /proc/self/fd/1, or the file stdout is redirected to), where
// the report and the output would be mixed. A device (/dev/null, a
// terminal) takes both without harm.
bool IsStdout(const std::string& path) {
  struct stat out, file;
  return ::fstat(STDOUT_FILENO, &out) == 0 &&
         (S_ISREG(out.st_mode) || S_ISFIFO(out.st_mode) || S_ISSOCK(out.st_mode)) &&
         ::stat(path.c_str(), &file) == 0 && out.st_dev == file.st_dev && out.st_ino == file.st_ino;
}

}  // namespace

Status CheckJsonPath(const std::string& json,
                     const std::vector<std::string>& inputs,
                     const std::vector<std::string>& outputs) {
  if (json.empty()) return Status::Ok();
  if (json == "-") {
    for (const std::string& out : outputs) {
      if (IsStdout(out)) return Errorf("--json -: stdout is also the output '{}'", out);
    }
    return Status::Ok();
  }
  TGPT_RETURN_IF_ERROR(CheckOutputsAreNotInputs(inputs, {json}));
  if (!CheckOutputsAreNotInputs(outputs, {json}).ok()) {
    return Errorf("--json '{}': also one of the command's outputs", json);
  }
  return CheckOutputFolder(json);
}

}  // namespace tgpt
