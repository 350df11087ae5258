// One interface for every screened Poisson solver (Ceres' LinearSolver::Create,
// Eigen's compute()/solve()).
//
// A Solver is made from SolverOptions by name through one table (Solvers()),
// which also feeds the CLI's --solver choices and help text, the docs test
// and the benchmarks. It is set up once for an operator and its channels'
// systems (Compute: preconditioners, scratch, the L2 start's solvers) and then
// solved (Solve), which overwrites each channel's x, whose input is the
// starting point. Channels are solved in parallel where they are independent
// (dct, cg, ceres) and together where they share weights (irls, admm); either way
// the answer does not depend on the thread count.
//
// A new solver is one header/source pair that defines a factory
//   std::unique_ptr<Solver> NewFooSolver(const SolverOptions&);
// and one line in the table of solver.cpp.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "io/check.h"
#include "io/status.h"
#include "reconstruct/admm_solver.h"
#include "reconstruct/ceres_solver.h"
#include "reconstruct/cg_solver.h"
#include "reconstruct/irls_solver.h"
#include "reconstruct/pdhg_solver.h"
#include "reconstruct/poisson_operator.h"
#include "reconstruct/solver_types.h"

namespace tgpt {

/// What to solve with: a solver name from Solvers() and each family's options.
struct SolverOptions {
  std::string solver = "cg";
  CgOptions cg;        // cg, and the L2 start of irls when the weights vary
  IrlsOptions irls;    // irls
  CeresOptions ceres;  // ceres
  AdmmOptions admm;    // admm
  PdhgOptions pdhg;    // pdhg
  // Bytes the solve may use (with what the process holds already); 0: no
  // limit. The channels are solved at once when that fits and the problem
  // is small (2^21 unknowns or fewer), else one after another (the same
  // answer; a third of the scratch, and for independent channels of the
  // systems too). admm has no such choice. It does not make ceres tile
  // (tile_memory does).
  int64_t memory_limit = 0;
  // ceres: the memory its tiles are sized for (0: one piece). Why apart
  // from memory_limit: tiles change the answer (within ceres's tolerance),
  // so they follow only from this number and the problem's size, never from
  // the free memory of the moment, and it is part of the fingerprint. The
  // CLI sets it from an explicit --memory-limit.
  int64_t tile_memory = 0;
  /// An error names the unknown solver or the option at fault.
  Status Validate() const;
  /// The options of the families the chosen solver uses, as " name=value"
  /// pairs (SequenceOptions::Fingerprint; the name itself is not in it).
  std::string Fingerprint() const;
};

/// Solves the weighted least-squares systems of one operator, one per channel.
/// Compute validates and may set up; a solver may also defer set-up to Solve
/// so that its phases never hold memory at once (irls builds its L2 start's
/// solvers there, one channel at a time, and its own scratch after them).
class Solver {
 public:
  /// The solver options.solver names, or an error naming the bad option.
  static Status Create(const SolverOptions& options, std::unique_ptr<Solver>* solver);
  virtual ~Solver() = default;

  /// Sets up for `systems` (one per channel) on `op`. The operator and the
  /// systems' data must outlive Solve (the views themselves are copied, so
  /// channels may share one weight buffer: SolveProblem does so when their
  /// weights are equal).
  virtual Status Compute(const PoissonOperator& op, std::span<const SystemView> systems) = 0;
  /// Solves every channel; x[c] (op.unknowns() values) is the starting point
  /// on input and the answer on output. One summary per channel.
  virtual std::vector<SolverSummary> Solve(std::span<std::vector<float>> x) = 0;

