#include "io/video.h"

#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>

extern char** environ;

namespace tgpt {

bool ParseTonemap(const std::string& name, Tonemap* t) {
  if (name == "clamp") {
    *t = Tonemap::kClamp;
  } else if (name == "reinhard") {
    *t = Tonemap::kReinhard;
  } else if (name == "filmic") {
    *t = Tonemap::kFilmic;
  } else {
    return false;
  }
  return true;
}

double SrgbOetf(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x <= 0.0031308 ? 12.92 * x : 1.055 * std::pow(x, 1.0 / 2.4) - 0.055;
}

uint8_t DisplayValue(double x, double exposure, Tonemap tonemap) {
  if (!std::isfinite(x)) x = 0;
  x = std::max(0.0, x * std::exp2(exposure));
  switch (tonemap) {
    case Tonemap::kClamp:
      break;
    case Tonemap::kReinhard:
      x = x / (1.0 + x);
      break;
    case Tonemap::kFilmic:
      // ACES filmic fit (Narkowicz 2015).
      x = (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14);
      break;
  }
  return uint8_t(std::lround(255.0 * SrgbOetf(x)));
}

Status ToDisplay(const FrameBuffers& frame, double exposure, Tonemap tonemap, Rgb8Image* image) {
  if (!frame.HasLayer(Layer::kColor)) return Status::Error("frame has no R, G, B");
  image->width = frame.width();
  image->height = frame.height();
  image->rgb.resize(size_t(frame.pixel_count()) * 3);
  const auto planes = frame.LayerPlanes(Layer::kColor);
  for (int64_t i = 0; i < frame.pixel_count(); ++i) {
    for (int c = 0; c < 3; ++c)
      image->rgb[size_t(3 * i + c)] = DisplayValue(planes[c][size_t(i)], exposure, tonemap);
  }
  return Status::Ok();
}

void BurnLabel(const std::string& label, Rgb8Image* image) {
  if (label.empty() || image->width < 8 || image->height < 8) return;
  cv::Mat m(image->height, image->width, CV_8UC3, image->rgb.data());
  const double scale = std::clamp(image->height / 400.0, 0.35, 1.5);
  int baseline = 0;
  const cv::Size size = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &baseline);
  const int pad = 4;
  cv::rectangle(m,
                cv::Point(0, 0),
                cv::Point(size.width + 2 * pad, size.height + baseline + 2 * pad),
                cv::Scalar(0, 0, 0),
                cv::FILLED);
  cv::putText(m,
              label,
              cv::Point(pad, pad + size.height),
              cv::FONT_HERSHEY_SIMPLEX,
              scale,
              cv::Scalar(255, 255, 255),
              1,
              cv::LINE_AA);
}

