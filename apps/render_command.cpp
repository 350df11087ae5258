// tgpt render: path-trace frames of an animated scene into the frame format.

#include <memory>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "apps/render_settings.h"
#include "io/exr_io.h"
#include "io/sequence.h"
#include "io/stopwatch.h"
#include "render/path_tracer.h"

namespace tgpt {
namespace {

struct RenderArgs {
  std::string scene, frames, out, json;
  RenderSettings render;
  int threads = 0;
  bool quiet = false;
};

// The --json report's fields that the options decide; the frames and the
// totals are added as the run goes.
nlohmann::json ReportHeader(const RenderArgs& a,
                            const RenderOptions& options,
                            const SceneDescription& scene) {
  nlohmann::json report = {{"command", "render"},
                           {"scene", a.scene},
                           {"mode", a.render.mode},
                           {"spp", a.render.spp},
                           {"aux_spp", a.render.aux_spp},
                           {"seed", a.render.seed},
                           // Where dt came from: offsets, replay, or none
                           // (pt, --no-dt).
                           {"dt",
                            options.mode == RenderMode::kGpt && options.temporal_gradients
                                ? std::string(DtModeName(options.dt))
                                : std::string("none")},
                           {"width", scene.width},
                           {"height", scene.height},
                           {"frames", nlohmann::json::array()}};
  if (options.mode == RenderMode::kGpt) report["primal"] = a.render.primal;
  return report;
}

// A count per second of `seconds`, finite for a time that rounds to 0.
double PerSecond(int64_t count, double seconds) { return count / std::max(seconds, 1e-9); }

// One frame's entry of the --json report.
nlohmann::json FrameJson(int frame, const std::string& path, const RenderStats& stats) {
  return {{"frame", frame},
          {"output", path},
          {"seconds", stats.seconds},
          {"paths", stats.paths},
          {"paths_per_second", PerSecond(stats.paths, stats.seconds)},
          {"rays", stats.rays},
          {"rays_per_second", PerSecond(stats.rays, stats.seconds)}};
}

int RunRender(const RenderArgs& a) {
  const Stopwatch start;
  RenderOptions options;
  if (Status s = MakeRenderOptions(a.render, &options); !s.ok()) return ReportError(s);
  ThreadLimit threads;
  if (Status s = threads.Set(a.threads); !s.ok()) return ReportError(s);
  SceneDescription scene;
  if (Status s = LoadScene(a.scene, &scene); !s.ok()) return ReportError(s);
  ApplyFilmSize(a.render, &scene);
  SequencePattern out;
  if (Status s = SequencePattern::Parse(a.out, &out); !s.ok()) return ReportError(s);
  std::vector<int> frames;
  if (Status s = SceneFrames(scene, a.frames, &frames); !s.ok()) return ReportError(s);
  if (frames.size() > 1 && out.is_single_file()) {
    return ReportError(
        Errorf("--out '{}': {} frames need a pattern with %04d or ####", a.out, frames.size()));
  }
  std::vector<std::string> outputs;
  for (int f : frames) outputs.push_back(out.Path(f));
  if (Status s = CheckOutputsAreNotInputs(scene.files, outputs); !s.ok()) return ReportError(s);
  if (Status s = CheckFrameName(outputs.front()); !s.ok()) return ReportError(s);
  if (Status s = CheckJsonPath(a.json, scene.files, outputs); !s.ok()) return ReportError(s);
  nlohmann::json report = ReportHeader(a, options, scene);
  ProgressBar progress("render", int(frames.size()), a.quiet);
  double render_seconds = 0;
  int64_t paths = 0, rays = 0;
  // With --dt replay consecutive frames share their replays (render/path_tracer.h).
  SequenceRenderer renderer(scene, options);
  for (size_t i = 0; i < frames.size(); ++i) {
    FrameBuffers frame;
    RenderStats stats;
    if (Status s = renderer.Render(frames[i], &frame, &stats); !s.ok()) {
      return ReportError(Errorf("{}: frame {}: {}", a.scene, frames[i], s.message()), &progress);
    }
    const std::string path = out.Path(frames[i]);
    if (Status s = WriteFrame(path, frame); !s.ok()) return ReportError(s, &progress);
    render_seconds += stats.seconds;
    paths += stats.paths;
    rays += stats.rays;
    report["frames"].push_back(FrameJson(frames[i], path, stats));
    progress.Update(int(i) + 1);
  }
  progress.Finish();
  report["render_seconds"] = render_seconds;
  report["paths"] = paths;
  report["paths_per_second"] = PerSecond(paths, render_seconds);
  report["rays"] = rays;
  report["rays_per_second"] = PerSecond(rays, render_seconds);
  report["seconds"] = start.Seconds();
  if (!a.json.empty()) {
    if (Status s = WriteJson(a.json, report); !s.ok()) return ReportError(s);
  }
  return 0;
}

}  // namespace

void AddRenderCommand(CLI::App& app, CommandRunner* run) {
  auto a = std::make_shared<RenderArgs>();
  CLI::App* cmd =
      app.add_subcommand("render", "Path-trace frames of an animated scene (docs/scenes.md)");
  cmd->add_option("scene", a->scene, "Scene file (data/scenes/*.json)")->required();
  cmd->add_option("--out", a->out, "Output frames: 'DIR/name.%04d.exr'")->required();
  cmd->add_option(
      "--frames", a->frames, "Frames: 0-23, 0-23x2, 3,5,7 (default: all frames of the scene)");
  cmd->add_option("--spp", a->render.spp, "Samples per pixel (default 16)");
  cmd->add_option("--aux-spp",
                  a->render.aux_spp,
                  fmt::format("Camera samples per pixel of albedo and N, first hits only, when "
                              "more than --spp (default {}; 0: the paths' own)",
                              a->render.aux_spp));
  cmd->add_option(
      "--mode",
      a->render.mode,
      "pt (path tracing) or gpt (gradient-domain: adds dx, dy, dt and their variances)");
  cmd->add_option("--seed", a->render.seed, "Seed of the random streams (default 1)");
  cmd->add_option("--threads",
                  a->threads,
                  "Worker threads (default: all cores); the output does not depend on it");
  cmd->add_option("--max-depth",
                  a->render.max_depth,
                  "Longest path, in segments from the camera: 1 sees emitters, 2 adds direct light "
                  "(default 8)");
  cmd->add_option("--shift-roughness",
                  a->render.shift_roughness,
                  "gpt: GGX alpha below which a glossy vertex is shifted by half-vector copy, "
                  "not reconnection (default 0.001)");
  cmd->add_flag("--no-dt", a->render.no_dt, "gpt: no dt layers (for per-frame reconstruction)");
  cmd->add_option("--dt",
                  a->render.dt,
                  "gpt: dt from a temporal offset path per sample (offsets, the default) or "
                  "from replays of the previous frame's numbers, at no extra paths (replay; "
                  "--spp >= 2, not with --no-dt; docs/scenes.md)");
  cmd->add_flag("--very-direct",
                a->render.very_direct,
                "gpt: leave light seen directly (the emitted layer) out of dx, dy and dt, as the "
                "G-PT reference does; reconstruction then solves for colour - emitted");
  cmd->add_option("--primal",
                  a->render.primal,
                  "gpt: the colour from the base paths and their neighbours' offsets, MIS-weighted "
                  "(mis, the default, as the G-PT reference does), or from the base paths alone "
                  "(base)");
  cmd->add_option("--width", a->render.width, "Override the scene's width");
  cmd->add_option("--height", a->render.height, "Override the scene's height");
  cmd->add_option("--json", a->json, "Write time, paths and paths/s as JSON ('-' for stdout)");
  cmd->add_flag("--quiet", a->quiet, "No progress bar");
  cmd->callback([a, run] { *run = [a] { return RunRender(*a); }; });
}

}  // namespace tgpt
