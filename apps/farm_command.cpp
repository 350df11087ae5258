// tgpt farm: a Slurm job directory that renders and reconstructs a sequence.
//
// The work splits where tgpt's results do not depend on each other: render
// tasks of --chunk frames each (a frame's dt needs only the scene at t_k and
// t_k+1, and with --dt replay t_k-1, not another task's output: a chunk's
// first frame traces its own replays of frame k-1, render/path_tracer.h),
// one reconstruction job per temporal window (`tgpt reconstruct
// --solve-window K --parts`), each depending only on the render tasks that
// make its frames, and a blend job (`--blend`) that depends on every window.
// Every task writes atomically and deterministically, so a requeued task
// rewrites the same bytes, and the blend's frames are byte-identical to one
// machine's `tgpt render` + `tgpt reconstruct`. The scheduling, retries and
// accounting are Slurm's: the directory holds sbatch scripts and submit.sh,
// which `--submit` runs.
#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "apps/render_settings.h"
#include "io/atomic_file.h"
#include "io/layer_map.h"
#include "io/memory.h"
#include "io/sequence.h"
#include "io/video.h"
#include "reconstruct/sequence_reconstructor.h"
#include "render/path_tracer.h"
#include "render/scene.h"

namespace tgpt {
namespace {

namespace fs = std::filesystem;

struct FarmArgs {
  std::string scene, job, frames;
  std::string in;     // an existing EXR sequence instead of a scene: no render jobs
  std::string video;  // the blend job also writes this video
  int chunk = 4;
  bool submit = false;
  // tgpt render's options, passed to every render task (the mode gpt unless
  // given: AddFarmCommand).
  RenderSettings render;
  std::vector<std::string> render_options_given;  // their names (and --chunk's), e.g. "--spp"
  // tgpt reconstruct's options (passed to every window and the blend). No
  // --solver, --temporal or --features: tgpt reconstruct's default
  // configuration, and then --weights, --beta and --variance-floor are
  // passed only when given, as tgpt reconstruct reads them.
  SolverSettings solver;
  std::optional<std::string> weights;
  std::optional<double> beta, variance_floor;
  double alpha = 0.2, beta_zero = ProblemOptions{}.beta_zero;
  std::string layers = "auto";
  bool temporal = false, sanitize = false, features = false;
  int window = 10, step = 5;
  // Slurm's, passed through as #SBATCH lines.
  std::string partition, account, time, mem;
  std::optional<int> cpus_per_task;
};

// Single-quotes `s` for bash.
std::string Quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// The script's #SBATCH lines (Slurm reads them up to the first command) and
// its shell options; `extra` is one more directive ("--array=0-3").
std::string SbatchHeader(const FarmArgs& a,
                         const std::string& name,
                         const std::string& log,
                         const std::string& extra = "") {
  std::string h = "#!/bin/bash\n";
  h += fmt::format("#SBATCH --job-name={}\n#SBATCH --output={}\n", name, log);
  if (!extra.empty()) h += fmt::format("#SBATCH {}\n", extra);
  if (!a.partition.empty()) h += fmt::format("#SBATCH --partition={}\n", a.partition);
  if (!a.account.empty()) h += fmt::format("#SBATCH --account={}\n", a.account);
  if (!a.time.empty()) h += fmt::format("#SBATCH --time={}\n", a.time);
  if (!a.mem.empty()) h += fmt::format("#SBATCH --mem={}\n", a.mem);
  if (a.cpus_per_task) h += fmt::format("#SBATCH --cpus-per-task={}\n", *a.cpus_per_task);
  // Requeued after a node failure, a task reruns from the start: its
  // outputs are written atomically and are the same bytes.
  h += "#SBATCH --requeue\nset -euo pipefail\n";
  return h;
}

// Slurm's --mem as tgpt's --memory-limit: a whole number with an optional
// unit K, M, G or T, megabytes without one (as Slurm reads it); empty for
// no --mem or 0 (the whole node). An error for anything Slurm would refuse.
Status MemoryLimitOfMem(const std::string& mem, std::string* limit) {
  limit->clear();
  if (mem.empty() || mem == "0") return Status::Ok();
  const size_t digits = mem.find_first_not_of("0123456789");
  const std::string unit = digits == std::string::npos ? "" : mem.substr(digits);
  if (digits == 0 || !(unit.empty() ||
                       (unit.size() == 1 && std::string("KMGT").find(unit) != std::string::npos))) {
    return Errorf("--mem '{}': not a Slurm memory size (a whole number, then K, M, G or T)", mem);
  }
  *limit = unit.empty() ? mem + "M" : mem;
  int64_t bytes = 0;
  return ParseByteSize(*limit, &bytes);
}

// The reconstruct options every window and the blend share (so that the
// window files' tgpt:reconstruction matches).
std::string ReconstructFlags(const FarmArgs& a) {
  std::string f = fmt::format(" --alpha {}", a.alpha);
  if (!a.solver.solver.empty()) f += " --solver " + a.solver.solver;
  if (a.weights) f += " --weights " + *a.weights;
  if (!a.solver.preset.empty()) f += " --preset " + a.solver.preset;
  if (!a.solver.preconditioner.empty()) f += " --preconditioner " + a.solver.preconditioner;
  if (!a.solver.loss.empty()) f += " --loss " + a.solver.loss;
  if (a.solver.tolerance) f += fmt::format(" --tol {}", *a.solver.tolerance);
  if (a.solver.max_iterations) f += fmt::format(" --max-iter {}", *a.solver.max_iterations);
  if (a.solver.p) f += fmt::format(" --p {}", *a.solver.p);
  if (!a.solver.linear_solver.empty()) f += " --linear-solver " + a.solver.linear_solver;
  if (a.variance_floor) f += fmt::format(" --variance-floor {}", *a.variance_floor);
  if (a.beta) f += fmt::format(" --beta {}", *a.beta);
  // Without cgroups a task would use every core of its node: hold it to its share.
  if (a.cpus_per_task) f += fmt::format(" --threads {}", *a.cpus_per_task);
  // And to its memory, so that a window that would not fit fails at once
  // with the --window that does.
  if (std::string limit; MemoryLimitOfMem(a.mem, &limit).ok() && !limit.empty()) {
    f += " --memory-limit " + limit;
  }
  if (a.temporal) {
    f += fmt::format(
        " --temporal --beta-zero {} --window {} --step {}", a.beta_zero, a.window, a.step);
  }
  // A JSON map is found from the job folder, where the tasks run.
  if (a.layers != "auto") {
    f +=
        " --layers " + Quote(IsLayerMapFile(a.layers) ? fs::absolute(a.layers).string() : a.layers);
  }
  if (a.features) f += " --features";
  if (a.sanitize) f += " --sanitize";
  return f;
}

// Whether `s` has no spaces or control characters.
bool OneWord(const std::string& s) {
  return std::none_of(s.begin(), s.end(), [](unsigned char c) { return c <= ' ' || c == 0x7f; });
}

// The options that are neither tgpt render's nor the sequence's: the
// reconstruction's numbers, Slurm's and the chunk.
Status CheckJobOptions(const FarmArgs& a) {
  if (a.variance_floor && !(*a.variance_floor > 0 && std::isfinite(*a.variance_floor)))
    return Errorf("--variance-floor {}: must be > 0", *a.variance_floor);
  TGPT_RETURN_IF_ERROR(CheckTermWeight("--alpha", a.alpha));
  if (a.beta) TGPT_RETURN_IF_ERROR(CheckTermWeight("--beta", *a.beta));
  TGPT_RETURN_IF_ERROR(CheckTermWeight("--beta-zero", a.beta_zero));
  if (a.cpus_per_task && *a.cpus_per_task < 1)
    return Errorf("--cpus-per-task {}: must be >= 1", *a.cpus_per_task);
  std::string memory_limit;
  TGPT_RETURN_IF_ERROR(MemoryLimitOfMem(a.mem, &memory_limit));
  if (a.chunk < 1) return Errorf("--chunk {}: must be >= 1", a.chunk);
  // Copied into the scripts' #SBATCH lines as they are: a newline would end
  // the directive and start a line of shell.
  for (const auto& [option, value] :
       {std::pair{"--partition", &a.partition}, {"--account", &a.account}, {"--time", &a.time}}) {
    if (!OneWord(*value)) {
      return Errorf(
          "{} '{}': must be one word, without spaces or control characters", option, *value);
    }
  }
  // So are the logs' paths in the job folder, and sbatch ends a directive's
  // value at a space and refuses an unmatched quote.
  if (const std::string job = fs::absolute(a.job).string();
      !OneWord(job) || job.find_first_of("'\"\\%") != std::string::npos) {
    return Errorf(
        "--job '{}': the #SBATCH lines cannot carry a path with spaces, quotes, '%' "
        "(Slurm's file patterns) or control characters; choose a folder without them",
        a.job);
  }
  return Status::Ok();
}

// The reconstruction every window and the blend run, as tgpt reconstruct
// would read the same options.
Status MakeSequenceOptions(const FarmArgs& a, SequenceOptions* seq) {
  SolverSettings solver = a.solver;
  if (solver.solver.empty()) solver.solver = "irls";  // the default configuration's
  if (Status s = MakeSolverOptions(solver, &seq->solver); !s.ok()) return s;
  if (Status s = ParseWeightMode(a.weights.value_or("uniform"), &seq->problem.weights); !s.ok())
    return s;
  seq->problem.alpha = a.alpha;
  seq->problem.variance_floor = a.variance_floor.value_or(ProblemOptions{}.variance_floor);
  seq->problem.beta = a.beta.value_or(ProblemOptions{}.beta);
  seq->problem.beta_zero = a.beta_zero;
  seq->layers = a.layers;
  if (a.features) seq->features = FeatureRegressionOptions{};
  seq->problem.temporal = a.temporal;
  seq->window = a.window;
  seq->step = a.step;
  return seq->Validate();
}

// A checked farm job: what it renders (or reads) and how it reconstructs.
struct FarmPlan {
  // The user's options, with the default configuration's choices written
  // in as explicit flags (ChooseDefaultConfiguration).
  FarmArgs a;
  RenderOptions render;
  SequenceOptions seq;
  bool render_jobs = false;  // a scene to render, not --in
  std::vector<int> frames;
  SequencePattern in_pattern;            // with --in
  std::vector<std::string> scene_files;  // with a scene: it and the files it reads
  std::string default_configuration;
  std::vector<FrameWindow> windows;
};

// The frames of the scene, or of the --in sequence.
Status ResolveFarmFrames(FarmPlan* p) {
  if (p->render_jobs) {
    SceneDescription scene;
    if (Status s = LoadScene(p->a.scene, &scene); !s.ok()) return s;
    p->scene_files = scene.files;
    return SceneFrames(scene, p->a.frames, &p->frames);
  }
  if (Status s = SequencePattern::Parse(p->a.in, &p->in_pattern); !s.ok()) return s;
  return ResolveFrames(p->in_pattern, p->a.frames, &p->frames);
}

// tgpt reconstruct's default configuration (no --solver, --temporal or
// --features), chosen as it chooses it from the first frame's layers: those
// the render tasks will write, or the input's. The choices become flags, so
// that no window job has to read a frame outside its own to choose them,
// and every window and the blend choose the same.
Status ChooseDefaultConfiguration(FarmPlan* p) {
  FarmArgs& a = p->a;
  FrameHeader header;
  if (p->render_jobs) {
    if (a.layers != "auto") {
      return Errorf(
          "--layers {}: the render tasks write tgpt's own layers; give --layers with "
          "--in, or --solver with a scene",
          a.layers);
    }
    for (Layer l : RenderedLayers(p->render)) {
      for (std::string_view c : LayerChannels(l)) header.channels.emplace_back(c);
    }
    std::sort(header.channels.begin(), header.channels.end());
  } else {
    FrameSequence first;
    if (Status s =
            FrameSequence::Open(p->in_pattern, {p->frames.front()}, {}, &first, p->seq.layers);
        !s.ok()) {
      return s;
    }
    header = first.header(0);
  }
  std::optional<WeightMode> weights;
  if (a.weights) weights = p->seq.problem.weights;
  p->default_configuration =
      ApplyDefaultConfiguration(header,
                                {a.solver.max_iterations, a.beta, weights, a.variance_floor},
                                &p->seq,
                                ConsecutiveFrames(p->frames));
  // The choices as flags: the same options, so the same fingerprint and
  // bytes as one machine's tgpt reconstruct without flags.
  a.solver.solver = "irls";
  a.temporal = p->seq.problem.temporal;
  a.features = p->seq.features.has_value();
  if (a.features && !a.solver.max_iterations) a.solver.max_iterations = kDefaultOuterWithFeatures;
  if (a.temporal) a.beta = p->seq.problem.beta;
  a.weights = WeightModeName(p->seq.problem.weights);
  if (p->seq.problem.weights == WeightMode::kVariance)
    a.variance_floor = p->seq.problem.variance_floor;
  return Status::Ok();
}

// Checks everything a task would refuse, here, before any job runs, and
// plans the windows.
Status PlanFarm(const FarmArgs& given, FarmPlan* p) {
  p->a = given;
  const FarmArgs& a = p->a;
  if (a.scene.empty() == a.in.empty())
    return Status::Error("give a scene to render, or --in with an EXR sequence");
  p->render_jobs = a.in.empty();
  // The render options matter only where the farm renders: with --in they
  // would be ignored, so they are refused.
  if (!p->render_jobs && !a.render_options_given.empty()) {
    return Errorf("{}: a render option, and --in renders nothing", a.render_options_given[0]);
  }
  if (p->render_jobs) TGPT_RETURN_IF_ERROR(MakeRenderOptions(a.render, &p->render));
  TGPT_RETURN_IF_ERROR(CheckJobOptions(a));
  TGPT_RETURN_IF_ERROR(MakeSequenceOptions(a, &p->seq));
  if (p->render_jobs && a.temporal && a.render.mode != "gpt")
    return Status::Error("--temporal needs --mode gpt (dt layers)");
  if (Status s = ResolveFarmFrames(p); !s.ok()) return s;
  const bool by_default = given.solver.solver.empty() && !given.temporal && !given.features;
  if (by_default && !p->frames.empty()) {
    if (Status s = ChooseDefaultConfiguration(p); !s.ok()) return s;
  }
  if (!p->render_jobs) {
    // The sequence is checked now (every file, its layers), as a window would.
    SequenceReconstructor check;
    if (Status s = SequenceReconstructor::Open(p->in_pattern, p->frames, p->seq, &check); !s.ok())
      return s;
  }
  if (given.temporal && a.window > int(p->frames.size()))
    return Errorf("--window {}: larger than the sequence's {} frames", a.window, p->frames.size());
  return SequenceReconstructor::Plan(p->frames, p->seq, &p->windows);
}

// Where the job's tasks find tgpt and their inputs and outputs (absolute).
struct JobPaths {
  fs::path job;
  std::string tgpt, scene, in, out;
};

// render.sbatch: an array of render tasks, one per chunk of `chunks`
// (indices into the plan's frames, [begin, end)).
std::string RenderScript(const FarmPlan& p,
                         const JobPaths& paths,
                         const std::vector<std::pair<int, int>>& chunks) {
  const FarmArgs& a = p.a;
  std::string script = SbatchHeader(a,
                                    "tgpt-render",
                                    (paths.job / "logs" / "render-%A_%a.log").string(),
                                    fmt::format("--array=0-{}", chunks.size() - 1));
  script += "chunks=(";
  for (auto [b, e] : chunks) {
    std::string list;
    for (int i = b; i < e; ++i) list += fmt::format("{}{}", i > b ? "," : "", p.frames[size_t(i)]);
    script += " " + list;
  }
  script += fmt::format(
      " )\nexec {} render {} --out {} --frames \"${{chunks[$SLURM_ARRAY_TASK_ID]}}\"{}{} --quiet\n",
      Quote(paths.tgpt),
      Quote(paths.scene),
      Quote(paths.in),
      RenderFlags(a.render),
      a.cpus_per_task ? fmt::format(" --threads {}", *a.cpus_per_task) : std::string());
  return script;
}

// The reconstruct command line that window.sbatch and blend.sbatch share.
std::string ReconstructCommand(const FarmPlan& p, const JobPaths& paths) {
  std::string frame_list;
  for (size_t i = 0; i < p.frames.size(); ++i)
    frame_list += fmt::format("{}{}", i ? "," : "", p.frames[i]);
  return fmt::format("{} reconstruct --in {} --out {} --frames {}{} --parts {} --quiet",
                     Quote(paths.tgpt),
                     Quote(paths.in),
                     Quote(paths.out),
                     frame_list,
                     ReconstructFlags(p.a),
                     Quote((paths.job / "parts").string()));
}

// submit.sh: the dependency graph. A window waits for exactly the render
// tasks of its frames; the blend for every window.
std::string SubmitScript(const FarmPlan& p, const std::vector<std::pair<int, int>>& chunks) {
  std::string submit =
      "#!/bin/bash\n# Submits the job graph; prints the job ids.\nset -euo pipefail\ncd "
      "\"$(dirname \"$0\")\"\n";
  if (p.render_jobs) {
    submit +=
        "render=$(sbatch --parsable render.sbatch)\nrender=${render%%;*}\necho \"render "
        "$render\"\n";
  }
  submit += "windows=\"\"\n";
  for (size_t w = 0; w < p.windows.size(); ++w) {
    std::string deps;
    for (size_t c = 0; p.render_jobs && c < chunks.size(); ++c) {
      if (chunks[c].first < p.windows[w].end && p.windows[w].begin < chunks[c].second) {
        deps += fmt::format(":${{render}}_{}", c);
      }
    }
    if (!deps.empty()) deps = " --dependency=afterok" + deps;
    submit += fmt::format(
        "id=$(sbatch --parsable{} window.sbatch {})\nid=${{id%%;*}}\necho "
        "\"window {} $id\"\nwindows=\"$windows:$id\"\n",
        deps,
        w,
        w);
  }
  submit +=
      "blend=$(sbatch --parsable --dependency=afterok$windows "
      "blend.sbatch)\nblend=${blend%%;*}\necho \"blend $blend\"\n";
  return submit;
}

// Runs the job directory's submit.sh.
int Submit(const fs::path& job) {
  if (std::system("command -v sbatch >/dev/null 2>&1") != 0) {
    return ReportError(
        Status::Error("--submit: sbatch is not on PATH (submit the job directory's submit.sh on a "
                      "Slurm login node)"));
  }
  const int rc = std::system(Quote((job / "submit.sh").string()).c_str());
  if (rc != 0)
    return ReportError(
        Errorf("{}: sbatch failed (exit status {})", (job / "submit.sh").string(), rc));
  return 0;
}

// `path` absolute and normal, without a trailing separator, for comparing
// folders.
fs::path NormalFolder(const fs::path& path) {
  std::error_code ec;
  fs::path n = fs::weakly_canonical(fs::absolute(path), ec).lexically_normal();
  if (ec) n = fs::absolute(path).lexically_normal();  // (an unreadable folder, say)
  return n.has_filename() || !n.has_parent_path() ? n : n.parent_path();
}

// Refuses a job whose files (its scripts, report, frames, window parts and
// video) would land on one of its inputs (the scene with the meshes,
// textures and environment map it reads, the --in frames, the --layers
// map), or whose video would land on one of its own files: the tasks would
// overwrite it when they run, long after this command. The video's folder
// must exist or be one that RunFarm makes: the job folder, its missing
// ancestors, or its logs/, frames/ (when it renders), reconstructed/ or
// parts/; the video may not be a folder itself.
Status CheckFarmOutputs(const FarmPlan& p, const JobPaths& paths) {
  const FarmArgs& a = p.a;
  std::vector<std::string> inputs = p.scene_files, written;
  if (IsLayerMapFile(a.layers)) inputs.push_back(a.layers);
  SequencePattern out_pattern, in_pattern;
  TGPT_RETURN_IF_ERROR(SequencePattern::Parse(paths.out, &out_pattern));
  TGPT_RETURN_IF_ERROR(SequencePattern::Parse(paths.in, &in_pattern));
  for (int frame : p.frames) {
    (p.render_jobs ? written : inputs).push_back(in_pattern.Path(frame));
    written.push_back(out_pattern.Path(frame));
  }
  for (const char* name :
       {"render.sbatch", "window.sbatch", "blend.sbatch", "submit.sh", "reconstruct.json"}) {
    written.push_back((paths.job / name).string());
  }
  for (size_t w = 0; w < p.windows.size(); ++w) {
    written.push_back(WindowPath((paths.job / "parts").string(), int(w)));
  }
  TGPT_RETURN_IF_ERROR(CheckOutputsAreNotInputs(inputs, written));
  if (a.video.empty()) return Status::Ok();
  TGPT_RETURN_IF_ERROR(CheckOutputsAreNotInputs(inputs, {a.video}));
  if (!CheckOutputsAreNotInputs(written, {a.video}).ok()) {
    return Errorf("--video '{}': also one of the job's own files", a.video);
  }
  // The folders RunFarm makes: the job folder with its missing ancestors
  // (create_directories), and its logs/, frames/ (when it renders),
  // reconstructed/ and parts/.
  const fs::path job = NormalFolder(paths.job);
  const auto made_by_farm = [&](const fs::path& folder) {
    if (std::mismatch(folder.begin(), folder.end(), job.begin(), job.end()).first == folder.end())
      return true;
    for (const char* made : {"logs", "frames", "reconstructed", "parts"}) {
      if (made == std::string_view("frames") && !p.render_jobs) continue;
      if (folder == NormalFolder(paths.job / made)) return true;
    }
    return false;
  };
  std::error_code ec;
  if (made_by_farm(NormalFolder(a.video)) || fs::is_directory(a.video, ec)) {
    return Errorf("--video '{}': a folder, not a file", a.video);
  }
  TGPT_RETURN_IF_ERROR(CheckVideoName(a.video));
  if (made_by_farm(NormalFolder(fs::absolute(a.video).parent_path()))) return Status::Ok();
  return CheckOutputFolder(a.video);
}

int RunFarm(const FarmArgs& given) {
  FarmPlan p;
  if (Status s = PlanFarm(given, &p); !s.ok()) return ReportError(s);
  const FarmArgs& a = p.a;
  std::error_code ec;
  JobPaths paths;
  paths.job = fs::absolute(a.job);
  paths.tgpt = fs::canonical("/proc/self/exe", ec).string();
  paths.scene = p.render_jobs ? fs::absolute(a.scene).string() : "";
  paths.in =
      p.render_jobs ? (paths.job / "frames" / "f.%04d.exr").string() : fs::absolute(a.in).string();
  paths.out = (paths.job / "reconstructed" / "f.%04d.exr").string();
  if (Status s = CheckFarmOutputs(p, paths); !s.ok()) return ReportError(s);
  fs::create_directories(fs::path(a.job) / "logs", ec);
  if (ec || !fs::is_directory(a.job))
    return ReportError(Errorf("--job '{}': cannot create the folder: {}", a.job, ec.message()));
  if (p.render_jobs) fs::create_directories(paths.job / "frames", ec);
  fs::create_directories(paths.job / "reconstructed", ec);
  fs::create_directories(paths.job / "parts", ec);

  // Render chunks: consecutive runs of --chunk frames.
  std::vector<std::pair<int, int>> chunks;  // indices into `frames`, [begin, end)
  for (int i = 0; i < int(p.frames.size()); i += a.chunk)
    chunks.push_back({i, std::min(i + a.chunk, int(p.frames.size()))});
  const std::string common = ReconstructCommand(p, paths);
  std::string window_script =
      SbatchHeader(a, "tgpt-window", (paths.job / "logs" / "window-%j.log").string());
  window_script += "exec " + common + " --solve-window \"$1\"\n";
  std::string blend_script =
      SbatchHeader(a, "tgpt-blend", (paths.job / "logs" / "blend-%j.log").string());
  blend_script +=
      common + " --blend --json " + Quote((paths.job / "reconstruct.json").string()) + "\n";
  if (!a.video.empty()) {
    blend_script += fmt::format("{} video --in {} --out {} --quiet\n",
                                Quote(paths.tgpt),
                                Quote(paths.out),
                                Quote(fs::absolute(a.video).string()));
  }
  std::vector<std::pair<std::string, std::string>> files = {{"window.sbatch", window_script},
                                                            {"blend.sbatch", blend_script},
                                                            {"submit.sh", SubmitScript(p, chunks)}};
  if (p.render_jobs) files.insert(files.begin(), {"render.sbatch", RenderScript(p, paths, chunks)});
  for (const auto& [name, text] : files) {
    const std::string path = (paths.job / name).string();
    if (Status s = WriteTextFile(path, text); !s.ok()) return ReportError(s);
    ::chmod(path.c_str(), 0755);
  }
  std::printf(
      "tgpt farm: %s: %zu render tasks of up to %d frames, %zu windows, 1 blend; outputs in %s\n",
      paths.job.c_str(),
      p.render_jobs ? chunks.size() : size_t(0),
      a.chunk,
      p.windows.size(),
      paths.out.c_str());
  if (!p.default_configuration.empty()) {
    std::printf("tgpt farm: default configuration: %s\n", p.default_configuration.c_str());
  }
  std::fflush(stdout);  // before submit.sh's own output
  return a.submit ? Submit(paths.job) : 0;
}

// tgpt render's options, passed to every render task; returns them.
std::vector<CLI::Option*> AddRenderOptions(CLI::App* cmd, RenderSettings& a) {
  return {
      cmd->add_option("--mode", a.mode, "render: pt or gpt (default gpt)"),
      cmd->add_option("--spp", a.spp, "render: samples per pixel (default 16)"),
      cmd->add_option(
          "--aux-spp",
          a.aux_spp,
          fmt::format("render: camera samples per pixel of albedo and N (default {})", a.aux_spp)),
      cmd->add_option("--seed", a.seed, "render: seed (default 1)"),
      cmd->add_option("--max-depth", a.max_depth, "render: longest path in segments (default 8)"),
      cmd->add_option("--shift-roughness",
                      a.shift_roughness,
                      "render: GGX alpha below which a vertex is not rough (default 0.001)"),
      cmd->add_option("--width", a.width, "render: override the scene's width"),
      cmd->add_option("--height", a.height, "render: override the scene's height"),
      cmd->add_flag("--no-dt", a.no_dt, "render: no temporal gradients"),
      cmd->add_option(
          "--dt",
          a.dt,
          "render: offsets (default) or replay (tgpt render --dt; --mode gpt, not --no-dt)"),
      cmd->add_flag(
          "--very-direct", a.very_direct, "render: leave light seen directly out of the gradients"),
      cmd->add_option("--primal", a.primal, "render: mis (default) or base")};
}

// tgpt reconstruct's options, passed to every window and the blend.
void AddReconstructOptions(CLI::App* cmd, FarmArgs& a) {
  cmd->add_option(
      "--solver",
      a.solver.solver,
      "reconstruct: " + SolverNameList() +
          " (default irls; with none of --solver, --temporal and --features, tgpt reconstruct's "
          "default configuration, chosen from the frames' layers)");
  cmd->add_option("--preset", a.solver.preset, "reconstruct: irls preset");
  cmd->add_option(
      "--preconditioner", a.solver.preconditioner, "reconstruct: cg/irls/admm/pdhg preconditioner");
  cmd->add_option("--loss", a.solver.loss, "reconstruct: ceres loss");
  cmd->add_option("--tol", a.solver.tolerance, "reconstruct: tolerance");
  cmd->add_option("--max-iter", a.solver.max_iterations, "reconstruct: iteration limit");
  cmd->add_option("--p", a.solver.p, "reconstruct: irls exponent");
  cmd->add_option("--linear-solver", a.solver.linear_solver, "reconstruct: ceres linear solver");
  cmd->add_option("--weights", a.weights, "reconstruct: uniform or variance");
  cmd->add_option("--variance-floor",
                  a.variance_floor,
                  "reconstruct: with --weights variance, the variance floor (default 1e-3; the "
                  "default configuration's: 3)");
  cmd->add_option("--alpha", a.alpha, "reconstruct: colour term weight, 0 to 1e6 (default 0.2)");
  cmd->add_flag("--temporal",
                a.temporal,
                "reconstruct: temporal terms, windows of --window every --step frames");
  cmd->add_option("--beta",
                  a.beta,
                  "reconstruct: temporal term weight, 0 to 1e6 (default 1; the default "
                  "configuration's: 2)");
  cmd->add_option(
      "--beta-zero",
      a.beta_zero,
      fmt::format("reconstruct: target-0 temporal weight, 0 to 1e6 (default {})", a.beta_zero));
  cmd->add_option("--layers", a.layers, "reconstruct: the input's channel names (default auto)");
  cmd->add_option("--window", a.window, "reconstruct: frames per window (default 10)");
  cmd->add_option("--step", a.step, "reconstruct: window step (default 5)");
  cmd->add_flag("--features", a.features, "reconstruct: feature guidance (albedo, N, depth)");
  cmd->add_flag("--sanitize", a.sanitize, "reconstruct: set NaN and Inf inputs to 0");
}

// Slurm's, written into the scripts as #SBATCH lines.
void AddSlurmOptions(CLI::App* cmd, FarmArgs& a) {
  cmd->add_option("--partition", a.partition, "Slurm: partition (#SBATCH --partition)");
  cmd->add_option("--account", a.account, "Slurm: account");
  cmd->add_option("--time", a.time, "Slurm: time limit per task");
  cmd->add_option(
      "--cpus-per-task", a.cpus_per_task, "Slurm: cores per task (also every task's --threads)");
  cmd->add_option(
      "--mem", a.mem, "Slurm: memory per task (e.g. 8G); the reconstruction's --memory-limit too");
}

}  // namespace

void AddFarmCommand(CLI::App& app, CommandRunner* run) {
  auto a = std::make_shared<FarmArgs>();
  a->solver.solver.clear();  // unset: the default configuration
  a->render.mode = "gpt";    // a farm renders for a reconstruction
  CLI::App* cmd = app.add_subcommand(
      "farm",
      "Write (and with --submit, submit) Slurm jobs that render and reconstruct a sequence");
  cmd->add_option("scene", a->scene, "Scene file (JSON) to render");
  cmd->add_option(
      "--in",
      a->in,
      "Instead of a scene: an existing EXR sequence, 'DIR/name.%04d.exr' (no render jobs)");
  cmd->add_option("--video", a->video, "The blend job also writes this H.264 video (tgpt video)");
  cmd->add_option("--job",
                  a->job,
                  "Job folder: sbatch scripts, submit.sh, frames/, parts/, reconstructed/, logs/")
      ->required();
  cmd->add_option("--frames", a->frames, "Frames: 0-23, 0-23x2, 3,5,7 (default: the scene's)");
  CLI::Option* chunk = cmd->add_option("--chunk", a->chunk, "Frames per render task (default 4)");
  cmd->add_flag("--submit", a->submit, "Run submit.sh (sbatch) and print the job ids");
  std::vector<CLI::Option*> render_options = AddRenderOptions(cmd, a->render);
  render_options.push_back(chunk);
  AddReconstructOptions(cmd, *a);
  AddSlurmOptions(cmd, *a);
  cmd->callback([a, run, render_options] {
    for (const CLI::Option* o : render_options) {
      if (o->count() > 0) a->render_options_given.push_back(o->get_name());
    }
    *run = [a] { return RunFarm(*a); };
  });
}

}  // namespace tgpt
