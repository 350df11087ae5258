#include "reconstruct/sequence_reconstructor.h"

#include <fmt/ranges.h>
#include <oneapi/tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "io/exr_io.h"
#include "io/memory.h"
#include "io/validate.h"

namespace tgpt {
namespace {

constexpr const char* kRgb[3] = {"R", "G", "B"};

std::string WindowChannel(int frame_number, int c) {
  return fmt::format("{}.{}", frame_number, kRgb[c]);
}

// Regresses a window's answer on its frames' features (feature_regression.h);
// `temporal`: the problem had temporal terms (its colour planes are all
// that is left of it).
Status Guide(FeatureRegressionOptions options,
             const ScreenedPoissonProblem& problem,
             bool temporal,
             const std::vector<FrameBuffers>& buffers,
             ReconstructResult* result);

// Without gradients, temporal terms or features the answer is the colour.
Status CheckSomethingToSolve(const SequenceOptions& options, bool has_gradients) {
  if (has_gradients || options.problem.temporal || options.features) return Status::Ok();
  return Status::Error(
      "missing layer 'dx' (without gradients a reconstruction needs --temporal or --features");
}

}  // namespace

Status SequenceOptions::Validate() const {
  TGPT_RETURN_IF_ERROR(CheckTermWeight("alpha", problem.alpha));
  TGPT_RETURN_IF_ERROR(CheckTermWeight("beta", problem.beta));
  TGPT_RETURN_IF_ERROR(CheckTermWeight("beta_zero", problem.beta_zero));
  if (!(problem.variance_floor > 0) || !std::isfinite(problem.variance_floor)) {
    return Errorf("variance floor {}: must be > 0", problem.variance_floor);
  }
  if (problem.temporal && (window < 1 || step < 1)) {
    return Errorf("window {} and step {}: both must be >= 1", window, step);
  }
  if (features) TGPT_RETURN_IF_ERROR(features->Validate());
  return solver.Validate();
}

std::string SequenceOptions::Fingerprint() const {
  std::string text = fmt::format("solver={} alpha={} weights={}",
                                 solver.solver,
                                 problem.alpha,
                                 WeightModeName(problem.weights));
  if (problem.weights == WeightMode::kVariance) {
    text += fmt::format(" variance_floor={}", problem.variance_floor);
  }
  if (problem.temporal) {
    text += fmt::format(" temporal beta={} beta_zero={} window={} step={}",
                        problem.beta,
                        problem.beta_zero,
                        window,
                        step);
  }
  text += solver.Fingerprint();
  if (features) text += features->Fingerprint("features.");
  if (sanitize) text += " sanitize";
  return text;
}

bool ConsecutiveFrames(const std::vector<int>& frames) {
  for (size_t i = 1; i < frames.size(); ++i) {
    if (frames[i] != frames[i - 1] + 1) return false;
  }
  return true;
}

std::string ApplyDefaultConfiguration(const FrameHeader& header,
                                      const UserChoices& given,
                                      SequenceOptions* options,
                                      bool consecutive_frames) {
  auto has = [&](std::initializer_list<Layer> layers) {
    return std::all_of(layers.begin(), layers.end(), [&](Layer l) { return header.HasLayer(l); });
  };
  options->solver.solver = "irls";
  // Temporal terms with dt where the frames have it; target-0 terms (a
  // flicker reducer, masked by the motion) only for frames with no
  // gradients at all: a gpt --no-dt render keeps its spatial-only solve.
  const bool dt = has({Layer::kDt, Layer::kDtValid});
  const bool gradients = has({Layer::kDx}) || has({Layer::kDy});
  options->problem.temporal =
      consecutive_frames && has({Layer::kForward, Layer::kBackward}) && (dt || !gradients);
  const bool features = has({Layer::kAlbedo, Layer::kNormal, Layer::kDepth});
  options->features.reset();
  if (features) options->features = FeatureRegressionOptions{};
  // As if --max-iter and --beta were given (the summary line below says
  // so), unless they were.
  const std::optional<int> iterations =
      features && !given.max_iterations ? kDefaultOuterWithFeatures : given.max_iterations;
  if (iterations && !given.max_iterations) SetMaxIterations(*iterations, &options->solver);
  const std::optional<double> beta = features && dt && options->problem.temporal && !given.beta
                                         ? kDefaultBetaWithFeatures
                                         : given.beta;
  if (beta && !given.beta) options->problem.beta = *beta;
  const bool variances = has({Layer::kVariance}) &&
                         (!has({Layer::kDx}) || has({Layer::kDxVariance})) &&
                         (!has({Layer::kDy}) || has({Layer::kDyVariance})) &&
                         (!(dt && options->problem.temporal) || has({Layer::kDtVariance}));
  // Measured on gpt frames only (the colour's variance alone, another
  // renderer's, is not: frames without gradients keep uniform weights).
  // A --weights variance of the user's gets the default's floor too.
  const bool robust = features && gradients && variances &&
                      given.weights.value_or(WeightMode::kVariance) == WeightMode::kVariance;
  if (robust) {
    options->problem.weights = WeightMode::kVariance;
    if (!given.variance_floor) options->problem.variance_floor = kDefaultVarianceFloor;
  }
  std::vector<std::string> have, lack;
  (gradients ? have : lack).push_back("gradients");
  (dt ? have : lack).push_back("dt");
  (has({Layer::kForward, Layer::kBackward}) ? have : lack).push_back("motion both ways");
  (features ? have : lack).push_back("albedo/N/depth");
  (variances ? have : lack).push_back("variances");
  if (!consecutive_frames) lack.push_back("consecutive frames");
  return fmt::format("--solver irls{}{}{}{}{} (the frames have: {}; lack: {})",
                     options->problem.temporal ? " --temporal" : "",
                     features ? " --features" : "",
                     iterations ? fmt::format(" --max-iter {}", *iterations) : "",
                     beta ? fmt::format(" --beta {}", *beta) : "",
                     robust ? fmt::format(" --weights variance --variance-floor {}",
                                          options->problem.variance_floor)
                            : "",
                     have.empty() ? "-" : fmt::format("{}", fmt::join(have, ", ")),
                     lack.empty() ? "-" : fmt::format("{}", fmt::join(lack, ", ")));
}

std::vector<Layer> SequenceReconstructor::PassThroughLayers() {
  return {Layer::kAlbedo,
          Layer::kNormal,
          Layer::kDepth,
          Layer::kForward,
          Layer::kBackward,
          Layer::kEmitted};
}

Status SequenceReconstructor::Plan(const std::vector<int>& frames,
                                   const SequenceOptions& options,
                                   std::vector<FrameWindow>* windows) {
  const bool temporal = options.problem.temporal;
  for (size_t i = 1; temporal && i < frames.size(); ++i) {
    if (frames[i] != frames[i - 1] + 1) {
      return Errorf("--temporal needs consecutive frames; {} follows {}", frames[i], frames[i - 1]);
    }
  }
  return PlanWindows(
      int(frames.size()), temporal ? options.window : 1, temporal ? options.step : 1, windows);
}

int64_t EstimateWindowMemory(
    const SequenceOptions& options, int64_t pixels, int frames, int floats_read, int64_t resident) {
  // Uniform weights are the same for every channel (ChannelsShareWeights).
  const ProblemSize size{pixels,
                         frames,
                         3,
                         options.problem.temporal && frames > 1,
                         options.problem.weights == WeightMode::kUniform};
  const int64_t n = size.unknowns();
  const int64_t colour = 4 * int64_t(size.channels) * n;
  const int64_t read = 4 * int64_t(floats_read) * n;
  int64_t features = 0;
  if (options.features) {
    // The optional ones are counted whether or not the frames have them.
    std::vector<Layer> layers = FeatureLayers(options.problem.temporal);
    for (Layer layer : OptionalFeatureLayers()) layers.push_back(layer);
    for (Layer layer : layers) features += 4 * int64_t(LayerChannels(layer).size()) * n;
  }
  const SolveMemory solve = EstimateSolveMemory(options.solver, size, resident + read);
  // Channels solved in turn keep the planes of the channels still to come
  // (their systems are built just before their solves).
  const int64_t waiting =
      solve.in_sequence && FindSolver(options.solver.solver)->independent_channels
          ? std::max<int64_t>(0, read - colour - features) * (size.channels - 1) / size.channels
          : 0;
  const int64_t guidance =
      options.features ? features + colour + solve.answer + kRegressionBytesPerPixel * n : 0;
  // What does not grow with the window: the EXR reader's buffers and the
  // thread pools' working memory (measured on 160x120 frames).
  constexpr int64_t kFixed = int64_t(16) << 20;
  return kFixed + colour +
         std::max({2 * read,
                   read + solve.systems + solve.op,
                   features + (options.features ? colour : 0) + waiting + solve.total(),
                   guidance});
}

namespace {

// The threads that may reserve a malloc arena (64 MiB of address space
// each, glibc's default on 64-bit) and a stack: oneTBB's and OpenEXR's.
int64_t ThreadAddressSpaceBytes() {
  const int64_t threads =
      2 * int64_t(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)) +
      1;
  return threads * (int64_t(72) << 20);
}

// An error when the largest window of `longest` frames would not fit in the
// memory limit or the address space, with the --window that would fit.
Status CheckWindowMemory(const SequenceOptions& options,
                         const std::string& path,
                         int width,
                         int height,
                         int longest,
                         int floats_read,
                         int64_t resident,
                         int64_t* estimate,
                         int64_t* address_space) {
  const int64_t pixels = int64_t(width) * height;
  auto need = [&](int frames) {
    return EstimateWindowMemory(options, pixels, frames, floats_read, resident);
  };
  *estimate = need(longest);
  *address_space = VirtualBytes() + ThreadAddressSpaceBytes() + *estimate;
  // The room each limit leaves: the memory limit counts what the process
  // holds, the address-space limit what it has mapped and its threads may.
  struct Limit {
    int64_t room;
    std::string name;
  };
  std::vector<Limit> limits;
  if (options.solver.memory_limit > 0) {
    limits.push_back({options.solver.memory_limit - resident,
                      "the memory limit (--memory-limit; default: the memory available)"});
  }
  if (const int64_t as = AddressSpaceLimitBytes(); as > 0) {
    limits.push_back({as - (*address_space - *estimate), "the address-space limit (ulimit -v)"});
  }
  for (const Limit& limit : limits) {
    if (*estimate <= limit.room) continue;
    const double gb = 1.0 / double(int64_t(1) << 30);
    std::string advice = "raise the limit";
    if (options.problem.temporal) {
      int fits = longest - 1;
      while (fits >= 2 && need(fits) > limit.room) --fits;
      if (fits >= 2) {
        advice = fmt::format("--window {}{} fits",
                             fits,
                             options.step > fits ? fmt::format(" --step {}", (fits + 1) / 2) : "");
      } else if (need(1) <= limit.room) {
        advice = "only frames solved one at a time fit: leave out --temporal, or raise the limit";
      }
    }
    return Errorf(
        "{}: a window of {} frame{} of {}x{} with --solver {} needs about {:.2f} GiB, "
        "more than the {:.2f} GiB that {} leaves; {}",
        path,
        longest,
        longest == 1 ? "" : "s",
        width,
        height,
        options.solver.solver,
        double(*estimate) * gb,
        double(std::max<int64_t>(limit.room, 0)) * gb,
        limit.name,
        advice);
  }
  return Status::Ok();
}

// An error when a temporal window of `longest` frames would have more
// temporal rows than one window holds (kMaxTemporalRows). Open calls it
// before any frame's pixels are read.
Status CheckTemporalRows(const FrameSequence& sequence, int longest) {
  const int64_t pixels = int64_t(sequence.width()) * sequence.height();
  const int64_t rows = pixels * (longest - 1);
  if (rows <= kMaxTemporalRows) return Status::Ok();
  return Errorf(
      "{}: a window of {} frames of {}x{} has {} temporal rows, more than one window "
      "holds ({}): use --window {} or less",
      sequence.path(0),
      longest,
      sequence.width(),
      sequence.height(),
      rows,
      kMaxTemporalRows,
      kMaxTemporalRows / pixels + 1);
}

}  // namespace

