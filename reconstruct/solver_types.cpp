#include "reconstruct/solver_types.h"

#include <fmt/format.h>

namespace tgpt {

const char* TerminationName(Termination t) {
  switch (t) {
    case Termination::kNotRun:
      return "not_run";
    case Termination::kConverged:
      return "converged";
    case Termination::kMaxIterations:
      return "max_iterations";
    case Termination::kFailure:
      return "failure";
  }
  return "unknown";
}

std::string SolverSummary::BriefReport() const {
  std::string s =
      fmt::format("{}: {}, {} iterations", solver, TerminationName(termination), iterations);
  if (inner_iterations > 0) s += fmt::format(" ({} inner)", inner_iterations);
  if (final_residual >= 0)
    s += fmt::format(", residual {:.3g} -> {:.3g}", initial_residual, final_residual);
  if (primal_residual >= 0) {
    s += fmt::format(
        ", primal/dual residual {:.3g}/{:.3g} of their bounds", primal_residual, dual_residual);
  }
  s += fmt::format(", objective {:.6g}, {:.3f} s", objective, seconds);
  if (termination == Termination::kFailure) s += ": " + message;
  return s;
}

}  // namespace tgpt