  /// Solves `problem` on `op` straight from its planes, without building
  /// its systems, when the solver can (dct: uniform weights, no temporal
  /// rows); x and summaries as Solve. Returns false, having done nothing,
  /// when it cannot: then SolveProblem builds the systems and calls Compute
  /// and Solve.
  virtual bool SolvePlanes(const ScreenedPoissonProblem& problem,
                           const PoissonOperator& op,
                           std::span<std::vector<float>> x,
                           std::vector<SolverSummary>* summaries) {
    (void)problem, (void)op, (void)x, (void)summaries;
    return false;
  }
};

/// One registered solver.
struct SolverInfo {
  std::string_view name;         // --solver NAME
  std::string_view description;  // one line, for --help and docs
  bool handles_weights;          // false: needs uniform weights (dct)
  // false: temporal rows must be static, all valid and uniformly weighted
  // (dct). A solver that handles motion handles weights too (the table's
  // rule, which dct's refusals rely on).
  bool handles_motion;
  // true: each channel is solved on its own (PerChannelSolver), so the
  // channels can be solved one after another, each system built just before
  // its solve (SolveProblem), with one channel's memory at a time.
  bool independent_channels;
  // true: the solver can solve its channels one after another with one
  // channel's scratch (the independent ones, and irls through
  // IrlsOptions::channels_at_once); SolveProblem then chooses from
  // SolverOptions::memory_limit.
  bool channels_in_turn;
  // true: one channel's solve runs on every thread (all but ceres), so
  // large problems are solved one channel at a time even when all would fit
  // (ChannelsInSequence in reconstruct_frame.cpp).
  bool parallel_within_channel;
  // true: over the memory limit the frames are solved in overlapping tiles
  // (ceres, whose memory per pixel is 25 times the others'; SolveProblem).
  bool tiles;
  // Whether --preconditioner applies: the solver runs cg, its own, irls'
  // inner one, or admm's x-updates' and pdhg's L2 start's, which run with
  // non-uniform weights (with uniform weights those two solve by DCT and
  // use none). dct and ceres run no cg. (--tol and --max-iter apply to
  // every solver but dct, which ignores them, so that one command line can
  // run every solver.)
  bool preconditioned;
  // The memory estimate (EstimateSolveMemory): about how many floats per
  // unknown, and per residual row, one channel's solve allocates besides
  // its system (measured at 1280x720: cg over 10 frames; ceres 1.7 GB for
  // one channel of one frame, with two channels at once on 2 cores; irls:
  // its cg), the rows of scratch shared by
  // all channels (irls: m^2), and floats per pixel of one frame (the DCT's
  // double planes: eigenvalues and two work planes). weight_scratch_rows:
  // rows of scratch made from a channel's w2 (irls: its reweighted w2;
  // admm: W), one set for all channels solved together when they share
  // their weights (ChannelsShareWeights), else one per channel at once.
  int channel_scratch_floats;
  int channel_scratch_rows;
  int channel_scratch_frame_floats;
  int shared_scratch_rows;
  int weight_scratch_rows;
  std::unique_ptr<Solver> (*create)(const SolverOptions& options);
};

/// Every solver, in the order help texts list them.
std::span<const SolverInfo> Solvers();
/// The solver called `name`, or nullptr.
const SolverInfo* FindSolver(std::string_view name);
/// "dct, cg, irls, ceres, admm or pdhg": the names for error messages (with
/// `only`, of the solvers where that flag is true).
std::string SolverNameList(bool SolverInfo::*only = nullptr);

/// The user-level knobs of the CLI (and the Python module), by name, before
/// they are turned into typed options. Unset knobs keep each solver's default.
struct SolverSettings {
  std::string solver = "cg";
  std::string preset;          // irls: a name IrlsPreset() knows ("default" when empty)
  std::string preconditioner;  // cg, irls, admm, pdhg: a name ParsePreconditioner() knows
  std::string loss;            // ceres: "huber:0.1", ...
  std::string linear_solver;   // ceres: "cgnr" or "sparse_normal_cholesky"
  // cg tolerance, irls inner tolerance, admm relative and pdhg tolerance,
  // ceres function tolerance
  std::optional<double> tolerance;
  // cg iterations, irls outer iterations, admm, pdhg and ceres iterations
  std::optional<int> max_iterations;
  std::optional<double> p;  // irls exponent
};

/// Turns settings into validated options; an error names the flag at fault.
Status MakeSolverOptions(const SolverSettings& settings, SolverOptions* options);

/// What --max-iter n sets: cg's iterations (also those of irls's L2 start),
/// irls's outer iterations, and ceres's, admm's and pdhg's iterations.
void SetMaxIterations(int n, SolverOptions* options);

/// The factories of the registered solvers (each defined beside its solver).
std::unique_ptr<Solver> NewDctSolver(const SolverOptions& options);
std::unique_ptr<Solver> NewCgSolver(const SolverOptions& options);
std::unique_ptr<Solver> NewIrlsSolver(const SolverOptions& options);
std::unique_ptr<Solver> NewCeresSolver(const SolverOptions& options);
std::unique_ptr<Solver> NewAdmmSolver(const SolverOptions& options);
std::unique_ptr<Solver> NewPdhgSolver(const SolverOptions& options);

namespace internal {

/// Calls f(c) for c in [0, channels), in parallel (oneTBB).
void ForEachChannel(size_t channels, const std::function<void(size_t)>& f);

/// A Solver from one independent solver per channel. ChannelSolver has
///   Status Compute(const PoissonOperator&, SystemView);
///   SolverSummary Solve(SystemView, float* x);
/// and optionally the plane path (Solver::SolvePlanes)
///   bool ComputePlanes(const ScreenedPoissonProblem&, const PoissonOperator&);
///   SolverSummary SolvePlanes(const ChannelTerms&, float* x);
/// and `make` returns a fresh one. Channels are solved in parallel.
template <typename ChannelSolver>
class PerChannelSolver final : public Solver {
 public:
  explicit PerChannelSolver(std::function<ChannelSolver()> make) : make_(std::move(make)) {}