bool TakesMaskFromMotion(const std::vector<Layer>* previous) {
  return previous != nullptr &&
         std::find(previous->begin(), previous->end(), Layer::kDtValid) == previous->end();
}

Status SolveChannels(const SequenceOptions& options,
                     const std::vector<Layer>& present,
                     const std::vector<Layer>* previous,
                     std::vector<std::string>* channels) {
  std::vector<Layer> layers;
  TGPT_RETURN_IF_ERROR(FrameLayers(options.problem, present, &layers));
  auto add = [&](Layer layer) {
    if (std::find(layers.begin(), layers.end(), layer) == layers.end()) layers.push_back(layer);
  };
  const auto has = [&](Layer layer) {
    return std::find(present.begin(), present.end(), layer) != present.end();
  };
  if (options.features) {
    for (Layer layer : FeatureLayers(options.problem.temporal)) add(layer);
    for (Layer layer : OptionalFeatureLayers()) {
      if (has(layer)) add(layer);
    }
  }
  if (options.problem.temporal && TakesMaskFromMotion(previous)) {
    if (!has(Layer::kBackward)) return Status::Error("missing layer 'backward'");
    add(Layer::kBackward);
  }
  channels->clear();
  for (Layer layer : layers) {
    for (std::string_view c : LayerChannels(layer)) channels->emplace_back(c);
  }
  return Status::Ok();
}

