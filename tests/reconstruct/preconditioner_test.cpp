// Every preconditioner is what CG needs: z = M^{-1} r symmetric and positive
// definite on weighted temporal problems, and the diagonal ones exactly
// diag(N)^{-1} (or I) against the rows of A read one by one.
#include "reconstruct/preconditioner.h"

#include <gtest/gtest.h>

#include <random>

#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

std::vector<float> RandomVector(int64_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> v(static_cast<size_t>(n));
  for (float& x : v) x = g(rng);
  return v;
}

double Dot(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += double(a[i]) * b[i];
  return s;
}

ScreenedPoissonProblem WeightedTemporalProblem() {
  ScreenedPoissonProblem p = testing::RandomProblem(13, 9, 4);
  testing::AddTemporal(&p, 3, 8, 1.5);
  testing::AddRandomWeights(&p, 6);
  return p;
}

TEST(Preconditioner, EveryTypeIsSymmetricPositiveDefinite) {
  const ScreenedPoissonProblem p = WeightedTemporalProblem();
  const PoissonOperator op(p);
  LeastSquaresSystem system;
  BuildSystem(p, 0, op, &system);
  const int64_t n = op.unknowns();
  for (PreconditionerType type : AllPreconditioners()) {
    std::unique_ptr<Preconditioner> m = Preconditioner::Create(type);
    ASSERT_NE(m, nullptr);
    EXPECT_EQ(m->type(), type);
    ASSERT_TRUE(m->Compute(op, system).ok()) << PreconditionerName(type);
    for (uint32_t seed = 1; seed <= 4; ++seed) {
      const std::vector<float> r = RandomVector(n, seed), s = RandomVector(n, seed + 100);
      std::vector<float> mr(static_cast<size_t>(n)), ms(static_cast<size_t>(n));
      m->Apply(r.data(), mr.data());
      m->Apply(s.data(), ms.data());
      // <M^-1 r, s> = <r, M^-1 s>, to float rounding of the application.
      const double a = Dot(mr, s), b = Dot(r, ms);
      const double scale = std::sqrt(Dot(mr, mr) * Dot(s, s));
      EXPECT_NEAR(a, b, 1e-5 * scale) << PreconditionerName(type) << " seed " << seed;
      EXPECT_GT(Dot(mr, r), 0) << PreconditionerName(type);
    }
  }
}

TEST(Preconditioner, DiagonalTypesAreTheInverseDiagonalOfTheRows) {
  const ScreenedPoissonProblem p = WeightedTemporalProblem();
  const PoissonOperator op(p);
  LeastSquaresSystem system;
  BuildSystem(p, 0, op, &system);
  const int64_t n = op.unknowns();
  // diag(N)_j = sum_i w2_i A_ij^2, from the rows directly.
  std::vector<double> diag(size_t(n), 0.0);
  std::array<int64_t, 5> cols;
  std::array<float, 5> coeffs;
  for (int64_t row = 0; row < op.residuals(); ++row) {
    const int count = op.RowEntries(row, &cols, &coeffs);
    for (int k = 0; k < count; ++k) {
      diag[size_t(cols[k])] += double(system.w2[size_t(row)]) * coeffs[k] * coeffs[k];
    }
  }
  const std::vector<float> r = RandomVector(n, 3);
  for (PreconditionerType type : AllPreconditioners()) {
    std::unique_ptr<Preconditioner> m = Preconditioner::Create(type);
    ASSERT_TRUE(m->Compute(op, system).ok());
    const bool diagonal =
        type == PreconditionerType::kNone || type == PreconditionerType::kJacobi;
    EXPECT_EQ(m->inverse_diagonal() != nullptr, diagonal) << PreconditionerName(type);
    if (!diagonal) continue;
    std::vector<float> z(static_cast<size_t>(n));
    m->Apply(r.data(), z.data());
    for (int64_t j = 0; j < n; ++j) {
      const double expected =
          type == PreconditionerType::kNone ? r[size_t(j)] : r[size_t(j)] / diag[size_t(j)];
      ASSERT_NEAR(z[size_t(j)], expected, 1e-5 * (1 + std::abs(expected))) << j;
      ASSERT_EQ(m->inverse_diagonal()[j] * r[size_t(j)], z[size_t(j)]);
    }
  }
}

TEST(Preconditioner, NamesRoundTrip) {
  for (PreconditionerType type : AllPreconditioners()) {
    PreconditionerType parsed = PreconditionerType::kNone;
    ASSERT_TRUE(ParsePreconditioner(PreconditionerName(type), &parsed));
    EXPECT_EQ(parsed, type);
  }
  PreconditionerType t;
  EXPECT_FALSE(ParsePreconditioner("ilu", &t));
}

}  // namespace
}  // namespace tgpt
