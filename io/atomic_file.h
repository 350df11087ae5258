// AtomicFile: write a file in full or not at all (the one atomic-write idiom).
//
// The content is written to a temporary file beside the target (same folder,
// so the rename never crosses a file system) and renamed over the target by
// Commit(). A writer that fails, returns early or throws leaves no partial
// file: the destructor removes the temporary file unless it was committed.
// A target that exists and is neither a regular file nor a folder (a device
// such as /dev/null or /dev/stdout, a FIFO) is written into instead, since a
// rename would replace it with a regular file; its temporary file is made in
// the system's temporary folder, and a failure mid-copy can leave part of
// the bytes with the reader. A symbolic link to a regular file (/dev/stdout
// redirected to a file) is followed: the file it names is replaced.
#pragma once

#include <sys/types.h>

#include <initializer_list>
#include <string>
#include <string_view>

#include "io/status.h"

namespace tgpt {

/// What an interrupted process leaves behind: while an object of this class
/// watches a temporary file or a child process, SIGINT, SIGTERM and SIGHUP
/// (once RemoveTemporaryFilesOnSignal has been called) kill and reap the
/// child and remove the file, then end the process as the signal would
/// have. AtomicFile watches its temporary file, VideoWriter its ffmpeg and
/// ffmpeg's log. The table has 64 entries of paths up to 4095 bytes; what
/// finds no entry is not cleaned up on a signal.
class RemovedOnSignal {
 public:
  RemovedOnSignal() = default;
  ~RemovedOnSignal() { Forget(); }
  RemovedOnSignal(const RemovedOnSignal&) = delete;
  RemovedOnSignal& operator=(const RemovedOnSignal&) = delete;

  /// Watches `path` (which need not exist yet), in place of what was watched.
  void WatchFile(const std::string& path);
  /// Watches child process `pid`, killed and reaped before the files go
  /// (so that it cannot make one again), in place of what was watched.
  void WatchChild(pid_t pid);
  /// Stops watching (the file was renamed or removed, the child reaped).
  void Forget();

 private:
  int entry_ = -1;
};

/// Installs the handlers that RemovedOnSignal's entries need, for those of
/// the three signals not ignored at start (a background job's SIGINT,
/// nohup's SIGHUP). The tgpt CLI calls it once at start; the Python module
/// does not, since the interpreter owns SIGINT.
void RemoveTemporaryFilesOnSignal();

/// The folder that `path` would be written in (its parent, or ".") exists;
/// otherwise an error names the path and the folder. Checked before a
/// command's work, so that a mistyped output folder fails at once rather
/// than after it.
Status CheckOutputFolder(const std::string& path);

/// `path`'s name ends in one of `extensions` (".exr"; letter case aside),
/// since what is written there is `format` and other tools go by the name;
/// otherwise an error names the path, the format and the extensions. An
/// existing device or FIFO (/dev/null, a pipe) has no format in its name
/// and passes.
Status CheckOutputExtension(const std::string& path,
                            std::initializer_list<std::string_view> extensions,
                            std::string_view format);

/// A temporary file that becomes `path` on Commit().
class AtomicFile {
 public:
  /// Chooses the temporary name ".<name>.tmp<pid>-<n>" beside `path` (see
  /// above for devices and links); creates nothing.
  explicit AtomicFile(std::string path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  /// The file to write to.
  const std::string& temp_path() const { return temp_; }
  /// The file it becomes.
  const std::string& path() const { return path_; }

  /// Renames the temporary file to path() (or, for a device or FIFO there,
  /// removes it and copies its bytes in from the still-open file); an error
  /// names path().
  Status Commit();
  /// Removes the temporary file (also done by the destructor when not committed).
  void Discard();

 private:
  std::string path_;
  std::string target_;  // what the rename replaces: path_, or the file a link names
  std::string temp_;
  bool device_ = false;  // path_ is a device or FIFO: Commit() copies into it
  bool done_ = false;
  RemovedOnSignal on_signal_;  // temp_, until Commit() or Discard()
};

}  // namespace tgpt