namespace {

// The channels to read of frame i (SolveChannels), in place of *channels.
// An error names the file, what is missing and the options that need it
// (`needed_by`).
Status FrameChannels(const SequenceOptions& options,
                     const FrameSequence& sequence,
                     int i,
                     const std::string& needed_by,
                     std::vector<std::string>* channels) {
  const FrameHeader& header = sequence.header(i);
  const std::string& path = sequence.path(i);
  const std::vector<Layer> previous =
      i > 0 ? sequence.header(i - 1).Layers() : std::vector<Layer>{};
  const std::vector<Layer>* before = i > 0 ? &previous : nullptr;
  // (SolveChannels' own error would not name the frame before.)
  if (options.problem.temporal && TakesMaskFromMotion(before) &&
      !header.HasLayer(Layer::kBackward)) {
    return Errorf(
        "{}: missing layer 'backward' ({} has no dt.valid, so its temporal mask "
        "comes from this frame's backward motion), {}",
        path,
        sequence.path(i - 1),
        needed_by);
  }
  if (Status s = SolveChannels(options, header.Layers(), before, channels); !s.ok()) {
    return Errorf("{}: {}, {}", path, s.message(), needed_by);
  }
  if (Status s = CheckSomethingToSolve(options, header.HasLayer(Layer::kDx)); !s.ok()) {
    return Errorf("{}: {}; {})", path, s.message(), needed_by);
  }
  return Status::Ok();
}

}  // namespace

