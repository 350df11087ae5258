// Solve a ScreenedPoissonProblem with any registered solver (reconstruct/solver.h).
//
// Builds the operator and each channel's system, creates the solver by name,
// and solves from the colour C. The result does not depend on the thread count.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "reconstruct/feature_regression.h"
#include "reconstruct/problem.h"
#include "reconstruct/solver.h"

namespace tgpt {

struct ReconstructResult {
  // One vector of K W H values per channel, frame-major.
  std::vector<std::vector<float>> channels;
  // One summary per channel (irls: the shared solve, repeated per channel).
  std::vector<SolverSummary> summaries;
  // The terms the problem had: "data", "dx", "dy", and "dt" with temporal terms.
  std::vector<std::string> terms;
  // Temporal rows used, and those of them that are motion compensated.
  int64_t temporal_rows = 0;
  int64_t moving_temporal_rows = 0;
  // The channels were solved one after another: to stay within
  // SolverOptions::memory_limit, or because the problem is large
  // (ChannelsInSequence in reconstruct_frame.cpp).
  bool channels_in_sequence = false;
  // ceres over the limit: the frame was solved in `tiles` overlapping tiles
  // of tile_size^2 pixels plus kTileMargin on each side (0: in one piece).
  int tiles = 0;
  int tile_size = 0;
  // With feature guidance (SequenceOptions::features): what the regression
  // of the answer on the aux features did; "features" is then in `terms`.
  std::optional<RegressionSummary> regression;
};

/// The size of a problem, for memory estimates before it exists.
struct ProblemSize {
  int64_t pixels = 0;  // per frame
  int frames = 1;
  int channels = 3;
  bool temporal = false;
  // Every channel's weights equal (uniform weights): one w2 serves all.
  bool shared_weights = false;

  int64_t unknowns() const { return pixels * frames; }
  int64_t temporal_rows() const { return temporal ? pixels * (frames - 1) : 0; }
  int64_t residuals() const { return 3 * unknowns() + temporal_rows(); }
};

/// The size of `problem` (shared_weights: ChannelsShareWeights).
ProblemSize SizeOf(const ScreenedPoissonProblem& problem);

/// About the memory SolveProblemReleasing allocates for a problem of
/// `size`, beyond the problem's own planes, in bytes, with `resident` bytes
/// held when it starts (which, with options.memory_limit, decides whether
/// the channels are solved at once or one after another):
///   systems   4 x residuals x (b: channels, or 1 in turn when the
///             solver's channels are independent; w2: as many, or 1 when
///             the channels share their weights)
///   op        temporal rows x 28 (the compact block and its transpose)
///             + 4 per unknown
///   answer    4 x unknowns x channels
///   scratch   4 x SolverInfo::shared_scratch_rows x residuals, and the
///             per-channel scratch (channel_scratch_floats per unknown,
///             7 more with a multigrid preconditioner, channel_scratch_rows
///             per row, channel_scratch_frame_floats per pixel of a frame)
///             for each channel or for one, and weight_scratch_rows per row
///             for each channel solved at once, or once when they share
///             their weights.
/// Checked against measured peaks in docs/benchmarks.md.
/// A solver that tiles (ceres) and does not fit in one piece is estimated
/// for its tile (`tile`, the side SolveProblem will use), its cropped
/// problem and the whole answer.
struct SolveMemory {
  int64_t systems = 0, op = 0, answer = 0, scratch = 0;
  bool in_sequence = false;
  int tile = 0;  // > 0: solved in tiles of this side

  int64_t total() const { return systems + op + answer + scratch; }
};
SolveMemory EstimateSolveMemory(const SolverOptions& options,
                                const ProblemSize& size,
                                int64_t resident);

/// The part of `problem` inside [x0, x0 + w) x [y0, y0 + h) of every frame:
/// every plane cropped; a temporal link whose motion leaves the rectangle
/// has no row (as one leaving the frame).
ScreenedPoissonProblem CropProblem(
    const ScreenedPoissonProblem& problem, int x0, int y0, int w, int h);

/// The pixels a tile solve adds on each side of its tile. Why 64: with
/// data weight alpha^2 and unit gradient weights the screened Poisson
/// answer's response to a change at distance d decays like
/// exp(-alpha d) (5 pixels at alpha 0.2), so beyond 64 pixels the border
/// moves the answer by about 3e-6 of the change, below ceres's tolerances.
inline constexpr int kTileMargin = 64;

/// Solves `problem` with options.solver. The starting point is the colour C
/// (irls starts from its own L2 answer). A solver that fails returns an error
/// naming it. When the solver tiles (ceres) and the whole problem would pass
/// options.tile_memory, the frames are solved in square tiles, the largest
/// of 1024, 768, 512, 384, 256 and 128 pixels whose problem fits (the
/// smallest if none does), each with kTileMargin pixels of context, and
/// each tile's answer is kept inside the tile only (`tile_size` > 0 forces
/// that size).
Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const SolverOptions& options,
                    ReconstructResult* result,
                    int tile_size = 0);

/// As SolveProblem, but each channel's gradient, temporal and weight planes
/// (and the problem's motion) are released once the solve has what it
/// needs from them, which is most of the problem's memory; so are the
/// colour planes, unless `keep_colour` (feature guidance reads them after).
Status SolveProblemReleasing(ScreenedPoissonProblem* problem,
                             const SolverOptions& options,
                             ReconstructResult* result,
                             bool keep_colour = false);

}  // namespace tgpt
