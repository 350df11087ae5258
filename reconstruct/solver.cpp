#include "reconstruct/solver.h"

#include <oneapi/tbb/parallel_for.h>

namespace tgpt {
namespace {

// The one table of solvers: name, help line, capabilities, factory.
constexpr SolverInfo kSolvers[] = {
    {"dct", "exact L2 by DCT (uniform weights)", false, false, true, 14, &NewDctSolver},
    {"cg", "weighted L2 by preconditioned conjugate gradient", true, true, true, 11, &NewCgSolver},
    {"irls", "L1/Lp by iteratively reweighted least squares", true, true, false, 0, &NewIrlsSolver},
    {"ceres", "robust losses with Ceres Solver", true, true, true, 300, &NewCeresSolver},
    {"admm",
     "L1 by ADMM with exact DCT or fixed-matrix cg x-updates",
     true,
     true,
     false,
     0,
     &NewAdmmSolver},
};

}  // namespace

std::span<const SolverInfo> Solvers() { return kSolvers; }

const SolverInfo* FindSolver(std::string_view name) {
  for (const SolverInfo& info : kSolvers) {
    if (info.name == name) return &info;
  }
  return nullptr;
}

std::string SolverNameList() {
  std::string list;
  const size_t n = std::size(kSolvers);
  for (size_t i = 0; i < n; ++i) {
    if (i > 0) list += i + 1 == n ? " or " : ", ";
    list += kSolvers[i].name;
  }
  return list;
}

Status SolverOptions::Validate() const {
  if (FindSolver(solver) == nullptr) {
    return Errorf("solver '{}' is unknown: use {}", solver, SolverNameList());
  }
  // The families the chosen solver uses (irls starts from a cg L2 answer).
  if (solver == "cg" || solver == "irls") TGPT_RETURN_IF_ERROR(cg.Validate());
  if (solver == "irls") TGPT_RETURN_IF_ERROR(irls.Validate());
  if (solver == "admm") TGPT_RETURN_IF_ERROR(admm.Validate());
  if (solver == "ceres") TGPT_RETURN_IF_ERROR(ceres.Validate());
  return Status::Ok();
}

Status Solver::Create(const SolverOptions& options, std::unique_ptr<Solver>* solver) {
  TGPT_RETURN_IF_ERROR(options.Validate());
  *solver = FindSolver(options.solver)->create(options);
  return Status::Ok();
}

Status MakeSolverOptions(const SolverSettings& s, SolverOptions* out) {
  SolverOptions o;
  if (FindSolver(s.solver) == nullptr) {
    return Errorf("--solver '{}': use {}", s.solver, SolverNameList());
  }
  o.solver = s.solver;
  const bool irls = s.solver == "irls";
  const bool ceres = s.solver == "ceres";
  if (!s.preset.empty() && !irls) return Status::Error("--preset applies to --solver irls only");
  const std::string preset = s.preset.empty() ? "default" : s.preset;
  if (!IrlsPreset(preset, &o.irls)) {
    std::string names;
    for (const std::string& n : IrlsPresetNames()) names += (names.empty() ? "" : ", ") + n;
    return Errorf("--preset '{}': unknown preset (use {})", s.preset, names);
  }
  if (!s.preconditioner.empty()) {
    PreconditionerType pc;
    if (!ParsePreconditioner(s.preconditioner, &pc)) {
      return Errorf("--preconditioner '{}': use none, jacobi, dct or multigrid", s.preconditioner);
    }
    o.admm.x_update.preconditioner = pc;
    o.cg.preconditioner = pc;
    o.irls.preconditioner = pc;
  }
  if (!s.loss.empty()) {
    if (!ceres) return Status::Error("--loss applies to --solver ceres only");
    TGPT_RETURN_IF_ERROR(ParseCeresLoss(s.loss, &o.ceres));
  }
  if (!s.linear_solver.empty() && !ceres) {
    return Status::Error("--linear-solver applies to --solver ceres only");
  }
  if (!s.linear_solver.empty() &&
      !ParseCeresLinearSolver(s.linear_solver, &o.ceres.linear_solver)) {
    return Errorf("--linear-solver '{}': use cgnr or sparse_normal_cholesky", s.linear_solver);
  }
  if (s.p) {
    if (!irls) return Status::Error("--p applies to --solver irls only");
    o.irls.p = *s.p;
  }
  if (s.tolerance) {
    o.admm.rel_tolerance = *s.tolerance;
    o.cg.tolerance = *s.tolerance;
    o.irls.inner_tolerance = *s.tolerance;
    o.ceres.function_tolerance = *s.tolerance;
  }
  if (s.max_iterations) SetMaxIterations(*s.max_iterations, &o);
  TGPT_RETURN_IF_ERROR(o.Validate());
  *out = std::move(o);
  return Status::Ok();
}

void SetMaxIterations(int n, SolverOptions* o) {
  o->admm.max_iterations = n;
  o->cg.max_iterations = n;
  o->irls.outer_iterations = n;
  o->ceres.max_iterations = n;
}

namespace internal {

void ForEachChannel(size_t channels, const std::function<void(size_t)>& f) {
  tbb::parallel_for(size_t(0), channels, [&](size_t c) { f(c); });
}

}  // namespace internal
}  // namespace tgpt
