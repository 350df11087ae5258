#include "reconstruct/irls_solver.h"

#include <fmt/format.h>
#include <oneapi/tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "io/stopwatch.h"
#include "reconstruct/dct_solver.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {

using internal::DeterministicSum;
using internal::kChunk;
using internal::ParallelFor;

std::string IrlsOptions::Fingerprint(std::string_view p) const {
  return fmt::format(
      " {0}p={1} {0}outer={2} {0}inner={3} {0}inner_tolerance={4} {0}reg={5}x{6}^k "
      "{0}objective_tolerance={7} {0}preconditioner={8} {0}weighting={9}",
      p,
      this->p,
      outer_iterations,
      inner_iterations,
      inner_tolerance,
      reg_initial,
      reg_decay,
      objective_tolerance,
      PreconditionerName(preconditioner),
      weighting == IrlsWeighting::kReference ? "reference" : "tgpt");
}

Status IrlsOptions::Validate() const {
  if (!(p >= 1 && p <= 2)) return Errorf("irls p {} is not in [1, 2]", p);
  if (outer_iterations < 1 || inner_iterations < 1) {
    return Status::Error("irls iteration counts must be >= 1");
  }
  if (!(inner_tolerance > 0 && inner_tolerance < 1)) {
    return Errorf("irls inner tolerance {} is not in (0, 1)", inner_tolerance);
  }
  if (!(reg_initial > 0) || !(reg_decay > 0 && reg_decay <= 1)) {
    return Errorf("irls reg {} x {}^k needs reg > 0 and decay in (0, 1]", reg_initial, reg_decay);
  }
  if (!(objective_tolerance >= 0)) return Status::Error("irls objective tolerance must be >= 0");
  if (weighting == IrlsWeighting::kReference && p != 1.0) {
    return Errorf("irls p {}: the reference presets are L1 (p = 1)", p);
  }
  return Status::Ok();
}

bool IrlsPreset(const std::string& name, IrlsOptions* o) {
  IrlsOptions preset;
  if (name == "default") {
    // tgpt's L1 method: 20 outer x 8 warm-started, Jacobi-preconditioned
    // inner iterations with a slower reg decay than L1D; chosen with
    // bench/irls_sweep (docs/benchmarks.md) to reach L1D's objective in a
    // fraction of its time.
    preset.outer_iterations = 20;
    preset.inner_iterations = 8;
    preset.reg_initial = 0.05;
    preset.reg_decay = 0.6;
    preset.preconditioner = PreconditionerType::kJacobi;
  } else if (name == "L1D" || name == "L1Q" || name == "L1L" || name == "L2D" || name == "L2Q") {
    // The G-PT reference's Solver::Params::setConfigPreset: IRLS iterations
    // (the first one unweighted), CG iterations per IRLS iteration, reg
    // schedule; plain CG with no tolerance (cgTolerance 0; L1L's 1e-20 is
    // never reached in float either).
    struct Reference {
      const char* name;
      int irls, cg;
      double reg_init, reg_iter;
    };
    constexpr Reference kReference[] = {{"L1D", 20, 50, 0.05, 0.5},
                                        {"L1Q", 64, 1000, 1.0, 0.7},
                                        {"L1L", 7, 20000, 1e-4, 0.1},
                                        {"L2D", 1, 50, 0, 0},
                                        {"L2Q", 1, 500, 0, 0}};
    for (const Reference& r : kReference) {
      if (name != r.name) continue;
      preset.weighting = IrlsWeighting::kReference;
      preset.outer_iterations = r.irls;
      preset.inner_iterations = r.cg;
      preset.inner_tolerance = 1e-30;  // fixed CG iteration counts
      // The L2 presets have one unweighted solve: reg is never used, but
      // must validate.
      preset.reg_initial = r.reg_init > 0 ? r.reg_init : 1.0;
      preset.reg_decay = r.reg_iter > 0 ? r.reg_iter : 1.0;
      preset.preconditioner = PreconditionerType::kNone;
    }
  } else if (name == "converged") {
    preset.outer_iterations = 200;
    preset.inner_iterations = 20;
    preset.reg_initial = 0.05;
    preset.reg_decay = 0.7;
    preset.objective_tolerance = 1e-4;
    preset.preconditioner = PreconditionerType::kJacobi;
  } else {
    return false;
  }
  *o = preset;
  return true;
}

std::vector<std::string> IrlsPresetNames() {
  return {"default", "converged", "L1D", "L1Q", "L1L", "L2D", "L2Q"};
}

