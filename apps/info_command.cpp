// tgpt info FILE...: what a frame file holds.
#include <iostream>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/exr_io.h"
#include "io/layer_map.h"
#include "io/validate.h"

namespace tgpt {
namespace {

struct InfoArgs {
  std::vector<std::string> files;
  std::string json;
  std::string layers = "auto";
  bool no_stats = false;
};

nlohmann::json MetadataJson(const FrameMetadata& m) {
  nlohmann::json j = nlohmann::json::object();
  if (m.format_version) j["tgpt:formatVersion"] = *m.format_version;
  if (m.frame) j["tgpt:frame"] = *m.frame;
  if (m.spp) j["tgpt:spp"] = *m.spp;
  if (m.aux_spp) j["tgpt:auxSpp"] = *m.aux_spp;
  if (m.seed) j["tgpt:seed"] = *m.seed;
  if (m.scene) j["tgpt:scene"] = *m.scene;
  if (m.mode) j["tgpt:mode"] = *m.mode;
  if (m.world_to_camera) j["worldToCamera"] = *m.world_to_camera;
  if (m.world_to_ndc) j["worldToNDC"] = *m.world_to_ndc;
  if (m.motion_convention) j["tgpt:motionConvention"] = *m.motion_convention;
  if (m.reconstruction) j["tgpt:reconstruction"] = *m.reconstruction;
  if (m.window) j["tgpt:window"] = *m.window;
  if (m.inputs) j["tgpt:inputs"] = *m.inputs;
  if (m.gradients) j["tgpt:gradients"] = *m.gradients;
  if (m.primal) j["tgpt:primal"] = *m.primal;
  if (m.dt_motion) j["tgpt:dtMotion"] = *m.dt_motion;
  return j;
}

std::string Describe(const nlohmann::json& j) {
  std::string text = fmt::format("{}: {}x{}, {} channels, {} compression\n",
                                 j["file"].get<std::string>(),
                                 j["width"].get<int>(),
                                 j["height"].get<int>(),
                                 j["channels"].size(),
                                 j["compression"].get<std::string>());
  std::string layers;
  for (const auto& l : j["layers"]) layers += " " + l.get<std::string>();
  text += fmt::format("  layers:{}\n", layers.empty() ? " (none of the tgpt format)" : layers);
  if (j.contains("read_as")) {
    text += fmt::format("  read as: {}\n", j["read_as"].get<std::string>());
    for (const auto& line : j["layer_map"])
      text += fmt::format("    {}\n", line.get<std::string>());
  }
  if (!j["other_channels"].empty()) {
    std::string other;
    for (const auto& c : j["other_channels"]) other += " " + c.get<std::string>();
    text += fmt::format("  other channels:{}\n", other);
  }
  for (const auto& [name, value] : j["attributes"].items()) {
    text += fmt::format(
        "  {} = {}\n", name, value.is_string() ? value.get<std::string>() : value.dump());
  }
  if (j.contains("stats")) {
    text += fmt::format("  {:<16} {:>14} {:>14} {:>14} {:>8} {:>8}\n",
                        "channel",
                        "min",
                        "max",
                        "mean",
                        "NaN",
                        "Inf");
    for (const auto& s : j["stats"]) {
      text += fmt::format("  {:<16} {:>14.6g} {:>14.6g} {:>14.6g} {:>8} {:>8}\n",
                          s["channel"].get<std::string>(),
                          s["min"].get<double>(),
                          s["max"].get<double>(),
                          s["mean"].get<double>(),
                          s["nan"].get<int64_t>(),
                          s["inf"].get<int64_t>());
    }
  }
  return text;
}

// One file's report: its header, the layers tgpt reads under the layer
// map's names, the channels they leave unread, attributes, and value ranges
// unless --no-stats.
Status DescribeFile(const std::string& file, const InfoArgs& args, nlohmann::json* out) {
  FrameHeader header;
  FrameBuffers frame;
  Status status = ReadFrameHeader(file, &header);
  if (status.ok() && !args.no_stats) status = ReadFrame(file, &frame);
  LayerMap map;
  if (status.ok()) status = LayerMap::ForFile(file, header, args.layers, &map);
  FrameHeader mapped = header;
  if (status.ok()) status = map.MapHeader(file, &mapped);
  if (!status.ok()) return status;
  nlohmann::json& j = *out;
  j["file"] = file;
  j["width"] = header.width;
  j["height"] = header.height;
  j["compression"] = header.compression;
  j["channels"] = header.channels;
  j["layers"] = nlohmann::json::array();
  std::vector<std::string> used;  // the file's channels that the layers read
  for (Layer layer : mapped.Layers()) {
    j["layers"].push_back(std::string(LayerName(layer)));
    for (std::string_view c : LayerChannels(layer)) {
      auto it = map.sources().find(c);
      used.push_back(it == map.sources().end() ? std::string(c) : it->second.channel);
    }
  }
  if (!map.is_identity()) {
    j["read_as"] = map.description();
    j["layer_map"] = map.DescribeLayers();
  }
  j["other_channels"] = nlohmann::json::array();
  for (const std::string& c : header.channels) {
    if (std::find(used.begin(), used.end(), c) == used.end()) j["other_channels"].push_back(c);
  }
  nlohmann::json attributes = MetadataJson(header.metadata);
  for (const auto& [name, value] : header.other_attributes) attributes[name] = value;
  j["attributes"] = attributes;
  if (!args.no_stats) {
    j["stats"] = nlohmann::json::array();
    for (const ChannelStats& s : ComputeChannelStats(frame)) {
      j["stats"].push_back({{"channel", s.channel},
                            {"min", s.min},
                            {"max", s.max},
                            {"mean", s.mean},
                            {"nan", s.nan_count},
                            {"inf", s.inf_count}});
    }
  }
  return Status::Ok();
}

int RunInfo(const InfoArgs& args) {
  std::vector<std::string> inputs = args.files;
  if (IsLayerMapFile(args.layers)) inputs.push_back(args.layers);
  if (Status s = CheckJsonPath(args.json, inputs, {}); !s.ok()) return ReportError(s);
  nlohmann::json all = nlohmann::json::array();
  int failures = 0;
  for (const std::string& file : args.files) {
    nlohmann::json j;
    if (Status s = DescribeFile(file, args, &j); !s.ok()) {
      ReportError(s);  // the other files are still described
      ++failures;
      continue;
    }
    if (args.json.empty()) std::cout << Describe(j);
    all.push_back(std::move(j));
  }
  if (!args.json.empty()) {
    if (Status s = WriteJson(args.json, all); !s.ok()) return ReportError(s);
  }
  return failures > 0 ? 1 : 0;
}

}  // namespace

void AddInfoCommand(CLI::App& app, CommandRunner* run) {
  auto args = std::make_shared<InfoArgs>();
  CLI::App* cmd = app.add_subcommand(
      "info", "Print the size, layers, attributes and value ranges of frame files");
  cmd->add_option("files", args->files, "EXR files")->required();
  cmd->add_option("--json",
                  args->json,
                  "Write the report as JSON to this file ('-' for stdout) instead of text");
  cmd->add_option("--layers",
                  args->layers,
                  "How the channels are named: auto (default), tgpt, blender, blender:VIEWLAYER, "
                  "nuke, or a JSON layer map");
  cmd->add_flag(
      "--no-stats", args->no_stats, "Read headers only; skip value ranges and non-finite counts");
  cmd->callback([args, run] { *run = [args] { return RunInfo(*args); }; });
}

}  // namespace tgpt
