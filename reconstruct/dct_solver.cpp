#include "reconstruct/dct_solver.h"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <opencv2/core.hpp>
#include <optional>

#include "io/check.h"
#include "io/stopwatch.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// The orthonormal DCT-II matrix: C[k][n] = s_k cos(pi (n + 1/2) k / N).
cv::Mat DctMatrix(int n) {
  cv::Mat c(n, n, CV_64F);
  for (int k = 0; k < n; ++k) {
    const double s = k == 0 ? std::sqrt(1.0 / n) : std::sqrt(2.0 / n);
    for (int i = 0; i < n; ++i)
      c.at<double>(k, i) = s * std::cos(std::numbers::pi * (i + 0.5) * k / n);
  }
  return c;
}

// Rows [begin, end) of matrix rows, in blocks on oneTBB's threads. Why: one
// cv::dct call runs on one thread, and the preconditioner applies it at
// every cg iteration; each row is the same arithmetic on any thread, so the
// answer does not depend on the thread count.
template <typename F>
void ForRowBlocks(int rows, const F& f) {
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 16),
                    [&](const tbb::blocked_range<int>& r) { f(r.begin(), r.end()); });
}

// The 1D DCT of every row of `m` (DCT_ROWS), in row blocks.
void DctRows(cv::Mat& m, int flags) {
  ForRowBlocks(m.rows, [&](int begin, int end) {
    cv::Mat block = m.rowRange(begin, end);
    cv::dct(block, block, flags | cv::DCT_ROWS);
  });
}

// t = m^T (allocated), in blocks of m's columns.
void Transpose(const cv::Mat& m, cv::Mat* t) {
  t->create(m.cols, m.rows, m.type());
  ForRowBlocks(m.cols, [&](int begin, int end) {
    cv::Mat out = t->rowRange(begin, end);
    cv::transpose(m.colRange(begin, end), out);
  });
}

// Copies a W x H plane into the double matrix `m` (W x H, already allocated), and back.
template <typename T>
void LoadPlane(const T* plane, cv::Mat* m) {
  ForRowBlocks(m->rows, [&](int begin, int end) {
    for (int y = begin; y < end; ++y) {
      double* row = m->ptr<double>(y);
      for (int x = 0; x < m->cols; ++x) row[x] = double(plane[int64_t(y) * m->cols + x]);
    }
  });
}

template <typename T>
void StorePlane(const cv::Mat& m, T* plane) {
  ForRowBlocks(m.rows, [&](int begin, int end) {
    for (int y = begin; y < end; ++y) {
      const double* row = m.ptr<double>(y);
      for (int x = 0; x < m.cols; ++x) plane[int64_t(y) * m.cols + x] = T(row[x]);
    }
  });
}

double RelativeNormalResidual(const PoissonOperator& op,
                              SystemView system,
                              const float* x,
                              std::vector<float>* rhs,
                              std::vector<float>* r,
                              std::vector<float>* scratch) {
  NormalRhs(op, system, rhs->data());
  op.ApplyNormal(system.w2.data(), x, r->data(), scratch->data());
  const int64_t n = op.unknowns();
  double rr = 0, bb = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double d = double((*rhs)[i]) - (*r)[i];
    rr += d * d;
    bb += double((*rhs)[i]) * (*rhs)[i];
  }
  return bb > 0 ? std::sqrt(rr / bb) : std::sqrt(rr);
}

}  // namespace

// The transforms' matrices and scratch.
struct DctScratch {
  cv::Mat frame_matrix;                        // K x K DCT matrix
  cv::Mat work, transposed;                    // double (Solve)
  cv::Mat transposed_float;                    // float (ApplyInverse, SolvePlanes)
  cv::Mat row_matrix, col_matrix;              // W x W and H x H DCT matrices, for odd sizes
  cv::Mat row_matrix_float, col_matrix_float;  // their float copies, made when needed
  cv::Mat gemm_out;
};

DctSolver::DctSolver() : scratch_planes_(std::make_unique<DctScratch>()) {}
DctSolver::~DctSolver() = default;
DctSolver::DctSolver(DctSolver&&) noexcept = default;
DctSolver& DctSolver::operator=(DctSolver&&) noexcept = default;

