#include "reconstruct/reconstruct_frame.h"

#include <oneapi/tbb/parallel_for.h>

#include <algorithm>

#include "io/check.h"
#include "io/memory.h"

namespace tgpt {
namespace {

// Frees a vector's memory (clear() keeps it).
void Release(std::vector<float>* v) { std::vector<float>().swap(*v); }

void ReleaseTerms(ChannelTerms* c, bool keep_colour) {
  for (std::vector<float>* v : {&c->gx, &c->gy, &c->dt, &c->w_color, &c->w_gx, &c->w_gy, &c->w_dt})
    Release(v);
  if (!keep_colour) Release(&c->color);
}

// The motion, once the operator has it.
void ReleaseMotion(ScreenedPoissonProblem* p) {
  for (std::vector<float>* v : {&p->dt_valid, &p->forward_u, &p->forward_v}) Release(v);
}

// The terms for the summary: the problem's, or data, dx, dy and (with
// temporal rows) dt.
std::vector<std::string> SummaryTerms(const ScreenedPoissonProblem& problem, bool temporal) {
  if (!problem.terms.empty()) return problem.terms;
  std::vector<std::string> terms = {"data", "dx", "dy"};
  if (temporal) terms.push_back("dt");
  return terms;
}

// Floats per unknown of a multigrid preconditioner's hierarchy (coarse
// operators and vectors), beyond the solver's own scratch: measured by
// bench/scaling.py at 2048^2 (cg multigrid 28 bytes per pixel and frame
// above cg jacobi, per frame and temporal).
constexpr int kMultigridFloats = 7;

// One channel's solver scratch (irls: its cg), with a
// multigrid hierarchy when cg's or irls's preconditioner is one.
int64_t ScratchBytes(const SolverOptions& options,
                     const SolverInfo& info,
                     const ProblemSize& size) {
  const bool multigrid =
      (options.solver == "cg" && options.cg.preconditioner == PreconditionerType::kMultigrid) ||
      (options.solver == "irls" && options.irls.preconditioner == PreconditionerType::kMultigrid);
  return 4 * (int64_t(info.channel_scratch_rows) * size.residuals() +
              int64_t(info.channel_scratch_floats + (multigrid ? kMultigridFloats : 0)) *
                  size.unknowns() +
              int64_t(info.channel_scratch_frame_floats) * size.pixels);
}

// The scratch made from the channels' w2 (SolverInfo::weight_scratch_rows)
// when `together` channels are solved at once: one set when they share
// their weights.
int64_t WeightScratchBytes(const SolverInfo& info, const ProblemSize& size, int64_t together) {
  return 4 * int64_t(info.weight_scratch_rows) * size.residuals() *
         (size.shared_weights ? 1 : together);
}

// The systems of `built` channels: b for each, and w2 for each or one
// shared by all (ChannelsShareWeights).
int64_t SystemsBytes(const ProblemSize& size, int64_t built) {
  return 4 * size.residuals() * (built + (size.shared_weights ? 1 : built));
}

// What solving the channels one after another saves per channel: its
// scratch, and the system of an independent channel (built just before its
// solve).
int64_t ChannelBytes(const SolverOptions& options,
                     const SolverInfo& info,
                     const ProblemSize& size) {
  return ScratchBytes(options, info, size) + (info.independent_channels ? 8 * size.residuals() : 0);
}

// Above this many unknowns, a solver that runs each channel on every thread
// solves the channels one after another even when all would fit: on 2 cores
// at 1280x720 x 10 frames (9.2M unknowns) that takes about the same time
// (cg 27 s against 31 at once, irls 67.8 against 66.2) with a third of the
// scratch, while a single 720p frame (0.9M) is faster at once (irls L1D
// 7.6 s against 9.3: its short passes wait less on each other's barriers).
constexpr int64_t kChannelsInTurnUnknowns = int64_t(1) << 21;

// The channels go one after another when all at once would pass the limit,
// or when the problem is large and each channel's solve is parallel. All at
// once is every channel's share (ChannelBytes) and, for coupled channels,
// their systems and the shared scratch, built after this choice.
bool ChannelsInSequence(const SolverOptions& options, const ProblemSize& size, int64_t resident) {
  const SolverInfo& info = *FindSolver(options.solver);
  if (!info.channels_in_turn || size.channels < 2) return false;
  int64_t at_once = int64_t(size.channels) * ChannelBytes(options, info, size) +
                    WeightScratchBytes(info, size, size.channels);
  if (!info.independent_channels) {
    at_once += SystemsBytes(size, size.channels) +
               4 * int64_t(info.shared_scratch_rows) * size.residuals();
  }
  const bool fit = options.memory_limit <= 0 || resident + at_once <= options.memory_limit;
  return !fit || (info.parallel_within_channel && size.unknowns() > kChannelsInTurnUnknowns);
}

Status SolveTiles(const ScreenedPoissonProblem& problem,
                  const SolverOptions& options,
                  int tile,
                  ReconstructResult* result);

// SolveProblem's body; `release` (may be null) is the problem to release
// planes of, the same object as `problem`, its colour too unless
// `keep_colour`; `tile` > 0 solves in tiles of that size, 0 in tiles when
// the memory limit asks for them, -1 in one piece (a tile's own solve,
// which decides on its channels under the same limit).
Status Solve(const ScreenedPoissonProblem& problem,
             const SolverOptions& options,
             ScreenedPoissonProblem* release,
             bool keep_colour,
             int tile,
             ReconstructResult* result) {
  TGPT_RETURN_IF_ERROR(problem.Validate());
  TGPT_RETURN_IF_ERROR(options.Validate());
  if (tile == 0) tile = EstimateSolveMemory(options, SizeOf(problem), 0).tile;
  if (tile > 0 && (tile < problem.width || tile < problem.height)) {
    TGPT_RETURN_IF_ERROR(SolveTiles(problem, options, tile, result));
    if (release) {
      for (ChannelTerms& c : release->channels) ReleaseTerms(&c, keep_colour);
      ReleaseMotion(release);
    }
    return Status::Ok();
  }
  const PoissonOperator op(problem);
  const size_t channels = problem.channels.size();
  const ProblemSize size = SizeOf(problem);  // before the motion goes
  if (release) ReleaseMotion(release);       // the operator has the motion

  ReconstructResult r;
  r.terms = SummaryTerms(problem, op.has_temporal());
  r.temporal_rows = op.valid_temporal_rows();
  r.moving_temporal_rows = op.moving_temporal_rows();
  r.channels.resize(channels);
  for (size_t c = 0; c < channels; ++c) r.channels[c] = problem.channels[c].color;

  const SolverInfo& info = *FindSolver(options.solver);
  r.channels_in_sequence = ChannelsInSequence(options, size, ResidentBytes());
  std::unique_ptr<Solver> solver;
  SolverOptions chosen = options;
  chosen.irls.channels_at_once = !r.channels_in_sequence;
  TGPT_RETURN_IF_ERROR(Solver::Create(chosen, &solver));
  if (solver->SolvePlanes(problem, op, r.channels, &r.summaries)) {
    // No systems: the channels were solved at once, straight from the planes.
    r.channels_in_sequence = false;
    if (release) {
      for (ChannelTerms& c : release->channels) ReleaseTerms(&c, keep_colour);
    }
  } else if (r.channels_in_sequence && info.independent_channels) {
    // One channel at a time: its system and the solver's scratch exist for
    // its own solve only (a third of the memory of all three at once). cg
    // and dct parallelise within a channel (see kChannelsInTurnUnknowns for
    // the cost); ceres runs each channel on one thread, so it is up to 3
    // times slower.
    for (size_t c = 0; c < channels; ++c) {
      LeastSquaresSystem system;
      BuildSystem(problem, int(c), op, &system);
      if (release) ReleaseTerms(&release->channels[c], keep_colour);
      const SystemView view(system);
      TGPT_RETURN_IF_ERROR(solver->Compute(op, std::span(&view, 1)));
      std::vector<SolverSummary> s = solver->Solve(std::span(&r.channels[c], 1));
      r.summaries.push_back(std::move(s.at(0)));
    }
  } else {
    // Channels with equal weights share the first one's w2.
    const bool shared = ChannelsShareWeights(problem);
    std::vector<LeastSquaresSystem> systems(channels);
    tbb::parallel_for(size_t(0), channels, [&](size_t c) {
      if (shared && c > 0) {
        BuildTargets(problem, int(c), op, &systems[c].b);
      } else {
        BuildSystem(problem, int(c), op, &systems[c]);
      }
    });
    if (release) {
      for (ChannelTerms& c : release->channels) ReleaseTerms(&c, keep_colour);
    }
    std::vector<SystemView> views;
    for (size_t c = 0; c < channels; ++c) {
      views.emplace_back(systems[c].b, systems[shared ? 0 : c].w2);
    }
    TGPT_RETURN_IF_ERROR(solver->Compute(op, views));
    r.summaries = solver->Solve(r.channels);
  }
  for (const SolverSummary& s : r.summaries) {
    if (s.termination == Termination::kFailure) {
      return Errorf("{} failed: {}", s.solver, s.message);
    }
  }
  *result = std::move(r);
  return Status::Ok();
}

// Rows [y0, y0 + h) and columns [x0, x0 + w) of each of the planes of
// `from` (W x H each); empty stays empty.
std::vector<float> CropPlanes(
    const std::vector<float>& from, int width, int height, int x0, int y0, int w, int h) {
  if (from.empty()) return {};
  const int64_t n = int64_t(width) * height;
  const int64_t planes = int64_t(from.size()) / n;
  std::vector<float> to(size_t(planes * w * h));
  for (int64_t k = 0; k < planes; ++k) {
    for (int y = 0; y < h; ++y) {
      const float* row = from.data() + k * n + int64_t(y0 + y) * width + x0;
      std::copy(row, row + w, to.data() + (k * h + y) * w);
    }
  }
  return to;
}

// Solves `problem` in tiles of tile^2 pixels, each with kTileMargin pixels
// of context, keeping each tile's answer inside the tile.
Status SolveTiles(const ScreenedPoissonProblem& problem,
                  const SolverOptions& options,
                  int tile,
                  ReconstructResult* result) {
  const int w = problem.width, h = problem.height;
  const int64_t n = problem.pixels_per_frame();
  const size_t channels = problem.channels.size();
  ReconstructResult r;
  r.channels.assign(channels, std::vector<float>(size_t(problem.unknowns())));
  r.summaries.resize(channels);
  r.tile_size = tile;
  for (int ty = 0; ty < h; ty += tile) {
    for (int tx = 0; tx < w; tx += tile) {
      const int x0 = std::max(0, tx - kTileMargin), y0 = std::max(0, ty - kTileMargin);
      const int x1 = std::min(w, tx + tile + kTileMargin),
                y1 = std::min(h, ty + tile + kTileMargin);
      ReconstructResult part;
      TGPT_RETURN_IF_ERROR(
          Solve(CropProblem(problem, x0, y0, x1 - x0, y1 - y0), options, nullptr, true, -1, &part));
      const int cw = x1 - x0, ch = y1 - y0;
      const int64_t cn = int64_t(cw) * ch;
      for (size_t c = 0; c < channels; ++c) {
        for (int k = 0; k < problem.frames; ++k) {
          for (int y = ty; y < std::min(h, ty + tile); ++y) {
            const float* from = part.channels[c].data() + k * cn + int64_t(y - y0) * cw + (tx - x0);
            std::copy(from,
                      from + (std::min(w, tx + tile) - tx),
                      r.channels[c].data() + k * n + int64_t(y) * w + tx);
          }
        }
        SolverSummary& s = r.summaries[c];
        const SolverSummary& p = part.summaries[c];
        if (r.tiles == 0) {
          s = p;
          s.iterations = 0;
          s.seconds = 0;
        }
        s.iterations += std::max(p.iterations, 0);
        s.seconds += p.seconds;
        // The worst tile's termination: not converged when one is not.
        if (p.termination != Termination::kConverged) s.termination = p.termination;
      }
      r.channels_in_sequence = r.channels_in_sequence || part.channels_in_sequence;
      ++r.tiles;
    }
  }
  // The terms and temporal rows of the whole problem, not of the tiles'
  // overlapping crops.
  if (problem.has_temporal()) {
    const PoissonOperator op(problem);
    r.temporal_rows = op.valid_temporal_rows();
    r.moving_temporal_rows = op.moving_temporal_rows();
  }
  r.terms = SummaryTerms(problem, r.temporal_rows > 0);
  for (SolverSummary& s : r.summaries) {
    // Per-tile objectives and residuals overlap in the margins: not reported.
    s.objective = s.initial_objective = -1;
    s.initial_residual = s.final_residual = -1;
    s.full_report.clear();
    s.message = fmt::format("Solved in {} tiles of {}x{} pixels with {} pixels of context; {}",
                            r.tiles,
                            tile,
                            tile,
                            kTileMargin,
                            s.termination == Termination::kConverged ? "every tile converged."
                                                                     : "not every tile converged.");
  }
  *result = std::move(r);
  return Status::Ok();
}

}  // namespace

ProblemSize SizeOf(const ScreenedPoissonProblem& problem) {
  return {problem.pixels_per_frame(),
          problem.frames,
          int(problem.channels.size()),
          problem.has_temporal() && problem.frames > 1,
          ChannelsShareWeights(problem)};
}

ScreenedPoissonProblem CropProblem(
    const ScreenedPoissonProblem& problem, int x0, int y0, int w, int h) {
  TGPT_CHECK(x0 >= 0 && y0 >= 0 && w >= 1 && h >= 1 && x0 + w <= problem.width &&
             y0 + h <= problem.height)
      << "crop " << x0 << "," << y0 << " " << w << "x" << h;
  ScreenedPoissonProblem out;
  out.width = w;
  out.height = h;
  out.frames = problem.frames;
  out.alpha = problem.alpha;
  out.beta = problem.beta;
  out.terms = problem.terms;
  auto crop = [&](const std::vector<float>& v) {
    return CropPlanes(v, problem.width, problem.height, x0, y0, w, h);
  };
  for (const ChannelTerms& c : problem.channels) {
    out.channels.push_back({crop(c.color),
                            crop(c.gx),
                            crop(c.gy),
                            crop(c.dt),
                            crop(c.w_color),
                            crop(c.w_gx),
                            crop(c.w_gy),
                            crop(c.w_dt)});
  }
  out.dt_valid = crop(problem.dt_valid);
  out.forward_u = crop(problem.forward_u);
  out.forward_v = crop(problem.forward_v);
  return out;
}

namespace {

SolveMemory EstimateWhole(const SolverOptions& options, const ProblemSize& size, int64_t resident) {
  const SolverInfo& info = *FindSolver(options.solver);
  SolveMemory m;
  m.in_sequence = ChannelsInSequence(options, size, resident);
  const int64_t channels = size.channels;
  const int64_t rows = size.residuals(), n = size.unknowns();
  m.systems = SystemsBytes(size, m.in_sequence && info.independent_channels ? 1 : channels);
  m.op = size.temporal ? 28 * size.temporal_rows() + 4 * n : 0;
  m.answer = 4 * n * channels;
  m.scratch = 4 * int64_t(info.shared_scratch_rows) * rows +
              (m.in_sequence ? 1 : channels) * ScratchBytes(options, info, size) +
              WeightScratchBytes(info, size, m.in_sequence ? 1 : channels);
  return m;
}

}  // namespace

SolveMemory EstimateSolveMemory(const SolverOptions& options,
                                const ProblemSize& size,
                                int64_t resident) {
  SolveMemory whole = EstimateWhole(options, size, resident);
  // Tiles follow from tile_memory and the size alone (see SolverOptions).
  const int64_t limit = options.tile_memory;
  if (!FindSolver(options.solver)->tiles || limit <= 0 ||
      EstimateWhole(options, size, 0).total() <= limit) {
    return whole;
  }
  // The largest tile whose solve fits, with its own cropped problem (about
  // 8 planes per frame and channel) beside the whole answer.
  constexpr int kSizes[] = {1024, 768, 512, 384, 256, 128};
  SolveMemory tiled;
  for (int tile : kSizes) {
    const int64_t side = tile + 2 * kTileMargin;
    ProblemSize part = size;
    part.pixels = std::min(size.pixels, side * side);
    // The whole problem's planes stay while its tiles are solved.
    tiled = EstimateWhole(options, part, 0);
    tiled.scratch += 32 * (part.unknowns() + size.unknowns()) * part.channels;
    tiled.answer += whole.answer;
    tiled.tile = tile;
    if (tiled.total() <= limit) break;
  }
  return tiled;
}

Status SolveProblem(const ScreenedPoissonProblem& problem,
                    const SolverOptions& options,
                    ReconstructResult* result,
                    int tile_size) {
  return Solve(problem, options, nullptr, true, tile_size, result);
}

Status SolveProblemReleasing(ScreenedPoissonProblem* problem,
                             const SolverOptions& options,
                             ReconstructResult* result,
                             bool keep_colour) {
  return Solve(*problem, options, problem, keep_colour, 0, result);
}

}  // namespace tgpt
