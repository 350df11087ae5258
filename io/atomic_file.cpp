#include "io/atomic_file.h"

#include <unistd.h>

#include <array>
#include <atomic>
#include <filesystem>
#include <fstream>

namespace tgpt {

namespace fs = std::filesystem;

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  // The pid and a counter keep concurrent writers (threads, processes) apart.
  static std::atomic<int> counter{0};
  const fs::path target(path_);
  temp_ =
      (target.parent_path() /
       fmt::format(".{}.tmp{}-{}", target.filename().string(), ::getpid(), counter.fetch_add(1)))
          .string();
}

AtomicFile::~AtomicFile() {
  if (!done_) Discard();
}

namespace {

// Copies the file `from` into the existing file `to`, in full.
Status CopyInto(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  std::ofstream out(to, std::ios::binary);
  if (!in || !out) return Errorf("{}: cannot open for writing", to);
  std::array<char, 1 << 16> buffer;
  while (in.read(buffer.data(), buffer.size()) || in.gcount() > 0) {
    if (!out.write(buffer.data(), in.gcount())) break;
  }
  out.flush();
  if (!out || in.bad()) return Errorf("{}: cannot write", to);
  return Status::Ok();
}

}  // namespace

Status AtomicFile::Commit() {
  std::error_code ec;
  // A device or FIFO (/dev/null, /dev/stdout, a pipe) takes the bytes: a
  // rename would replace it with a regular file (and, for root, replace
  // /dev/null for every process on the machine).
  const fs::file_status target = fs::status(path_, ec);
  if (!ec && fs::exists(target) && !fs::is_regular_file(target) && !fs::is_directory(target)) {
    const Status s = CopyInto(temp_, path_);
    Discard();
    return s;
  }
  fs::rename(temp_, path_, ec);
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