  Status Compute(const PoissonOperator& op, std::span<const SystemView> systems) override {
    systems_.assign(systems.begin(), systems.end());
    solvers_.clear();
    for (size_t c = 0; c < systems.size(); ++c) solvers_.push_back(make_());
    std::vector<Status> statuses(systems.size());
    ForEachChannel(systems.size(),
                   [&](size_t c) { statuses[c] = solvers_[c].Compute(op, systems[c]); });
    for (const Status& s : statuses) TGPT_RETURN_IF_ERROR(s);
    return Status::Ok();
  }

  bool SolvePlanes(const ScreenedPoissonProblem& problem,
                   const PoissonOperator& op,
                   std::span<std::vector<float>> x,
                   std::vector<SolverSummary>* summaries) override {
    if constexpr (requires(ChannelSolver & s, const ChannelTerms& t, float* v) {
                    s.ComputePlanes(problem, op);
                    s.SolvePlanes(t, v);
                  }) {
      const size_t channels = problem.channels.size();
      TGPT_CHECK(x.size() == channels) << "one x per channel";
      std::vector<ChannelSolver> solvers;  // this solver's state is left alone until they all fit
      for (size_t c = 0; c < channels; ++c) {
        solvers.push_back(make_());
        if (!solvers[c].ComputePlanes(problem, op)) return false;
      }
      solvers_ = std::move(solvers);
      systems_.clear();
      summaries->assign(channels, SolverSummary());
      ForEachChannel(channels, [&](size_t c) {
        (*summaries)[c] = solvers_[c].SolvePlanes(problem.channels[c], x[c].data());
      });
      return true;
    } else {
      return Solver::SolvePlanes(problem, op, x, summaries);
    }
  }

  std::vector<SolverSummary> Solve(std::span<std::vector<float>> x) override {
    TGPT_CHECK(x.size() == systems_.size()) << "one x per channel";
    std::vector<SolverSummary> summaries(systems_.size());
    ForEachChannel(systems_.size(),
                   [&](size_t c) { summaries[c] = solvers_[c].Solve(systems_[c], x[c].data()); });
    return summaries;
  }

 private:
  std::function<ChannelSolver()> make_;
  std::vector<SystemView> systems_;
  std::vector<ChannelSolver> solvers_;
};

}  // namespace internal
}  // namespace tgpt
