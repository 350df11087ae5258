#include "reconstruct/solver.h"

#include <oneapi/tbb/parallel_for.h>

namespace tgpt {
namespace {

// The one table of solvers: name, help line, capabilities, factory.
constexpr SolverInfo kSolvers[] = {
    {.name = "dct",
     .description = "exact L2 by DCT (uniform weights)",
     .handles_weights = false,
     .handles_motion = false,
     .independent_channels = true,
     .channels_in_turn = true,
     .parallel_within_channel = true,
     .tiles = false,
     .preconditioned = false,
     .channel_scratch_floats = 14,
     .channel_scratch_rows = 0,
     .channel_scratch_frame_floats = 6,
     .shared_scratch_rows = 0,
     .weight_scratch_rows = 0,
     .create = &NewDctSolver},
    {.name = "cg",
     .description = "weighted L2 by preconditioned conjugate gradient",
     .handles_weights = true,
     .handles_motion = true,
     .independent_channels = true,
     .channels_in_turn = true,
     .parallel_within_channel = true,
     .tiles = false,
     .preconditioned = true,
     .channel_scratch_floats = 11,
     .channel_scratch_rows = 0,
     .channel_scratch_frame_floats = 6,
     .shared_scratch_rows = 0,
     .weight_scratch_rows = 0,
     .create = &NewCgSolver},
    {.name = "irls",
     .description = "L1/Lp by iteratively reweighted least squares",
     .handles_weights = true,
     .handles_motion = true,
     .independent_channels = false,
     .channels_in_turn = true,
     .parallel_within_channel = true,
     .tiles = false,
     .preconditioned = true,
     .channel_scratch_floats = 7,
     .channel_scratch_rows = 0,
     .channel_scratch_frame_floats = 6,
     .shared_scratch_rows = 1,
     .weight_scratch_rows = 1,
     .create = &NewIrlsSolver},
    {.name = "ceres",
     .description = "robust losses with Ceres Solver",
     .handles_weights = true,
     .handles_motion = true,
     .independent_channels = true,
     .channels_in_turn = true,
     .parallel_within_channel = false,
     .tiles = true,
     .preconditioned = false,
     .channel_scratch_floats = 460,
     .channel_scratch_rows = 0,
     .channel_scratch_frame_floats = 0,
     .shared_scratch_rows = 0,
     .weight_scratch_rows = 0,
     .create = &NewCeresSolver},
    // Per channel: the z, u, v planes and the x-update's targets (4 rows),
    // q = A^T W z, its update and the x-update's cg (13 floats); W is one
    // row for channels that share their weights.
    {.name = "admm",
     .description = "L1 by ADMM with exact DCT or fixed-matrix cg x-updates",
     .handles_weights = true,
     .handles_motion = true,
     .independent_channels = false,
     .channels_in_turn = false,
     .parallel_within_channel = true,
     .tiles = false,
     .preconditioned = true,
     .channel_scratch_floats = 13,
     .channel_scratch_rows = 4,
     .channel_scratch_frame_floats = 6,
     .shared_scratch_rows = 0,
     .weight_scratch_rows = 1,
     .create = &NewAdmmSolver},
    // Per channel: w, y and scratch rows (3 rows); T, the column sums and
    // xb, and the L2 start's cg (14 floats); S is one row for all channels.
    {.name = "pdhg",
     .description = "L1 by primal-dual hybrid gradient (no solve per iteration)",
     .handles_weights = true,
     .handles_motion = true,
     .independent_channels = false,
     .channels_in_turn = false,
     .parallel_within_channel = true,
     .tiles = false,
     .preconditioned = true,
     .channel_scratch_floats = 14,
     .channel_scratch_rows = 3,
     .channel_scratch_frame_floats = 6,
     .shared_scratch_rows = 1,
     .weight_scratch_rows = 0,
     .create = &NewPdhgSolver},
};

}  // namespace

std::span<const SolverInfo> Solvers() { return kSolvers; }

const SolverInfo* FindSolver(std::string_view name) {
  for (const SolverInfo& info : kSolvers) {
    if (info.name == name) return &info;
  }
  return nullptr;
}

std::string SolverNameList(bool SolverInfo::*only) {
  std::vector<std::string_view> names;
  for (const SolverInfo& info : kSolvers) {
    if (only == nullptr || info.*only) names.push_back(info.name);
  }
  std::string list;
  for (size_t i = 0; i < names.size(); ++i) {
    if (i > 0) list += i + 1 == names.size() ? " or " : ", ";
    list += names[i];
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
  if (solver == "pdhg") TGPT_RETURN_IF_ERROR(pdhg.Validate());
  if (solver == "ceres") TGPT_RETURN_IF_ERROR(ceres.Validate());
  return Status::Ok();
}

std::string SolverOptions::Fingerprint() const {
  // The families the chosen solver uses, as Validate checks them.
  std::string text;
  if (solver == "cg" || solver == "irls") text += cg.Fingerprint("cg.");
  if (solver == "irls") text += irls.Fingerprint("irls.");
  if (solver == "ceres") {
    text += ceres.Fingerprint("ceres.");
    if (tile_memory > 0) text += fmt::format(" ceres.tile_memory={}", tile_memory);
  }
  if (solver == "admm") text += admm.Fingerprint("admm.");
  if (solver == "pdhg") text += pdhg.Fingerprint("pdhg.");
  return text;
}

Status Solver::Create(const SolverOptions& options, std::unique_ptr<Solver>* solver) {
  TGPT_RETURN_IF_ERROR(options.Validate());
  *solver = FindSolver(options.solver)->create(options);
  return Status::Ok();
}

Status MakeSolverOptions(const SolverSettings& s, SolverOptions* out) {
  SolverOptions o;
  const SolverInfo* info = FindSolver(s.solver);
  if (info == nullptr) return Errorf("--solver '{}': use {}", s.solver, SolverNameList());
  // A solver-specific option the chosen solver would ignore is refused.
  if (!s.preconditioner.empty() && !info->preconditioned) {
    return Errorf("--preconditioner applies to --solver {} only",
                  SolverNameList(&SolverInfo::preconditioned));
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
    o.pdhg.l2_start.preconditioner = pc;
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
    o.pdhg.tolerance = *s.tolerance;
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
  o->pdhg.max_iterations = n;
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
