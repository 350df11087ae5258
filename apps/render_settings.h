// tgpt render's options as its command line spells them, shared by tgpt
// render and by tgpt farm, whose render tasks get them as flags: the one
// place they are checked and turned into RenderOptions.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "io/status.h"
#include "render/path_tracer.h"
#include "render/scene.h"

namespace tgpt {

/// The user-level render knobs, by name, before they are typed.
struct RenderSettings {
  std::string mode = "pt";  // pt or gpt
  int spp = 16;
  int aux_spp = RenderOptions().aux_spp;
  int64_t seed = 1;  // 0 .. 2^31 - 1
  int max_depth = 8;
  double shift_roughness = 0.001;
  bool no_dt = false;
  std::string dt = "offsets";  // offsets or replay
  bool very_direct = false;
  std::string primal = "mis";        // mis or base
  std::optional<int> width, height;  // overrides of the scene's, 1 .. 16384
};

/// Turns settings into validated options (RenderOptions::Validate
/// included); an error names the flag at fault.
Status MakeRenderOptions(const RenderSettings& settings, RenderOptions* options);

/// Applies --width and --height to the scene (MakeRenderOptions checked them).
void ApplyFilmSize(const RenderSettings& settings, SceneDescription* scene);

/// The settings as tgpt render's flags, each with a leading space
/// (" --mode gpt --spp 16 ..."), every one explicit so that a task does not
/// depend on tgpt render's defaults.
std::string RenderFlags(const RenderSettings& settings);

}  // namespace tgpt
