#include "reconstruct/poisson_operator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "tests/reconstruct/problem_factory.h"

namespace tgpt {
namespace {

using testing::DotD;
using testing::RandomVector;

struct Shape {
  int w, h, frames;
  bool temporal;
  // Motion to half-pixel places, a third of them on the last column or row
  // (the compact block's fraction-1 taps), so that 1-pixel-wide or -high
  // frames keep temporal rows.
  bool on_grid = false;
};

void PrintTo(const Shape& s, std::ostream* os) {
  *os << s.w << "x" << s.h << "x" << s.frames << (s.temporal ? " temporal" : "")
      << (s.on_grid ? " on grid" : "");
}

// Moves every temporal row's sample to a random half-pixel place in the
// frame, a third of them on the last column and a third on the last row.
void PutMotionOnGrid(ScreenedPoissonProblem* p, uint32_t seed) {
  std::mt19937 rng(seed);
  const int w = p->width, h = p->height;
  std::uniform_int_distribution<int> hx(0, 2 * (w - 1)), hy(0, 2 * (h - 1)), third(0, 2);
  for (size_t i = 0; i < p->forward_u.size(); ++i) {
    const int64_t pixel = int64_t(i) % p->pixels_per_frame();
    const int x = int(pixel % w), y = int(pixel / w);
    const int pick = third(rng);
    const double sx = pick == 0 ? w - 1 : hx(rng) / 2.0, sy = pick == 1 ? h - 1 : hy(rng) / 2.0;
    p->forward_u[i] = float(sx - x);
    p->forward_v[i] = float(sy - y);
  }
}

class OperatorTest : public ::testing::TestWithParam<Shape> {
 protected:
  ScreenedPoissonProblem MakeProblem() const {
    const Shape s = GetParam();
    ScreenedPoissonProblem p = testing::RandomProblem(s.w, s.h, 3);
    if (s.temporal) {
      testing::AddTemporal(&p, s.frames, 11, 2.5);
      if (s.on_grid) PutMotionOnGrid(&p, 12);
    }
    return p;
  }
};

TEST_P(OperatorTest, AdjointMatchesApply) {
  const ScreenedPoissonProblem p = MakeProblem();
  const PoissonOperator op(p);
  const std::vector<float> x = RandomVector(op.unknowns(), 1);
  const std::vector<float> y = RandomVector(op.residuals(), 2);
  std::vector<float> ax(size_t(op.residuals())), aty(size_t(op.unknowns()));
  op.Apply(x.data(), ax.data());
  op.ApplyTranspose(y.data(), aty.data());
  const double lhs = DotD(ax, y);
  const double rhs = DotD(x, aty);
  // <Ax, y> = <x, A^T y> up to float rounding of the stored products.
  EXPECT_NEAR(lhs, rhs, 1e-5 * (std::abs(lhs) + std::abs(rhs) + 1.0)) << lhs << " vs " << rhs;
}

TEST_P(OperatorTest, WeightedTransposeIsTheTransposeOfTheProduct) {
  const ScreenedPoissonProblem p = MakeProblem();
  const PoissonOperator op(p);
  if (GetParam().on_grid) {
    EXPECT_GT(op.valid_temporal_rows(), 0);
  }
  const std::vector<float> w2 = RandomVector(op.residuals(), 21),
                           b = RandomVector(op.residuals(), 22);
  std::vector<float> product(w2.size()), a(size_t(op.unknowns())), fused(a.size());
  for (size_t i = 0; i < w2.size(); ++i) product[i] = w2[i] * b[i];
  op.ApplyTranspose(product.data(), a.data());
  op.ApplyWeightedTranspose(w2.data(), b.data(), fused.data());
  EXPECT_EQ(a, fused);
}

TEST_P(OperatorTest, ReduceResidualsVisitsEveryRowOnceWithApplysValue) {
  // Every row once, with the bits of Apply's row, and the sum of f's
  // results equal to a plain double sum of them (to rounding of the order).
  const ScreenedPoissonProblem p = MakeProblem();
  const PoissonOperator op(p);
  const std::vector<float> x = RandomVector(op.unknowns(), 31);
  std::vector<float> ax(size_t(op.residuals()));
  op.Apply(x.data(), ax.data());
  std::vector<float> seen(ax.size(), 0.0f);
  std::vector<int> visits(ax.size(), 0);
  const double sum = op.ReduceResiduals(x.data(), [&](int64_t i, float v) {
    seen[size_t(i)] = v;
    ++visits[size_t(i)];
    return double(v) * double(i % 7);
  });
  EXPECT_EQ(seen, ax);
  EXPECT_EQ(std::count(visits.begin(), visits.end(), 1), int64_t(visits.size()));
  double expected = 0;
  for (size_t i = 0; i < ax.size(); ++i) expected += double(ax[i]) * double(i % 7);
  EXPECT_NEAR(sum, expected, 1e-9 * (1 + std::abs(expected)));
}

TEST_P(OperatorTest, NormalIsTransposeTimesWeightedApply) {
  const ScreenedPoissonProblem p = MakeProblem();
  const PoissonOperator op(p);
  const std::vector<float> x = RandomVector(op.unknowns(), 3);
  std::vector<float> w2 = RandomVector(op.residuals(), 4);
  for (float& v : w2) v = v * v;
  std::vector<float> ax(size_t(op.residuals())), expected(size_t(op.unknowns())),
      got(size_t(op.unknowns()));
  std::vector<float> scratch(size_t(std::max<int64_t>(op.temporal_rows(), 1)));
  op.Apply(x.data(), ax.data());
  for (size_t i = 0; i < ax.size(); ++i) ax[i] *= w2[i];
  op.ApplyTranspose(ax.data(), expected.data());
  op.ApplyNormal(w2.data(), x.data(), got.data(), scratch.data());
  EXPECT_LT(testing::RelativeMaxError(got, expected), 1e-5);
}

// The dense checks run on small shapes only.
class DenseOperatorTest : public OperatorTest {};

TEST_P(DenseOperatorTest, DiagonalAndRowsMatchApply) {
  const ScreenedPoissonProblem p = MakeProblem();
  const PoissonOperator op(p);
  std::vector<float> w2 = RandomVector(op.residuals(), 5);
  for (float& v : w2) v = v * v;
  std::vector<float> diag(size_t(op.unknowns()));
  op.NormalDiagonal(w2.data(), diag.data());
  std::vector<float> e(size_t(op.unknowns()), 0.0f), col(size_t(op.residuals())),
      ne(size_t(op.unknowns()));
  std::vector<float> scratch(size_t(std::max<int64_t>(op.temporal_rows(), 1)));
  // Dense A, column by column, against RowEntries.
  std::vector<std::vector<float>> dense(size_t(op.residuals()),
                                        std::vector<float>(size_t(op.unknowns())));
  for (int64_t j = 0; j < op.unknowns(); ++j) {
    std::fill(e.begin(), e.end(), 0.0f);
    e[size_t(j)] = 1.0f;
    op.Apply(e.data(), col.data());
    for (int64_t r = 0; r < op.residuals(); ++r) dense[size_t(r)][size_t(j)] = col[size_t(r)];
    op.ApplyNormal(w2.data(), e.data(), ne.data(), scratch.data());
    EXPECT_NEAR(ne[size_t(j)], diag[size_t(j)], 1e-4 * (1 + std::abs(diag[size_t(j)])));
  }
  std::array<int64_t, 5> cols;
  std::array<float, 5> coeffs;
  for (int64_t r = 0; r < op.residuals(); ++r) {
    std::vector<float> row(size_t(op.unknowns()), 0.0f);
    const int count = op.RowEntries(r, &cols, &coeffs);
    for (int j = 0; j < count; ++j) row[size_t(cols[j])] += coeffs[j];
    for (int64_t j = 0; j < op.unknowns(); ++j) {
      ASSERT_NEAR(row[size_t(j)], dense[size_t(r)][size_t(j)], 1e-6) << "row " << r << " col " << j;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes,
                         OperatorTest,
                         ::testing::Values(Shape{1, 1, 1, false},
                                           Shape{1, 7, 1, false},
                                           Shape{7, 1, 1, false},
                                           Shape{5, 4, 1, false},
                                           Shape{64, 48, 1, false},
                                           Shape{4, 3, 3, true},
                                           Shape{33, 20, 4, true},
                                           Shape{1, 7, 3, true, true},
                                           Shape{7, 1, 3, true, true},
                                           Shape{1, 1, 2, true, true},
                                           Shape{9, 6, 3, true, true}));

INSTANTIATE_TEST_SUITE_P(SmallShapes,
                         DenseOperatorTest,
                         ::testing::Values(Shape{1, 1, 1, false},
                                           Shape{1, 7, 1, false},
                                           Shape{7, 1, 1, false},
                                           Shape{5, 4, 1, false},
                                           Shape{4, 3, 3, true},
                                           Shape{6, 5, 2, true},
                                           Shape{1, 7, 3, true, true},
                                           Shape{7, 1, 3, true, true},
                                           Shape{1, 1, 2, true, true},
                                           Shape{5, 4, 3, true, true}));

TEST(PoissonOperator, ZeroMotionGivesPlainTemporalDifferences) {
  ScreenedPoissonProblem p = testing::RandomProblem(6, 5, 1);
  testing::AddTemporal(&p, 3, 2, 0.0);
  std::fill(p.dt_valid.begin(), p.dt_valid.end(), 1.0f);
  std::fill(p.forward_u.begin(), p.forward_u.end(), 0.0f);
  std::fill(p.forward_v.begin(), p.forward_v.end(), 0.0f);
  const PoissonOperator op(p);
  const std::vector<float> x = RandomVector(op.unknowns(), 9);
  std::vector<float> r(size_t(op.residuals()));
  op.Apply(x.data(), r.data());
  const int64_t n = op.pixels_per_frame();
  const int64_t dt = op.block_offset(Block::kDt);
  for (int64_t i = 0; i < op.temporal_rows(); ++i) {
    EXPECT_EQ(r[size_t(dt + i)], x[size_t(i + n)] - x[size_t(i)]) << i;
  }
}

TEST(PoissonOperator, OffScreenAndInvalidRowsAreRemoved) {
  ScreenedPoissonProblem p = testing::RandomProblem(4, 4, 1);
  testing::AddTemporal(&p, 2, 2, 0.0);
  std::fill(p.dt_valid.begin(), p.dt_valid.end(), 1.0f);
  std::fill(p.forward_u.begin(), p.forward_u.end(), 0.0f);
  std::fill(p.forward_v.begin(), p.forward_v.end(), 0.0f);
  p.forward_u[3] = 0.5f;    // pixel (3,0) + 0.5 is off screen
  p.dt_valid[5] = 0.0f;     // no correspondence
  p.forward_v[6] = -0.25f;  // pixel (2,1) - 0.25 in y: still inside
  const PoissonOperator op(p);
  LeastSquaresSystem system;
  BuildSystem(p, 0, op, &system);
  const int64_t dt = op.block_offset(Block::kDt);
  EXPECT_EQ(system.w2[size_t(dt + 3)], 0.0f);
  EXPECT_EQ(system.w2[size_t(dt + 5)], 0.0f);
  EXPECT_EQ(system.w2[size_t(dt + 6)], 1.0f);
  EXPECT_FALSE(op.temporal_row_valid(3));
  EXPECT_TRUE(op.temporal_row_valid(6));
  // Border rows of the gradients carry no weight.
  const int64_t dx = op.block_offset(Block::kDx), dy = op.block_offset(Block::kDy);
  EXPECT_EQ(system.w2[size_t(dx + 3)], 0.0f);
  EXPECT_EQ(system.w2[size_t(dx + 2)], 1.0f);
  EXPECT_EQ(system.w2[size_t(dy + 12)], 0.0f);
  EXPECT_FLOAT_EQ(system.w2[0], float(0.2 * 0.2));
}

TEST(PoissonOperator, TemporalRowsSampleAsMotionsWarpDoes) {
  // One bilinear rule (motion/warp.h): the dt row at p is
  // WarpByFlow(X_{k+1}, forward_k)(p) - X_k(p), on the rows that exist,
  // including 1-pixel-wide and -high frames and samples on the last column
  // and row.
  for (const auto& [w, h] : {std::pair{9, 7}, std::pair{1, 6}, std::pair{5, 1}}) {
    ScreenedPoissonProblem p = testing::RandomProblem(w, h, 3);
    testing::AddTemporal(&p, 2, 4, 2.5);
    // A thin frame's motion along its one pixel is 0; some samples lie
    // exactly on the last column and row.
    if (w == 1) std::fill(p.forward_u.begin(), p.forward_u.end(), 0.0f);
    if (h == 1) std::fill(p.forward_v.begin(), p.forward_v.end(), 0.0f);
    for (int64_t i = 0; i < int64_t(w) * h; i += 3) {
      p.forward_u[size_t(i)] = float(w - 1 - int(i % w));
      p.forward_v[size_t(i)] = float(h - 1 - int(i / w));
    }
    const PoissonOperator op(p);
    const std::vector<float> x = RandomVector(op.unknowns(), 5);
    std::vector<float> r(size_t(op.residuals()));
    op.Apply(x.data(), r.data());
    const int64_t n = op.pixels_per_frame();
    MotionField flow{w, h, p.forward_u, p.forward_v};
    std::vector<float> warped(static_cast<size_t>(n));
    std::vector<uint8_t> inside(static_cast<size_t>(n));
    ASSERT_TRUE(WarpByFlow(std::span(x).subspan(size_t(n)), flow, warped, inside).ok());
    const int64_t dt = op.block_offset(Block::kDt);
    int rows = 0;
    for (int64_t i = 0; i < n; ++i) {
      const bool exists = p.dt_valid[size_t(i)] > 0.5f && inside[size_t(i)];
      EXPECT_EQ(op.temporal_row_valid(i), exists) << w << "x" << h << " row " << i;
      if (!exists) continue;
      EXPECT_NEAR(r[size_t(dt + i)], warped[size_t(i)] - x[size_t(i)], 1e-6)
          << w << "x" << h << " row " << i;
      ++rows;
    }
    EXPECT_GT(rows, n / 4) << w << "x" << h;
  }
}

TEST(BilinearTap, TapsStayInsideAndReproduceLinearFunctions) {
  BilinearTap tap;
  ASSERT_TRUE(BilinearTapAt(4.0, 2.0, 5, 3, &tap));  // the last column and row
  EXPECT_EQ(tap.x0, 3);
  EXPECT_EQ(tap.y0, 1);
  EXPECT_EQ(tap.fx, 1.0f);
  EXPECT_EQ(tap.fy, 1.0f);
  ASSERT_TRUE(BilinearTapAt(0.0, 0.5, 1, 3, &tap));  // one pixel wide
  EXPECT_EQ(tap.x0, 0);
  EXPECT_EQ(tap.fx, 0.0f);
  EXPECT_FALSE(BilinearTapAt(4.01, 1.0, 5, 3, &tap));
  EXPECT_FALSE(BilinearTapAt(-0.01, 1.0, 5, 3, &tap));
  EXPECT_FALSE(BilinearTapAt(std::nan(""), 1.0, 5, 3, &tap));
  // f(x, y) = 2 + 3 x - y is reproduced anywhere inside.
  std::vector<float> plane(15);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 5; ++x) plane[size_t(y * 5 + x)] = float(2 + 3 * x - y);
  for (const auto& [x, y] : {std::pair{0.25, 0.5}, std::pair{3.75, 1.9}, std::pair{4.0, 2.0}}) {
    ASSERT_TRUE(BilinearTapAt(x, y, 5, 3, &tap));
    EXPECT_NEAR(SampleBilinear(plane, 5, 3, tap), 2 + 3 * x - y, 1e-5) << x << ", " << y;
  }
}

}  // namespace
}  // namespace tgpt
