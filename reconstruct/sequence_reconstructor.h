// The sequence reconstructor: a frame sequence in, reconstructed frames out.
//
// It plans sliding windows (reconstruct/temporal_window.h: one frame per
// window without temporal terms), reads and checks each window's frames,
// builds and solves its problem with any registered solver, and blends the
// frames that several windows solved with Hann weights:
//
//   X(k) = sum_w h_w(k) X_w(k) / sum_w h_w(k),
//
// accumulated in float, window by window in plan order. A frame is final once
// no later window touches it; the pass-through layers (albedo, normal, depth,
// motion, emitted) are then read back from its input file and added to it,
// and so is the emitted light the solve left out (OptionalLayers() in
// reconstruct/problem.h): the output colour is X + E.
//
// The CLI, the benchmarks and a cluster backend all call this. A window can be
// solved on its own, written with WriteWindow, and blended later in another
// process: the blend reads the same floats and adds them in the same order,
// so the frames are bit-identical to a single run.
#pragma once

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "io/exr_io.h"
#include "io/frame_buffers.h"
#include "io/sequence.h"
#include "io/status.h"
#include "reconstruct/feature_regression.h"
#include "reconstruct/problem.h"
#include "reconstruct/reconstruct_frame.h"
#include "reconstruct/solver.h"
#include "reconstruct/temporal_window.h"

namespace tgpt {

/// Everything that decides a reconstruction's pixels.
struct SequenceOptions {
  ProblemOptions problem;
  SolverOptions solver;
  // With problem.temporal: frames per window and the distance between the
  // first frames of consecutive windows (10 and 5, as in the T-GPT reference).
  int window = 10;
  int step = 5;
  // Set NaN and Inf inputs to 0 instead of failing, reporting those the
  // solve reads (WindowSolution::sanitized); the layers only passed through
  // to the output are cleaned too, without a report.
  bool sanitize = false;
  // Guide the answer by the aux features (reconstruct/feature_regression.h):
  // each window's answer is regressed on albedo, normal and depth (and, with
  // temporal terms, on its neighbouring frames along the motion).
  std::optional<FeatureRegressionOptions> features;
  // How the frames' channels are named: a LayerMap::Detect convention
  // ("auto", "tgpt", "blender", "blender:<view layer>", "nuke") or a JSON
  // layer map's path (io/layer_map.h). It decides which file channels are
  // read, not what is done with them, so it is not in the fingerprint.
  std::string layers = "auto";