Status IrlsSolver::Compute(const PoissonOperator& op, std::span<const SystemView> systems) {
  TGPT_RETURN_IF_ERROR(options_.Validate());
  if (systems.empty()) return Status::Error("irls: no channels");
  op_ = &op;
  base_.assign(systems.begin(), systems.end());
  CgOptions cg;
  cg.max_iterations = options_.inner_iterations;
  cg.tolerance = options_.inner_tolerance;
  cg.preconditioner = options_.preconditioner;
  cg.warm_start = true;
  cg.compute_objective = false;
  // The reference's CG is plain CG; the level correction is tgpt's own.
  cg.correct_level = options_.weighting == IrlsWeighting::kTgpt;
  const size_t channels = systems.size();
  const size_t slots = options_.channels_at_once ? channels : 1;
  const size_t rows = size_t(op.residuals());
  cg_.clear();
  for (size_t k = 0; k < slots; ++k) cg_.emplace_back(cg);
  // A weight buffer for each weight group (channels_at_once), or one that
  // the channels take in turn.
  group_ = WeightGroups(systems);
  const size_t buffers =
      options_.channels_at_once ? *std::max_element(group_.begin(), group_.end()) + 1 : 1;
  held_group_.assign(buffers, 0);
  held_epoch_.assign(buffers, -1);
  w2_.assign(buffers, std::vector<float>(rows, 0.0f));
  m2_.assign(rows, 0.0f);
  return Status::Ok();
}

// Calls f(u) with u(m2_i) = u_i, the weight of a row under the last
// Reweight's reg (see the header), and returns what f returns. u is picked
// once, outside f's loops, so that they have no branch and vectorise.
template <class F>
auto IrlsSolver::WithRowWeight(F&& f) const {
  if (options_.weighting == IrlsWeighting::kReference) {
    if (unweighted_) return f([s = scale_](double) { return s; });
    return f([s = scale_, reg = reg_](double m2) { return s / (std::sqrt(m2) + reg); });
  }
  // u = (m^2 + reg^2)^((p - 2) / 2) with m^2 the mean over the channels:
  // finite where a residual is exactly 0.
  const double n = double(base_.size()), reg2 = reg_ * reg_, p = options_.p;
  if (p == 1.0) return f([=](double m2) { return 1.0 / std::sqrt(m2 / n + reg2); });
  return f([=](double m2) { return std::pow(m2 / n + reg2, 0.5 * (p - 2.0)); });
}

SystemView IrlsSolver::Weighted(size_t c) {
  const size_t k = w2_.size() > 1 ? group_[c] : 0;
  std::vector<float>& w2 = w2_[k];
  if (held_epoch_[k] != epoch_ || held_group_[k] != group_[c]) {
    const float* base = base_[c].w2.data();
    const float* m2 = m2_.data();
    float* out = w2.data();
    WithRowWeight([&](auto u) {
      ParallelFor(op_->residuals(), kChunk, [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) out[i] = float(double(base[i]) * u(double(m2[i])));
      });
      return 0;
    });
    held_group_[k] = group_[c];
    held_epoch_[k] = epoch_;
  }
  return SystemView(base_[c].b, w2);
}

// Sums m2_i = sum_c e_ic^2 at x and sets the weights' reg (and the
// reference's rescaling); returns the objective at x.
double IrlsSolver::Reweight(std::span<const std::vector<float>> x, double reg, bool unweighted) {
  const size_t channels = base_.size();
  const double p = options_.p;
  const int64_t rows = op_->residuals();
  const bool reference = options_.weighting == IrlsWeighting::kReference;
  reg_ = reg;
  unweighted_ = unweighted;
  scale_ = 1.0;
  ++epoch_;
  // One channel at a time, in a fixed order (the sums do not depend on the
  // thread count); tgpt's objective sum_c |e_ic|^p is summed with them.
  double objective = 0;
  for (size_t c = 0; c < channels; ++c) {
    const SystemView& base = base_[c];
    objective += op_->ReduceResiduals(x[c].data(), [&](int64_t i, float ax) {
      const double r = double(ax) - base.b[size_t(i)];
      const double e2 = double(base.w2[size_t(i)]) * r * r;
      m2_[size_t(i)] = float((c == 0 ? 0.0 : double(m2_[size_t(i)])) + e2);
      if (reference) return 0.0;
      return p == 1.0 ? std::sqrt(e2) : std::pow(e2, 0.5 * p);
    });
  }
  if (!reference) return objective;
  // The reference: the objective is sum_i ||e_i||_2, and u is rescaled to
  // mean 1 over the rows that exist (that some channel weights).
  const std::array<double, 3> sums = WithRowWeight([&](auto u) {
    return internal::DeterministicSums<3>(rows, [&](int64_t begin, int64_t end) {
      double norms = 0, u_sum = 0, existing = 0;
      for (int64_t i = begin; i < end; ++i) {
        norms += std::sqrt(double(m2_[size_t(i)]));
        bool exists = false;
        for (size_t c = 0; c < channels; ++c) exists = exists || base_[c].w2[size_t(i)] > 0;
        if (!exists) continue;
        u_sum += u(double(m2_[size_t(i)]));
        existing += 1;
      }
      return std::array<double, 3>{norms, u_sum, existing};
    });
  });
  scale_ = sums[1] > 0 ? sums[2] / sums[1] : 1.0;
  return sums[0];
}

