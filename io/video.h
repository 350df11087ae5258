// Display transforms and H.264 video output.
//
// Linear radiance is scaled by 2^exposure, tonemapped (clamp, Reinhard, or
// the ACES filmic fit of Narkowicz 2015), encoded with the sRGB OETF and
// quantised to 8 bits in our own code; the Debian ffmpeg binary then encodes
// 8-bit H.264, yuv420p, through a pipe. Odd sizes are padded to even with
// black, as yuv420p needs.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "io/atomic_file.h"
#include "io/frame_buffers.h"
#include "io/status.h"

namespace tgpt {

enum class Tonemap { kClamp, kReinhard, kFilmic };

bool ParseTonemap(const std::string& name, Tonemap* tonemap);

/// The sRGB OETF of a linear value in [0, 1].
double SrgbOetf(double linear);

/// 8-bit sRGB of linear radiance x: OETF(tonemap(x * 2^exposure)).
uint8_t DisplayValue(double x, double exposure, Tonemap tonemap);

/// An 8-bit RGB image, interleaved, row-major.
struct Rgb8Image {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;
};

/// The display image of a frame's R, G, B.
Status ToDisplay(const FrameBuffers& frame, double exposure, Tonemap tonemap, Rgb8Image* image);

/// Draws `label` in the top-left corner (white text on a dark box).
void BurnLabel(const std::string& label, Rgb8Image* image);

/// A video may be written to `path`: its name ends in .mp4 or .m4v (or
/// `path` is an existing device), since VideoWriter writes MP4 whatever the
/// name. Checked by Open, before ffmpeg starts, and by farm for --video.
Status CheckVideoName(const std::string& path);

/// Writes frames to an H.264 MP4 with ffmpeg. The file appears at `path`
/// only when Finish() succeeds (temporary file, then rename).
class VideoWriter {
 public:
  VideoWriter() = default;
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  /// Starts ffmpeg for frames of width x height (padded to even); `path`
  /// passes CheckVideoName.
  Status Open(const std::string& path, int width, int height, double fps);
  Status Write(const Rgb8Image& image);
  Status Finish();

 private:
  void Abort();
  std::string FfmpegMessage() const;
  std::string path_, log_;
  std::unique_ptr<AtomicFile> file_;  // the MP4 being written
  int width_ = 0, height_ = 0, padded_width_ = 0, padded_height_ = 0;
  int pipe_ = -1;
  int pid_ = -1;
  RemovedOnSignal ffmpeg_on_signal_, log_on_signal_;  // pid_ and log_
  std::vector<uint8_t> row_buffer_;
};

}  // namespace tgpt