  /// An error names the option at fault.
  Status Validate() const;
  /// A canonical one-line text of every option above (numbers printed to
  /// round-trip), written to each output's tgpt:reconstruction attribute.
  std::string Fingerprint() const;
};

/// The default configuration (tgpt reconstruct without --solver) for frames
/// whose layers are those of `header`: irls (its default preset), with
/// temporal terms when the frames carry forward and backward motion and
/// either dt and dt.valid or no gradients at all (then the temporal target is
/// 0: another renderer's frames), and with feature guidance when they carry
/// albedo, N and depth; the other fields of `options` are kept. With
/// feature guidance it adds, each unless the user gave it (`given`):
/// - --max-iter kDefaultOuterWithFeatures (irls's outer iterations, and the
///   cg of its L2 start): the regression takes out what irls's later
///   reweightings would, in half the time;
/// - on frames with dt, --beta kDefaultBetaWithFeatures: a temporal term
///   twice as strong halves the flicker of the Cornell box and cuts
///   mirror_glass_pan's by a third;
/// - on frames with gradients and the variance layers of every term they
///   have (Variance, dxVariance, dyVariance, and dtVariance with dt), --weights
///   variance --variance-floor kDefaultVarianceFloor (the floor also when the
///   user gave --weights variance alone): each term weighted by its layer's
///   noise level, 1/sqrt(3 m) with m the mean of the layer's positive finite
///   variances (per frame and channel),
///   and a sample whose variance is above 3 m by its own, 1/sqrt(v). So the
///   colour and the gradients are balanced by their noise, and a gradient
///   firefly (a caustic found by one sample, which the offset path cannot
///   follow) no longer pins the answer; a floor at the mean rather than at
///   zero keeps the 4-sample estimates of dim pixels (often 0) from
///   weighting the answer towards black.
/// The scene benchmark chose them (docs/benchmarks.md, docs/reconstruction.md).
/// Returns one line saying what was chosen and why.
inline constexpr int kDefaultOuterWithFeatures = 8;
inline constexpr double kDefaultBetaWithFeatures = 2.0;
inline constexpr double kDefaultVarianceFloor = 3.0;
struct UserChoices {                     // what the user gave explicitly
  std::optional<int> max_iterations;     // --max-iter
  std::optional<double> beta;            // --beta
  std::optional<WeightMode> weights;     // --weights
  std::optional<double> variance_floor;  // --variance-floor
};
/// Frames that are not consecutive (`consecutive_frames` false: a strided
/// --frames list) get no temporal terms, which need neighbouring frames.
std::string ApplyDefaultConfiguration(const FrameHeader& header,
                                      const UserChoices& given,
                                      SequenceOptions* options,
                                      bool consecutive_frames);

/// Whether each frame number follows the one before it.
bool ConsecutiveFrames(const std::vector<int>& frames);

/// Whether the temporal link into a frame takes its mask from that frame's
/// backward motion: the frame before it, whose layers are `previous` (null
/// for a first frame), has no dt.valid. (AppendLink in problem.cpp asks
/// whether that frame has dt; FrameLayers requires dt and dt.valid
/// together, so the two agree.)
bool TakesMaskFromMotion(const std::vector<Layer>* previous);

/// The channels a solve with `options` reads of a frame with the layers
/// `present`: its own terms' layers (FrameLayers: gradients and dt where it
/// has them), the feature layers with --features, and the backward motion
/// where the link into it takes its mask from it (temporal terms, and
/// TakesMaskFromMotion(previous)). An error says what is missing.
Status SolveChannels(const SequenceOptions& options,
                     const std::vector<Layer>& present,
                     const std::vector<Layer>* previous,
                     std::vector<std::string>* channels);

/// Those of a frame's `channels` that a solve with `weights` needs finite
/// (CheckFinite): all but the colour's variance under uniform weights,
/// which only the regression's noise ridge reads, and it skips non-finite
/// values.
std::vector<std::string> ChannelsToCheck(const std::vector<std::string>& channels,
                                         WeightMode weights);

/// One solved window.
struct WindowSolution {
  int index = -1;      // the window's number in the plan
  FrameWindow frames;  // indices into the sequence
  // channels: R, G, B, each K W H values, frame-major over the window.
  ReconstructResult result;
  std::string sanitized;  // what --sanitize set to 0, one line per frame; empty if nothing
};

/// About the peak memory of solving one window of `frames` frames of
/// `pixels` pixels, each read as `floats_read` float channels per pixel,
/// beyond what the process holds before (`resident` bytes), with N = pixels
/// x frames and C = 3 colour channels:
///   fixed     16 MiB (the EXR reader's buffers, the thread pools; measured
///             on 160x120 frames with 2 threads)
///   + blend   4 C N (the frames awaiting later windows)
///   + the largest of
///     reading   2 x 4 floats_read N (the frames and the problem built from them)
///     systems   4 floats_read N + the solve's systems and operator
///     solve     features (and with them 4 C N, the colour) +
///               EstimateSolveMemory's total + waiting, the planes of the
///               channels still to come when an independent solver takes
///               them in turn: (4 floats_read N - colour - features) (C-1)/C
///     guidance  features + 4 C N + the answer + kRegressionBytesPerPixel N
///               (the regression's packed neighbourhoods)
/// where features = 4 x (the feature layers' channels, the optional ones
/// included) x N with --features.
/// SequenceReconstructor::Open refuses a plan whose largest window would
/// pass options.solver.memory_limit, or the address-space limit (ulimit -v).
int64_t EstimateWindowMemory(
    const SequenceOptions& options, int64_t pixels, int frames, int floats_read, int64_t resident);

class SequenceReconstructor {
 public:
  /// Opens `frames` of `pattern` (headers only) and plans the windows. An
  /// error names the file and the missing layer, or the bad option, or says
  /// which --window would fit when the largest window would not fit in
  /// options.solver.memory_limit or the address-space limit. With
  /// only_window >= 0 only that window's frames are opened (they are all it
  /// reads): SolveWindow and WriteWindow work for it, Blend does not.
  static Status Open(const SequencePattern& pattern,
                     const std::vector<int>& frames,
                     const SequenceOptions& options,
                     SequenceReconstructor* out,
                     int only_window = -1);

  /// The windows of `frames` under `options` (one frame each without
  /// temporal terms); an error when temporal frames are not consecutive.
  static Status Plan(const std::vector<int>& frames,
                     const SequenceOptions& options,
                     std::vector<FrameWindow>* windows);