Status SequenceReconstructor::Open(const SequencePattern& pattern,
                                   const std::vector<int>& frames,
                                   const SequenceOptions& options,
                                   SequenceReconstructor* out,
                                   int only_window) {
  TGPT_RETURN_IF_ERROR(options.Validate());
  SequenceReconstructor r;
  r.options_ = options;
  TGPT_RETURN_IF_ERROR(Plan(frames, options, &r.windows_));
  const bool temporal = options.problem.temporal;
  std::vector<Layer> required = RequiredLayers(options.problem);
  if (options.features) {
    for (Layer layer : FeatureLayers(temporal)) {
      if (std::find(required.begin(), required.end(), layer) == required.end()) {
        required.push_back(layer);
      }
    }
  }
  r.frames_ = frames;
  std::vector<int> opened = frames;
  if (only_window >= 0) {
    if (only_window >= int(r.windows_.size())) {
      return Errorf(
          "--solve-window {}: the plan has windows 0-{}", only_window, int(r.windows_.size()) - 1);
    }
    // A window's task needs only its own frames on disk (a cluster's other
    // render tasks may not have run yet).
    const FrameWindow& w = r.windows_[size_t(only_window)];
    r.offset_ = w.begin;
    opened.assign(frames.begin() + w.begin, frames.begin() + w.end);
  }
  const std::string needed_by = fmt::format("needed by --solver {}{}{}",
                                            options.solver.solver,
                                            temporal ? " --temporal" : "",
                                            options.features ? " --features" : "");
  TGPT_RETURN_IF_ERROR(
      FrameSequence::Open(pattern, opened, required, &r.sequence_, options.layers, needed_by));
  int longest = 0;
  for (const FrameWindow& w : r.windows_) longest = std::max(longest, w.size());
  if (temporal) TGPT_RETURN_IF_ERROR(CheckTemporalRows(r.sequence_, longest));
  r.channels_.resize(size_t(r.sequence_.size()));
  for (int i = 0; i < r.sequence_.size(); ++i) {
    TGPT_RETURN_IF_ERROR(
        FrameChannels(options, r.sequence_, i, needed_by, &r.channels_[size_t(i)]));
  }
  size_t floats_read = 0;
  for (const std::vector<std::string>& channels : r.channels_) {
    floats_read = std::max(floats_read, channels.size());
  }
  r.resident_at_open_ = ResidentBytes();
  TGPT_RETURN_IF_ERROR(CheckWindowMemory(options,
                                         r.sequence_.path(0),
                                         r.sequence_.width(),
                                         r.sequence_.height(),
                                         longest,
                                         int(floats_read),
                                         r.resident_at_open_,
                                         &r.window_memory_,
                                         &r.address_space_));
  *out = std::move(r);
  return Status::Ok();
}

