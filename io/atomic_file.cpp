#include "io/atomic_file.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>

namespace tgpt {

namespace fs = std::filesystem;

namespace {

// RemovedOnSignal's table. An entry is claimed (kFilling) before its path or
// pid is written and published (kFile, kChild) after, so that the handler
// reads only whole entries. The handler takes each published entry
// (kHandling) before it reads it, so that no thread frees and refills it
// meanwhile: such a thread waits for the end (WaitForTheEnd), as does one
// that would claim an entry once the handler has begun (g_dying). Lock-free
// atomics, which a signal handler may use.
enum EntryState : int { kFree = 0, kFilling, kFile, kChild, kHandling };
struct Entry {
  std::atomic<int> state{kFree};
  pid_t pid = -1;
  char path[4096] = {};
};
static_assert(std::atomic<int>::is_always_lock_free && std::atomic<bool>::is_always_lock_free);
Entry g_entries[64];
std::atomic<bool> g_dying{false};

// The handler is cleaning up and will end the process.
[[noreturn]] void WaitForTheEnd() {
  for (;;) ::pause();
}

int Claim() {
  if (g_dying.load()) WaitForTheEnd();
  for (int i = 0; i < int(std::size(g_entries)); ++i) {
    int expected = kFree;
    if (g_entries[i].state.compare_exchange_strong(expected, kFilling)) return i;
  }
  return -1;
}

extern "C" void RemoveOnSignal(int signal_number) {
  g_dying.store(true);
  for (Entry& e : g_entries) {
    int child = kChild;
    if (e.state.compare_exchange_strong(child, kHandling) && e.pid > 0) {
      ::kill(e.pid, SIGKILL);
      ::waitpid(e.pid, nullptr, 0);
    }
  }
  for (Entry& e : g_entries) {
    int file = kFile;
    if (e.state.compare_exchange_strong(file, kHandling)) ::unlink(e.path);
  }
  // The three signals are blocked in the handler (sa_mask), so a second
  // Ctrl-C waits; with the default action back, the signal raised here ends
  // the process as it would have once the handler returns.
  struct sigaction default_action = {};
  default_action.sa_handler = SIG_DFL;
  ::sigaction(signal_number, &default_action, nullptr);
  ::raise(signal_number);
}

}  // namespace

void RemovedOnSignal::WatchFile(const std::string& path) {
  Forget();
  if (path.size() >= sizeof(Entry::path) || (entry_ = Claim()) < 0) return;
  std::memcpy(g_entries[entry_].path, path.c_str(), path.size() + 1);
  g_entries[entry_].state.store(kFile, std::memory_order_release);
}

void RemovedOnSignal::WatchChild(pid_t pid) {
  Forget();
  if ((entry_ = Claim()) < 0) return;
  g_entries[entry_].pid = pid;
  g_entries[entry_].state.store(kChild, std::memory_order_release);
}

void RemovedOnSignal::Forget() {
  if (entry_ < 0) return;
  int state = g_entries[entry_].state.load();
  while (state == kFile || state == kChild) {
    if (g_entries[entry_].state.compare_exchange_weak(state, kFree)) break;
  }
  if (state == kHandling) WaitForTheEnd();
  entry_ = -1;
}

void RemoveTemporaryFilesOnSignal() {
  struct sigaction action = {};
  action.sa_handler = RemoveOnSignal;
  sigemptyset(&action.sa_mask);
  for (int s : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&action.sa_mask, s);
  for (int s : {SIGINT, SIGTERM, SIGHUP}) {
    // A signal ignored at start (SIGINT for a background job of a script,
    // SIGHUP under nohup) stays ignored.
    struct sigaction old = {};
    if (::sigaction(s, nullptr, &old) == 0 && old.sa_handler == SIG_IGN) continue;
    ::sigaction(s, &action, nullptr);
  }
}

Status CheckOutputFolder(const std::string& path) {
  const fs::path target(path);
  const fs::path folder = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) {
    return Errorf("{}: folder '{}' does not exist", path, folder.string());
  }
  return Status::Ok();
}

Status CheckOutputExtension(const std::string& path,
                            std::initializer_list<std::string_view> extensions,
                            std::string_view format) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (!ec && fs::exists(status) && !fs::is_regular_file(status) && !fs::is_directory(status))
    return Status::Ok();
  std::string name = fs::path(path).filename().string();
  for (char& c : name) c = char(std::tolower(static_cast<unsigned char>(c)));
  std::string list;
  for (std::string_view extension : extensions) {
    if (name.size() > extension.size() && name.ends_with(extension)) return Status::Ok();
    list += (list.empty() ? "" : " or ") + std::string(extension);
  }
  return Errorf("{}: written as {}, so the name must end in {}", path, format, list);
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
  on_signal_.WatchFile(temp_);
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
  on_signal_.Forget();
  done_ = true;
  return Status::Ok();
}

void AtomicFile::Discard() {
  std::error_code ec;
  fs::remove(temp_, ec);
  on_signal_.Forget();
  done_ = true;
}

}  // namespace tgpt
