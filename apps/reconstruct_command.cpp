// tgpt reconstruct: screened Poisson reconstruction of a frame sequence.
#include <oneapi/tbb/global_control.h>

#include <chrono>
#include <map>
#include <memory>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/sequence.h"
#include "io/validate.h"
#include "reconstruct/reconstruct_frame.h"
#include "reconstruct/temporal_window.h"

namespace tgpt {
namespace {

struct ReconstructArgs {
  std::string in;
  std::string out;
  std::string frames;
  std::string solver;
  std::string preset;
  std::string weights = "uniform";
  std::string preconditioner;
  std::string loss;
  std::string linear_solver;
  std::optional<double> tol;
  std::optional<int> max_iter;
  std::optional<double> p;
  double alpha = 0.2;
  double variance_floor = 1e-3;
  bool sanitize = false;
  bool temporal = false;
  double beta = 1.0;
  int window = 10;
  int step = 5;
  bool quiet = false;
  int threads = 0;
  std::string json;
};

// Layers copied from the input to the output unchanged.
constexpr Layer kPassThrough[] = {
    Layer::kAlbedo, Layer::kNormal, Layer::kDepth, Layer::kForward, Layer::kBackward};

nlohmann::json SummaryJson(const SolverSummary& s) {
  nlohmann::json j = {{"solver", s.solver},
                      {"termination", TerminationName(s.termination)},
                      {"iterations", s.iterations},
                      {"inner_iterations", s.inner_iterations},
                      {"initial_residual", s.initial_residual},
                      {"final_residual", s.final_residual},
                      {"initial_objective", s.initial_objective},
                      {"objective", s.objective},
                      {"seconds", s.seconds},
                      {"message", s.message},
                      {"brief_report", s.BriefReport()}};
  if (!s.full_report.empty()) j["full_report"] = s.full_report;
  return j;
}

Status ParseOptions(const ReconstructArgs& a, ReconstructOptions* o, ProblemOptions* po) {
  if (!ParseSolverKind(a.solver, &o->solver)) {
    return Errorf("--solver '{}': use dct, cg, irls or ceres", a.solver);
  }
  if (!std::isfinite(a.alpha) || a.alpha < 0) return Errorf("--alpha {}: must be >= 0", a.alpha);
  po->alpha = a.alpha;
  if (a.weights == "uniform") {
    po->weights = WeightMode::kUniform;
  } else if (a.weights == "variance") {
    po->weights = WeightMode::kVariance;
  } else {
    return Errorf("--weights '{}': use uniform or variance", a.weights);
  }
  if (!(a.variance_floor > 0)) return Errorf("--variance-floor {}: must be > 0", a.variance_floor);
  po->variance_floor = a.variance_floor;
  if (!std::isfinite(a.beta) || a.beta < 0) return Errorf("--beta {}: must be >= 0", a.beta);
  po->beta = a.beta;
  po->temporal = a.temporal;
  if (!a.preset.empty()) {
    if (o->solver != SolverKind::kIrls)
      return Status::Error("--preset applies to --solver irls only");
    if (!IrlsPreset(a.preset, &o->irls)) {
      std::string names;
      for (const std::string& n : IrlsPresetNames()) names += (names.empty() ? "" : ", ") + n;
      return Errorf("--preset '{}': unknown preset (use {})", a.preset, names);
    }
  } else {
    IrlsPreset("default", &o->irls);
  }
  if (!a.preconditioner.empty()) {
    Preconditioner pc;
    if (!ParsePreconditioner(a.preconditioner, &pc)) {
      return Errorf("--preconditioner '{}': use none, jacobi, dct or multigrid", a.preconditioner);
    }
    o->cg.preconditioner = pc;
    o->irls.preconditioner = pc;
  }
  if (!a.loss.empty()) {
    if (o->solver != SolverKind::kCeres)
      return Status::Error("--loss applies to --solver ceres only");
    TGPT_RETURN_IF_ERROR(ParseCeresLoss(a.loss, &o->ceres));
  }
  if (!a.linear_solver.empty() &&
      !ParseCeresLinearSolver(a.linear_solver, &o->ceres.linear_solver)) {
    return Errorf("--linear-solver '{}': use cgnr or sparse_normal_cholesky", a.linear_solver);
  }
  if (a.p) {
    if (o->solver != SolverKind::kIrls) return Status::Error("--p applies to --solver irls only");
    o->irls.p = *a.p;
  }
  if (a.tol) {
    o->cg.tolerance = *a.tol;
    o->irls.inner_tolerance = *a.tol;
    o->ceres.function_tolerance = *a.tol;
  }
  if (a.max_iter) {
    o->cg.max_iterations = *a.max_iter;
    o->irls.outer_iterations = *a.max_iter;
    o->ceres.max_iterations = *a.max_iter;
  }
  std::string error;
  if (!o->cg.IsValid(&error) || !o->irls.IsValid(&error) || !o->ceres.IsValid(&error)) {
    return Status::Error(error);
  }
  return Status::Ok();
}

// A frame's blended output while windows are still adding to it.
struct PendingFrame {
  std::vector<float> rgb[3];
  double weight = 0;
  FrameBuffers passthrough;  // aux and motion layers, and the metadata
};

int RunReconstruct(const ReconstructArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  ReconstructOptions options;
  ProblemOptions problem_options;
  if (Status s = ParseOptions(args, &options, &problem_options); !s.ok()) return ReportError(s);
  std::unique_ptr<tbb::global_control> threads;
  if (args.threads < 0) return ReportError(Errorf("--threads {}: must be >= 0", args.threads));
  if (args.threads > 0) {
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    size_t(args.threads));
  }