const std::vector<std::string>& SequenceReconstructor::ChannelsToRead(int index) const {
  return channels_[size_t(index - offset_)];
}

std::vector<std::string> ChannelsToCheck(const std::vector<std::string>& channels,
                                         WeightMode weights) {
  if (weights != WeightMode::kUniform) return channels;
  const auto variance = LayerChannels(Layer::kVariance);
  std::vector<std::string> out;
  for (const std::string& c : channels) {
    if (std::find(variance.begin(), variance.end(), c) == variance.end()) out.push_back(c);
  }
  return out;
}

Status SequenceReconstructor::SolveWindow(int index, WindowSolution* solution) const {
  TGPT_CHECK(index >= 0 && index < int(windows_.size())) << "window " << index;
  const FrameWindow& window = windows_[size_t(index)];
  TGPT_CHECK(window.begin >= offset_ && window.end - offset_ <= sequence_.size())
      << "window " << index << " is not open";
  WindowSolution w;
  w.index = index;
  w.frames = window;
  std::vector<FrameBuffers> buffers(size_t(window.size()));
  for (int j = window.begin; j < window.end; ++j) {
    FrameBuffers& frame = buffers[size_t(j - window.begin)];
    const std::vector<std::string>& channels = ChannelsToRead(j);
    TGPT_RETURN_IF_ERROR(sequence_.Read(j - offset_, &frame, channels));
    TGPT_RETURN_IF_ERROR(CheckFinite(sequence_.path(j - offset_),
                                     ChannelsToCheck(channels, options_.problem.weights),
                                     options_.sanitize,
                                     &frame,
                                     &w.sanitized));
  }
  const std::string& first = sequence_.path(window.begin - offset_);
  if (Status s = SolveFrames(options_, &buffers, &w.result); !s.ok()) {
    return Errorf("{}: {}", first, s.message());
  }
  *solution = std::move(w);
  return Status::Ok();
}

Status SequenceReconstructor::CheckFramesFinite(const SequenceOptions& options,
                                                const std::vector<FrameBuffers>& frames) {
  for (size_t k = 0; k < frames.size(); ++k) {
    const std::vector<Layer> previous = k > 0 ? frames[k - 1].Layers() : std::vector<Layer>{};
    std::vector<std::string> channels;
    if (!SolveChannels(options, frames[k].Layers(), k > 0 ? &previous : nullptr, &channels).ok())
      continue;
    TGPT_RETURN_IF_ERROR(RequireFinite(fmt::format("frames[{}]", k),
                                       ChannelsToCheck(channels, options.problem.weights),
                                       frames[k]));
  }
  return Status::Ok();
}

Status SequenceReconstructor::SolveFrames(const SequenceOptions& options,
                                          std::vector<FrameBuffers>* buffers,
                                          ReconstructResult* result) {
  TGPT_RETURN_IF_ERROR(options.Validate());
  std::vector<const FrameBuffers*> pointers;
  for (size_t k = 0; k < buffers->size(); ++k) {
    const FrameBuffers& b = (*buffers)[k];
    if (Status s = CheckSomethingToSolve(options, b.HasLayer(Layer::kDx)); !s.ok()) {
      return Errorf("frame {}: {})", k, s.message());
    }
    pointers.push_back(&b);
  }
  ScreenedPoissonProblem problem;
  TGPT_RETURN_IF_ERROR(BuildProblem(pointers, options.problem, &problem));
  if (!options.features) {
    buffers->clear();  // the problem holds what the solve needs
  } else {
    // Keep only what the regression reads through the solve.
    std::vector<std::string> keep;
    for (Layer layer : FeatureLayers(options.problem.temporal)) {
      for (std::string_view c : LayerChannels(layer)) keep.emplace_back(c);
    }
    for (Layer layer : OptionalFeatureLayers()) {
      for (std::string_view c : LayerChannels(layer)) keep.emplace_back(c);
    }
    for (FrameBuffers& b : *buffers) {
      for (Layer layer : FeatureLayers(options.problem.temporal)) {
        if (!b.HasLayer(layer))
          return Errorf("--features: a frame lacks layer '{}'", LayerName(layer));
      }
      for (const std::string& name : b.ChannelNames()) {
        if (std::find(keep.begin(), keep.end(), name) == keep.end()) b.RemoveChannel(name);
      }
    }
  }
  const bool temporal = problem.has_temporal();  // the solve releases the motion
  TGPT_RETURN_IF_ERROR(
      SolveProblemReleasing(&problem, options.solver, result, options.features.has_value()));
  if (options.features) {
    TGPT_RETURN_IF_ERROR(Guide(*options.features, problem, temporal, *buffers, result));
  }
  return Status::Ok();
}

