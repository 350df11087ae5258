#include "io/frame_buffers.h"

#include "io/check.h"

namespace tgpt {
namespace {

struct LayerSpec {
  Layer layer;
  std::string_view name;
  std::vector<std::string_view> channels;
};

const std::vector<LayerSpec>& LayerSpecs() {
  static const std::vector<LayerSpec> specs = {
      {Layer::kColor, "color", {"R", "G", "B"}},
      {Layer::kDx, "dx", {"dx.R", "dx.G", "dx.B"}},
      {Layer::kDy, "dy", {"dy.R", "dy.G", "dy.B"}},
      {Layer::kDt, "dt", {"dt.R", "dt.G", "dt.B"}},
      {Layer::kDtValid, "dt.valid", {"dt.valid"}},
      {Layer::kForward, "forward", {"forward.u", "forward.v"}},
      {Layer::kBackward, "backward", {"backward.u", "backward.v"}},
      {Layer::kAlbedo, "albedo", {"albedo.R", "albedo.G", "albedo.B"}},
      {Layer::kNormal, "N", {"N.X", "N.Y", "N.Z"}},
      {Layer::kDepth, "depth", {"depth.Z"}},
      {Layer::kVariance, "Variance", {"Variance.R", "Variance.G", "Variance.B"}},
      {Layer::kDxVariance, "dxVariance", {"dxVariance.R", "dxVariance.G", "dxVariance.B"}},
      {Layer::kDyVariance, "dyVariance", {"dyVariance.R", "dyVariance.G", "dyVariance.B"}},
      {Layer::kDtVariance, "dtVariance", {"dtVariance.R", "dtVariance.G", "dtVariance.B"}},
      {Layer::kEmitted, "emitted", {"emitted.R", "emitted.G", "emitted.B"}},
  };
  return specs;
}

const LayerSpec& Spec(Layer layer) {
  const LayerSpec& spec = LayerSpecs()[static_cast<int>(layer)];
  TGPT_CHECK(spec.layer == layer) << "layer table out of order";
  return spec;
}

}  // namespace

std::span<const Layer> AllLayers() {
  static const std::array<Layer, kLayerCount> layers = [] {
    std::array<Layer, kLayerCount> all{};
    for (int i = 0; i < kLayerCount; ++i) all[i] = static_cast<Layer>(i);
    return all;
  }();
  return layers;
}

std::string_view LayerName(Layer layer) { return Spec(layer).name; }

std::optional<Layer> LayerFromName(std::string_view name) {
  for (const LayerSpec& spec : LayerSpecs()) {
    if (spec.name == name) return spec.layer;
  }
  return std::nullopt;
}

std::span<const std::string_view> LayerChannels(Layer layer) { return Spec(layer).channels; }

std::span<float> FrameBuffers::AddChannel(const std::string& name) {
  auto [it, inserted] = channels_.try_emplace(name);
  if (inserted) it->second.assign(size_t(pixel_count()), 0.0f);
  return it->second;
}

void FrameBuffers::AddLayer(Layer layer) {
  for (std::string_view channel : LayerChannels(layer)) AddChannel(std::string(channel));
}

void FrameBuffers::RemoveChannel(const std::string& name) { channels_.erase(name); }

bool FrameBuffers::HasChannel(std::string_view name) const {
  return channels_.find(name) != channels_.end();
}

bool FrameBuffers::HasLayer(Layer layer) const {
  for (std::string_view channel : LayerChannels(layer)) {
    if (!HasChannel(channel)) return false;
  }
  return true;
}

std::span<float> FrameBuffers::Channel(std::string_view name) {
  auto it = channels_.find(name);
  if (it == channels_.end()) return {};
  return it->second;
}

std::span<const float> FrameBuffers::Channel(std::string_view name) const {
  auto it = channels_.find(name);
  if (it == channels_.end()) return {};
  return it->second;
}

std::vector<std::span<float>> FrameBuffers::LayerPlanes(Layer layer) {
  TGPT_CHECK(HasLayer(layer)) << "missing layer " << LayerName(layer);
  std::vector<std::span<float>> planes;
  for (std::string_view channel : LayerChannels(layer)) planes.push_back(Channel(channel));
  return planes;
}

std::vector<std::span<const float>> FrameBuffers::LayerPlanes(Layer layer) const {
  TGPT_CHECK(HasLayer(layer)) << "missing layer " << LayerName(layer);
  std::vector<std::span<const float>> planes;
  for (std::string_view channel : LayerChannels(layer)) planes.push_back(Channel(channel));
  return planes;
}

std::vector<std::string> FrameBuffers::ChannelNames() const {
  std::vector<std::string> names;
  for (const auto& [name, plane] : channels_) names.push_back(name);
  return names;
}

std::vector<Layer> FrameBuffers::Layers() const {
  std::vector<Layer> layers;
  for (Layer layer : AllLayers()) {
    if (HasLayer(layer)) layers.push_back(layer);
  }
  return layers;
}

}  // namespace tgpt
