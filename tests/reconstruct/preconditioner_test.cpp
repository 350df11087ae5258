// Every preconditioner is what CG needs: z = M^{-1} r symmetric and positive
// definite on weighted temporal problems, and the diagonal ones exactly
// diag(N)^{-1} (or I) against the rows of A read one by one.
#include "reconstruct/preconditioner.h"

#include <gtest/gtest.h>

#include <random>

#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

using testing::DotD;
using testing::RandomVector;

// A weighted temporal problem with sub-pixel motion, its operator and the
// system of its channel 0.
class PreconditionerTest : public ::testing::Test {
 protected:
  PreconditionerTest() : problem_(Problem()), op_(problem_) {
    BuildSystem(problem_, 0, op_, &system_);
  }
  static ScreenedPoissonProblem Problem() {
    ScreenedPoissonProblem p = testing::RandomProblem(13, 9, 4);
    testing::AddTemporal(&p, 3, 8, 1.5);
    testing::AddRandomWeights(&p, 6);
    return p;
  }
  const ScreenedPoissonProblem problem_;
  const PoissonOperator op_;
  LeastSquaresSystem system_;
};

TEST_F(PreconditionerTest, EveryTypeIsSymmetricPositiveDefinite) {
  const PoissonOperator& op = op_;
  SystemView system = system_;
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
      const double a = DotD(mr, s), b = DotD(r, ms);
      const double scale = std::sqrt(DotD(mr, mr) * DotD(s, s));
      EXPECT_NEAR(a, b, 1e-5 * scale) << PreconditionerName(type) << " seed " << seed;
      EXPECT_GT(DotD(mr, r), 0) << PreconditionerName(type);
    }
  }
}

TEST_F(PreconditionerTest, DiagonalTypesAreTheInverseDiagonalOfTheRows) {
  const PoissonOperator& op = op_;
  SystemView system = system_;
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
    const bool diagonal = type == PreconditionerType::kNone || type == PreconditionerType::kJacobi;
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