bool UniformWeights(const PoissonOperator& op,
                    SystemView system,
                    double* data_w2,
                    double* dx_w2,
                    double* dy_w2,
                    double* dt_w2) {
  *dt_w2 = 0;
  if (op.has_temporal()) {
    if (op.moving_temporal_rows() != 0 || op.valid_temporal_rows() != op.temporal_rows())
      return false;
    const float* wt = system.w2.data() + op.block_offset(Block::kDt);
    for (int64_t i = 0; i < op.temporal_rows(); ++i) {
      if (wt[i] != wt[0]) return false;
    }
    *dt_w2 = wt[0];
  }
  const int64_t kn = op.unknowns();
  const int w = op.width(), h = op.height();
  const float* w2 = system.w2.data();
  std::optional<float> d, gx, gy;
  auto same = [](std::optional<float>* ref, float v) {
    if (!*ref) *ref = v;
    return **ref == v;
  };
  for (int64_t i = 0; i < kn; ++i) {
    const int xx = int(i % w), yy = int((i / w) % h);
    if (!same(&d, w2[i])) return false;
    if (xx + 1 < w && !same(&gx, w2[kn + i])) return false;
    if (yy + 1 < h && !same(&gy, w2[2 * kn + i])) return false;
  }
  *data_w2 = d.value_or(0.0f);
  *dx_w2 = gx.value_or(0.0f);
  *dy_w2 = gy.value_or(0.0f);
  return true;
}

Status DctSolver::Compute(const PoissonOperator& op, double data_w2, double dx_w2, double dy_w2) {
  if (!(data_w2 >= 0 && dx_w2 >= 0 && dy_w2 >= 0) || !std::isfinite(data_w2 + dx_w2 + dy_w2)) {
    return Errorf(
        "dct: weights must be finite and >= 0 (data {}, dx {}, dy {})", data_w2, dx_w2, dy_w2);
  }
  op_ = &op;
  data_w2_ = data_w2;
  dx_w2_ = dx_w2;
  dy_w2_ = dy_w2;
  dt_w2_ = 0;
  const int w = op.width(), h = op.height();
  // The eigenvalues are separable: W + H cosines, not W H.
  lx_.resize(size_t(w));
  ly_.resize(size_t(h));
  for (int u = 0; u < w; ++u) {
    lx_[size_t(u)] = dx_w2 * (2.0 - 2.0 * std::cos(std::numbers::pi * u / w));
  }
  for (int v = 0; v < h; ++v) {
    ly_[size_t(v)] = data_w2 + dy_w2 * (2.0 - 2.0 * std::cos(std::numbers::pi * v / h));
  }
  const double largest =
      *std::max_element(lx_.begin(), lx_.end()) + *std::max_element(ly_.begin(), ly_.end());
  // ApplyInverse (the cg preconditioner) divides by at least this: with a
  // tiny data weight the constant mode's eigenvalue alpha^2 would amplify
  // float rounding in the residual by 1/alpha^2. Solve sets that mode from
  // the data instead, so the exact solve is unaffected.
  smallest_inverse_eigen_ = 1e-6 * largest;
  scratch_planes_->row_matrix = (w > 1 && w % 2 == 1) ? DctMatrix(w) : cv::Mat();
  scratch_planes_->col_matrix = (h > 1 && h % 2 == 1) ? DctMatrix(h) : cv::Mat();
  scratch_planes_->row_matrix_float.release();
  scratch_planes_->col_matrix_float.release();
  return Status::Ok();
}

Status DctSolver::Compute(const PoissonOperator& op, SystemView system) {
  double d = 0, gx = 0, gy = 0, gt = 0;
  if (!UniformWeights(op, system, &d, &gx, &gy, &gt)) {
    if (op.has_temporal()) {
      return Errorf(
          "dct: temporal terms with motion, invalid rows or varying weights need another "
          "--solver: {}",
          SolverNameList(&SolverInfo::handles_motion));
    }
    return Errorf(
        "dct: needs uniform weights; where they vary (--weights variance, or frames with and "
        "without gradients) use --solver {}",
        SolverNameList(&SolverInfo::handles_weights));
  }
  TGPT_RETURN_IF_ERROR(Compute(op, d, gx, gy));
  // Solve's buffers; the preconditioner (the other Compute) needs none.
  rhs_.assign(size_t(op.unknowns()), 0.0f);
  if (diagnostics_) AllocateDiagnostics();
  dt_w2_ = gt;
  if (dt_w2_ > 0) {
    scratch_planes_->frame_matrix = DctMatrix(op.frames());
    volume_.assign(size_t(op.unknowns()), 0.0);
  }
  return Status::Ok();
}