namespace {

// True when every frame's feature layers had at least twice as many camera
// samples as its colour (tgpt:auxSpp against tgpt:spp), stratified (the
// renderer's AuxFeatures): their coverage noise is then well below the
// colour's, and the regression may use the albedo as a regressor. Frames that do not say
// (other renderers', older tgpt files) are regressed on X' alone.
bool CleanFeatures(const std::vector<FrameBuffers>& buffers) {
  for (const FrameBuffers& b : buffers) {
    const FrameMetadata& m = b.metadata();
    if (!m.aux_spp || !m.spp || *m.spp < 1 || *m.aux_spp < 2 * int64_t(*m.spp)) return false;
  }
  return !buffers.empty();
}

Status Guide(FeatureRegressionOptions options,
             const ScreenedPoissonProblem& problem,
             bool temporal,
             const std::vector<FrameBuffers>& buffers,
             ReconstructResult* result) {
  options.albedo_regressors = CleanFeatures(buffers);
  const int64_t n = problem.pixels_per_frame();
  std::vector<FeatureFrame> frames(buffers.size());
  for (size_t k = 0; k < buffers.size(); ++k) {
    const FrameBuffers& b = buffers[k];
    FeatureFrame& f = frames[k];
    const auto albedo = b.LayerPlanes(Layer::kAlbedo);
    const auto normal = b.LayerPlanes(Layer::kNormal);
    for (int c = 0; c < 3; ++c) {
      // C as the problem has it: the colour, minus emitted when split.
      f.color[size_t(c)] = std::span<const float>(problem.channels[size_t(c)].color)
                               .subspan(size_t(int64_t(k) * n), size_t(n));
      f.albedo[size_t(c)] = albedo[size_t(c)];
      f.normal[size_t(c)] = normal[size_t(c)];
    }
    f.depth = b.Channel("depth.Z");
    if (b.HasLayer(Layer::kVariance)) {
      const auto variance = b.LayerPlanes(Layer::kVariance);
      for (int c = 0; c < 3; ++c) f.variance[size_t(c)] = variance[size_t(c)];
    }
    if (temporal) {
      f.forward_u = b.Channel("forward.u");
      f.forward_v = b.Channel("forward.v");
      f.backward_u = b.Channel("backward.u");
      f.backward_v = b.Channel("backward.v");
    }
  }
  RegressionSummary summary;
  TGPT_RETURN_IF_ERROR(RegressOnFeatures(
      options, problem.width, problem.height, frames, result->channels, &summary));
  result->regression = summary;
  result->terms.push_back("features");
  return Status::Ok();
}

}  // namespace

Status SequenceReconstructor::Blend(const WindowSolution& solution, const FrameSink& sink) {
  TGPT_CHECK(offset_ == 0 && sequence_.size() == int(frames_.size()))
      << "a blend needs every frame open (Open without only_window)";
  if (solution.index != next_window_) {
    return Errorf(
        "window {} blended out of order (expected window {})", solution.index, next_window_);
  }
  const FrameWindow& window = windows_[size_t(solution.index)];
  const int64_t n = int64_t(sequence_.width()) * sequence_.height();
  TGPT_CHECK(solution.result.channels.size() == 3) << "RGB";
  for (int j = window.begin; j < window.end; ++j) {
    const int t = j - window.begin;
    const double weight = HannWeight(t, window.size());
    auto [it, inserted] = pending_.try_emplace(j);
    PendingFrame& p = it->second;
    if (inserted) {
      for (auto& plane : p.rgb) plane.assign(size_t(n), 0.0f);
    }
    for (int c = 0; c < 3; ++c) {
      const float* x = solution.result.channels[size_t(c)].data() + int64_t(t) * n;
      float* acc = p.rgb[c].data();
      for (int64_t i = 0; i < n; ++i) acc[i] += float(weight) * x[i];
    }
    p.weight += double(float(weight));  // the weights the planes were scaled by
  }
  ++next_window_;
  // Frames no later window touches are final.
  const int next_begin = next_window_ < int(windows_.size()) ? windows_[size_t(next_window_)].begin
                                                             : int(frames_.size());
  for (auto it = pending_.begin(); it != pending_.end() && it->first < next_begin;) {
    TGPT_RETURN_IF_ERROR(Finish(it->first, &it->second, sink));
    it = pending_.erase(it);
  }
  return Status::Ok();
}