void IrlsSolver::SolveChannels(std::span<std::vector<float>> x,
                               std::vector<SystemView>* weighted,
                               std::span<SolverSummary> summaries) {
  const size_t channels = base_.size();
  // Each channel's cg, in its own slot or through the one slot in turn.
  auto solve = [&](size_t c, size_t slot, const SystemView& system) {
    Status s = cg_[slot].Compute(*op_, system);
    if (!s.ok()) {
      summaries[c].termination = Termination::kFailure;
      summaries[c].message = s.message();
      return;
    }
    summaries[c] = cg_[slot].Solve(system, x[c].data());
  };
  if (cg_.size() == channels) {
    // The weights first, so that channels sharing a buffer make it once.
    weighted->clear();
    for (size_t c = 0; c < channels; ++c) weighted->push_back(Weighted(c));
    tbb::parallel_for(size_t(0), channels, [&](size_t c) { solve(c, c, (*weighted)[c]); });
  } else {
    for (size_t c = 0; c < channels; ++c) solve(c, 0, Weighted(c));
  }
}

namespace {

// What the channel solves of the outer iterations so far add up to: their
// inner iterations, the largest initial residual of the first and final
// residual of the last, and whether one failed (with its message).
struct InnerTally {
  int iterations = 0;
  double first_residual = -1, last_residual = -1;
  bool failed = false;
  std::string failure;
  void Add(std::span<const SolverSummary> inner, bool first) {
    last_residual = 0;
    for (const SolverSummary& s : inner) {
      if (first) first_residual = std::max(first_residual, s.initial_residual);
      iterations += std::max(s.iterations, 0);
      last_residual = std::max(last_residual, s.final_residual);
      if (s.termination == Termination::kFailure) {
        failed = true;
        failure = s.message;
      }
    }
  }
};

// Why the outer iterations stopped, into summary's termination and message.
void SetTermination(const IrlsOptions& options,
                    bool failed,
                    const std::string& failure,
                    bool converged,
                    int outer,
                    SolverSummary* summary) {
  if (failed) {
    summary->termination = Termination::kFailure;
    summary->message = failure;
  } else if (converged) {
    summary->termination = Termination::kConverged;
    summary->message = fmt::format("Objective changed by less than {:.3g} (relative).",
                                   options.objective_tolerance);
  } else if (options.objective_tolerance > 0) {
    summary->termination = Termination::kMaxIterations;
    summary->message =
        fmt::format("Reached {} outer iterations before the objective settled.", outer);
  } else {
    // A fixed schedule ends on its iteration count, not on a tolerance: that
    // is kMaxIterations, whatever the answer's quality (Ceres' NO_CONVERGENCE).
    summary->termination = Termination::kMaxIterations;
    summary->message = fmt::format(
        "Ran the {} outer iterations of the schedule (no objective tolerance set).", outer);
  }
}

}  // namespace