namespace {

// The orthonormal 2D DCT-II (or its inverse, DCT-III) in place, as a 1D DCT
// of the rows and one of the columns (through a transpose), each in
// parallel row blocks. cv::dct handles even sizes only; an odd dimension is
// transformed by a product with the DCT matrix, which costs O(n^2) per line
// instead of O(n log n).
void Transform(DctScratch& s, cv::Mat& m, bool inverse) {
  const int flags = inverse ? cv::DCT_INVERSE : 0;
  const int h = m.rows, w = m.cols;
  // The DCT matrices in m's precision (float copies made once).
  const bool single = m.type() == CV_32F;
  auto matrix = [&](const cv::Mat& double_matrix, cv::Mat* float_matrix) -> const cv::Mat& {
    if (!single) return double_matrix;
    if (float_matrix->empty()) double_matrix.convertTo(*float_matrix, CV_32F);
    return *float_matrix;
  };
  cv::Mat& transposed = single ? s.transposed_float : s.transposed;
  if (w > 1) {
    if (w % 2 == 0) {
      DctRows(m, flags);
    } else {
      // rows: y = x C^T forward, x = y C inverse
      cv::gemm(m,
               matrix(s.row_matrix, &s.row_matrix_float),
               1.0,
               cv::noArray(),
               0.0,
               s.gemm_out,
               inverse ? 0 : cv::GEMM_2_T);
      s.gemm_out.copyTo(m);
    }
  }
  if (h > 1) {
    if (h % 2 == 0) {
      Transpose(m, &transposed);
      DctRows(transposed, flags);
      Transpose(transposed, &m);
    } else {
      // columns: Y = C X forward, X = C^T Y inverse
      cv::gemm(matrix(s.col_matrix, &s.col_matrix_float),
               m,
               1.0,
               cv::noArray(),
               0.0,
               s.gemm_out,
               inverse ? cv::GEMM_1_T : 0);
      s.gemm_out.copyTo(m);
    }
  }
}

// Divides DCT mode (u, v) of m (float or double) by its eigenvalue
// ly[v] + lx[u], at least `floor`; modes with eigenvalue 0 become 0.
template <typename T>
void DivideByEigenvalues(const std::vector<double>& lx,
                         const std::vector<double>& ly,
                         double floor,
                         cv::Mat* m) {
  ForRowBlocks(m->rows, [&](int begin, int end) {
    for (int y = begin; y < end; ++y) {
      T* row = m->ptr<T>(y);
      for (int u = 0; u < m->cols; ++u) {
        const double e = ly[size_t(y)] + lx[size_t(u)];
        row[u] = e > 0 ? T(row[u] / std::max(e, floor)) : T(0);
      }
    }
  });
}

}  // namespace

void DctSolver::AllocateDiagnostics() {
  r_.assign(size_t(op_->unknowns()), 0.0f);
  scratch_.assign(size_t(std::max<int64_t>(op_->temporal_rows(), 1)), 0.0f);
  residuals_.assign(size_t(op_->residuals()), 0.0f);
}

void DctSolver::TransformFrames(std::vector<double>* volume, bool inverse) {
  const int k = op_->frames();
  const int64_t n = op_->pixels_per_frame();
  std::vector<double> line(static_cast<size_t>(k)), out(static_cast<size_t>(k));
  for (int64_t i = 0; i < n; ++i) {
    for (int f = 0; f < k; ++f) line[size_t(f)] = (*volume)[size_t(f * n + i)];
    // Forward: y = C x; inverse: x = C^T y.
    for (int r = 0; r < k; ++r) {
      double s = 0;
      for (int c = 0; c < k; ++c) {
        s += (inverse ? scratch_planes_->frame_matrix.at<double>(c, r)
                      : scratch_planes_->frame_matrix.at<double>(r, c)) *
             line[size_t(c)];
      }
      out[size_t(r)] = s;
    }
    for (int f = 0; f < k; ++f) (*volume)[size_t(f * n + i)] = out[size_t(f)];
  }
}

