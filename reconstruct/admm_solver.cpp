#include "reconstruct/admm_solver.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "io/stopwatch.h"
#include "io/uninitialised.h"
#include "reconstruct/dct_solver.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {

using internal::DeterministicSums;
using internal::kChunk;
using internal::LaneSum;
using internal::ParallelFor;

std::string AdmmOptions::Fingerprint(std::string_view p) const {
  return fmt::format(
             " {0}max_iterations={1} {0}tolerances={2},{3} {0}relaxation={4} {0}rho={5} "
             "{0}balancing={6}",
             p,
             max_iterations,
             abs_tolerance,
             rel_tolerance,
             relaxation,
             rho,
             residual_balancing) +
         x_update.Fingerprint(std::string(p) + "x_update.");
}

Status AdmmOptions::Validate() const {
  if (max_iterations < 1) return Errorf("admm max_iterations {} is not >= 1", max_iterations);
  if (!(abs_tolerance >= 0) || !(rel_tolerance >= 0) || !(abs_tolerance + rel_tolerance > 0)) {
    return Errorf("admm tolerances {} (absolute) and {} (relative) must be >= 0, one of them > 0",
                  abs_tolerance,
                  rel_tolerance);
  }
  if (!(relaxation >= 1 && relaxation < 2)) {
    return Errorf("admm relaxation {} is not in [1, 2)", relaxation);
  }
  if (!(rho >= 0) || !std::isfinite(rho)) return Errorf("admm rho {} is not >= 0", rho);
  return x_update.Validate();
}

namespace {

// The group shrinkage keeps one row's channels on the stack.
constexpr size_t kMaxChannels = 8;
// Rows per block of AdmmMethod::Step.
constexpr int kBlock = 256;

// The second half of AdmmMethod::Step for n rows of one channel: with the
// shrinkage's h, g = h + u and scale, z' = scale g, u' = u + h - z', the
// targets b + (z' - u') / w (b where w = 0), and v = W (z' - z) (v = A x on
// entry), for the dual residual; adds (v - z')^2 to r2 and z'^2 to z2 per
// row, with v = W (A x - b). A function of its own so that the planes can be
// declared unaliased and the loop vectorises (GCC gives up on more than ten
// run-time alias checks).
void UpdateChannel(int n,
                   const float* __restrict b,
                   const float* __restrict w,
                   const float* __restrict g,
                   const float* __restrict h,
                   const float* __restrict scale,
                   float* __restrict v,
                   float* __restrict z,
                   float* __restrict u,
                   float* __restrict t,
                   double* __restrict r2,
                   double* __restrict z2) {
  for (int j = 0; j < n; ++j) {
    const float vj = w[j] * (v[j] - b[j]);
    const float zc = scale[j] * g[j];
    const float uc = u[j] + (h[j] - zc);
    v[j] = w[j] * (zc - z[j]);
    z[j] = zc;
    u[j] = uc;
    // b + (z' - u') / w, and b where w = 0 (w >= 0, a square root), by a
    // division by w or 1 and a product by 1 or 0 rather than a branch, so
    // that the loop vectorises. Where w = 0 the result may differ from b in
    // the sign of a zero; the x-update weights those rows by w^2 = 0, so
    // there it only has to be finite.
    const float exists = float(w[j] > 0);
    t[j] = b[j] + (zc - uc) / (w[j] + (1 - exists)) * exists;
    r2[j] += double(vj - zc) * (vj - zc);
    z2[j] += double(zc) * zc;
  }
}

// The group shrinkage's scale = max(1 - t / ||g||, 0) per row from g2 =
// ||g||^2, and norm = sqrt(v2). 1 - t / max(||g||, t) is exactly 0 where
// ||g|| <= t (t / t = 1, for t > 0), so the loop needs no select and vectorises (with
// -fno-math-errno for the square roots); std::max also keeps the division
// away from zero. Out of line because GCC 12 does not vectorise the loop
// once inlined into Step's lambda ("control flow in loop").
[[gnu::noinline]] void ShrinkScales(int n,
                                    const double* __restrict g2,
                                    const double* __restrict v2,
                                    double t,
                                    float* __restrict scale,
                                    double* __restrict norm) {
  for (int j = 0; j < n; ++j) {
    scale[j] = float(1 - t / std::max(std::sqrt(g2[j]), t));
    norm[j] = std::sqrt(v2[j]);
  }
}

// ADMM as a Solver (the formulas are in admm_solver.h). Every buffer is
// allocated in Compute; an iteration allocates only its inner solvers'
// summary messages.
class AdmmMethod final : public Solver {
 public:
  explicit AdmmMethod(const AdmmOptions& options) : options_(options) {}

