// Layer maps: reading frames whose channels follow another tool's names.
//
// A LayerMap says where each channel of the tgpt format (docs/format.md)
// is in a file, and by what factor it is scaled on the way in:
//
//   tgpt(c) = scale_c * file(source_c).
//
// A scale other than 1 only ever converts a motion convention; this file is
// the one implementation of those conversions (docs/format.md, "Other
// renderers' files"):
//
//   Blender/Cycles Vector pass (pixels, y up): XY = p_prev - p_cur and
//   ZW = p_cur - p_next, so forward = (-Z, W) and backward = (X, -Y).
//   Nuke / OpenEXR forward.u/v, backward.u/v (pixels, y up): v flips sign.
//
// Maps come from a file's header (Detect: tgpt's own names, a Blender
// multilayer EXR, a Nuke EXR) or from a JSON file (FromJsonFile). Readers
// then see only tgpt names: MapHeader renames a header's channels and
// ReadMappedFrame reads, renames and scales the pixels.
#pragma once

#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "io/exr_io.h"
#include "io/frame_buffers.h"
#include "io/status.h"

namespace tgpt {

/// Where one tgpt channel is in a file.
struct ChannelSource {
  std::string channel;  // the file's channel name
  float scale = 1.0f;   // tgpt value = scale * file value
};

/// How one file's channels become tgpt's: a tgpt channel -> ChannelSource
/// table (empty for tgpt's own files), and its description.
class LayerMap {
 public:
  /// The tgpt convention: every channel is read under its own name.
  LayerMap() = default;

  /// The map for a file with these header contents. `convention` is "auto"
  /// (tgpt attributes or names -> tgpt; "<view layer>.Combined.R" -> Blender;
  /// a "nuke/..." attribute -> Nuke), "tgpt", "nuke", "blender" or
  /// "blender:<view layer>". An error names `path` and the channel at fault
  /// (for example a Vector pass without all of X Y Z W).
  static Status Detect(const std::string& path,
                       const FrameHeader& header,
                       std::string_view convention,
                       LayerMap* map);

  /// Reads a JSON map (docs/format.md): an object from layer names (as
  /// LayerName() prints them, plus "vector" for a Blender-style four-channel
  /// Vector pass) to arrays of the file's channel names, and optionally
  /// "motion_y": "down" (default) or "up". An error names `path` and the key.
  static Status FromJsonFile(const std::string& path, LayerMap* map);

  /// The map `layers` names for the file `path` with this header: a JSON
  /// map's path (ending in .json) or a Detect convention.
  static Status ForFile(const std::string& path,
                        const FrameHeader& header,
                        const std::string& layers,
                        LayerMap* map);

  /// True for the tgpt convention (no renaming, every channel passes).
  bool is_identity() const { return sources_.empty(); }
  /// "tgpt", "Blender/Cycles multilayer (view layer 'ViewLayer')", "Nuke", or the JSON file.
  const std::string& description() const { return description_; }
  /// tgpt channel -> source, for the channels the map provides.
  const std::map<std::string, ChannelSource, std::less<>>& sources() const { return sources_; }

  /// The header as tgpt sees it: channels renamed to tgpt names (only the
  /// mapped ones), everything else kept. An error names `path` and the
  /// first mapped channel the file lacks.
  Status MapHeader(const std::string& path, FrameHeader* header) const;

  /// One line per mapped layer, "forward <- -ViewLayer.Vector.Z, ViewLayer.Vector.W".
  std::vector<std::string> DescribeLayers() const;

 private:
  // Adds tgpt channel `target` read from `source`; an error when `source`
  // is already used or `target` is already mapped.
  Status Add(const std::string& where,
             const std::string& target,
             const std::string& source,
             float scale);

  // Detect's conventions, each adding to this map, which must be empty
  // (Detect's own). An error names `path` and the channel, pass or view
  // layer at fault.
  // A Nuke file's channels: motion y up, Z as depth.
  Status AddNukeChannels(const std::string& path, const FrameHeader& header);
  // A Blender multilayer file's view layer (the file's only one when
  // `view_layer` is empty).
  Status AddBlenderChannels(const std::string& path,
                            const FrameHeader& header,
                            std::string view_layer);

  std::string description_ = "tgpt";
  std::map<std::string, ChannelSource, std::less<>> sources_;
};

/// Reads `path` through `map`: the tgpt `channels` (all that the map
/// provides when empty), renamed and scaled. With the identity map this is
/// ReadFrame.
Status ReadMappedFrame(const std::string& path,
                       const LayerMap& map,
                       FrameBuffers* frame,
                       const std::vector<std::string>& channels = {});

/// True when `layers` (the --layers value) is a JSON map's path (ending in
/// .json) rather than a convention name: a file the run reads, which no
/// output may overwrite.
bool IsLayerMapFile(std::string_view layers);

}  // namespace tgpt
