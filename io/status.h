// Status: the result of an operation on input or I/O that can fail.
//
// Input and I/O errors are values, never exceptions (../shared/STYLE.md): a
// function that reads a file returns a Status whose message names the file and
// the problem, and the CLI turns it into "tgpt: error: <message>" and exit 1.
#pragma once

#include <fmt/format.h>

#include <string>
#include <utility>

namespace tgpt {

/// The outcome of an operation: ok, or an error with a one-line message.
class [[nodiscard]] Status {
 public:
  Status() = default;
  /// The success value.
  static Status Ok() { return Status(); }
  /// An error; `message` is one line that names the file or argument at fault.
  static Status Error(std::string message) { return Status(std::move(message)); }

  bool ok() const { return !failed_; }
  const std::string& message() const { return message_; }

 private:
  explicit Status(std::string message) : failed_(true), message_(std::move(message)) {}
  bool failed_ = false;
  std::string message_;
};

/// The first line of a library's error text (OpenEXR, OpenImageIO and
/// tinyobjloader add more lines), for a one-line message.
inline std::string FirstLine(std::string text) {
  if (auto nl = text.find('\n'); nl != std::string::npos) text.resize(nl);
  return text;
}

/// Formats an error Status: Errorf("{}: not an OpenEXR file", path).
template <typename... Args>
Status Errorf(fmt::format_string<Args...> format, Args&&... args) {
  return Status::Error(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace tgpt

/// Returns the status from the enclosing function when it is an error.
#define TGPT_RETURN_IF_ERROR(expr)               \
  do {                                           \
    ::tgpt::Status tgpt_status_ = (expr);        \
    if (!tgpt_status_.ok()) return tgpt_status_; \
  } while (0)