namespace {

// Waits for child `pid` to end, watched by `on_signal` meanwhile (x264's
// flush may take seconds), and reaps it, returning its status. It is
// forgotten while it is a zombie, whose pid cannot be reused, so the
// handler never kills another process.
int Reap(RemovedOnSignal* on_signal, pid_t pid) {
  siginfo_t info;
  while (::waitid(P_PID, id_t(pid), &info, WEXITED | WNOWAIT) != 0 && errno == EINTR) {
  }
  on_signal->Forget();
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

}  // namespace

VideoWriter::~VideoWriter() { Abort(); }

void VideoWriter::Abort() {
  if (pipe_ >= 0) ::close(pipe_);
  pipe_ = -1;
  if (pid_ > 0) {
    ::kill(pid_, SIGTERM);
    Reap(&ffmpeg_on_signal_, pid_);
  }
  pid_ = -1;
  file_.reset();  // removes the temporary MP4
  std::error_code ec;
  if (!log_.empty()) std::filesystem::remove(log_, ec);
  log_.clear();
  log_on_signal_.Forget();
}

std::string VideoWriter::FfmpegMessage() const {
  std::ifstream in(log_);
  std::string line;
  std::getline(in, line);
  return line.empty() ? "" : ": " + line;
}

Status CheckVideoName(const std::string& path) {
  return CheckOutputExtension(path, {".mp4", ".m4v"}, "H.264 MP4");
}

Status VideoWriter::Open(const std::string& path, int width, int height, double fps) {
  TGPT_RETURN_IF_ERROR(CheckVideoName(path));
  if (width < 1 || height < 1) return Errorf("{}: empty {}x{} video", path, width, height);
  if (!(fps > 0) || !std::isfinite(fps)) return Errorf("{}: fps {} must be > 0", path, fps);
  TGPT_RETURN_IF_ERROR(CheckOutputFolder(path));
  path_ = path;
  file_ = std::make_unique<AtomicFile>(path);
  width_ = width;
  height_ = height;
  padded_width_ = width + (width % 2);
  padded_height_ = height + (height % 2);
  int fds[2];
  if (::pipe(fds) != 0) return Errorf("{}: cannot create a pipe to ffmpeg", path);
  const std::string size = fmt::format("{}x{}", padded_width_, padded_height_);
  const std::string rate = fmt::format("{}", fps);
  std::vector<std::string> args = {
      "ffmpeg",  "-nostdin", "-y",      "-loglevel", "error", "-f", "rawvideo", "-pix_fmt",
      "rgb24",   "-s",       size,      "-r",        rate,    "-i", "-",        "-c:v",
      "libx264", "-pix_fmt", "yuv420p", "-crf",      "18",    "-f", "mp4",      file_->temp_path()};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[0], STDIN_FILENO);
  posix_spawn_file_actions_addclose(&actions, fds[1]);
  // ffmpeg's messages go to a log beside the output; the first line is quoted in errors.
  log_ = file_->temp_path() + ".log";
  log_on_signal_.WatchFile(log_);
  posix_spawn_file_actions_addopen(
      &actions, STDERR_FILENO, log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  // The interrupt signals wait from the spawn until ffmpeg is watched, so
  // that none can leave it running; ffmpeg itself starts with the mask that
  // was.
  sigset_t interrupts, mask;
  sigemptyset(&interrupts);
  for (int s : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&interrupts, s);
  ::pthread_sigmask(SIG_BLOCK, &interrupts, &mask);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  posix_spawnattr_setsigmask(&attributes, &mask);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETSIGMASK);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, "ffmpeg", &actions, &attributes, argv.data(), environ);
  if (rc == 0) ffmpeg_on_signal_.WatchChild(pid);
  ::pthread_sigmask(SIG_SETMASK, &mask, nullptr);
  posix_spawnattr_destroy(&attributes);
  posix_spawn_file_actions_destroy(&actions);
  ::close(fds[0]);
  if (rc != 0) {
    ::close(fds[1]);
    file_.reset();
    return Errorf("{}: cannot run ffmpeg (is the Debian ffmpeg package installed?)", path);
  }
  ::signal(SIGPIPE, SIG_IGN);  // a dying ffmpeg gives a write error, not a signal
  pid_ = pid;
  pipe_ = fds[1];
  row_buffer_.assign(size_t(padded_width_) * padded_height_ * 3, 0);
  return Status::Ok();
}

Status VideoWriter::Write(const Rgb8Image& image) {
  if (pipe_ < 0) return Errorf("{}: video is not open", path_);
  if (image.width != width_ || image.height != height_) {
    return Errorf(
        "{}: frame is {}x{}, the video {}x{}", path_, image.width, image.height, width_, height_);
  }
  for (int y = 0; y < height_; ++y) {
    std::copy_n(image.rgb.data() + size_t(y) * width_ * 3,
                size_t(width_) * 3,
                row_buffer_.data() + size_t(y) * padded_width_ * 3);
  }
  size_t done = 0;
  while (done < row_buffer_.size()) {
    const ssize_t n = ::write(pipe_, row_buffer_.data() + done, row_buffer_.size() - done);
    if (n <= 0) {
      const std::string message = FfmpegMessage();
      Abort();
      return Errorf("{}: ffmpeg stopped accepting frames{}", path_, message);
    }
    done += size_t(n);
  }
  return Status::Ok();
}

Status VideoWriter::Finish() {
  if (pipe_ < 0) return Errorf("{}: video is not open", path_);
  ::close(pipe_);
  pipe_ = -1;
  const int status = Reap(&ffmpeg_on_signal_, pid_);
  pid_ = -1;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    const std::string message = FfmpegMessage();
    Abort();
    return Errorf("{}: ffmpeg failed (exit status {}){}",
                  path_,
                  WIFEXITED(status) ? WEXITSTATUS(status) : -1,
                  message);
  }
  if (Status s = file_->Commit(); !s.ok()) {
    Abort();
    return s;
  }
  file_.reset();
  std::error_code ec;
  std::filesystem::remove(log_, ec);
  log_.clear();
  log_on_signal_.Forget();
  return Status::Ok();
}

}  // namespace tgpt