void DctSolver::ApplyInverse(const float* rhs, float* x) {
  // In float, in place in x: a preconditioner need not be exact, and cg
  // stores its vectors in float.
  const int w = op_->width(), h = op_->height();
  const int64_t n = op_->pixels_per_frame();
  for (int k = 0; k < op_->frames(); ++k) {
    float* out = x + k * n;
    if (out != rhs + k * n) std::copy(rhs + k * n, rhs + (k + 1) * n, out);
    cv::Mat m(h, w, CV_32F, out);
    Transform(*scratch_planes_, m, false);
    DivideByEigenvalues<float>(lx_, ly_, smallest_inverse_eigen_, &m);
    Transform(*scratch_planes_, m, true);
  }
}

namespace {

// The DC coefficient of the exact answer is sum(C) / sqrt(N) whatever the
// data weight: the gradient part of the rhs sums to 0, so dividing its
// rounding error by a tiny data weight would only add noise. With coupled
// frames the same holds over the whole volume.
double DcCoefficient(std::span<const float> b, int64_t begin, int64_t end) {
  double s = 0;
  for (int64_t i = begin; i < end; ++i) s += b[size_t(i)];
  return s / std::sqrt(double(end - begin));
}

// A direct solve's verdict: exact, unless it made a NaN or an infinity.
void Conclude(const float* x, int64_t n, const Stopwatch& stopwatch, SolverSummary* summary) {
  const bool finite = internal::AllFinite(x, n);
  summary->termination = finite ? Termination::kConverged : Termination::kFailure;
  summary->message = finite ? "Exact DCT solve." : "The DCT solve produced non-finite values.";
  summary->seconds = stopwatch.Seconds();
}

}  // namespace

void DctSolver::SolveCoupled(std::span<const float> b, float* x) {
  const int w = op_->width(), h = op_->height();
  const int64_t n = op_->pixels_per_frame();
  const int frames = op_->frames();
  for (int k = 0; k < frames; ++k) {
    LoadPlane(rhs_.data() + k * n, &scratch_planes_->work);
    Transform(*scratch_planes_, scratch_planes_->work, false);
    StorePlane(scratch_planes_->work, volume_.data() + k * n);
  }
  TransformFrames(&volume_, false);
  for (int k = 0; k < frames; ++k) {
    const double lt = dt_w2_ * (2.0 - 2.0 * std::cos(std::numbers::pi * k / frames));
    for (int y = 0; y < h; ++y) {
      for (int xx = 0; xx < w; ++xx) {
        double& v = volume_[size_t(k * n + int64_t(y) * w + xx)];
        const double ev = Eigen(xx, y) + lt;
        v = ev > 0 ? v / ev : 0.0;
      }
    }
  }
  volume_[0] = DcCoefficient(b, 0, op_->unknowns());
  TransformFrames(&volume_, true);
  for (int k = 0; k < frames; ++k) {
    LoadPlane(volume_.data() + k * n, &scratch_planes_->work);
    Transform(*scratch_planes_, scratch_planes_->work, true);
    StorePlane(scratch_planes_->work, x + k * n);
  }
}

void DctSolver::SolveFrames(std::span<const float> b, float* x) {
  const int64_t n = op_->pixels_per_frame();
  for (int k = 0; k < op_->frames(); ++k) {
    LoadPlane(rhs_.data() + k * n, &scratch_planes_->work);
    Transform(*scratch_planes_, scratch_planes_->work, false);
    DivideByEigenvalues<double>(lx_, ly_, 0.0, &scratch_planes_->work);
    scratch_planes_->work.at<double>(0, 0) = DcCoefficient(b, k * n, (k + 1) * n);
    Transform(*scratch_planes_, scratch_planes_->work, true);
    StorePlane(scratch_planes_->work, x + k * n);
  }
}

SolverSummary DctSolver::Solve(SystemView system, float* x) {
  const Stopwatch stopwatch;
  SolverSummary summary;
  summary.solver = "dct";
  scratch_planes_->work.create(op_->height(), op_->width(), CV_64F);
  NormalRhs(*op_, system, rhs_.data());
  if (dt_w2_ > 0) {
    SolveCoupled(system.b, x);
  } else {
    SolveFrames(system.b, x);
  }
  summary.iterations = 0;
  if (diagnostics_) {
    if (residuals_.empty()) AllocateDiagnostics();  // turned on after Compute
    summary.initial_residual = 1.0;
    summary.final_residual = RelativeNormalResidual(*op_, system, x, &rhs_, &r_, &scratch_);
    summary.objective = L2Objective(*op_, system, x, residuals_.data());
  }
  Conclude(x, op_->unknowns(), stopwatch, &summary);
  return summary;
}

