// Reading and writing tgpt frames as single-part scanline OpenEXR files.
//
// The contract is docs/format.md: FLOAT channels, ZIP compression, channels
// found by name. Reading is defensive, because frames come from other tools
// and from damaged disks: the header is parsed first with OpenEXR's core
// library under size limits, the claimed pixel count is checked against the
// file size before anything is allocated, and every OpenEXR exception is
// caught and turned into a Status naming the file.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "io/frame_buffers.h"
#include "io/status.h"

namespace tgpt {

/// What a file's header says, read without decoding pixels.
struct FrameHeader {
  int width = 0;
  int height = 0;
  std::vector<std::string> channels;  // sorted, as OpenEXR stores them
  std::string compression;            // "zip", "piz", ...
  FrameMetadata metadata;
  std::map<std::string, std::string> other_attributes;  // name -> printable text
  int64_t file_bytes = 0;

  bool HasChannel(std::string_view name) const;
  bool HasLayer(Layer layer) const;
  /// The format layers whose channels are all present.
  std::vector<Layer> Layers() const;
};

/// Limits the reader enforces before allocating (hostile or damaged files).
struct ReadLimits {
  // Largest width or height accepted, in pixels.
  int max_dimension = 1 << 16;
  // Largest decoded size accepted: pixels x channels x 4 bytes. 8 GiB fits a
  // 4K frame with every layer of the format several times over.
  int64_t max_decoded_bytes = int64_t(8) << 30;
  // A compressed file cannot decode to more than this many times its size.
  // zlib's ceiling is about 1032:1; PIZ and DWA on constant images go
  // further, so the bound is generous while still rejecting headers that
  // claim 10^8 pixels in a few hundred bytes.
  double max_compression_ratio = 1e4;
  // Decoded bytes always allowed on top of the ratio, for tiny files.
  int64_t ratio_slack_bytes = int64_t(1) << 20;
};

/// Reads the header of `path`.
Status ReadFrameHeader(const std::string& path,
                       FrameHeader* header,
                       const ReadLimits& limits = ReadLimits());

/// Reads `path` into `frame`. When `channels` is non-empty, reads only those
/// channels, and it is an error if one is missing.
Status ReadFrame(const std::string& path,
                 FrameBuffers* frame,
                 const std::vector<std::string>& channels = {},
                 const ReadLimits& limits = ReadLimits());

/// A frame may be written to `path`: its name ends in .exr (or `path` is
/// an existing device). Checked by WriteFrame, and by the commands before
/// their work, so that `--out x.%04d.jpg` fails at once.
Status CheckFrameName(const std::string& path);

/// Writes `frame` to `path` as a FLOAT, ZIP-compressed scanline EXR with the
/// tgpt attributes; `path` passes CheckFrameName. Atomic: writes a temporary file in the same
/// folder and renames it, so a failed write never leaves a partial file at `path`.
Status WriteFrame(const std::string& path, const FrameBuffers& frame);

/// Sets how many threads OpenEXR uses to decompress and compress a file's
/// line blocks (0: as many as oneTBB may use, which respects CPU affinity;
/// `tgpt` sets that at start). The blocks are independent, so the bytes
/// written and the values read do not depend on it; a six-frame 256x256 dct
/// reconstruction takes 0.83 s instead of 1.30 s on two cores. OpenEXR's
/// pool does not survive fork(), which is why the Python module leaves it
/// at its default of none (the calling thread does the work).
void SetExrThreads(int threads);

}  // namespace tgpt