SolverSummary IrlsSolver::Solve(std::span<std::vector<float>> x) {
  const Stopwatch stopwatch;
  SolverSummary summary;
  summary.solver = "irls";
  const size_t channels = base_.size();
  const bool reference = options_.weighting == IrlsWeighting::kReference;
  // The reference's first solve is unweighted; tgpt's starts at reg_initial.
  double objective = Reweight(x, options_.reg_initial, reference);
  double previous = objective;
  const double initial_objective = objective;
  int outer = 0;
  InnerTally inner;
  bool failed = false;
  bool converged = false;
  std::string failure;
  std::vector<SolverSummary> inner_summaries(channels);
  std::vector<SystemView> weighted;
  weighted.reserve(channels);
  for (outer = 0; outer < options_.outer_iterations; ++outer) {
    SolveChannels(x, &weighted, inner_summaries);
    inner.Add(inner_summaries, outer == 0);
    if (inner.failed) {
      failed = true;
      failure = "Inner solve failed: " + inner.failure;
      break;
    }
    // The next solve's reg: reg_initial decay^(k - 1) for the reference's
    // solve k >= 1, reg_initial decay^k for tgpt's solve k.
    const double reg =
        options_.reg_initial * std::pow(options_.reg_decay, reference ? outer : outer + 1);
    objective = Reweight(x, reg);
    if (!std::isfinite(objective)) {
      failed = true;
      failure = "The objective became non-finite.";
      break;
    }
    if (options_.objective_tolerance > 0 &&
        std::abs(previous - objective) <=
            options_.objective_tolerance * std::max(previous, 1e-300)) {
      converged = true;
      ++outer;
      break;
    }
    previous = objective;
  }
  summary.iterations = outer;
  summary.inner_iterations = inner.iterations;
  summary.initial_objective = initial_objective;
  summary.initial_residual = inner.first_residual;
  summary.final_residual = inner.last_residual;
  summary.objective = objective;
  SetTermination(options_, failed, failure, converged, outer, &summary);
  summary.seconds = stopwatch.Seconds();
  return summary;
}

}  // namespace tgpt

namespace tgpt {
namespace {

// IRLS as a Solver: the L2 answer of every channel (exact dct when its
// weights are uniform, else DCT-preconditioned cg), then the shared IRLS.
class IrlsMethod final : public Solver {
 public:
  explicit IrlsMethod(const SolverOptions& options) : options_(options), irls_(options.irls) {}

  Status Compute(const PoissonOperator& op, std::span<const SystemView> systems) override {
    op_ = &op;
    systems_.assign(systems.begin(), systems.end());
    if (systems.empty()) return Status::Error("irls: no channels");
    // The L2 start's solvers and IRLS's own scratch are made in Solve, one
    // after the other, so that they never hold memory at the same time.
    TGPT_RETURN_IF_ERROR(options_.irls.Validate());
    return options_.cg.Validate();
  }

  std::vector<SolverSummary> Solve(std::span<std::vector<float>> x) override {
    if (options_.irls.weighting == IrlsWeighting::kReference) {
      // The reference starts from x = C, its first IRLS iteration being the L2 pass.
      if (Status s = irls_.Compute(*op_, systems_); !s.ok()) return Failed(s, x.size());
      SolverSummary summary = irls_.Solve(x);
      summary.message += " Started from the colour (the G-PT reference's schedule).";
      return std::vector<SolverSummary>(x.size(), summary);
    }
    // The L2 answer of each channel in turn: exact dct when its weights are
    // uniform, else DCT-preconditioned cg; each solver lives for its channel.
    std::vector<SolverSummary> l2(x.size());
    double l2_seconds = 0;
    for (size_t c = 0; c < x.size(); ++c) {
      double d = 0, gx = 0, gy = 0, gt = 0;
      SolverOptions options = options_;
      options.cg.preconditioner = PreconditionerType::kDct;
      options.solver = UniformWeights(*op_, systems_[c], &d, &gx, &gy, &gt) ? "dct" : "cg";
      std::unique_ptr<Solver> solver;
      Status s = Solver::Create(options, &solver);
      if (s.ok()) s = solver->Compute(*op_, std::span(systems_).subspan(c, 1));
      if (!s.ok()) {
        l2[c].solver = options.solver;
        l2[c].termination = Termination::kFailure;
        l2[c].message = s.message();
      } else {
        l2[c] = solver->Solve(x.subspan(c, 1))[0];
      }
      if (l2[c].termination == Termination::kFailure) {
        return std::vector<SolverSummary>(x.size(), l2[c]);
      }
      l2_seconds += l2[c].seconds;
    }
    if (Status s = irls_.Compute(*op_, systems_); !s.ok()) return Failed(s, x.size());
    SolverSummary summary = irls_.Solve(x);
    summary.seconds += l2_seconds;
    summary.message += fmt::format(" Started from the L2 answer ({}).", l2[0].solver);
    return std::vector<SolverSummary>(x.size(), summary);
  }

 private:
  static std::vector<SolverSummary> Failed(const Status& s, size_t channels) {
    SolverSummary failure;
    failure.solver = "irls";
    failure.termination = Termination::kFailure;
    failure.message = s.message();
    return std::vector<SolverSummary>(channels, failure);
  }

  SolverOptions options_;
  IrlsSolver irls_;
  const PoissonOperator* op_ = nullptr;
  std::vector<SystemView> systems_;
};

}  // namespace

std::unique_ptr<Solver> NewIrlsSolver(const SolverOptions& options) {
  return std::make_unique<IrlsMethod>(options);
}

}  // namespace tgpt