bool DctSolver::ComputePlanes(const ScreenedPoissonProblem& problem, const PoissonOperator& op) {
  if (op.has_temporal()) return false;
  for (const ChannelTerms& c : problem.channels) {
    if (!c.w_color.empty() || !c.w_gx.empty() || !c.w_gy.empty()) return false;
  }
  if (!Compute(op, problem.alpha * problem.alpha, 1.0, 1.0).ok()) return false;
  // Float transforms carry a relative rounding of about 1e-7 of the largest
  // mode into every mode; the division by the eigenvalues multiplies it by
  // up to largest / smallest. Past 1e3 (alpha below about 0.09 on large
  // frames) the transforms are done in double, so that the answer stays
  // within about 1e-5 of exact whatever alpha is (measured: 1.6e-5 in float
  // at 641 x 359, alpha 1e-6).
  const int w = op.width(), h = op.height();
  const double smallest =
      data_w2_ + std::min(w > 1 ? lx_[1] : kInfinity, h > 1 ? ly_[1] - data_w2_ : kInfinity);
  const double largest = lx_.back() + ly_.back();
  planes_in_double_ = !(largest <= 1e3 * smallest);
  return true;
}

namespace {

// One frame's terms for SolvePlanes: colour C and gradients G_x, G_y, each
// W x H, with uniform weights a, g_x and g_y (squared).
struct PlaneTerms {
  const float* c;
  const float* gx;
  const float* gy;
  int w, h;
  double a, gx_w2, gy_w2;
  // rhs_i = a C_i + g_x (G_x,i-1 - G_x,i) + g_y (G_y,i-W - G_y,i), the
  // gradient rows existing inside the frame only; i = y W + u.
  double Rhs(int64_t i, int u, int y) const {
    double v = a * c[i];
    if (u > 0) v += gx_w2 * gx[i - 1];
    if (u + 1 < w) v -= gx_w2 * gx[i];
    if (y > 0) v += gy_w2 * gy[i - w];
    if (y + 1 < h) v -= gy_w2 * gy[i];
    return v;
  }
};

// The solve's diagnostics for the answer x of one frame: its objective,
// |rhs - N x|^2 and |rhs|^2. With e_x = G_x - D_x x and e_y likewise on the
// rows that exist, rhs - N x = a (C - x) + g_x (e_x,i-1 - e_x,i) +
// g_y (e_y,i-W - e_y,i).
std::array<double, 3> SumPlaneDiagnostics(const PlaneTerms& t, const float* x) {
  const int w = t.w, h = t.h;
  auto ex = [&](int64_t i) { return double(t.gx[i]) - (double(x[i + 1]) - x[i]); };
  auto ey = [&](int64_t i) { return double(t.gy[i]) - (double(x[i + w]) - x[i]); };
  // In blocks of 8 rows (a fixed split: the sums do not depend on the
  // thread count).
  return internal::DeterministicSums<3>(h, 8, [&](int64_t y0, int64_t y1) {
    std::array<double, 3> acc{};
    for (int y = int(y0); y < int(y1); ++y) {
      for (int u = 0; u < w; ++u) {
        const int64_t i = int64_t(y) * w + u;
        const double r_c = double(t.c[i]) - x[i];
        const double rhs = t.Rhs(i, u, y);
        double normal = t.a * r_c;
        acc[0] += t.a * r_c * r_c;
        if (u + 1 < w) {
          const double e = ex(i);
          acc[0] += t.gx_w2 * e * e;
          normal -= t.gx_w2 * e;
        }
        if (u > 0) {
          normal += t.gx_w2 * ex(i - 1);
        }
        if (y + 1 < h) {
          const double e = ey(i);
          acc[0] += t.gy_w2 * e * e;
          normal -= t.gy_w2 * e;
        }
        if (y > 0) {
          normal += t.gy_w2 * ey(i - w);
        }
        acc[1] += normal * normal;
        acc[2] += rhs * rhs;
      }
    }
    return acc;
  });
}

// One frame's answer in m (W x H, continuous, of T): the right-hand side,
// its 2D DCT divided by the eigenvalues, the data's mean (Solve's, summed
// here in DeterministicSum's fixed order), and the inverse DCT.
template <typename T>
void SolvePlaneAs(const PlaneTerms& t,
                  const std::vector<double>& lx,
                  const std::vector<double>& ly,
                  DctScratch& scratch,
                  cv::Mat& m) {
  const int w = t.w;
  const int64_t n = int64_t(t.w) * t.h;
  T* plane = m.ptr<T>(0);
  ForRowBlocks(t.h, [&](int begin, int end) {
    for (int y = begin; y < end; ++y) {
      for (int u = 0; u < w; ++u) plane[int64_t(y) * w + u] = T(t.Rhs(int64_t(y) * w + u, u, y));
    }
  });
  Transform(scratch, m, false);
  DivideByEigenvalues<T>(lx, ly, 0.0, &m);
  const double sum_c = internal::DeterministicSum(n, [&](int64_t begin, int64_t end) {
    double s = 0;
    for (int64_t i = begin; i < end; ++i) s += t.c[i];
    return s;
  });
  m.at<T>(0, 0) = T(sum_c / std::sqrt(double(n)));
  Transform(scratch, m, true);
}

// SolvePlaneAs in m's type: float (in place in x) or double (the work
// plane, for ill-conditioned problems).
void SolvePlane(const PlaneTerms& t,
                const std::vector<double>& lx,
                const std::vector<double>& ly,
                DctScratch& scratch,
                cv::Mat& m) {
  TGPT_CHECK(m.isContinuous() && m.rows == t.h && m.cols == t.w &&
             (m.type() == CV_32FC1 || m.type() == CV_64FC1));
  if (m.depth() == CV_64F) {
    SolvePlaneAs<double>(t, lx, ly, scratch, m);
  } else {
    SolvePlaneAs<float>(t, lx, ly, scratch, m);
  }
}

}  // namespace