  SequencePattern in_pattern, out_pattern;
  if (Status s = SequencePattern::Parse(args.in, &in_pattern); !s.ok()) return ReportError(s);
  if (Status s = SequencePattern::Parse(args.out, &out_pattern); !s.ok()) return ReportError(s);
  std::vector<int> frames;
  if (Status s = ResolveFrames(in_pattern, args.frames, &frames); !s.ok()) return ReportError(s);
  if (frames.size() > 1 && out_pattern.is_single_file()) {
    return ReportError(
        Errorf("--out '{}': {} frames need a pattern with %04d or ####", args.out, frames.size()));
  }
  if (args.temporal) {
    for (size_t i = 1; i < frames.size(); ++i) {
      if (frames[i] != frames[i - 1] + 1) {
        return ReportError(
            Errorf("--temporal needs consecutive frames; {} follows {}", frames[i], frames[i - 1]));
      }
    }
  }
  std::vector<FrameWindow> windows;
  if (Status s = PlanWindows(int(frames.size()),
                             args.temporal ? args.window : 1,
                             args.temporal ? args.step : 1,
                             &windows);
      !s.ok()) {
    return ReportError(s);
  }
  const std::vector<Layer> required = RequiredLayers(problem_options);
  FrameSequence sequence;
  if (Status s = FrameSequence::Open(in_pattern, frames, required, &sequence); !s.ok()) {
    return ReportError(Errorf("{} (needed by --solver {}{})",
                              s.message(),
                              args.solver,
                              args.temporal ? " --temporal" : ""));
  }
  std::vector<std::string> inputs, outputs;
  for (int i = 0; i < sequence.size(); ++i) {
    inputs.push_back(sequence.path(i));
    outputs.push_back(out_pattern.Path(sequence.frame_number(i)));
  }
  if (Status s = CheckOutputsAreNotInputs(inputs, outputs); !s.ok()) return ReportError(s);