  Status Compute(const PoissonOperator& op, std::span<const SystemView> systems) override {
    TGPT_RETURN_IF_ERROR(options_.Validate());
    if (systems.empty() || systems.size() > kMaxChannels) {
      return Errorf("admm: {} channels (1 to {} are supported)", systems.size(), kMaxChannels);
    }
    op_ = &op;
    base_.assign(systems.begin(), systems.end());
    inner_.resize(systems.size());
    const size_t channels = systems.size(), rows = size_t(op.residuals());
    // Every plane is written in full by Solve before it is read, so none is
    // zeroed here (UninitialisedVector). One W per weight group.
    w_of_ = WeightGroups(systems);
    const size_t planes_of_w = *std::max_element(w_of_.begin(), w_of_.end()) + 1;
    for (auto* v : {&w_, &targets_, &v_, &z_, &u_}) {
      v->resize(v == &w_ ? planes_of_w : channels);
      for (UninitialisedVector<float>& plane : *v) plane.resize(rows);
    }
    for (auto* v : {&back_, &q_}) {
      v->resize(channels);
      for (UninitialisedVector<float>& plane : *v) plane.resize(size_t(op.unknowns()));
    }
    uniform_ = true;
    size_t made = 0;
    for (size_t c = 0; c < channels; ++c) {
      if (w_of_[c] < made) continue;  // its group's W is made (groups go in order)
      ++made;
      const float* w2 = systems[c].w2.data();
      float* w = w_[w_of_[c]].data();
      ParallelFor(int64_t(rows), kChunk, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) w[i] = std::sqrt(w2[i]);
      });
      double d = 0, gx = 0, gy = 0, gt = 0;
      uniform_ = uniform_ && UniformWeights(op, systems[c], &d, &gx, &gy, &gt);
    }
    dct_.clear();
    cg_.clear();
    std::vector<Status> statuses(channels);
    if (uniform_) {
      dct_.resize(channels);
      internal::ForEachChannel(channels, [&](size_t c) {
        dct_[c].set_diagnostics(false);
        statuses[c] = dct_[c].Compute(op, systems[c]);
      });
    } else {
      for (size_t c = 0; c < channels; ++c) cg_.emplace_back(options_.x_update);
      // The preconditioner is built once: the x-update's matrix is fixed.
      internal::ForEachChannel(channels,
                               [&](size_t c) { statuses[c] = cg_[c].Compute(op, systems[c]); });
    }
    for (const Status& s : statuses) TGPT_RETURN_IF_ERROR(s);
    return Status::Ok();
  }

  std::vector<SolverSummary> Solve(std::span<std::vector<float>> x) override {
    const Stopwatch stopwatch;
    SolverSummary summary;
    summary.solver = "admm";
    const size_t channels = base_.size();
    const int64_t rows = op_->residuals();
    auto done = [&](Termination t, std::string message) {
      summary.termination = t;
      summary.message = std::move(message);
      summary.seconds = stopwatch.Seconds();
      return std::vector<SolverSummary>(channels, summary);
    };
    // The exact L2 answer (targets b), then z = W (A x - b), u = 0.
    if (!XUpdate(x, /*from_b=*/true, &summary)) {
      return done(Termination::kFailure, summary.message);
    }
    for (size_t c = 0; c < channels; ++c) op_->Apply(x[c].data(), v_[c].data());
    const std::array<double, 3> start = Start();
    double objective = start[0];
    const auto existing = int64_t(start[1]);
    const double data_norm = start[2];
    summary.initial_objective = objective;
    // An L2 answer that fits the weighted data to float rounding (consistent
    // data) is the L1 answer too.
    if (!(objective > 1e-6 * data_norm) || existing == 0) {
      summary.iterations = 0;
      summary.objective = objective;
      summary.primal_residual = summary.dual_residual = 0;
      return done(Termination::kConverged, "The L2 answer fits every row: it is the L1 answer.");
    }
    double rho = options_.rho > 0 ? options_.rho : double(existing) / objective;
    const double sqrt_m = std::sqrt(double(existing) * double(channels));
    const double sqrt_n = std::sqrt(double(op_->unknowns()) * double(channels));
    double primal = 0, dual = 0, eps_pri = 0, eps_dual = 0;
    // The first x-update's targets (z = v, u = 0), and q = A^T W z.
    SetTargets();
    InitialQ();
    int k = 0;
    for (; k < options_.max_iterations; ++k) {
      if (!XUpdate(x, /*from_b=*/false, &summary)) {
        return done(Termination::kFailure, summary.message);
      }
      for (size_t c = 0; c < channels; ++c) op_->Apply(x[c].data(), v_[c].data());
      const std::array<double, 4> sums = Step(rho);
      objective = sums[3];
      primal = std::sqrt(sums[0]);
      // s = rho A^T W (z' - z), and ||rho A^T W z'|| for the dual bound
      // (see admm_solver.h); v holds W (z' - z) now.
      const std::array<double, 2> q = TransposeNorms();
      dual = rho * std::sqrt(q[0]);
      eps_pri = sqrt_m * options_.abs_tolerance +
                options_.rel_tolerance * std::sqrt(std::max(sums[1], sums[2]));
      eps_dual = sqrt_n * options_.abs_tolerance + options_.rel_tolerance * rho * std::sqrt(q[1]);
      if (!std::isfinite(objective) || !std::isfinite(primal) || !std::isfinite(dual)) {
        summary.iterations = k + 1;
        return done(Termination::kFailure, "ADMM produced non-finite values.");
      }
      if (primal <= eps_pri && dual <= eps_dual) {
        ++k;
        break;
      }
      // Residual balancing (Boyd et al. 3.4.1) on the residuals relative to
      // their bounds, which, unlike ||r|| against ||s||, does not depend on
      // the data's scale (s carries a factor rho); u is scaled by 1 / rho,
      // and the targets that Step made from it are made again.
      if (options_.residual_balancing) {
        const double rel_primal = primal / eps_pri, rel_dual = dual / eps_dual;
        double factor = 1;
        if (rel_primal > 10 * rel_dual) factor = 2;
        if (rel_dual > 10 * rel_primal) factor = 0.5;
        if (factor != 1) {
          rho *= factor;
          const float scale = float(1 / factor);
          for (auto& u : u_) {
            float* up = u.data();
            ParallelFor(rows, kChunk, [&](int64_t b, int64_t e) {
              for (int64_t i = b; i < e; ++i) up[i] *= scale;
            });
          }
          SetTargets();
        }
      }
    }
    for (size_t c = 0; c < channels; ++c) {
      if (!internal::AllFinite(x[c].data(), op_->unknowns())) {
        return done(Termination::kFailure, "ADMM produced non-finite values.");
      }
    }
    summary.iterations = k;
    summary.objective = objective;
    summary.primal_residual = eps_pri > 0 ? primal / eps_pri : 0;
    summary.dual_residual = eps_dual > 0 ? dual / eps_dual : 0;
    const bool converged = primal <= eps_pri && dual <= eps_dual;
    const std::string state = fmt::format(
        "primal residual {:.3g} (bound {:.3g}), dual {:.3g} (bound {:.3g}), rho {:.3g}; x-updates "
        "by {}.",
        primal,
        eps_pri,
        dual,
        eps_dual,
        rho,
        uniform_ ? "exact DCT" : "warm-started cg");
    if (converged) return done(Termination::kConverged, "Converged: " + state);
    return done(Termination::kMaxIterations,
                fmt::format("Reached {} iterations: {}", options_.max_iterations, state));
  }

 private:
  // Channel c's w = sqrt(w2).
  const float* W(size_t c) const { return w_[w_of_[c]].data(); }

  // targets_ = b + (z - u) / w on the rows that exist.
  void SetTargets() {
    const int64_t rows = op_->residuals();
    for (size_t c = 0; c < base_.size(); ++c) {
      const float* b = base_[c].b.data();
      const float* w = W(c);
      const float* z = z_[c].data();
      const float* u = u_[c].data();
      float* t = targets_[c].data();
      ParallelFor(rows, kChunk, [&](int64_t s, int64_t e) {
        for (int64_t i = s; i < e; ++i) t[i] = w[i] > 0 ? b[i] + (z[i] - u[i]) / w[i] : b[i];
      });
    }
  }

  // x = the L2 answer for targets_ (for b with from_b), each channel from
  // its own solver.
  bool XUpdate(std::span<std::vector<float>> x, bool from_b, SolverSummary* summary) {
    const size_t channels = base_.size();
    internal::ForEachChannel(channels, [&](size_t c) {
      const SystemView sub = from_b ? base_[c] : SystemView(targets_[c], base_[c].w2);
      inner_[c] = uniform_ ? dct_[c].Solve(sub, x[c].data()) : cg_[c].Solve(sub, x[c].data());
    });
    for (const SolverSummary& s : inner_) {
      summary->inner_iterations += std::max(s.iterations, 0);
      if (s.termination == Termination::kFailure) {
        summary->message = "x-update failed: " + s.message;
        return false;
      }
    }
    return true;
  }

  // Solve's start, one pass over the rows with v = A x (the L2 answer's)
  // on entry: v = W (A x - b), z = v and u = 0. Returns the objective
  // sum_i ||v_i||_2, the rows that exist (w > 0; the channels share the
  // rows) and the weighted data's own size sum_i ||W b_i||_2. In blocks, a
  // channel at a time, as in Step.
  std::array<double, 3> Start() {
    const size_t channels = base_.size();
    return DeterministicSums<3>(op_->residuals(), [&](int64_t begin, int64_t end) {
      double objective = 0, existing = 0, data_norm = 0;
      for (int64_t start = begin; start < end; start += kBlock) {
        const int n = int(std::min<int64_t>(kBlock, end - start));
        double v2[kBlock] = {}, b2[kBlock] = {};
        for (size_t c = 0; c < channels; ++c) {
          const float* b = base_[c].b.data() + start;
          const float* w = W(c) + start;
          float* v = v_[c].data() + start;
          float* z = z_[c].data() + start;
          float* u = u_[c].data() + start;
          for (int j = 0; j < n; ++j) {
            const float vj = w[j] * (v[j] - b[j]);
            v[j] = z[j] = vj;
            u[j] = 0;
            v2[j] += double(vj) * vj;
            const double wb = double(w[j]) * b[j];
            b2[j] += wb * wb;
          }
        }
        const float* w0 = W(0) + start;
        for (int j = 0; j < n; ++j) {
          objective += std::sqrt(v2[j]);
          existing += w0[j] > 0;
          data_norm += std::sqrt(b2[j]);
        }
      }
      return std::array<double, 3>{objective, existing, data_norm};
    });
  }

  // One pass over the rows after the x-update, with v = A x on entry
  // (admm_solver.h, fused): v = W (A x - b); h = alpha v + (1 - alpha) z;
  // z' = shrink(h + u, 1 / rho); u += h - z'; the next x-update's targets
  // from z' and u; and v = W (z' - z) on exit, for the dual residual.
  // Returns ||v - z'||^2, ||v||^2, ||z'||^2 and the objective sum_i ||v_i||
  // for the v = W (A x - b) of this x-update, each summed over a block's
  // rows by LaneSum and then block by block (an order fixed by the rows alone).
  //
  // Why in blocks of kBlock rows, a channel at a time: done row by row the
  // pass reads and writes 18 planes at once (six per channel), which glibc
  // maps at the same offset within a page; on the 720p frame of
  // docs/benchmarks.md such a pass took 60 ms on freshly allocated planes
  // and 26 ms on reused ones at other offsets (likely cache-set conflicts
  // or 4K aliasing between the streams; not confirmed with counters). In
  // blocks it takes 26 ms, and 20 with UpdateChannel's loop vectorised.
  std::array<double, 4> Step(double rho) {
    const size_t channels = base_.size();
    const float alpha = float(options_.relaxation), beta = float(1 - options_.relaxation);
    // Kept > 0, as ShrinkScales needs, should balancing ever drive rho to
    // infinity (1 / rho is a positive double for any finite rho).
    const double threshold = std::max(1.0 / rho, std::numeric_limits<double>::min());
    return DeterministicSums<4>(op_->residuals(), [&](int64_t begin, int64_t end) {
      std::array<double, 4> sums{0, 0, 0, 0};
      for (int64_t start = begin; start < end; start += kBlock) {
        const int n = int(std::min<int64_t>(kBlock, end - start));
        float h[kMaxChannels][kBlock], g[kMaxChannels][kBlock], scale[kBlock];
        double g2[kBlock] = {}, v2[kBlock] = {}, r2[kBlock] = {}, z2[kBlock] = {}, norm[kBlock];
        for (size_t c = 0; c < channels; ++c) {
          const float* b = base_[c].b.data() + start;
          const float* w = W(c) + start;
          const float* v = v_[c].data() + start;
          const float* z = z_[c].data() + start;
          const float* u = u_[c].data() + start;
          for (int j = 0; j < n; ++j) {
            const float vj = w[j] * (v[j] - b[j]);
            h[c][j] = alpha * vj + beta * z[j];
            g[c][j] = h[c][j] + u[j];
            g2[j] += double(g[c][j]) * g[c][j];
            v2[j] += double(vj) * vj;
          }
        }
        ShrinkScales(n, g2, v2, threshold, scale, norm);
        for (size_t c = 0; c < channels; ++c) {
          UpdateChannel(n,
                        base_[c].b.data() + start,
                        W(c) + start,
                        g[c],
                        h[c],
                        scale,
                        v_[c].data() + start,
                        z_[c].data() + start,
                        u_[c].data() + start,
                        targets_[c].data() + start,
                        r2,
                        z2);
        }
        sums[0] += LaneSum(0, n, [&](int64_t j) { return r2[j]; });
        sums[1] += LaneSum(0, n, [&](int64_t j) { return v2[j]; });
        sums[2] += LaneSum(0, n, [&](int64_t j) { return z2[j]; });
        sums[3] += LaneSum(0, n, [&](int64_t j) { return norm[j]; });
      }
      return sums;
    });
  }

  // q = A^T W z from z (before the first iteration; v is scratch).
  void InitialQ() {
    for (size_t c = 0; c < base_.size(); ++c) {
      const float* w = W(c);
      const float* z = z_[c].data();
      float* v = v_[c].data();
      ParallelFor(op_->residuals(), kChunk, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) v[i] = w[i] * z[i];
      });
      op_->ApplyTranspose(v, q_[c].data());
    }
  }

  // With v = W (z' - z): d = A^T v per channel; returns sum_c ||d||^2 (the
  // dual residual over rho, squared) and sum_c ||q + d||^2, and keeps
  // q + d as q = A^T W z' for the dual bound. Updating q by the transposed
  // difference keeps one transpose an iteration and the dual residual the
  // transpose of the difference itself (A^T W z' - A^T W z in float would
  // floor it at the rounding of A^T W z).
  std::array<double, 2> TransposeNorms() {
    std::array<double, 2> total{0, 0};
    for (size_t c = 0; c < base_.size(); ++c) {
      op_->ApplyTranspose(v_[c].data(), back_[c].data());
      const float* d = back_[c].data();
      float* q = q_[c].data();
      const std::array<double, 2> part =
          DeterministicSums<2>(op_->unknowns(), [&](int64_t b, int64_t e) {
            double d2 = 0, q2 = 0;
            for (int64_t i = b; i < e; ++i) {
              d2 += double(d[i]) * d[i];
              q[i] += d[i];
              q2 += double(q[i]) * q[i];
            }
            return std::array<double, 2>{d2, q2};
          });
      total[0] += part[0];
      total[1] += part[1];
    }
    return total;
  }

  AdmmOptions options_;
  const PoissonOperator* op_ = nullptr;
  std::vector<SystemView> base_;
  std::vector<UninitialisedVector<float>> targets_;  // the x-update's b, one per channel
  // w = sqrt(w2), one per weight group (w_of_: channel c's); v, z, u as in
  // admm_solver.h; q = A^T W z, kept up to date, and back = A^T W (z' - z)
  // (per channel, unknowns long).
  std::vector<UninitialisedVector<float>> w_, v_, z_, u_, back_, q_;
  std::vector<size_t> w_of_;
  bool uniform_ = true;
  std::vector<DctSolver> dct_;
  std::vector<CgSolver> cg_;
  std::vector<SolverSummary> inner_;  // the x-updates' summaries
};

}  // namespace

std::unique_ptr<Solver> NewAdmmSolver(const SolverOptions& options) {
  return std::make_unique<AdmmMethod>(options.admm);
}

}  // namespace tgpt
