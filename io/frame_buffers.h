// FrameBuffers: the named float planes of one W x H frame (docs/format.md).
//
// A frame is a set of channels, each a planar row-major float image with y
// pointing down (EXR pixel space). Channels are looked up by name, never by
// position, and grouped into the layers of the tgpt frame format: the dx layer
// is the three planes dx.R, dx.G, dx.B.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace tgpt {

/// The layers of the frame format, in the order docs/format.md lists them.
enum class Layer {
  kColor,       // R G B: the primal colour (mean radiance)
  kDx,          // dx.R dx.G dx.B: I(x+1,y) - I(x,y), 0 in the last column
  kDy,          // dy.R dy.G dy.B: I(x,y+1) - I(x,y), 0 in the last row
  kDt,          // dt.R dt.G dt.B: I_{k+1}(p + forward_k(p)) - I_k(p)
  kDtValid,     // dt.valid: 1 where dt exists
  kForward,     // forward.u forward.v: p_next - p_cur, pixels, x right, y down
  kBackward,    // backward.u backward.v: p_prev - p_cur
  kAlbedo,      // albedo.R albedo.G albedo.B
  kNormal,      // N.X N.Y N.Z: world-space shading normal
  kDepth,       // depth.Z: distance from the camera
  kVariance,    // Variance.R/G/B: variance of the colour estimate's mean
  kDxVariance,  // dxVariance.R/G/B
  kDyVariance,  // dyVariance.R/G/B
  kDtVariance,  // dtVariance.R/G/B
  kEmitted,     // emitted.R/G/B: emitters seen directly through the pixel (part of R G B)
};

inline constexpr int kLayerCount = 15;

/// All layers, for iteration.
std::span<const Layer> AllLayers();

/// The layer's name as docs/format.md and error messages spell it ("dx", "color").
std::string_view LayerName(Layer layer);

/// Parses a layer name as LayerName() prints it.
std::optional<Layer> LayerFromName(std::string_view name);

/// The full channel names of a layer, e.g. {"dx.R", "dx.G", "dx.B"}.
std::span<const std::string_view> LayerChannels(Layer layer);

/// The tgpt header attributes of a frame (docs/format.md). Absent values stay unset.
struct FrameMetadata {
  // The format version this build writes.
  static constexpr int kCurrentFormatVersion = 1;

  std::optional<int> format_version;  // tgpt:formatVersion
  std::optional<int> frame;           // tgpt:frame
  std::optional<int> spp;             // tgpt:spp
  // Camera samples of albedo and N (apart from the paths); absent: spp.
  std::optional<int> aux_spp;                            // tgpt:auxSpp
  std::optional<int> seed;                               // tgpt:seed
  std::optional<std::string> scene;                      // tgpt:scene
  std::optional<std::string> mode;                       // tgpt:mode, "gpt" or "pt"
  std::optional<std::array<float, 16>> world_to_camera;  // worldToCamera, row-major
  std::optional<std::array<float, 16>> world_to_ndc;     // worldToNDC, row-major
  std::optional<std::string> motion_convention;          // tgpt:motionConvention
  // What made a reconstructed frame: the configuration text of
  // SequenceOptions::Fingerprint(), which a blend checks window files against.
  std::optional<std::string> reconstruction;  // tgpt:reconstruction
  // A window solution file: the window's number in the plan, and what
  // identifies the input frames it was solved from (a hash of their files'
  // resolved paths and sizes, SequenceReconstructor::WindowInputs).
  std::optional<int> window;          // tgpt:window
  std::optional<std::string> inputs;  // tgpt:inputs
  // What dx, dy and dt are differences of: kGradientsOfRadiance (the colour;
  // also assumed when absent) or kGradientsOfIndirect (colour - emitted,
  // the very-direct split of docs/format.md).
  std::optional<std::string> gradients;  // tgpt:gradients
  // gpt frames: what the colour is, kPrimalMis (the MIS-combined primal of
  // the base paths and their neighbours' offsets) or kPrimalBase (the base
  // paths alone, as in gpt frames written before the attribute). Not on
  // reconstructed frames.
  std::optional<std::string> primal;  // tgpt:primal
  // gpt frames with dt: which pixel of frame k+1 dt pairs with p.
  // kDtMotionWholePixels: p + round(forward_k(p)), rounding halves away
  // from zero (motion/warp.h's WholePixelMotion), as tgpt's renderer pairs
  // them; absent: p + forward_k(p), sampled bilinearly.
  std::optional<std::string> dt_motion;  // tgpt:dtMotion
};

inline constexpr std::string_view kDtMotionWholePixels = "whole pixels";

inline constexpr std::string_view kPrimalMis = "mis";
inline constexpr std::string_view kPrimalBase = "base";

inline constexpr std::string_view kGradientsOfRadiance = "radiance";
inline constexpr std::string_view kGradientsOfIndirect = "radiance - emitted";

/// The motion convention string written in tgpt:motionConvention.
inline constexpr std::string_view kMotionConvention =
    "forward = p_next - p_cur, backward = p_prev - p_cur; pixels; x right, y down "
    "(OpenCV flow convention)";

/// The named float planes of one frame, plus its metadata.
class FrameBuffers {
 public:
  FrameBuffers() = default;
  FrameBuffers(int width, int height) : width_(width), height_(height) {}

  int width() const { return width_; }
  int height() const { return height_; }
  int64_t pixel_count() const { return int64_t(width_) * height_; }

  /// Adds a zero-filled channel (or returns the existing one) and returns its plane.
  std::span<float> AddChannel(const std::string& name);
  /// Adds all channels of a layer, zero-filled.
  void AddLayer(Layer layer);
  /// Removes a channel if present.
  void RemoveChannel(const std::string& name);

  bool HasChannel(std::string_view name) const;
  /// True when every channel of the layer is present.
  bool HasLayer(Layer layer) const;

  /// The plane of a channel; empty when absent.
  std::span<float> Channel(std::string_view name);
  std::span<const float> Channel(std::string_view name) const;

  /// The planes of a layer, in LayerChannels() order. The layer must be present.
  std::vector<std::span<float>> LayerPlanes(Layer layer);
  std::vector<std::span<const float>> LayerPlanes(Layer layer) const;

  /// Channel names, sorted.
  std::vector<std::string> ChannelNames() const;
  /// The layers of the format that are fully present.
  std::vector<Layer> Layers() const;

  FrameMetadata& metadata() { return metadata_; }
  const FrameMetadata& metadata() const { return metadata_; }

  /// Header attributes that are not part of FrameMetadata, as "name" -> printable text.
  /// Filled by ReadFrame for `tgpt info`; not written back.
  std::map<std::string, std::string>& other_attributes() { return other_attributes_; }
  const std::map<std::string, std::string>& other_attributes() const { return other_attributes_; }

 private:
  int width_ = 0;
  int height_ = 0;
  std::map<std::string, std::vector<float>, std::less<>> channels_;
  FrameMetadata metadata_;
  std::map<std::string, std::string> other_attributes_;
};

}  // namespace tgpt
