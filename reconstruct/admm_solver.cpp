#include "reconstruct/admm_solver.h"

#include <cmath>

#include "io/stopwatch.h"
#include "reconstruct/dct_solver.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {

using internal::DeterministicSum;
using internal::kChunk;
using internal::ParallelFor;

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
    targets_.resize(channels);  // the targets change, the weights do not
    for (std::vector<float>& t : targets_) t.resize(rows);
    for (auto* v : {&w_, &v_, &z_, &u_}) {
      v->resize(channels);
      for (std::vector<float>& plane : *v) plane.resize(rows);
    }
    back_.resize(channels);
    for (std::vector<float>& plane : back_) plane.resize(size_t(op.unknowns()));
    for (size_t c = 0; c < channels; ++c) {
      const float* w2 = systems[c].w2.data();
      float* w = w_[c].data();
      ParallelFor(int64_t(rows), kChunk, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) w[i] = std::sqrt(w2[i]);
      });
    }
    uniform_ = true;
    for (const SystemView& s : systems) {
      double d = 0, gx = 0, gy = 0, gt = 0;
      uniform_ = uniform_ && UniformWeights(op, s, &d, &gx, &gy, &gt);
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
    for (size_t c = 0; c < channels; ++c) {
      std::copy(base_[c].b.begin(), base_[c].b.end(), targets_[c].begin());
    }
    if (!XUpdate(x, &summary)) return done(Termination::kFailure, summary.message);
    Residuals(x);
    double objective = GroupNorm(v_);
    summary.initial_objective = objective;
    for (size_t c = 0; c < channels; ++c) std::copy(v_[c].begin(), v_[c].end(), z_[c].begin());
    for (auto& u : u_) std::fill(u.begin(), u.end(), 0.0f);
    int64_t existing = 0;
    for (int64_t i = 0; i < rows; ++i) existing += w_[0][size_t(i)] > 0;
    // The weighted data's own size: an L2 answer that fits it to float
    // rounding (consistent data) is the L1 answer too.
    const double data_norm = DeterministicSum(rows, [&](int64_t b, int64_t e) {
      double acc = 0;
      for (int64_t i = b; i < e; ++i) {
        double s2 = 0;
        for (size_t c = 0; c < channels; ++c) {
          const double wb = double(w_[c][size_t(i)]) * base_[c].b[size_t(i)];
          s2 += wb * wb;
        }
        acc += std::sqrt(s2);
      }
      return acc;
    });
    if (!(objective > 1e-6 * data_norm) || existing == 0) {
      summary.iterations = 0;
      summary.objective = objective;
      summary.primal_residual = summary.dual_residual = 0;
      return done(Termination::kConverged, "The L2 answer fits every row: it is the L1 answer.");
    }
    double rho = options_.rho > 0 ? options_.rho : double(existing) / objective;
    const double alpha = options_.relaxation;
    const double sqrt_m = std::sqrt(double(existing) * double(channels));
    const double sqrt_n = std::sqrt(double(op_->unknowns()) * double(channels));
    double primal = 0, dual = 0, eps_pri = 0, eps_dual = 0;
    int k = 0;
    for (; k < options_.max_iterations; ++k) {
      SetTargets();
      if (!XUpdate(x, &summary)) return done(Termination::kFailure, summary.message);
      Residuals(x);
      // h = alpha v + (1 - alpha) z; z' = shrink(h + u, 1 / rho); u += h - z';
      // v is then overwritten by W (z' - z) for the dual residual. Sums:
      // ||v - z'||^2, ||v||^2, ||z'||^2 and the objective sum_i ||v_i||.
      const double threshold = 1.0 / rho;
      const std::array<double, 4> sums = Sum4(rows, [&](int64_t b, int64_t e) {
        std::array<double, 4> acc{0, 0, 0, 0};
        for (int64_t i = b; i < e; ++i) {
          float g[kMaxChannels], h[kMaxChannels];
          double g2 = 0, v2 = 0;
          for (size_t c = 0; c < channels; ++c) {
            const float v = v_[c][size_t(i)];
            h[c] = float(alpha) * v + float(1 - alpha) * z_[c][size_t(i)];
            g[c] = h[c] + u_[c][size_t(i)];
            g2 += double(g[c]) * g[c];
            v2 += double(v) * v;
          }
          const double norm = std::sqrt(g2);
          const float scale = norm > threshold ? float(1 - threshold / norm) : 0.0f;
          for (size_t c = 0; c < channels; ++c) {
            const float z = scale * g[c];
            const float v = v_[c][size_t(i)];
            v_[c][size_t(i)] = w_[c][size_t(i)] * (z - z_[c][size_t(i)]);
            z_[c][size_t(i)] = z;
            u_[c][size_t(i)] += h[c] - z;
            acc[0] += double(v - z) * (v - z);
            acc[2] += double(z) * z;
          }
          acc[1] += v2;
          acc[3] += std::sqrt(v2);
        }
        return acc;
      });
      objective = sums[3];
      primal = std::sqrt(sums[0]);
      dual = rho * std::sqrt(TransposeNorm2(v_));
      // ||rho A^T W z|| for the dual bound (see admm_solver.h).
      for (size_t c = 0; c < channels; ++c) {
        ParallelFor(rows, kChunk, [&](int64_t b, int64_t e) {
          for (int64_t i = b; i < e; ++i) v_[c][size_t(i)] = w_[c][size_t(i)] * z_[c][size_t(i)];
        });
      }
      eps_pri = sqrt_m * options_.abs_tolerance +
                options_.rel_tolerance * std::sqrt(std::max(sums[1], sums[2]));
      eps_dual = sqrt_n * options_.abs_tolerance +
                 options_.rel_tolerance * rho * std::sqrt(TransposeNorm2(v_));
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
      // the data's scale (s carries a factor rho); u is scaled by 1 / rho.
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
  // targets_ = b + (z - u) / w on the rows that exist.
  void SetTargets() {
    const int64_t rows = op_->residuals();
    for (size_t c = 0; c < base_.size(); ++c) {
      const float* b = base_[c].b.data();
      const float* w = w_[c].data();
      const float* z = z_[c].data();
      const float* u = u_[c].data();
      float* t = targets_[c].data();
      ParallelFor(rows, kChunk, [&](int64_t s, int64_t e) {
        for (int64_t i = s; i < e; ++i) t[i] = w[i] > 0 ? b[i] + (z[i] - u[i]) / w[i] : b[i];
      });
    }
  }

  // x = the L2 answer for targets_, each channel from its own solver.
  bool XUpdate(std::span<std::vector<float>> x, SolverSummary* summary) {
    const size_t channels = base_.size();
    internal::ForEachChannel(channels, [&](size_t c) {
      const SystemView sub(targets_[c], base_[c].w2);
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

  // v = W (A x - b).
  void Residuals(std::span<std::vector<float>> x) {
    const int64_t rows = op_->residuals();
    for (size_t c = 0; c < base_.size(); ++c) {
      op_->Apply(x[c].data(), v_[c].data());
      const float* b = base_[c].b.data();
      const float* w = w_[c].data();
      float* v = v_[c].data();
      ParallelFor(rows, kChunk, [&](int64_t s, int64_t e) {
        for (int64_t i = s; i < e; ++i) v[i] = w[i] * (v[i] - b[i]);
      });
    }
  }

  // sum_i ||v_i||_2 over the channels.
  double GroupNorm(const std::vector<std::vector<float>>& v) const {
    return DeterministicSum(op_->residuals(), [&](int64_t b, int64_t e) {
      double acc = 0;
      for (int64_t i = b; i < e; ++i) {
        double s = 0;
        for (const auto& vc : v) s += double(vc[size_t(i)]) * vc[size_t(i)];
        acc += std::sqrt(s);
      }
      return acc;
    });
  }

  // sum_c ||A^T r_c||^2.
  double TransposeNorm2(const std::vector<std::vector<float>>& r) {
    double total = 0;
    for (size_t c = 0; c < r.size(); ++c) {
      op_->ApplyTranspose(r[c].data(), back_[c].data());
      total += internal::Dot(back_[c].data(), back_[c].data(), op_->unknowns());
    }
    return total;
  }

  template <typename F>
  static std::array<double, 4> Sum4(int64_t n, const F& f) {
    using Quad = std::array<double, 4>;
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<int64_t>(0, n, kChunk),
        Quad{0, 0, 0, 0},
        [&](const tbb::blocked_range<int64_t>& r, Quad acc) {
          const Quad part = f(r.begin(), r.end());
          for (int j = 0; j < 4; ++j) acc[size_t(j)] += part[size_t(j)];
          return acc;
        },
        [](Quad a, const Quad& b) {
          for (int j = 0; j < 4; ++j) a[size_t(j)] += b[size_t(j)];
          return a;
        },
        tbb::simple_partitioner());
  }

  AdmmOptions options_;
  const PoissonOperator* op_ = nullptr;
  std::vector<SystemView> base_;
  std::vector<std::vector<float>> targets_;  // the x-update's b, one per channel
  std::vector<std::vector<float>> w_, v_, z_, u_, back_;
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
