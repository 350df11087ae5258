#include "io/atomic_file.h"

#include <unistd.h>

#include <atomic>
#include <filesystem>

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

Status AtomicFile::Commit() {
  std::error_code ec;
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
