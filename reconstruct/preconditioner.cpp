#include "reconstruct/preconditioner.h"

#include "reconstruct/dct_solver.h"
#include "reconstruct/multigrid.h"
#include "reconstruct/parallel.h"

namespace tgpt {

const char* PreconditionerName(PreconditionerType type) {
  switch (type) {
    case PreconditionerType::kNone:
      return "none";
    case PreconditionerType::kJacobi:
      return "jacobi";
    case PreconditionerType::kDct:
      return "dct";
    case PreconditionerType::kMultigrid:
      return "multigrid";
  }
  return "unknown";
}

std::vector<PreconditionerType> AllPreconditioners() {
  return {PreconditionerType::kNone,
          PreconditionerType::kJacobi,
          PreconditionerType::kDct,
          PreconditionerType::kMultigrid};
}

bool ParsePreconditioner(const std::string& name, PreconditionerType* type) {
  for (PreconditionerType t : AllPreconditioners()) {
    if (name == PreconditionerName(t)) {
      *type = t;
      return true;
    }
  }
  return false;
}

namespace {

// M = diag(N) (Jacobi), or M = I: both diagonal, so CG fuses them.
class DiagonalPreconditioner final : public Preconditioner {
 public:
  explicit DiagonalPreconditioner(bool jacobi) : jacobi_(jacobi) {}
  PreconditionerType type() const override {
    return jacobi_ ? PreconditionerType::kJacobi : PreconditionerType::kNone;
  }
  Status Compute(const PoissonOperator& op, SystemView system) override {
    const size_t n = size_t(op.unknowns());
    if (!jacobi_) {
      inv_diag_.assign(n, 1.0f);
      return Status::Ok();
    }
    inv_diag_.resize(n);
    op.NormalDiagonal(system.w2.data(), inv_diag_.data());
    // A zero diagonal is an unknown no row touches; leave it alone (M = 1 there).
    for (float& d : inv_diag_) d = d > 0 ? 1.0f / d : 1.0f;
    return Status::Ok();
  }
  void Apply(const float* r, float* z) override {
    const float* d = inv_diag_.data();
    internal::ParallelFor(int64_t(inv_diag_.size()), internal::kChunk, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) z[i] = d[i] * r[i];
    });
  }
  const float* inverse_diagonal() const override { return inv_diag_.data(); }

 private:
  bool jacobi_;
  std::vector<float> inv_diag_;
};

// M = the uniform-weight normal matrix with each block's mean weight, whose
// inverse the DCT applies exactly (Bhat et al. 2008).
class DctPreconditioner final : public Preconditioner {
 public:
  PreconditionerType type() const override { return PreconditionerType::kDct; }
  Status Compute(const PoissonOperator& op, SystemView system) override {
    // The mean weight of each block over the rows that exist. Temporal rows
    // act on x_k like extra data weight, about twice their mean per frame.
    const int64_t kn = op.unknowns();
    const int w = op.width(), h = op.height();
    double sum[3] = {0, 0, 0};
    int64_t count[3] = {0, 0, 0};
    for (int64_t i = 0; i < kn; ++i) {
      const int xx = int(i % w), yy = int((i / w) % h);
      sum[0] += system.w2[size_t(i)], ++count[0];
      if (xx + 1 < w) sum[1] += system.w2[size_t(kn + i)], ++count[1];
      if (yy + 1 < h) sum[2] += system.w2[size_t(2 * kn + i)], ++count[2];
    }
    double mean[3];
    for (int b = 0; b < 3; ++b) mean[b] = count[b] > 0 ? sum[b] / double(count[b]) : 0.0;
    if (op.has_temporal()) {
      double st = 0;
      for (int64_t i = 0; i < op.temporal_rows(); ++i) st += system.w2[size_t(3 * kn + i)];
      mean[0] += 2.0 * st / double(kn);
    }
    // A zero-weight Laplacian has no inverse; fall back to a scaled identity part.
    if (mean[0] <= 0 && mean[1] <= 0 && mean[2] <= 0) mean[0] = 1.0;
    return dct_.Compute(op, mean[0], mean[1], mean[2]);
  }
  void Apply(const float* r, float* z) override { dct_.ApplyInverse(r, z); }

 private:
  DctSolver dct_;
};

// One V(2,2) cycle of the aggregation multigrid of reconstruct/multigrid.h.
class MultigridCycle final : public Preconditioner {
 public:
  PreconditionerType type() const override { return PreconditionerType::kMultigrid; }
  Status Compute(const PoissonOperator& op, SystemView system) override {
    multigrid_.Compute(op, system.w2.data());
    return Status::Ok();
  }
  void Apply(const float* r, float* z) override { multigrid_.Apply(r, z); }

 private:
  MultigridPreconditioner multigrid_;
};

}  // namespace

std::unique_ptr<Preconditioner> Preconditioner::Create(PreconditionerType type) {
  switch (type) {
    case PreconditionerType::kNone:
      return std::make_unique<DiagonalPreconditioner>(false);
    case PreconditionerType::kJacobi:
      return std::make_unique<DiagonalPreconditioner>(true);
    case PreconditionerType::kDct:
      return std::make_unique<DctPreconditioner>();
    case PreconditionerType::kMultigrid:
      return std::make_unique<MultigridCycle>();
  }
  return nullptr;
}

}  // namespace tgpt
