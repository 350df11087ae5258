// Frame sequences: file patterns, frame lists, and checked opening.
//
// A pattern names one file per frame: "dir/name.%04d.exr" (printf style) or
// "dir/name.####.exr" (one '#' per digit, as oiiotool and Nuke write it). A
// pattern with no placeholder names a single file. Frame lists follow
// oiiotool's --frames syntax: "1-10", "1-10x2", "3,5,7", or a mix "1-3,8".
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "io/exr_io.h"
#include "io/layer_map.h"
#include "io/status.h"

namespace tgpt {

/// A per-frame file name pattern.
class SequencePattern {
 public:
  /// Parses `pattern`; an error names a malformed placeholder.
  static Status Parse(const std::string& pattern, SequencePattern* out);

  /// The file of frame `frame`.
  std::string Path(int frame) const;
  /// True when the pattern has no placeholder and names one file.
  bool is_single_file() const { return !has_placeholder_; }
  const std::string& text() const { return text_; }

  /// The frames whose files exist on disk, sorted ascending.
  Status ListFrames(std::vector<int>* frames) const;

 private:
  std::string text_;
  std::string prefix_;
  std::string suffix_;
  int digits_ = 0;  // zero-padded width; 0 means no padding (%d)
  bool has_placeholder_ = false;
};

/// Parses an oiiotool-style frame list into frame numbers, in the order given.
/// Frames are non-negative; ranges ascend; a frame may appear only once.
Status ParseFrameList(std::string_view spec, std::vector<int>* frames);

/// The frames of `pattern` to process: the parsed `frame_list` when it is
/// non-empty, otherwise every frame on disk (an error when there is none).
Status ResolveFrames(const SequencePattern& pattern,
                     const std::string& frame_list,
                     std::vector<int>* frames);

/// A sequence whose files were all checked up front: every file exists, is
/// an EXR, has the required layers, and has the same size as the first.
/// Files are read through one layer map (io/layer_map.h), so headers and
/// frames carry tgpt channel names whatever tool wrote them.
class FrameSequence {
 public:
  /// Opens `frames` of `pattern`, reading only the headers. `layers` is a
  /// LayerMap::Detect convention ("auto" detects it from the first file) or
  /// the path of a JSON layer map (ending in .json); every file must have
  /// the map's channels. `needed_by` ("needed by --solver cg", say) ends
  /// the error for a missing required layer, in parentheses, and no other.
  static Status Open(const SequencePattern& pattern,
                     const std::vector<int>& frames,
                     const std::vector<Layer>& required_layers,
                     FrameSequence* out,
                     const std::string& layers = "auto",
                     std::string_view needed_by = {});

  int size() const { return int(frames_.size()); }
  int width() const { return width_; }
  int height() const { return height_; }
  int frame_number(int index) const { return frames_[index]; }
  const std::string& path(int index) const { return paths_[index]; }
  const std::vector<std::string>& paths() const { return paths_; }
  /// The file's header, with the map's tgpt channel names.
  const FrameHeader& header(int index) const { return headers_[index]; }
  /// The map every file is read through (detected from the first file).
  const LayerMap& layer_map() const { return map_; }

  /// Reads the frame at `index` (all channels, or only `channels`).
  Status Read(int index, FrameBuffers* frame, const std::vector<std::string>& channels = {}) const;

 private:
  std::vector<int> frames_;
  std::vector<std::string> paths_;
  std::vector<FrameHeader> headers_;
  LayerMap map_;
  int width_ = 0;
  int height_ = 0;
};

/// Refuses a run whose outputs would overwrite one of its inputs.
Status CheckOutputsAreNotInputs(const std::vector<std::string>& inputs,
                                const std::vector<std::string>& outputs);

}  // namespace tgpt
