#include "reconstruct/cg_solver.h"

#include <fmt/format.h>

#include <cmath>
#include <string>
#include <utility>

#include "io/stopwatch.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {

using internal::DeterministicSum;
using internal::Dot;
using internal::kChunk;
using internal::ParallelFor;

std::string CgOptions::Fingerprint(std::string_view p) const {
  return fmt::format(
      " {0}tolerance={1} {0}max_iterations={2} {0}preconditioner={3} {0}warm_start={4} "
      "{0}correct_level={5}",
      p,
      tolerance,
      max_iterations,
      PreconditionerName(preconditioner),
      warm_start,
      correct_level);
}

Status CgOptions::Validate() const {
  if (!(tolerance > 0 && tolerance < 1)) {
    return Errorf("cg tolerance {} is not in (0, 1)", tolerance);
  }
  if (max_iterations < 1) return Errorf("cg max_iterations {} is not >= 1", max_iterations);
  return Status::Ok();
}

Status CgSolver::Compute(const PoissonOperator& op, SystemView system) {
  TGPT_RETURN_IF_ERROR(options_.Validate());
  op_ = &op;
  const size_t n = size_t(op.unknowns());
  for (std::vector<float>* v : {&rhs_, &r_, &z_, &p_, &q_}) v->resize(n);
  scratch_.resize(size_t(std::max<int64_t>(op.temporal_rows(), 1)));
  // Only the objective needs a residual-sized scratch.
  if (options_.compute_objective) residuals_.resize(size_t(op.residuals()));
  if (!preconditioner_ || preconditioner_->type() != options_.preconditioner) {
    preconditioner_ = Preconditioner::Create(options_.preconditioner);
  }
  return preconditioner_->Compute(op, system);
}

bool CgSolver::CorrectLevel(SystemView system, float* x) {
  const int64_t n = op_->unknowns();
  const int64_t group = op_->has_temporal() ? n : op_->pixels_per_frame();
  const float* wd = system.w2.data();
  const float* c = system.b.data();
  bool changed = false;
  for (int64_t begin = 0; begin < n; begin += group) {
    double num = 0, den = 0;
    for (int64_t i = begin; i < begin + group; ++i) {
      num += double(wd[i]) * (double(c[i]) - x[i]);
      den += wd[i];
    }
    if (!(den > 0)) continue;
    const double shift = num / den;
    if (shift == 0 || !std::isfinite(shift)) continue;
    for (int64_t i = begin; i < begin + group; ++i) x[i] = float(x[i] + shift);
    changed = true;
  }
  return changed;
}

double CgSolver::TrueResidual(SystemView system, const float* x, double rhs_norm) {
  const int64_t n = op_->unknowns();
  op_->ApplyNormal(system.w2.data(), x, q_.data(), scratch_.data());
  float* r = r_.data();
  const float* q = q_.data();
  const float* b = rhs_.data();
  ParallelFor(n, kChunk, [&](int64_t s, int64_t e) {
    for (int64_t i = s; i < e; ++i) r[i] = b[i] - q[i];
  });
  return std::sqrt(Dot(r, r, n)) / rhs_norm;
}

bool CgSolver::Iterate(
    SystemView system, float* x, double rhs_norm, double* rel, int* iterations, double* pq) {
  const int64_t n = op_->unknowns();
  float* r = r_.data();
  float* z = z_.data();
  float* p = p_.data();
  float* q = q_.data();
  // With a diagonal preconditioner (none, jacobi) z = d r is never stored:
  // each iteration is three passes, q = N p with <p, q>; x, r and the two
  // inner products; p = d r + beta p.
  const float* d = preconditioner_->inverse_diagonal();
  const bool diagonal = d != nullptr;
  double rz = 0;
  if (diagonal) {
    rz = DeterministicSum(n, [&](int64_t s, int64_t e) {
      return internal::LaneSum(s, e, [&](int64_t i) {
        p[i] = d[i] * r[i];
        return double(r[i]) * p[i];
      });
    });
  } else {
    preconditioner_->Apply(r, z);
    ParallelFor(n, kChunk, [&](int64_t s, int64_t e) { std::copy(z + s, z + e, p + s); });
    rz = Dot(r, z, n);
  }
  while (*iterations < options_.max_iterations) {
    if (rz == 0) break;  // r = 0: x is exact (a fixed-count run can get here)
    *pq = op_->ApplyNormal(system.w2.data(), p, q, scratch_.data());
    if (!(*pq > 0) || !std::isfinite(*pq) || !std::isfinite(rz)) return *rel <= options_.tolerance;
    const float a = float(rz / *pq);
    const std::array<double, 2> sums = internal::DeterministicSums<2>(n, [&](int64_t s, int64_t e) {
      return internal::LaneSums<2>(s, e, [&](int64_t i) {
        x[i] += a * p[i];
        r[i] -= a * q[i];
        const double ri = r[i];
        return std::array<double, 2>{ri * ri, diagonal ? ri * ri * d[i] : 0.0};
      });
    });
    ++*iterations;
    *rel = std::sqrt(sums[0]) / rhs_norm;
    if (*rel <= options_.tolerance) break;
    double rz_new = sums[1];
    if (!diagonal) {
      preconditioner_->Apply(r, z);
      rz_new = Dot(r, z, n);
    }
    const float beta = float(rz_new / rz);
    rz = rz_new;
    if (diagonal) {
      ParallelFor(n, kChunk, [&](int64_t s, int64_t e) {
        for (int64_t i = s; i < e; ++i) p[i] = d[i] * r[i] + beta * p[i];
      });
    } else {
      ParallelFor(n, kChunk, [&](int64_t s, int64_t e) {
        for (int64_t i = s; i < e; ++i) p[i] = z[i] + beta * p[i];
      });
    }
  }
  return true;
}

