#include "apps/render_settings.h"

#include <fmt/format.h>

#include "io/frame_buffers.h"

namespace tgpt {

Status MakeRenderOptions(const RenderSettings& s, RenderOptions* options) {
  if (s.mode != "pt" && s.mode != "gpt") return Errorf("--mode '{}': use pt or gpt", s.mode);
  if (s.primal != kPrimalMis && s.primal != kPrimalBase)
    return Errorf("--primal '{}': use mis or base", s.primal);
  if (s.seed < 0 || s.seed > 0x7fffffff)
    return Errorf("--seed {}: must be in 0..2147483647", s.seed);
  for (const std::optional<int>* v : {&s.width, &s.height}) {
    if (*v && (**v < 1 || **v > 16384))
      return Errorf("--{} {}: must be in 1..16384", v == &s.width ? "width" : "height", **v);
  }
  options->mode = s.mode == "gpt" ? RenderMode::kGpt : RenderMode::kPt;
  options->spp = s.spp;
  options->aux_spp = s.aux_spp;
  options->seed = uint32_t(s.seed);
  options->path.max_depth = s.max_depth;
  options->path.shift_roughness = s.shift_roughness;
  options->path.very_direct = s.very_direct;
  options->temporal_gradients = !s.no_dt;
  TGPT_RETURN_IF_ERROR(ParseDtMode(s.dt, &options->dt));
  options->mis_primal = s.primal == kPrimalMis;
  return options->Validate();
}

void ApplyFilmSize(const RenderSettings& s, SceneDescription* scene) {
  if (s.width) scene->width = *s.width;
  if (s.height) scene->height = *s.height;
}

std::string RenderFlags(const RenderSettings& s) {
  std::string f = fmt::format(
      " --mode {} --spp {} --aux-spp {} --seed {} --max-depth {} "
      "--shift-roughness {}",
      s.mode,
      s.spp,
      s.aux_spp,
      s.seed,
      s.max_depth,
      s.shift_roughness);
  f += s.no_dt ? std::string(" --no-dt") : " --dt " + s.dt;
  if (s.very_direct) f += " --very-direct";
  f += " --primal " + s.primal;
  if (s.width) f += fmt::format(" --width {}", *s.width);
  if (s.height) f += fmt::format(" --height {}", *s.height);
  return f;
}

}  // namespace tgpt