  std::vector<std::string> checked;
  for (Layer layer : required) {
    for (std::string_view c : LayerChannels(layer)) checked.emplace_back(c);
  }
  nlohmann::json report = {
      {"command", "reconstruct"},
      {"solver", args.solver},
      {"preset", args.preset.empty() && args.solver == "irls" ? "default" : args.preset},
      {"alpha", problem_options.alpha},
      {"weights", args.weights},
      {"temporal", args.temporal},
      {"windows", nlohmann::json::array()},
      {"outputs", nlohmann::json::array()}};
  if (args.temporal) {
    report["beta"] = problem_options.beta;
    report["window"] = args.window;
    report["step"] = args.step;
  }
  const char* names[3] = {"R", "G", "B"};
  std::map<int, PendingFrame> pending;
  ProgressBar progress("reconstruct", int(windows.size()), args.quiet);
  for (size_t wi = 0; wi < windows.size(); ++wi) {
    const FrameWindow& window = windows[wi];
    std::vector<FrameBuffers> buffers(size_t(window.size()));
    std::vector<const FrameBuffers*> pointers;
    std::string sanitized;
    for (int j = window.begin; j < window.end; ++j) {
      FrameBuffers& frame = buffers[size_t(j - window.begin)];
      if (Status s = sequence.Read(j, &frame); !s.ok()) return ReportError(s);
      if (Status s = CheckFinite(inputs[size_t(j)], checked, args.sanitize, &frame, &sanitized);
          !s.ok()) {
        return ReportError(s);
      }
      pointers.push_back(&frame);
    }
    if (!sanitized.empty() && !args.quiet) std::fprintf(stderr, "tgpt: %s", sanitized.c_str());
    ScreenedPoissonProblem problem;
    if (Status s = BuildProblem(pointers, problem_options, &problem); !s.ok()) {
      return ReportError(Errorf("{}: {}", inputs[size_t(window.begin)], s.message()));
    }
    ReconstructResult result;
    if (Status s = SolveProblem(problem, options, &result); !s.ok()) {
      return ReportError(Errorf("{}: {}", inputs[size_t(window.begin)], s.message()));
    }
    const int64_t n = problem.pixels_per_frame();
    for (int j = window.begin; j < window.end; ++j) {
      const int t = j - window.begin;
      const double weight = HannWeight(t, window.size());
      auto [it, inserted] = pending.try_emplace(j);
      PendingFrame& p = it->second;
      const FrameBuffers& frame = buffers[size_t(t)];
      if (inserted) {
        for (auto& plane : p.rgb) plane.assign(size_t(n), 0.0f);
        p.passthrough = FrameBuffers(frame.width(), frame.height());
        p.passthrough.metadata() = frame.metadata();
        p.passthrough.metadata().format_version.reset();
        for (Layer layer : kPassThrough) {
          if (!frame.HasLayer(layer)) continue;
          for (std::string_view c : LayerChannels(layer)) {
            std::span<const float> src = frame.Channel(c);
            std::span<float> dst = p.passthrough.AddChannel(std::string(c));
            std::copy(src.begin(), src.end(), dst.begin());
          }
        }
      }
      for (int c = 0; c < 3; ++c) {
        const float* x = result.channels[size_t(c)].data() + int64_t(t) * n;
        for (int64_t i = 0; i < n; ++i) p.rgb[c][size_t(i)] += float(weight) * x[i];
      }
      p.weight += weight;
    }
    nlohmann::json wj = {{"first_frame", sequence.frame_number(window.begin)},
                         {"last_frame", sequence.frame_number(window.end - 1)},
                         {"terms", result.terms},
                         {"temporal_rows", result.temporal_rows},
                         {"motion_compensated_rows", result.moving_temporal_rows},
                         {"channels", nlohmann::json::array()}};
    if (!sanitized.empty()) wj["sanitized"] = sanitized;
    for (int c = 0; c < 3; ++c) {
      nlohmann::json cj = SummaryJson(result.summaries[size_t(c)]);
      cj["channel"] = names[c];
      wj["channels"].push_back(cj);
    }
    report["windows"].push_back(wj);
    // Frames no later window touches are final: blend and write them.
    const int next_begin = wi + 1 < windows.size() ? windows[wi + 1].begin : int(frames.size());
    for (auto it = pending.begin(); it != pending.end() && it->first < next_begin;) {
      PendingFrame& p = it->second;
      FrameBuffers out = std::move(p.passthrough);
      for (int c = 0; c < 3; ++c) {
        std::span<float> plane = out.AddChannel(names[c]);
        for (size_t i = 0; i < plane.size(); ++i) plane[i] = float(p.rgb[c][i] / p.weight);
      }
      if (Status s = WriteFrame(outputs[size_t(it->first)], out); !s.ok()) return ReportError(s);
      report["outputs"].push_back({{"frame", sequence.frame_number(it->first)},
                                   {"input", inputs[size_t(it->first)]},
                                   {"output", outputs[size_t(it->first)]}});
      it = pending.erase(it);
    }
    progress.Update(int(wi) + 1);
  }
  progress.Finish();
  report["seconds"] =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!args.json.empty()) {
    if (Status s = WriteJson(args.json, report); !s.ok()) return ReportError(s);
  }
  return 0;
}

}  // namespace

