#include "reconstruct/ceres_solver.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <cmath>
#include <memory>

#include "io/stopwatch.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {
namespace {

// One row of A as a residual: s (sum_j a_j x_j - b), with up to 5 unknowns.
class LinearRowCost final : public ceres::CostFunction {
 public:
  LinearRowCost(int count, const std::array<float, 5>& coeffs, double scale, double target)
      : count_(count), scale_(scale), target_(target) {
    for (int j = 0; j < count; ++j) coeffs_[j] = coeffs[j];
    set_num_residuals(1);
    for (int j = 0; j < count; ++j) mutable_parameter_block_sizes()->push_back(1);
  }

  bool Evaluate(double const* const* parameters,
                double* residuals,
                double** jacobians) const override {
    double v = -target_;
    for (int j = 0; j < count_; ++j) v += coeffs_[j] * parameters[j][0];
    residuals[0] = scale_ * v;
    if (jacobians != nullptr) {
      for (int j = 0; j < count_; ++j) {
        if (jacobians[j] != nullptr) jacobians[j][0] = scale_ * coeffs_[j];
      }
    }
    return true;
  }

 private:
  int count_;
  double coeffs_[5] = {0, 0, 0, 0, 0};
  double scale_;
  double target_;
};

std::unique_ptr<ceres::LossFunction> MakeLoss(const CeresOptions& o) {
  const double a = o.loss_scale;
  switch (o.loss) {
    case CeresLoss::kSquared:
      return nullptr;
    case CeresLoss::kHuber:
      return std::make_unique<ceres::HuberLoss>(a);
    case CeresLoss::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(a);
    case CeresLoss::kSoftL1:
      return std::make_unique<ceres::SoftLOneLoss>(a);
    case CeresLoss::kArctan:
      return std::make_unique<ceres::ArctanLoss>(a);
    case CeresLoss::kTukey:
      return std::make_unique<ceres::TukeyLoss>(a);
  }
  return nullptr;
}

}  // namespace

const char* CeresLossName(CeresLoss loss) {
  switch (loss) {
    case CeresLoss::kSquared:
      return "squared";
    case CeresLoss::kHuber:
      return "huber";
    case CeresLoss::kCauchy:
      return "cauchy";
    case CeresLoss::kSoftL1:
      return "soft_l1";
    case CeresLoss::kArctan:
      return "arctan";
    case CeresLoss::kTukey:
      return "tukey";
  }
  return "unknown";
}

const char* CeresLinearSolverName(CeresLinearSolver solver) {
  return solver == CeresLinearSolver::kCgnr ? "cgnr" : "sparse_normal_cholesky";
}

Status ParseCeresLoss(const std::string& text, CeresOptions* options) {
  const size_t colon = text.find(':');
  const std::string name = text.substr(0, colon);
  bool found = false;
  for (CeresLoss l : {CeresLoss::kSquared,
                      CeresLoss::kHuber,
                      CeresLoss::kCauchy,
                      CeresLoss::kSoftL1,
                      CeresLoss::kArctan,
                      CeresLoss::kTukey}) {
    if (name == CeresLossName(l)) {
      options->loss = l;
      found = true;
    }
  }
  if (!found) {
    return Errorf(
        "--loss '{}': unknown loss (use squared, huber, cauchy, soft_l1, arctan or tukey, "
        "with an optional :scale)",
        text);
  }
  if (colon != std::string::npos) {
    const std::string scale = text.substr(colon + 1);
    char* end = nullptr;
    const double v = std::strtod(scale.c_str(), &end);
    if (scale.empty() || end != scale.c_str() + scale.size() || !(v > 0) || !std::isfinite(v)) {
      return Errorf("--loss '{}': the scale must be a positive number", text);
    }
    options->loss_scale = v;
  }
  return Status::Ok();
}

bool ParseCeresLinearSolver(const std::string& name, CeresLinearSolver* solver) {
  for (CeresLinearSolver s : {CeresLinearSolver::kCgnr, CeresLinearSolver::kSparseNormalCholesky}) {
    if (name == CeresLinearSolverName(s)) {
      *solver = s;
      return true;
    }
  }
  return false;
}

std::string CeresOptions::Fingerprint(std::string_view p) const {
  return fmt::format(
      " {0}loss={1}:{2} {0}linear_solver={3} {0}max_iterations={4} {0}tolerances={5},{6},{7}",
      p,
      CeresLossName(loss),
      loss_scale,
      CeresLinearSolverName(linear_solver),
      max_iterations,
      function_tolerance,
      gradient_tolerance,
      parameter_tolerance);
}