Status SequenceReconstructor::Finish(int index, PendingFrame* p, const FrameSink& sink) const {
  // The pass-through layers come from the input file, so a window's frames
  // need not be held until they are final, and a separate blend sees the same.
  std::vector<std::string> channels;
  const FrameHeader& header = sequence_.header(index);
  for (Layer layer : PassThroughLayers()) {
    if (!header.HasLayer(layer)) continue;
    for (std::string_view c : LayerChannels(layer)) channels.emplace_back(c);
  }
  FrameBuffers out(sequence_.width(), sequence_.height());
  if (!channels.empty()) TGPT_RETURN_IF_ERROR(sequence_.Read(index, &out, channels));
  out.metadata() = header.metadata;
  out.metadata().format_version.reset();
  out.metadata().window.reset();
  out.metadata().gradients.reset();  // the output has no gradient layers
  out.metadata().primal.reset();     // nor a primal estimate
  out.metadata().dt_motion.reset();  // nor dt
  out.metadata().inputs.reset();
  out.metadata().reconstruction = options_.Fingerprint();
  out.other_attributes().clear();
  // With --sanitize the layers passed through are cleaned as the solve's
  // copies were, so that the output holds no NaN or Inf the run said it set
  // to 0 (SolveWindow reported those it read; the rest are cleaned
  // silently). Without it, the very-direct split's E, which is added back
  // here to the solve's C - E, is checked as the solve's copy was.
  const bool split = SplitsEmitted(header.metadata, out.HasLayer(Layer::kEmitted));
  std::string unreported;
  if (options_.sanitize) {
    TGPT_RETURN_IF_ERROR(CheckFinite(sequence_.path(index), channels, true, &out, &unreported));
  } else if (split) {
    std::vector<std::string> emitted;
    for (std::string_view c : LayerChannels(Layer::kEmitted)) emitted.emplace_back(c);
    TGPT_RETURN_IF_ERROR(CheckFinite(sequence_.path(index), emitted, false, &out, &unreported));
  }
  for (int c = 0; c < 3; ++c) {
    std::span<float> plane = out.AddChannel(kRgb[c]);
    std::span<const float> e =
        split ? out.LayerPlanes(Layer::kEmitted)[c] : std::span<const float>();
    for (size_t i = 0; i < plane.size(); ++i) {
      plane[i] = float(p->rgb[c][i] / p->weight + (split ? double(e[i]) : 0.0));
    }
  }
  return sink(index, std::move(out));
}

Status SequenceReconstructor::Run(const FrameSink& sink,
                                  const std::function<void(const WindowSolution&)>& on_window) {
  for (int i = 0; i < int(windows_.size()); ++i) {
    WindowSolution solution;
    TGPT_RETURN_IF_ERROR(SolveWindow(i, &solution));
    TGPT_RETURN_IF_ERROR(Blend(solution, sink));
    if (on_window) on_window(solution);
  }
  return Status::Ok();
}

Status SequenceReconstructor::WriteWindow(const WindowSolution& solution,
                                          const std::string& path) const {
  const int64_t n = int64_t(sequence_.width()) * sequence_.height();
  FrameBuffers out(sequence_.width(), sequence_.height());
  for (int j = solution.frames.begin; j < solution.frames.end; ++j) {
    const int t = j - solution.frames.begin;
    for (int c = 0; c < 3; ++c) {
      const float* x = solution.result.channels[size_t(c)].data() + int64_t(t) * n;
      std::span<float> plane = out.AddChannel(WindowChannel(frames_[size_t(j)], c));
      std::copy(x, x + n, plane.begin());
    }
  }
  out.metadata().window = solution.index;
  out.metadata().inputs = WindowInputs(solution.index);
  out.metadata().reconstruction = options_.Fingerprint();
  return WriteFrame(path, out);
}