void AddReconstructCommand(CLI::App& app, CommandRunner* run) {
  auto a = std::make_shared<ReconstructArgs>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct", "Reconstruct frames from sampled colour and gradients (screened Poisson)");
  cmd->add_option("--in", a->in, "Input frames: 'DIR/name.%04d.exr' or 'DIR/name.####.exr'")
      ->required();
  cmd->add_option("--out", a->out, "Output frames, same pattern syntax; never an input")
      ->required();
  cmd->add_option(
      "--frames", a->frames, "Frames to process: 1-10, 1-10x2, 3,5,7 (default: all on disk)");
  cmd->add_option("--solver",
                  a->solver,
                  "dct (exact L2, uniform weights), cg (weighted L2), irls (L1/Lp), ceres (robust)")
      ->required();
  cmd->add_option("--preset", a->preset, "irls preset: default, L1D, L1Q, L1L, converged");
  cmd->add_option(
      "--alpha", a->alpha, "Weight of the colour term (default 0.2, the G-PT reference's)");
  cmd->add_option(
      "--weights", a->weights, "uniform (default) or variance (inverse standard deviations)");
  cmd->add_option(
      "--variance-floor",
      a->variance_floor,
      "With --weights variance: variance floor as a fraction of the layer's mean (default 1e-3)");
  cmd->add_option("--preconditioner",
                  a->preconditioner,
                  "cg and irls: none, jacobi, dct or multigrid (defaults: cg dct, irls jacobi)");
  cmd->add_option(
      "--loss",
      a->loss,
      "ceres: squared, huber, cauchy, soft_l1, arctan or tukey, with :scale (default huber:0.1)");
  cmd->add_option(
      "--linear-solver", a->linear_solver, "ceres: cgnr (default) or sparse_normal_cholesky");
  cmd->add_option("--p", a->p, "irls: the norm's exponent in [1, 2] (default 1)");
  cmd->add_option(
      "--tol",
      a->tol,
      "cg: relative residual (default 1e-4); irls: inner cg tolerance; ceres: function tolerance");
  cmd->add_option("--max-iter",
                  a->max_iter,
                  "cg: iterations (default 1000); irls: outer iterations; ceres: iterations");
  cmd->add_flag("--temporal",
                a->temporal,
                "Add motion-compensated temporal terms (needs dt, dt.valid, forward) and solve "
                "windows of frames");
  cmd->add_option("--beta", a->beta, "With --temporal: weight of the temporal term (default 1)");
  cmd->add_option("--window", a->window, "With --temporal: frames per window (default 10)");
  cmd->add_option(
      "--step",
      a->step,
      "With --temporal: first frames of consecutive windows are this far apart (default 5)");
  cmd->add_flag("--sanitize",
                a->sanitize,
                "Set NaN and Inf inputs to 0 (and report them) instead of failing");
  cmd->add_option("--threads",
                  a->threads,
                  "Worker threads (default: all cores); the output does not depend on it");
  cmd->add_option(
      "--json", a->json, "Write a per-frame, per-channel solver summary as JSON ('-' for stdout)");
  cmd->add_flag("--quiet", a->quiet, "No progress bar");
  cmd->callback([a, run] { *run = [a] { return RunReconstruct(*a); }; });
}

}  // namespace tgpt