  /// The opened frames (all of them, or one window's).
  const FrameSequence& sequence() const { return sequence_; }
  /// The frame number of index `index` of the whole frame list.
  int frame_number(int index) const { return frames_[size_t(index)]; }
  const std::vector<FrameWindow>& windows() const { return windows_; }
  /// EstimateWindowMemory of the plan's largest window, from Open.
  int64_t window_memory_estimate() const { return window_memory_; }
  /// The address space the run needs (what ulimit -v must allow): what the
  /// process had mapped at Open, 72 MiB for each thread that may reserve a
  /// malloc arena and a stack (oneTBB's and OpenEXR's), and the estimate.
  int64_t address_space_needed() const { return address_space_; }
  /// The process's resident size when Open estimated the memory.
  int64_t resident_at_open() const { return resident_at_open_; }
  /// The layers copied from each input frame to its output.
  static std::vector<Layer> PassThroughLayers();

  /// Reads, checks and solves window `index`; the blend is not touched.
  Status SolveWindow(int index, WindowSolution* solution) const;

  /// What SolveWindow does once the frames are read: builds the problem of
  /// `frames` (consecutive, each with the layers FrameLayers asks for, and
  /// with the feature layers under options.features), solves it, and guides
  /// the answer by the features. `frames` is emptied, or trimmed to the
  /// feature layers. For callers that hold frames in memory (the Python
  /// module): one window, no blend. The caller checks the frames first
  /// (CheckFramesFinite), as SolveWindow checks what it reads.
  static Status SolveFrames(const SequenceOptions& options,
                            std::vector<FrameBuffers>* frames,
                            ReconstructResult* result);

  /// For SolveFrames' callers: an error, naming frames[k], where a channel
  /// that a solve with `options` reads (SolveChannels, ChannelsToCheck) holds
  /// NaN or Inf, as SolveWindow refuses it in a file (without --sanitize). A
  /// frame that lacks a layer is left to SolveFrames' own error.
  static Status CheckFramesFinite(const SequenceOptions& options,
                                  const std::vector<FrameBuffers>& frames);

  /// Called with each final frame: its index in the sequence and its buffers.
  using FrameSink = std::function<Status(int index, FrameBuffers&& frame)>;
  /// Adds `solution` to the blend. Windows must come in plan order, each
  /// once. Calls `sink`, in frame order, for every frame no later window
  /// touches. After the last window every frame has been passed to `sink`.
  Status Blend(const WindowSolution& solution, const FrameSink& sink);

  /// Solves every window in plan order and blends it; calls `on_window` with
  /// each solution after its blend.
  Status Run(const FrameSink& sink, const std::function<void(const WindowSolution&)>& on_window);

  /// Writes a window's answer (not its report) as a float EXR at `path`:
  /// channels "<frame>.R/G/B" for each frame number, with tgpt:window,
  /// tgpt:inputs (WindowInputs) and tgpt:reconstruction. Atomic, like every
  /// frame write.
  Status WriteWindow(const WindowSolution& solution, const std::string& path) const;
  /// Checks, from its header alone, that `path` holds window `index` as
  /// WriteWindow wrote it for this run; an error names `path` when it is
  /// missing, damaged, of another window, another configuration, other
  /// frames or other input files (WindowInputs). A blend checks every
  /// window so before it writes a frame.
  Status CheckWindowFile(const std::string& path, int index) const;
  /// Reads what WriteWindow wrote for window `index`, checked as
  /// CheckWindowFile checks it.
  Status ReadWindow(const std::string& path, int index, WindowSolution* solution) const;
  /// What identifies window `index`'s input: a hash of its frames' files
  /// (each one's absolute, normal path and size) and of the layer map (its
  /// file likewise, or its convention's name), as 16 hex digits, so that a
  /// blend refuses windows solved from other files.
  std::string WindowInputs(int index) const;

 private:
  // The channels of window `index`'s file: "<frame>.R/G/B" for its frames.
  std::vector<std::string> WindowChannels(int index) const;

  struct PendingFrame {
    std::vector<float> rgb[3];
    double weight = 0;
  };
  Status Finish(int index, PendingFrame* pending, const FrameSink& sink) const;
  // The channels frame `index` of the plan is read with (SolveChannels).
  const std::vector<std::string>& ChannelsToRead(int index) const;

  SequenceOptions options_;
  std::vector<int> frames_;  // every frame number of the plan
  int offset_ = 0;           // sequence_ holds frames_[offset_ ...]
  FrameSequence sequence_;
  std::vector<FrameWindow> windows_;
  std::vector<std::vector<std::string>> channels_;  // ChannelsToRead, per opened frame
  int64_t window_memory_ = 0;
  int64_t address_space_ = 0;
  int64_t resident_at_open_ = 0;
  int next_window_ = 0;  // the blend's next expected window
  std::map<int, PendingFrame> pending_;
};

}  // namespace tgpt
