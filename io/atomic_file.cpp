#include "io/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace tgpt {

namespace fs = std::filesystem;

Status CheckOutputFolder(const std::string& path) {
  const fs::path target(path);
  const fs::path folder = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) {
    return Errorf("{}: folder '{}' does not exist", path, folder.string());
  }
  return Status::Ok();
}

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)), target_(path_) {
  std::error_code ec;
  const fs::file_status followed = fs::status(path_, ec);
  fs::path folder = fs::path(path_).parent_path();
  if (!ec && fs::exists(followed) && !fs::is_regular_file(followed) &&
      !fs::is_directory(followed)) {
    // A device or FIFO takes the bytes at Commit(); the temporary file goes
    // where this process may create one (not /dev).
    device_ = true;
    folder = fs::temp_directory_path(ec);
  } else if (fs::is_regular_file(followed) && fs::is_symlink(fs::symlink_status(path_, ec))) {
    // Through a link (/dev/stdout redirected to a file, a linked output) the
    // file it names is replaced, not the link.
    if (fs::path resolved = fs::canonical(path_, ec); !ec) target_ = resolved.string();
    folder = fs::path(target_).parent_path();
  }
  // The pid and a counter keep concurrent writers (threads, processes) apart.
  static std::atomic<int> counter{0};
  temp_ =
      (folder /
       fmt::format(
           ".{}.tmp{}-{}", fs::path(target_).filename().string(), ::getpid(), counter.fetch_add(1)))
          .string();
}

AtomicFile::~AtomicFile() {
  if (!done_) Discard();
}

namespace {

// Writes all of `in` into the existing file `path` (a device or FIFO), or
// names the reason it cannot.
Status CopyInto(std::istream& in, const std::string& path) {
  // What the process printed before comes first where `path` is its
  // standard output or the pipe behind it.
  std::cout.flush();
  std::fflush(stdout);
  // No O_CREAT: the node exists, and a regular file must not appear in its
  // place if it vanished since the constructor looked.
  const int fd = ::open(path.c_str(), O_WRONLY | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) return Errorf("{}: cannot open for writing: {}", path, std::strerror(errno));
  std::array<char, 1 << 16> buffer;
  while (in.read(buffer.data(), buffer.size()) || in.gcount() > 0) {
    const char* p = buffer.data();
    for (ssize_t left = in.gcount(); left > 0;) {
      const ssize_t n = ::write(fd, p, size_t(left));
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        const int error = errno;
        ::close(fd);
        return Errorf("{}: cannot write: {}", path, std::strerror(error));
      }
      p += n;
      left -= n;
    }
  }
  if (::close(fd) != 0 || in.bad()) {
    return Errorf("{}: cannot write: {}", path, std::strerror(errno));
  }
  return Status::Ok();
}

}  // namespace

Status AtomicFile::Commit() {
  if (device_) {
    // A rename would replace the device or FIFO with a regular file (and,
    // for root, /dev/null for every process on the machine), so its bytes
    // are copied in. The temporary file is removed first (the open stream
    // keeps it), so nothing is left if the copy is cut short.
    std::ifstream in(temp_, std::ios::binary);
    Discard();
    if (!in) return Errorf("{}: cannot read back the temporary file", path_);
    return CopyInto(in, path_);
  }
  std::error_code ec;
  fs::rename(temp_, target_, ec);
  if (ec) {
    Discard();
    return Errorf("{}: cannot rename the temporary file into place: {}", path_, ec.message());
  }
  done_ = true;
  return Status::Ok();
}

void AtomicFile::Discard() {
  std::error_code ec;
  fs::remove(temp_, ec);
  done_ = true;
}

}  // namespace tgpt
