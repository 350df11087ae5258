// tgpt reconstruct: screened Poisson reconstruction of a frame sequence.

#include <filesystem>
#include <memory>
#include <optional>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/atomic_file.h"
#include "io/layer_map.h"
#include "io/memory.h"
#include "io/sequence.h"
#include "io/stopwatch.h"
#include "reconstruct/report.h"
#include "reconstruct/sequence_reconstructor.h"

namespace tgpt {
namespace {

struct ReconstructArgs {
  std::string in;
  std::string out;
  std::string frames;
  SolverSettings solver;
  std::optional<std::string> weights;  // not given: uniform (the default configuration may pick)
  double alpha = 0.2;
  std::optional<double> variance_floor;  // not given: ProblemOptions' (likewise)
  bool sanitize = false;
  bool features = false;
  bool temporal = false;
  std::string layers = "auto";
  std::optional<double> beta;  // not given: ProblemOptions' (the default configuration may pick)
  double beta_zero = ProblemOptions{}.beta_zero;
  int window = 10;
  int step = 5;
  std::string parts;
  std::optional<int> solve_window;
  bool blend = false;
  bool quiet = false;
  int threads = 0;
  std::string memory_limit;  // empty: the machine's available memory
  std::string json;
};

Status ParseOptions(const ReconstructArgs& a, SequenceOptions* o) {
  TGPT_RETURN_IF_ERROR(MakeSolverOptions(a.solver, &o->solver));
  TGPT_RETURN_IF_ERROR(CheckTermWeight("--alpha", a.alpha));
  o->problem.alpha = a.alpha;
  TGPT_RETURN_IF_ERROR(ParseWeightMode(a.weights.value_or("uniform"), &o->problem.weights));
  o->problem.variance_floor = a.variance_floor.value_or(ProblemOptions{}.variance_floor);
  if (!(o->problem.variance_floor > 0) || !std::isfinite(o->problem.variance_floor)) {
    return Errorf("--variance-floor {}: must be > 0", o->problem.variance_floor);
  }
  if (a.beta) TGPT_RETURN_IF_ERROR(CheckTermWeight("--beta", *a.beta));
  o->problem.beta = a.beta.value_or(ProblemOptions{}.beta);
  TGPT_RETURN_IF_ERROR(CheckTermWeight("--beta-zero", a.beta_zero));
  o->problem.beta_zero = a.beta_zero;
  o->problem.temporal = a.temporal;
  o->window = a.window;
  o->step = a.step;
  o->sanitize = a.sanitize;
  o->layers = a.layers;
  if (a.features) o->features = FeatureRegressionOptions{};
  if (a.memory_limit.empty()) {
    o->solver.memory_limit = DefaultMemoryBudget();
  } else if (Status s = ParseByteSize(a.memory_limit, &o->solver.memory_limit); !s.ok()) {
    return Errorf("--memory-limit {}", s.message());
  } else {
    o->solver.tile_memory = o->solver.memory_limit;
  }
  if ((a.solve_window || a.blend) && a.parts.empty()) {
    return Status::Error(a.blend ? "--blend needs --parts DIR"
                                 : "--solve-window needs --parts DIR");
  }
  if (a.solve_window && a.blend)
    return Status::Error("--solve-window and --blend exclude each other");
  return Status::Ok();
}

// tgpt reconstruct's default configuration (no --solver, --temporal or
// --features), chosen from the first frame's layers: into *options, and
// described in *description (empty where it does not apply).
Status ChooseDefaultConfiguration(const ReconstructArgs& args,
                                  const SequencePattern& in_pattern,
                                  const std::vector<int>& frames,
                                  SequenceOptions* options,
                                  std::string* description) {
  description->clear();
  const bool by_default = args.solver.solver.empty() && !args.temporal && !args.features;
  if (!by_default || frames.empty()) return Status::Ok();
  FrameSequence first;  // its header with the layer map's names
  TGPT_RETURN_IF_ERROR(
      FrameSequence::Open(in_pattern, {frames.front()}, {}, &first, options->layers));
  const std::optional<WeightMode> weights =
      args.weights ? std::optional(options->problem.weights) : std::nullopt;
  *description = ApplyDefaultConfiguration(
      first.header(0),
      {args.solver.max_iterations, args.beta, weights, args.variance_floor},
      options,
      ConsecutiveFrames(frames));
  return Status::Ok();
}

// The files a run reads and writes: the frames in and out, and the window
// files of --parts (solved into, or blended from).
struct ReconstructFiles {
  std::vector<std::string> inputs, outputs, windows, written;
};

// Names the files, and checks that no output lands on an input, that the
// --parts folder is there (a solve makes it), and that the output frames'
// folder exists, before the solve rather than after it.
Status PlanFiles(const ReconstructArgs& args,
                 const SequenceOptions& options,
                 const SequenceReconstructor& reconstructor,
                 const SequencePattern& out_pattern,
                 ReconstructFiles* f) {
  const FrameSequence& sequence = reconstructor.sequence();
  if (!args.parts.empty()) {
    std::error_code ec;
    if (!args.blend) std::filesystem::create_directories(args.parts, ec);
    if (!std::filesystem::is_directory(args.parts, ec))
      return Errorf("--parts '{}': not a folder", args.parts);
  }
  for (int i = 0; i < sequence.size(); ++i) {
    f->inputs.push_back(sequence.path(i));
    f->outputs.push_back(out_pattern.Path(sequence.frame_number(i)));
  }
  // The window files are outputs of a solve and inputs of a blend; either
  // way no frame may land on one.
  if (!args.parts.empty()) {
    for (size_t i = 0; i < reconstructor.windows().size(); ++i)
      f->windows.push_back(WindowPath(args.parts, int(i)));
  }
  f->written = f->outputs;
  auto& grows = args.blend ? f->inputs : f->written;
  grows.insert(grows.end(), f->windows.begin(), f->windows.end());
  if (IsLayerMapFile(options.layers)) f->inputs.push_back(options.layers);
  TGPT_RETURN_IF_ERROR(CheckOutputsAreNotInputs(f->inputs, f->written));
  TGPT_RETURN_IF_ERROR(CheckOutputsAreNotInputs(f->windows, f->outputs));
  TGPT_RETURN_IF_ERROR(CheckJsonPath(args.json, f->inputs, f->written));
  if (!args.solve_window && !f->outputs.empty()) {
    TGPT_RETURN_IF_ERROR(CheckFrameName(f->outputs.front()));
    TGPT_RETURN_IF_ERROR(CheckOutputFolder(f->outputs.front()));
  }
  return Status::Ok();
}

// The input and output patterns, and the input frames to reconstruct; an
// error for several frames into one file, or a negative --solve-window.
Status ParsePatterns(const ReconstructArgs& args,
                     SequencePattern* in,
                     SequencePattern* out,
                     std::vector<int>* frames) {
  TGPT_RETURN_IF_ERROR(SequencePattern::Parse(args.in, in));
  TGPT_RETURN_IF_ERROR(SequencePattern::Parse(args.out, out));
  TGPT_RETURN_IF_ERROR(ResolveFrames(*in, args.frames, frames));
  if (frames->size() > 1 && out->is_single_file()) {
    return Errorf(
        "--out '{}': {} frames need a pattern with %04d or ####", args.out, frames->size());
  }
  if (args.solve_window && *args.solve_window < 0) {
    return Errorf("--solve-window {}: must be >= 0", *args.solve_window);
  }
  return Status::Ok();
}

// Solves (or with --blend reads) each window of the plan, or the one of
// --solve-window, writes it to --parts when asked, blends it into the frames
// `sink` takes (not with --solve-window), and adds it to the report. Says
// on stderr what --sanitize set to 0, unless --quiet.
Status RunWindows(const ReconstructArgs& args,
                  const SequenceReconstructor::FrameSink& sink,
                  SequenceReconstructor* reconstructor,
                  nlohmann::json* report) {
  const int first = args.solve_window.value_or(0);
  const int last = args.solve_window ? first + 1 : int(reconstructor->windows().size());
  if (args.blend) {
    // Every window file's header is checked before a frame is written, so
    // that a blend refused for a missing or foreign window leaves no frames.
    for (int i = first; i < last; ++i) {
      TGPT_RETURN_IF_ERROR(reconstructor->CheckWindowFile(WindowPath(args.parts, i), i));
    }
  }
  ProgressBar progress("reconstruct", last - first, args.quiet);
  for (int i = first; i < last; ++i) {
    WindowSolution solution;
    Status s = args.blend ? reconstructor->ReadWindow(WindowPath(args.parts, i), i, &solution)
                          : reconstructor->SolveWindow(i, &solution);
    if (s.ok() && !args.parts.empty() && !args.blend) {
      s = reconstructor->WriteWindow(solution, WindowPath(args.parts, i));
    }
    if (s.ok() && !args.solve_window) s = reconstructor->Blend(solution, sink);
    TGPT_RETURN_IF_ERROR(s);
    if (!solution.sanitized.empty() && !args.quiet) {
      // One line per frame the window read, each as tgpt's own.
      std::string note;
      for (size_t at = 0; at < solution.sanitized.size();) {
        const size_t end = solution.sanitized.find('\n', at);
        const size_t next = end == std::string::npos ? solution.sanitized.size() : end + 1;
        note += "tgpt: " + solution.sanitized.substr(at, next - at);
        at = next;
      }
      progress.Print(note);
    }
    (*report)["windows"].push_back(WindowJson(*reconstructor, solution));
    progress.Update(i - first + 1);
  }
  progress.Finish();
  return Status::Ok();
}

int RunReconstruct(const ReconstructArgs& args) {
  const Stopwatch stopwatch;
  SequenceOptions options;
  ReconstructArgs parsed = args;
  if (parsed.solver.solver.empty()) parsed.solver.solver = "irls";  // the default configuration's
  if (Status s = ParseOptions(parsed, &options); !s.ok()) return ReportError(s);
  ThreadLimit threads;
  if (Status s = threads.Set(args.threads); !s.ok()) return ReportError(s);

  SequencePattern in_pattern, out_pattern;
  std::vector<int> frames;
  if (Status s = ParsePatterns(args, &in_pattern, &out_pattern, &frames); !s.ok())
    return ReportError(s);
  std::string default_configuration;
  if (Status s =
          ChooseDefaultConfiguration(args, in_pattern, frames, &options, &default_configuration);
      !s.ok()) {
    return ReportError(s);
  }
  SequenceReconstructor reconstructor;
  if (Status s = SequenceReconstructor::Open(
          in_pattern, frames, options, &reconstructor, args.solve_window.value_or(-1));
      !s.ok()) {
    return ReportError(s);
  }
  ReconstructFiles files;
  if (Status s = PlanFiles(args, options, reconstructor, out_pattern, &files); !s.ok())
    return ReportError(s);
  // Said once the run is checked, so that a refused run prints its error alone.
  if (!default_configuration.empty() && !args.quiet) {
    std::fprintf(stderr, "tgpt: default configuration: %s\n", default_configuration.c_str());
  }

  const FrameSequence& sequence = reconstructor.sequence();
  nlohmann::json report =
      SequenceReportHeader(options, sequence, args.solver.preset, default_configuration);
  if (!args.parts.empty()) report["parts"] = args.parts;
  auto sink = [&](int index, FrameBuffers&& frame) {
    TGPT_RETURN_IF_ERROR(WriteFrame(files.outputs[size_t(index)], frame));
    report["outputs"].push_back({{"frame", sequence.frame_number(index)},
                                 {"input", files.inputs[size_t(index)]},
                                 {"output", files.outputs[size_t(index)]}});
    return Status::Ok();
  };
  if (Status s = RunWindows(args, sink, &reconstructor, &report); !s.ok()) return ReportError(s);
  report["seconds"] = stopwatch.Seconds();
  report["memory"] = MemoryJson(options, reconstructor);
  if (!args.json.empty()) {
    if (Status s = WriteJson(args.json, report); !s.ok()) return ReportError(s);
  }
  return 0;
}

std::string SolverHelp() {
  std::string help;
  for (const SolverInfo& info : Solvers()) {
    help += fmt::format("{}{} ({})", help.empty() ? "" : ", ", info.name, info.description);
  }
  return help;
}

// Which solver, and its own settings.
void AddSolverOptions(CLI::App* cmd, ReconstructArgs& a) {
  cmd->add_option("--solver",
                  a.solver.solver,
                  SolverHelp() +
                      ". Without --solver (nor --temporal or --features): irls, with --temporal "
                      "and --features where the frames have their layers (the benchmark's best; "
                      "the summary says which)");
  std::string presets;
  for (const std::string& name : IrlsPresetNames()) presets += (presets.empty() ? "" : ", ") + name;
  cmd->add_option(
      "--preset",
      a.solver.preset,
      "irls preset: " + presets +
          " (default, converged: tgpt's; L1D, L1Q, L1L, L2D, L2Q: the G-PT reference's)");
  cmd->add_option(
      "--preconditioner",
      a.solver.preconditioner,
      "cg, irls, and with non-uniform weights admm's cg x-update and pdhg's cg L2 start: none, "
      "jacobi, dct or multigrid "
      "(defaults: cg dct, irls jacobi, admm and pdhg multigrid)");
  cmd->add_option(
      "--loss",
      a.solver.loss,
      "ceres: squared, huber, cauchy, soft_l1, arctan or tukey, with :scale (default huber:0.1)");
  cmd->add_option(
      "--linear-solver", a.solver.linear_solver, "ceres: cgnr (default) or sparse_normal_cholesky");
  cmd->add_option("--p", a.solver.p, "irls: the norm's exponent in [1, 2] (default 1)");
  cmd->add_option(
      "--tol",
      a.solver.tolerance,
      "cg: relative residual (default 1e-4); irls: inner cg tolerance; ceres: function tolerance; "
      "admm: relative tolerance (default 1e-3); pdhg: relative objective decrease per 10 "
      "iterations (default 1e-4)");
  cmd->add_option(
      "--max-iter",
      a.solver.max_iterations,
      "cg: iterations (default 1000); irls: outer iterations; ceres, admm, pdhg: iterations (admm "
      "default 200, pdhg 500)");
}

// The problem's terms and weights, and how the input is read.
void AddProblemOptions(CLI::App* cmd, ReconstructArgs& a) {
  cmd->add_option("--alpha",
                  a.alpha,
                  "Weight of the colour term, 0 to 1e6 (default 0.2, the G-PT reference's)");
  cmd->add_option(
      "--weights",
      a.weights,
      "uniform (default) or variance (inverse standard deviations; the default configuration's "
      "on gpt frames with gradients, aux layers and every variance layer)");
  cmd->add_option(
      "--variance-floor",
      a.variance_floor,
      "With --weights variance: variance floor as a fraction of the layer's mean positive variance "
      "(default 1e-3; the default configuration's: 3)");
  cmd->add_option("--layers",
                  a.layers,
                  "How the input's channels are named: auto (default: tgpt, Blender/Cycles "
                  "multilayer or Nuke, from the header), tgpt, blender, blender:VIEWLAYER, nuke, "
                  "or a JSON layer map (docs/format.md)");
  cmd->add_flag("--features",
                a.features,
                "Guide the answer by albedo, normal and depth: a local first-order regression "
                "of the colour on them and on the solve's answer (docs/reconstruction.md)");
  cmd->add_flag("--sanitize",
                a.sanitize,
                "Set NaN and Inf inputs to 0 instead of failing, and report those the solve reads "
                "(the layers only passed through to the output are cleaned too)");
}

// The temporal terms and their windows.
void AddTemporalOptions(CLI::App* cmd, ReconstructArgs& a) {
  cmd->add_flag("--temporal",
                a.temporal,
                "Add motion-compensated temporal terms (needs forward; dt and dt.valid where "
                "present, else target 0 with a mask from backward motion and depth) and solve "
                "windows of frames");
  cmd->add_option("--beta",
                  a.beta,
                  "With --temporal: weight of the temporal term, 0 to 1e6 (default 1; the default "
                  "configuration's: 2 "
                  "with --features on frames with dt)");
  cmd->add_option("--beta-zero",
                  a.beta_zero,
                  fmt::format("With --temporal: weight of target-0 temporal terms, in frames "
                              "without dt, 0 to 1e6 (default {})",
                              a.beta_zero));
  cmd->add_option("--window", a.window, "With --temporal: frames per window (default 10)");
  cmd->add_option(
      "--step",
      a.step,
      "With --temporal: first frames of consecutive windows are this far apart (default 5)");
}

// A run split into window solves and a blend (tgpt farm).
void AddPartsOptions(CLI::App* cmd, ReconstructArgs& a) {
  cmd->add_option("--parts",
                  a.parts,
                  "Also write each window's answer to DIR/window.NNNN.exr (for --solve-window "
                  "and --blend)");
  cmd->add_option("--solve-window",
                  a.solve_window,
                  "With --parts: solve only window K (0-based) and write its file, no frames");
  cmd->add_flag("--blend",
                a.blend,
                "With --parts: solve nothing; blend the window files (from the same options) "
                "into the frames, bit-identical to a single run");
}

}  // namespace

void AddReconstructCommand(CLI::App& app, CommandRunner* run) {
  auto a = std::make_shared<ReconstructArgs>();
  a->solver.solver.clear();  // unset: the default configuration
  CLI::App* cmd = app.add_subcommand(
      "reconstruct", "Reconstruct frames from sampled colour and gradients (screened Poisson)");
  cmd->add_option("--in", a->in, "Input frames: 'DIR/name.%04d.exr' or 'DIR/name.####.exr'")
      ->required();
  cmd->add_option("--out", a->out, "Output frames, same pattern syntax; never an input")
      ->required();
  cmd->add_option(
      "--frames", a->frames, "Frames to process: 1-10, 1-10x2, 3,5,7 (default: all on disk)");
  AddSolverOptions(cmd, *a);
  AddProblemOptions(cmd, *a);
  AddTemporalOptions(cmd, *a);
  AddPartsOptions(cmd, *a);
  cmd->add_option("--memory-limit",
                  a->memory_limit,
                  "Memory the solve may use, e.g. 8G (default: the machine's or the cgroup's "
                  "available memory): a window that would not fit is refused, naming the --window "
                  "that does; to fit, channels are solved one after another and ceres in tiles");
  cmd->add_option("--threads",
                  a->threads,
                  "Worker threads (default: all cores); the output does not depend on it");
  cmd->add_option(
      "--json", a->json, "Write a per-frame, per-channel solver summary as JSON ('-' for stdout)");
  cmd->add_flag("--quiet", a->quiet, "No progress bar");
  cmd->callback([a, run] { *run = [a] { return RunReconstruct(*a); }; });
}

}  // namespace tgpt
