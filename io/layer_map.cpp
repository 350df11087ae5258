#include "io/layer_map.h"

#include <fmt/format.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <optional>
#include <utility>

#include "io/text_file.h"

namespace tgpt {
namespace {

bool Has(const FrameHeader& header, const std::string& channel) {
  return header.HasChannel(channel);
}

// The view layers of a Blender multilayer file: every "<name>" with a
// "<name>.Combined.R" channel.
std::vector<std::string> BlenderViewLayers(const FrameHeader& header) {
  constexpr std::string_view kSuffix = ".Combined.R";
  std::vector<std::string> layers;
  for (const std::string& c : header.channels) {
    if (c.size() > kSuffix.size() && c.ends_with(kSuffix)) {
      layers.push_back(c.substr(0, c.size() - kSuffix.size()));
    }
  }
  return layers;
}

bool IsTgptFile(const FrameHeader& header) {
  return header.metadata.format_version.has_value() ||
         header.metadata.motion_convention.has_value();
}

bool IsNukeFile(const FrameHeader& header) {
  return std::any_of(header.other_attributes.begin(),
                     header.other_attributes.end(),
                     [](const auto& a) { return a.first.starts_with("nuke/"); });
}

// A group of channels that must be present together: returns true when all
// are, false when none is, and an error naming the first missing one when
// only some are.
Status GroupPresent(const std::string& path,
                    const FrameHeader& header,
                    const std::vector<std::string>& channels,
                    std::string_view pass,
                    bool* present) {
  std::vector<std::string> missing;
  for (const std::string& c : channels) {
    if (!Has(header, c)) missing.push_back(c);
  }
  *present = missing.empty();
  if (missing.empty() || missing.size() == channels.size()) return Status::Ok();
  return Errorf("{}: {} lacks channel '{}' (it needs {})",
                path,
                pass,
                missing.front(),
                fmt::join(channels, ", "));
}

}  // namespace

Status LayerMap::Add(const std::string& where,
                     const std::string& target,
                     const std::string& source,
                     float scale) {
  for (const auto& [t, s] : sources_) {
    if (s.channel == source) {
      return Errorf("{}: channel '{}' is mapped twice (to {} and {})", where, source, t, target);
    }
  }
  if (!sources_.emplace(target, ChannelSource{source, scale}).second) {
    return Errorf("{}: tgpt channel '{}' is mapped twice", where, target);
  }
  return Status::Ok();
}

Status LayerMap::Detect(const std::string& path,
                        const FrameHeader& header,
                        std::string_view convention,
                        LayerMap* map) {
  std::string view_layer;
  std::string kind(convention);
  if (convention.starts_with("blender:")) {
    view_layer = std::string(convention.substr(8));
    kind = "blender";
  }
  if (kind == "auto") {
    if (IsTgptFile(header)) {
      kind = "tgpt";
    } else if (!BlenderViewLayers(header).empty()) {
      kind = "blender";
    } else if (IsNukeFile(header)) {
      kind = "nuke";
    } else {
      kind = "tgpt";
    }
  }
  LayerMap m;
  if (kind == "tgpt") {
    *map = LayerMap();
    return Status::Ok();
  }
  if (kind == "nuke") {
    TGPT_RETURN_IF_ERROR(m.AddNukeChannels(path, header));
  } else if (kind == "blender") {
    TGPT_RETURN_IF_ERROR(m.AddBlenderChannels(path, header, std::move(view_layer)));
  } else {
    return Errorf("layer convention '{}' is not auto, tgpt, nuke, blender or blender:<view layer>",
                  convention);
  }
  *map = std::move(m);
  return Status::Ok();
}

Status LayerMap::AddNukeChannels(const std::string& path, const FrameHeader& header) {
  description_ = "Nuke (motion y up, Z as depth)";
  for (Layer layer : AllLayers()) {
    if (layer == Layer::kDepth) continue;
    const bool motion = layer == Layer::kForward || layer == Layer::kBackward;
    std::vector<std::string> channels(LayerChannels(layer).begin(), LayerChannels(layer).end());
    if (layer == Layer::kNormal && !Has(header, "N.X")) {
      // Nuke also writes normals as N.x N.y N.z or N.red N.green N.blue.
      for (std::vector<std::string> alt :
           {std::vector<std::string>{"N.x", "N.y", "N.z"},
            std::vector<std::string>{"N.red", "N.green", "N.blue"}}) {
        if (Has(header, alt[0])) channels = alt;
      }
    }
    bool present = false;
    TGPT_RETURN_IF_ERROR(GroupPresent(path, header, channels, LayerName(layer), &present));
    if (!present) continue;
    const auto targets = LayerChannels(layer);
    for (size_t i = 0; i < channels.size(); ++i) {
      const float scale = motion && i == 1 ? -1.0f : 1.0f;
      TGPT_RETURN_IF_ERROR(Add(path, std::string(targets[i]), channels[i], scale));
    }
  }
  if (Has(header, "depth.Z")) {
    TGPT_RETURN_IF_ERROR(Add(path, "depth.Z", "depth.Z", 1.0f));
  } else if (Has(header, "Z")) {
    TGPT_RETURN_IF_ERROR(Add(path, "depth.Z", "Z", 1.0f));
  }
  if (!sources_.count("R")) return Errorf("{}: a Nuke file needs channels R G B", path);
  return Status::Ok();
}

Status LayerMap::AddBlenderChannels(const std::string& path,
                                    const FrameHeader& header,
                                    std::string view_layer) {
  const std::vector<std::string> view_layers = BlenderViewLayers(header);
  if (view_layer.empty()) {
    if (view_layers.empty()) {
      return Errorf("{}: not a Blender multilayer file (no '<view layer>.Combined.R' channel)",
                    path);
    }
    if (view_layers.size() > 1) {
      return Errorf("{}: several view layers ({}); choose one with --layers blender:{}",
                    path,
                    fmt::join(view_layers, ", "),
                    view_layers.front());
    }
    view_layer = view_layers.front();
  }
  description_ = fmt::format("Blender/Cycles multilayer (view layer '{}')", view_layer);
  const std::string v = view_layer + ".";
  // Each tgpt layer from the first pass of its list that the file has.
  struct Rule {
    Layer layer;
    std::vector<std::string> passes;
    std::string_view suffixes;  // one letter per channel
  };
  const Rule rules[] = {
      {Layer::kColor, {"Combined"}, "RGB"},
      {Layer::kAlbedo, {"Denoising Albedo", "DiffCol"}, "RGB"},
      {Layer::kNormal, {"Normal", "Denoising Normal"}, "XYZ"},
      {Layer::kDepth, {"Depth", "Denoising Depth"}, "Z"},
  };
  for (const Rule& rule : rules) {
    for (const std::string& pass : rule.passes) {
      std::vector<std::string> channels;
      for (char s : rule.suffixes) channels.push_back(fmt::format("{}{}.{}", v, pass, s));
      bool present = false;
      TGPT_RETURN_IF_ERROR(
          GroupPresent(path, header, channels, fmt::format("the {} pass", pass), &present));
      if (!present) continue;
      const auto targets = LayerChannels(rule.layer);
      for (size_t i = 0; i < channels.size(); ++i) {
        TGPT_RETURN_IF_ERROR(Add(path, std::string(targets[i]), channels[i], 1.0f));
      }
      break;
    }
  }
  if (!sources_.count("R")) {
    return Errorf("{}: no '{}Combined.R/G/B' channels (view layer '{}')", path, v, view_layer);
  }
  // The Vector pass: exactly X Y Z W, or none.
  std::vector<std::string> vector_channels;
  for (const std::string& c : header.channels) {
    if (c.starts_with(v + "Vector.")) vector_channels.push_back(c.substr(v.size() + 7));
  }
  if (!vector_channels.empty()) {
    std::sort(vector_channels.begin(), vector_channels.end());
    if (vector_channels != std::vector<std::string>{"W", "X", "Y", "Z"}) {
      return Errorf("{}: the Vector pass has channels {}; it needs X Y Z W ({}Vector.*)",
                    path,
                    fmt::join(vector_channels, " "),
                    v);
    }
    TGPT_RETURN_IF_ERROR(Add(path, "backward.u", v + "Vector.X", 1.0f));
    TGPT_RETURN_IF_ERROR(Add(path, "backward.v", v + "Vector.Y", -1.0f));
    TGPT_RETURN_IF_ERROR(Add(path, "forward.u", v + "Vector.Z", -1.0f));
    TGPT_RETURN_IF_ERROR(Add(path, "forward.v", v + "Vector.W", 1.0f));
  }
  return Status::Ok();
}

Status LayerMap::FromJsonFile(const std::string& path, LayerMap* map) {
  std::string text;
  TGPT_RETURN_IF_ERROR(ReadTextFile(path, "the layer map", &text));
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return Errorf("{}: not valid JSON", path);
  if (!j.is_object()) return Errorf("{}: a layer map is a JSON object", path);
  float motion_v = 1.0f;
  if (j.contains("motion_y")) {
    const nlohmann::json& y = j["motion_y"];
    if (!y.is_string() || (y != "up" && y != "down")) {
      return Errorf("{}: \"motion_y\" is \"up\" or \"down\"", path);
    }
    if (y == "up") motion_v = -1.0f;
  }
  LayerMap m;
  m.description_ = fmt::format("layer map {}", path);
  for (const auto& [key, value] : j.items()) {
    if (key == "motion_y") continue;
    const bool vector = key == "vector";
    const std::optional<Layer> layer = LayerFromName(key);
    if (!vector && !layer) {
      return Errorf(
          "{}: unknown layer '{}' (layers are those of docs/format.md, or \"vector\")", path, key);
    }
    const size_t want = vector ? 4 : LayerChannels(*layer).size();
    if (!value.is_array() || value.size() != want ||
        !std::all_of(value.begin(), value.end(), [](const auto& s) { return s.is_string(); })) {
      return Errorf("{}: layer '{}' needs an array of {} channel names", path, key, want);
    }
    std::vector<std::string> names;
    for (const auto& s : value) names.push_back(s.get<std::string>());
    if (vector) {
      if (j.contains("forward") || j.contains("backward")) {
        return Errorf("{}: \"vector\" and \"forward\"/\"backward\" both give the motion", path);
      }
      TGPT_RETURN_IF_ERROR(m.Add(path, "backward.u", names[0], 1.0f));
      TGPT_RETURN_IF_ERROR(m.Add(path, "backward.v", names[1], -1.0f));
      TGPT_RETURN_IF_ERROR(m.Add(path, "forward.u", names[2], -1.0f));
      TGPT_RETURN_IF_ERROR(m.Add(path, "forward.v", names[3], 1.0f));
      continue;
    }
    const bool motion = *layer == Layer::kForward || *layer == Layer::kBackward;
    const auto targets = LayerChannels(*layer);
    for (size_t i = 0; i < names.size(); ++i) {
      const float scale = motion && i == 1 ? motion_v : 1.0f;
      TGPT_RETURN_IF_ERROR(m.Add(path, std::string(targets[i]), names[i], scale));
    }
  }
  if (!m.sources_.count("R")) return Errorf("{}: the map has no \"color\" layer", path);
  *map = std::move(m);
  return Status::Ok();
}

Status LayerMap::ForFile(const std::string& path,
                         const FrameHeader& header,
                         const std::string& layers,
                         LayerMap* map) {
  if (IsLayerMapFile(layers)) return FromJsonFile(layers, map);
  return Detect(path, header, layers, map);
}

bool IsLayerMapFile(std::string_view layers) { return layers.ends_with(".json"); }

Status LayerMap::MapHeader(const std::string& path, FrameHeader* header) const {
  if (is_identity()) return Status::Ok();
  std::vector<std::string> channels;
  for (const auto& [target, source] : sources_) {
    if (!header->HasChannel(source.channel)) {
      return Errorf(
          "{}: missing channel '{}' (tgpt {}, {})", path, source.channel, target, description_);
    }
    channels.push_back(target);
  }
  std::sort(channels.begin(), channels.end());
  header->channels = std::move(channels);
  return Status::Ok();
}

std::vector<std::string> LayerMap::DescribeLayers() const {
  std::vector<std::string> lines;
  if (is_identity()) return lines;
  for (Layer layer : AllLayers()) {
    std::vector<std::string> parts;
    for (std::string_view c : LayerChannels(layer)) {
      auto it = sources_.find(c);
      if (it == sources_.end()) break;
      parts.push_back(fmt::format("{}{}", it->second.scale < 0 ? "-" : "", it->second.channel));
    }
    if (parts.size() == LayerChannels(layer).size()) {
      lines.push_back(fmt::format("{} <- {}", LayerName(layer), fmt::join(parts, ", ")));
    }
  }
  return lines;
}

Status ReadMappedFrame(const std::string& path,
                       const LayerMap& map,
                       FrameBuffers* frame,
                       const std::vector<std::string>& channels) {
  if (map.is_identity()) return ReadFrame(path, frame, channels);
  std::vector<std::string> targets = channels;
  if (targets.empty()) {
    for (const auto& [target, source] : map.sources()) targets.push_back(target);
  }
  std::vector<std::string> sources;
  for (const std::string& t : targets) {
    auto it = map.sources().find(t);
    if (it == map.sources().end()) {
      return Errorf(
          "{}: missing channel '{}' ({} does not provide it)", path, t, map.description());
    }
    sources.push_back(it->second.channel);
  }
  FrameBuffers raw;
  TGPT_RETURN_IF_ERROR(ReadFrame(path, &raw, sources));
  FrameBuffers out(raw.width(), raw.height());
  out.metadata() = raw.metadata();
  out.other_attributes() = raw.other_attributes();
  for (size_t i = 0; i < targets.size(); ++i) {
    const ChannelSource& s = map.sources().find(targets[i])->second;
    std::span<const float> in = raw.Channel(s.channel);
    std::span<float> plane = out.AddChannel(targets[i]);
    for (size_t p = 0; p < plane.size(); ++p) plane[p] = s.scale * in[p];
  }
  *frame = std::move(out);
  return Status::Ok();
}

}  // namespace tgpt