namespace {

// How a run that ended with finite values and relative residual `rel`
// after `iterations` ended: converged, at the iteration limit, or with its
// restarts exhausted at the float floor.
std::pair<Termination, std::string> Verdict(double rel, int iterations, const CgOptions& o) {
  const double tol = o.tolerance;
  if (rel <= tol) {
    return {Termination::kConverged,
            fmt::format("Relative residual {:.3g} <= tolerance {:.3g}.", rel, tol)};
  }
  if (iterations >= o.max_iterations) {
    return {
        Termination::kMaxIterations,
        fmt::format(
            "Reached {} iterations with relative residual {:.3g} > {:.3g}.", iterations, rel, tol)};
  }
  // Restarts exhausted: float storage limits the residual.
  return {Termination::kMaxIterations,
          fmt::format("Stalled at relative residual {:.3g} > tolerance {:.3g}, the float "
                      "precision floor of this problem.",
                      rel,
                      tol)};
}

}  // namespace

bool CgSolver::IterateWithRestarts(
    SystemView system, float* x, double rhs_norm, double* rel, int* iterations, double* pq) {
  constexpr int kMaxRestarts = 4;
  const double tol = options_.tolerance;
  for (int restart = 0;
       restart <= kMaxRestarts && *rel > tol && *iterations < options_.max_iterations;
       ++restart) {
    if (!Iterate(system, x, rhs_norm, rel, iterations, pq)) return false;
    // Verify a claimed convergence against the true residual; at the
    // iteration limit the recursive residual is what is reported.
    if (*rel <= tol) *rel = TrueResidual(system, x, rhs_norm);
  }
  return true;
}

SolverSummary CgSolver::Solve(SystemView system, float* x) {
  const Stopwatch stopwatch;
  SolverSummary summary;
  summary.solver = "cg";
  const int64_t n = op_->unknowns();
  NormalRhs(*op_, system, rhs_.data());
  const double rhs_norm = std::sqrt(Dot(rhs_.data(), rhs_.data(), n));
  if (!options_.warm_start) std::fill(x, x + n, 0.0f);
  auto finish = [&](Termination t, std::string message) {
    summary.termination = t;
    summary.message = std::move(message);
    if (options_.compute_objective)
      summary.objective = L2Objective(*op_, system, x, residuals_.data());
    summary.seconds = stopwatch.Seconds();
    return summary;
  };
  if (!std::isfinite(rhs_norm)) {
    summary.iterations = 0;
    return finish(Termination::kFailure, "The right-hand side is not finite.");
  }
  if (rhs_norm == 0) {
    // N x = 0: x = 0 is the minimum-norm answer.
    std::fill(x, x + n, 0.0f);
    summary.iterations = 0;
    summary.initial_residual = summary.final_residual = 0;
    return finish(Termination::kConverged, "The right-hand side is 0, so x = 0.");
  }
  double rel = TrueResidual(system, x, rhs_norm);
  summary.initial_residual = rel;
  int iterations = 0;
  if (double pq = 0; !IterateWithRestarts(system, x, rhs_norm, &rel, &iterations, &pq)) {
    summary.iterations = iterations;
    summary.final_residual = rel;
    return finish(Termination::kFailure,
                  fmt::format("CG broke down at iteration {}: p^T N p = {}.", iterations, pq));
  }
  // The level: every exact answer satisfies sum_i w_d,i (x_i - C_i) = 0 per
  // independent frame (the gradient and temporal rows of A annihilate
  // constants). As alpha -> 0 this mode's eigenvalue, alpha^2 w_d, vanishes
  // and CG in float cannot resolve it, so it is set directly, as dct does.
  if (options_.correct_level && CorrectLevel(system, x)) rel = TrueResidual(system, x, rhs_norm);
  summary.iterations = iterations;
  summary.final_residual = rel;
  if (!internal::AllFinite(x, n)) {
    return finish(Termination::kFailure, "CG produced non-finite values.");
  }
  auto [termination, message] = Verdict(rel, iterations, options_);
  return finish(termination, std::move(message));
}

std::unique_ptr<Solver> NewCgSolver(const SolverOptions& options) {
  return std::make_unique<internal::PerChannelSolver<CgSolver>>(
      [cg = options.cg] { return CgSolver(cg); });
}

}  // namespace tgpt