SolverSummary DctSolver::SolvePlanes(const ChannelTerms& terms, float* x) {
  const Stopwatch stopwatch;
  SolverSummary summary;
  summary.solver = "dct";
  const int w = op_->width(), h = op_->height();
  const int64_t n = op_->pixels_per_frame();
  std::array<double, 3> diagnostics{};  // objective, |rhs - N x|^2, |rhs|^2
  for (int k = 0; k < op_->frames(); ++k) {
    const PlaneTerms t{terms.color.data() + k * n,
                       terms.gx.data() + k * n,
                       terms.gy.data() + k * n,
                       w,
                       h,
                       data_w2_,
                       dx_w2_,
                       dy_w2_};
    float* xk = x + k * n;
    // In float, in place in x; in double (the work plane) when the problem is so
    // ill-conditioned that float rounding, divided by the smallest
    // eigenvalues, would show (see ComputePlanes).
    if (planes_in_double_) {
      scratch_planes_->work.create(h, w, CV_64F);
      SolvePlane(t, lx_, ly_, *scratch_planes_, scratch_planes_->work);
      StorePlane(scratch_planes_->work, xk);
    } else {
      cv::Mat m(h, w, CV_32F, xk);
      SolvePlane(t, lx_, ly_, *scratch_planes_, m);
    }
    if (!diagnostics_) continue;
    const std::array<double, 3> d = SumPlaneDiagnostics(t, xk);
    for (size_t j = 0; j < 3; ++j) diagnostics[j] += d[j];
  }
  summary.iterations = 0;
  if (diagnostics_) {
    summary.initial_residual = 1.0;
    summary.final_residual =
        diagnostics[2] > 0 ? std::sqrt(diagnostics[1] / diagnostics[2]) : std::sqrt(diagnostics[1]);
    summary.objective = diagnostics[0];
  }
  Conclude(x, op_->unknowns(), stopwatch, &summary);
  return summary;
}

}  // namespace tgpt

namespace tgpt {

std::unique_ptr<Solver> NewDctSolver(const SolverOptions&) {
  return std::make_unique<internal::PerChannelSolver<DctSolver>>([] { return DctSolver(); });
}

}  // namespace tgpt