Status CeresOptions::Validate() const {
  if (!(loss_scale > 0) || !std::isfinite(loss_scale)) {
    return Errorf("ceres loss scale {} is not > 0", loss_scale);
  }
  if (max_iterations < 1) return Status::Error("ceres max_iterations must be >= 1");
  return Status::Ok();
}

Status CeresSolver::Compute(const PoissonOperator& op, SystemView) {
  TGPT_RETURN_IF_ERROR(options_.Validate());
  op_ = &op;
  return Status::Ok();
}

namespace {

// One residual block per row of A with a positive weight, on the
// parameters x (one block of size 1 per unknown, added first):
// r = sqrt(w2) (a . x - b) under `loss`.
void AddRows(const PoissonOperator& op,
             SystemView system,
             ceres::LossFunction* loss,
             std::vector<double>* x,
             ceres::Problem* problem) {
  for (double& xi : *x) problem->AddParameterBlock(&xi, 1);
  std::array<int64_t, 5> cols;
  std::array<float, 5> coeffs;
  std::vector<double*> blocks;
  blocks.reserve(5);
  for (int64_t row = 0; row < op.residuals(); ++row) {
    const float w2 = system.w2[size_t(row)];
    if (!(w2 > 0)) continue;
    const int count = op.RowEntries(row, &cols, &coeffs);
    if (count == 0) continue;
    blocks.clear();
    for (int j = 0; j < count; ++j) blocks.push_back(&(*x)[size_t(cols[j])]);
    problem->AddResidualBlock(
        new LinearRowCost(count, coeffs, std::sqrt(double(w2)), system.b[size_t(row)]),
        loss,
        blocks);
  }
}

// Ceres' options for `o`: its linear solver and tolerances, silent, on one
// thread.
ceres::Solver::Options SolverOptionsOf(const CeresOptions& o) {
  ceres::Solver::Options options;
  options.linear_solver_type =
      o.linear_solver == CeresLinearSolver::kCgnr ? ceres::CGNR : ceres::SPARSE_NORMAL_CHOLESKY;
  options.max_num_iterations = o.max_iterations;
  options.function_tolerance = o.function_tolerance;
  options.gradient_tolerance = o.gradient_tolerance;
  options.parameter_tolerance = o.parameter_tolerance;
  options.num_threads = 1;  // channels run in parallel; one thread keeps Ceres deterministic
  options.logging_type = ceres::SILENT;
  options.minimizer_progress_to_stdout = false;
  return options;
}

// Ceres' termination as tgpt's: anything but CONVERGENCE and NO_CONVERGENCE
// is a failure (tgpt sets no callback that could end in USER_SUCCESS).
Termination TerminationOf(ceres::TerminationType type) {
  switch (type) {
    case ceres::CONVERGENCE:
      return Termination::kConverged;
    case ceres::NO_CONVERGENCE:
      return Termination::kMaxIterations;
    default:
      return Termination::kFailure;
  }
}

}  // namespace

SolverSummary CeresSolver::Solve(SystemView system, float* x_out) {
  const Stopwatch stopwatch;
  SolverSummary summary;
  summary.solver = "ceres";
  const int64_t n = op_->unknowns();
  std::vector<double> x(x_out, x_out + n);

  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.enable_fast_removal = false;
  ceres::Problem problem(problem_options);
  std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options_);
  AddRows(*op_, system, loss.get(), &x, &problem);

  const ceres::Solver::Options options = SolverOptionsOf(options_);
  std::string error;
  if (!options.IsValid(&error)) {
    summary.termination = Termination::kFailure;
    summary.message = "Ceres options: " + error;
    return summary;
  }
  ceres::Solver::Summary ceres_summary;
  ceres::Solve(options, &problem, &ceres_summary);

  summary.iterations = int(ceres_summary.iterations.size()) - 1;
  summary.inner_iterations = ceres_summary.num_linear_solves;
  summary.initial_objective = ceres_summary.initial_cost;
  summary.objective = ceres_summary.final_cost;
  summary.message = ceres_summary.message;
  summary.full_report = ceres_summary.FullReport();
  summary.termination = TerminationOf(ceres_summary.termination_type);
  for (int64_t i = 0; i < n; ++i) x_out[i] = float(x[size_t(i)]);
  if (!internal::AllFinite(x_out, n)) {
    summary.termination = Termination::kFailure;
    summary.message = "Ceres produced non-finite values.";
  }
  summary.seconds = stopwatch.Seconds();
  return summary;
}

}  // namespace tgpt

namespace tgpt {

std::unique_ptr<Solver> NewCeresSolver(const SolverOptions& options) {
  return std::make_unique<internal::PerChannelSolver<CeresSolver>>(
      [ceres = options.ceres] { return CeresSolver(ceres); });
}

}  // namespace tgpt
