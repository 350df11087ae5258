#include "reconstruct/irls_solver.h"

#include <oneapi/tbb/parallel_for.h>

#include <cmath>

#include "io/stopwatch.h"
#include "reconstruct/dct_solver.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {

using internal::DeterministicSum;
using internal::kChunk;
using internal::ParallelFor;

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
  } else if (name == "L1D") {
    preset.outer_iterations = 20;
    preset.inner_iterations = 50;
    preset.inner_tolerance = 1e-20;
    preset.reg_initial = 0.05;
    preset.reg_decay = 0.5;
    preset.preconditioner = PreconditionerType::kNone;
  } else if (name == "L1Q") {
    preset.outer_iterations = 64;
    preset.inner_iterations = 1000;
    preset.inner_tolerance = 1e-20;
    preset.reg_initial = 1.0;
    preset.reg_decay = 0.7;
    preset.preconditioner = PreconditionerType::kNone;
  } else if (name == "L1L") {
    // "Inner until 1e-20": float CG stalls long before, so the inner limit
    // (2000) is what ends each solve; see docs/reconstruction.md.
    preset.outer_iterations = 7;
    preset.inner_iterations = 2000;
    preset.inner_tolerance = 1e-20;
    preset.reg_initial = 1e-4;
    preset.reg_decay = 0.1;
    preset.preconditioner = PreconditionerType::kNone;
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

std::vector<std::string> IrlsPresetNames() { return {"default", "L1D", "L1Q", "L1L", "converged"}; }

Status IrlsSolver::Compute(const PoissonOperator& op, std::span<const LeastSquaresSystem> systems) {
  TGPT_RETURN_IF_ERROR(options_.Validate());
  if (systems.empty()) return Status::Error("irls: no channels");
  op_ = &op;
  base_ = systems;
  weighted_.assign(systems.begin(), systems.end());
  CgOptions cg;
  cg.max_iterations = options_.inner_iterations;
  cg.tolerance = options_.inner_tolerance;
  cg.preconditioner = options_.preconditioner;
  cg.warm_start = true;
  cg.compute_objective = false;
  cg_.clear();
  for (size_t c = 0; c < systems.size(); ++c) cg_.emplace_back(cg);
  residuals_.assign(systems.size(), std::vector<float>(size_t(op.residuals())));
  group_.assign(size_t(op.residuals()), 0.0f);
  return Status::Ok();
}

// Computes the shared IRLS weights for reg and stores the reweighted systems;
// returns the objective sum_i sum_c |e_ic|^p at x.
double IrlsSolver::Reweight(std::span<const std::vector<float>> x, double reg) {
  const size_t channels = weighted_.size();
  // r = A x here; b is subtracted in the loop below, saving a pass.
  for (size_t c = 0; c < channels; ++c) op_->Apply(x[c].data(), residuals_[c].data());
  const double p = options_.p;
  const double reg2 = reg * reg;
  const int64_t rows = op_->residuals();
  return DeterministicSum(rows, [&](int64_t begin, int64_t end) {
    double objective = 0;
    for (int64_t i = begin; i < end; ++i) {
      double m2 = 0;
      for (size_t c = 0; c < channels; ++c) {
        const double r = double(residuals_[c][size_t(i)]) - base_[c].b[size_t(i)];
        const double e2 = double(base_[c].w2[size_t(i)]) * r * r;
        m2 += e2;
        objective += p == 1.0 ? std::sqrt(e2) : std::pow(e2, 0.5 * p);
      }
      m2 /= double(channels);
      // u = (m^2 + reg^2)^((p - 2) / 2): finite where a residual is exactly 0.
      const double u = p == 1.0 ? 1.0 / std::sqrt(m2 + reg2) : std::pow(m2 + reg2, 0.5 * (p - 2.0));
      for (size_t c = 0; c < channels; ++c) {
        weighted_[c].w2[size_t(i)] = float(double(base_[c].w2[size_t(i)]) * u);
      }
    }
    return objective;
  });
}

SolverSummary IrlsSolver::Solve(std::span<std::vector<float>> x) {
  const Stopwatch stopwatch;
  SolverSummary summary;
  summary.solver = "irls";
  const size_t channels = weighted_.size();
  double objective = Reweight(x, options_.reg_initial);
  double previous = objective;
  const double initial_objective = objective;
  int outer = 0;
  int inner = 0;
  bool failed = false;
  bool converged = false;
  std::string failure;
  double last_residual = -1;
  double first_residual = -1;
  std::vector<SolverSummary> inner_summaries(channels);
  for (outer = 0; outer < options_.outer_iterations; ++outer) {
    tbb::parallel_for(size_t(0), channels, [&](size_t c) {
      Status s = cg_[c].Compute(*op_, weighted_[c]);
      if (!s.ok()) {
        inner_summaries[c].termination = Termination::kFailure;
        inner_summaries[c].message = s.message();
        return;
      }
      inner_summaries[c] = cg_[c].Solve(weighted_[c], x[c].data());
    });
    last_residual = 0;
    for (const SolverSummary& s : inner_summaries) {
      if (outer == 0) first_residual = std::max(first_residual, s.initial_residual);
      inner += std::max(s.iterations, 0);
      last_residual = std::max(last_residual, s.final_residual);
      if (s.termination == Termination::kFailure) {
        failed = true;
        failure = s.message;
      }
    }
    if (failed) break;
    const double reg = options_.reg_initial * std::pow(options_.reg_decay, outer + 1);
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
  summary.inner_iterations = inner;
  summary.initial_objective = initial_objective;
  summary.initial_residual = first_residual;
  summary.final_residual = last_residual;
  summary.objective = objective;
  if (failed) {
    summary.termination = Termination::kFailure;
    summary.message = "Inner solve failed: " + failure;
  } else if (converged) {
    summary.termination = Termination::kConverged;
    summary.message = fmt::format("Objective changed by less than {:.3g} (relative).",
                                  options_.objective_tolerance);
  } else if (options_.objective_tolerance > 0) {
    summary.termination = Termination::kMaxIterations;
    summary.message =
        fmt::format("Reached {} outer iterations before the objective settled.", outer);
  } else {
    // A fixed schedule ends on its iteration count, not on a tolerance: that
    // is kMaxIterations, whatever the answer's quality (Ceres' NO_CONVERGENCE).
    summary.termination = Termination::kMaxIterations;
    summary.message = fmt::format(
        "Ran the {} outer iterations of the schedule (no objective tolerance set).", outer);
  }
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

  Status Compute(const PoissonOperator& op, std::span<const LeastSquaresSystem> systems) override {
    op_ = &op;
    systems_ = systems;
    l2_.clear();
    l2_.resize(systems.size());
    std::vector<Status> statuses(systems.size());
    internal::ForEachChannel(systems.size(), [&](size_t c) {
      double d = 0, gx = 0, gy = 0, gt = 0;
      SolverOptions l2 = options_;
      l2.cg.preconditioner = PreconditionerType::kDct;
      l2.solver = UniformWeights(op, systems[c], &d, &gx, &gy, &gt) ? "dct" : "cg";
      statuses[c] = Solver::Create(l2, &l2_[c]);
      if (statuses[c].ok()) statuses[c] = l2_[c]->Compute(op, systems.subspan(c, 1));
    });
    for (const Status& s : statuses) TGPT_RETURN_IF_ERROR(s);
    return irls_.Compute(op, systems);
  }

  std::vector<SolverSummary> Solve(std::span<std::vector<float>> x) override {
    std::vector<SolverSummary> l2(x.size());
    internal::ForEachChannel(x.size(),
                             [&](size_t c) { l2[c] = l2_[c]->Solve(x.subspan(c, 1))[0]; });
    double l2_seconds = 0;
    for (const SolverSummary& s : l2) {
      if (s.termination == Termination::kFailure) return std::vector<SolverSummary>(x.size(), s);
      l2_seconds = std::max(l2_seconds, s.seconds);
    }
    SolverSummary summary = irls_.Solve(x);
    summary.seconds += l2_seconds;
    summary.message += fmt::format(" Started from the L2 answer ({}).", l2[0].solver);
    return std::vector<SolverSummary>(x.size(), summary);
  }

 private:
  SolverOptions options_;
  IrlsSolver irls_;
  const PoissonOperator* op_ = nullptr;
  std::span<const LeastSquaresSystem> systems_;
  std::vector<std::unique_ptr<Solver>> l2_;
};

}  // namespace

std::unique_ptr<Solver> NewIrlsSolver(const SolverOptions& options) {
  return std::make_unique<IrlsMethod>(options);
}

}  // namespace tgpt
