// Shared pieces of the tgpt subcommands: errors, progress, JSON output.
#pragma once

#include <oneapi/tbb/global_control.h>

#include <CLI/CLI.hpp>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "io/status.h"
#include "io/stopwatch.h"

namespace tgpt {

/// Refuses an option or argument of the chosen subcommand given an empty
/// value (`--frames ''`, `--out ''`): each option's empty string means "not
/// given" to its command (`--frames` all frames, `--json` no report), so an
/// empty value, a script's unset variable most often, would silently do the
/// default. The error names the option.
Status CheckNoEmptyValues(const CLI::App& app);

/// Prints "tgpt: error: <message>" as one line on stderr and returns exit code 1.
int ReportError(const Status& status);

/// A one-line progress bar on stderr. Drawn only when stderr is a TTY and
/// not quiet.
class ProgressBar {
 public:
  ProgressBar(std::string label, int total, bool quiet);
  ~ProgressBar();
  /// Sets the number of finished items and redraws.
  void Update(int done);
  /// Writes `text` (whole lines) to stderr, quiet or not (the caller
  /// decides): where the bar is drawn its line is cleared first, so the two
  /// do not share a line, and the next Update draws the bar again below.
  void Print(const std::string& text);
  /// Clears the line; the bar is not drawn again.
  void Finish();

 private:
  std::string label_;
  int total_;
  bool enabled_;
  bool finished_ = false;
  Stopwatch stopwatch_;
};

/// ReportError for a failure while `progress` is drawn: finishes it first
/// (its line cleared, not drawn again), so the error is a line of its own.
int ReportError(const Status& status, ProgressBar* progress);

/// The --threads option: at most `threads` workers (0, or more than the
/// cores oneTBB would use: one per core) for oneTBB while the object lives,
/// and for OpenEXR's (de)compression from then on.
class ThreadLimit {
 public:
  /// An error when `threads` < 0.
  Status Set(int threads);

 private:
  std::unique_ptr<tbb::global_control> control_;
};

/// The window files of reconstruct's --parts, which farm's tasks share:
/// DIR/window.0007.exr.
std::string WindowPath(const std::string& dir, int index);

/// Writes `text` to `path` atomically (temporary file, then rename).
Status WriteTextFile(const std::string& path, const std::string& text);

/// Writes `json` (pretty-printed) to `path` atomically; "-" means stdout.
Status WriteJson(const std::string& path, const nlohmann::json& json);

/// The --json path `json` (empty: none; "-": stdout) may be neither one of
/// the command's `inputs` nor one of its other `outputs`, and its folder
/// must exist; with "-", no output may be the regular file or pipe stdout
/// writes to (/dev/stdout, or the file stdout is redirected to). An error
/// names it.
Status CheckJsonPath(const std::string& json,
                     const std::vector<std::string>& inputs,
                     const std::vector<std::string>& outputs);

}  // namespace tgpt