std::string SequenceReconstructor::WindowInputs(int index) const {
  // FNV-1a, 64 bits, over length-prefixed fields: a record, not a defence
  // against a forger.
  uint64_t h = 14695981039346656037ull;
  const auto add = [&h](std::string_view s) {
    for (unsigned char c : std::to_string(s.size()) + ":" + std::string(s))
      h = (h ^ c) * 1099511628211ull;
  };
  // A file as its absolute, normal path (links not followed: the nodes of a
  // cluster may mount one share under different real paths, but a farm's
  // tasks name it alike) and its size.
  const auto add_file = [&add](const std::string& path) {
    std::error_code ec;
    const std::filesystem::path absolute = std::filesystem::absolute(path, ec);
    add(ec ? path : absolute.lexically_normal().string());
    const uintmax_t size = std::filesystem::file_size(path, ec);
    add(ec ? "?" : std::to_string(size));
  };
  const FrameWindow& window = windows_[size_t(index)];
  for (int j = window.begin; j < window.end; ++j) add_file(sequence_.path(j - offset_));
  if (IsLayerMapFile(options_.layers)) {
    add_file(options_.layers);
  } else {
    add(options_.layers);
  }
  return fmt::format("{:016x}", h);
}

Status SequenceReconstructor::CheckWindowFile(const std::string& path, int index) const {
  TGPT_CHECK(index >= 0 && index < int(windows_.size())) << "window " << index;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return Errorf("{}: missing: window {} has not been solved", path, index);
  }
  FrameHeader header;
  TGPT_RETURN_IF_ERROR(ReadFrameHeader(path, &header));
  if (header.metadata.window != index) {
    return Errorf("{}: holds window {}, not window {}",
                  path,
                  header.metadata.window ? std::to_string(*header.metadata.window) : "(none)",
                  index);
  }
  const std::string fingerprint = options_.Fingerprint();
  if (header.metadata.reconstruction != fingerprint) {
    return Errorf("{}: solved with another configuration ('{}', this run is '{}')",
                  path,
                  header.metadata.reconstruction.value_or(""),
                  fingerprint);
  }
  if (header.width != sequence_.width() || header.height != sequence_.height()) {
    return Errorf("{}: {}x{}, the sequence is {}x{}",
                  path,
                  header.width,
                  header.height,
                  sequence_.width(),
                  sequence_.height());
  }
  const FrameWindow& window = windows_[size_t(index)];
  const std::string frames =
      fmt::format("frames {}-{}", frames_[size_t(window.begin)], frames_[size_t(window.end - 1)]);
  const std::vector<std::string> channels = WindowChannels(index);
  bool same_frames = header.channels.size() == channels.size();
  for (const std::string& c : channels) same_frames = same_frames && header.HasChannel(c);
  if (!same_frames) {
    return Errorf("{}: holds other frames than window {} ({}): solved with another --frames?",
                  path,
                  index,
                  frames);
  }
  if (!header.metadata.inputs) {
    return Errorf(
        "{}: has no tgpt:inputs (written by an older tgpt): solve window {} again", path, index);
  }
  if (*header.metadata.inputs != WindowInputs(index)) {
    return Errorf(
        "{}: solved from other input files than window {}'s (their paths or sizes differ from "
        "those of {} of this run)",
        path,
        index,
        frames);
  }
  return Status::Ok();
}

std::vector<std::string> SequenceReconstructor::WindowChannels(int index) const {
  const FrameWindow& window = windows_[size_t(index)];
  std::vector<std::string> channels;
  for (int j = window.begin; j < window.end; ++j) {
    for (int c = 0; c < 3; ++c) channels.push_back(WindowChannel(frames_[size_t(j)], c));
  }
  return channels;
}

Status SequenceReconstructor::ReadWindow(const std::string& path,
                                         int index,
                                         WindowSolution* solution) const {
  TGPT_RETURN_IF_ERROR(CheckWindowFile(path, index));
  const FrameWindow& window = windows_[size_t(index)];
  const std::vector<std::string> channels = WindowChannels(index);
  FrameBuffers frame;
  TGPT_RETURN_IF_ERROR(ReadFrame(path, &frame, channels));
  WindowSolution w;
  w.index = index;
  w.frames = window;
  w.result.channels.assign(3, {});
  const int64_t n = int64_t(sequence_.width()) * sequence_.height();
  for (int c = 0; c < 3; ++c) {
    std::vector<float>& x = w.result.channels[size_t(c)];
    x.resize(size_t(n * window.size()));
    for (int j = window.begin; j < window.end; ++j) {
      std::span<const float> plane = frame.Channel(WindowChannel(frames_[size_t(j)], c));
      std::copy(plane.begin(), plane.end(), x.begin() + (j - window.begin) * n);
    }
  }
  *solution = std::move(w);
  return Status::Ok();
}

}  // namespace tgpt
