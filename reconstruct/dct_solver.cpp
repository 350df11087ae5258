#include "reconstruct/dct_solver.h"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>

#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <optional>

#include "io/stopwatch.h"
#include "reconstruct/parallel.h"
#include "reconstruct/solver.h"

namespace tgpt {
namespace {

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
  dt_w2_ = 0;
  const int w = op.width(), h = op.height();
  eigen_.create(h, w, CV_64F);
  double largest = 0;
  // The eigenvalues are separable: W + H cosines, not W H.
  std::vector<double> lx(static_cast<size_t>(w));
  for (int u = 0; u < w; ++u)
    lx[size_t(u)] = dx_w2 * (2.0 - 2.0 * std::cos(std::numbers::pi * u / w));
  for (int v = 0; v < h; ++v) {
    const double ly = data_w2 + dy_w2 * (2.0 - 2.0 * std::cos(std::numbers::pi * v / h));
    double* row = eigen_.ptr<double>(v);
    for (int u = 0; u < w; ++u) {
      row[u] = ly + lx[size_t(u)];
      largest = std::max(largest, row[u]);
    }
  }
  // ApplyInverse (the cg preconditioner) divides by at least this: with a
  // tiny data weight the constant mode's eigenvalue alpha^2 would amplify
  // float rounding in the residual by 1/alpha^2. Solve sets that mode from
  // the data instead, so the exact solve is unaffected.
  smallest_inverse_eigen_ = 1e-6 * largest;
  work_.create(h, w, CV_64F);
  row_matrix_ = (w > 1 && w % 2 == 1) ? DctMatrix(w) : cv::Mat();
  col_matrix_ = (h > 1 && h % 2 == 1) ? DctMatrix(h) : cv::Mat();
  return Status::Ok();
}

Status DctSolver::Compute(const PoissonOperator& op, SystemView system) {
  double d = 0, gx = 0, gy = 0, gt = 0;
  if (!UniformWeights(op, system, &d, &gx, &gy, &gt)) {
    if (op.has_temporal()) {
      return Status::Error(
          "dct: temporal terms with motion, invalid rows or varying weights need the cg, "
          "irls or ceres solver");
    }
    return Status::Error("dct: needs uniform weights; use --solver cg for --weights variance");
  }
  TGPT_RETURN_IF_ERROR(Compute(op, d, gx, gy));
  // Solve's buffers; the preconditioner (the other Compute) needs none.
  rhs_.assign(size_t(op.unknowns()), 0.0f);
  if (diagnostics_) AllocateDiagnostics();
  dt_w2_ = gt;
  if (dt_w2_ > 0) {
    frame_matrix_ = DctMatrix(op.frames());
    volume_.assign(size_t(op.unknowns()), 0.0);
  }
  return Status::Ok();
}

// The orthonormal 2D DCT-II (or its inverse, DCT-III) in place, as a 1D DCT
// of the rows and one of the columns (through a transpose), each in
// parallel row blocks. cv::dct handles even sizes only; an odd dimension is
// transformed by a product with the DCT matrix, which costs O(n^2) per line
// instead of O(n log n).
void DctSolver::Transform(cv::Mat& m, bool inverse) {
  const int flags = inverse ? cv::DCT_INVERSE : 0;
  const int h = m.rows, w = m.cols;
  if (w > 1) {
    if (w % 2 == 0) {
      DctRows(m, flags);
    } else {
      // rows: y = x C^T forward, x = y C inverse
      cv::gemm(m, row_matrix_, 1.0, cv::noArray(), 0.0, gemm_out_, inverse ? 0 : cv::GEMM_2_T);
      gemm_out_.copyTo(m);
    }
  }
  if (h > 1) {
    if (h % 2 == 0) {
      Transpose(m, &work_t_);
      DctRows(work_t_, flags);
      Transpose(work_t_, &m);
    } else {
      // columns: Y = C X forward, X = C^T Y inverse
      cv::gemm(col_matrix_, m, 1.0, cv::noArray(), 0.0, gemm_out_, inverse ? cv::GEMM_1_T : 0);
      gemm_out_.copyTo(m);
    }
  }
}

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
        s += (inverse ? frame_matrix_.at<double>(c, r) : frame_matrix_.at<double>(r, c)) *
             line[size_t(c)];
      }
      out[size_t(r)] = s;
    }
    for (int f = 0; f < k; ++f) (*volume)[size_t(f * n + i)] = out[size_t(f)];
  }
}

void DctSolver::ApplyInverse(const float* rhs, float* x) {
  const int w = op_->width(), h = op_->height();
  const int64_t n = op_->pixels_per_frame();
  for (int k = 0; k < op_->frames(); ++k) {
    const float* in = rhs + k * n;
    LoadPlane(in, &work_);
    Transform(work_, false);
    ForRowBlocks(h, [&](int begin, int end) {
      for (int y = begin; y < end; ++y) {
        double* row = work_.ptr<double>(y);
        const double* e = eigen_.ptr<double>(y);
        for (int xx = 0; xx < w; ++xx)
          row[xx] = e[xx] > 0 ? row[xx] / std::max(e[xx], smallest_inverse_eigen_) : 0.0;
      }
    });
    Transform(work_, true);
    float* out = x + k * n;
    StorePlane(work_, out);
  }
}

SolverSummary DctSolver::Solve(SystemView system, float* x) {
  const Stopwatch stopwatch;
  SolverSummary summary;
  summary.solver = "dct";
  const int w = op_->width(), h = op_->height();
  const int64_t n = op_->pixels_per_frame();
  const int frames = op_->frames();
  NormalRhs(*op_, system, rhs_.data());
  // The DC coefficient of the exact answer is sum(C) / sqrt(N) whatever the
  // data weight: the gradient part of the rhs sums to 0, so dividing its
  // rounding error by a tiny data weight would only add noise. With coupled
  // frames the same holds over the whole volume.
  auto sum_c = [&](int64_t begin, int64_t end) {
    double s = 0;
    for (int64_t i = begin; i < end; ++i) s += system.b[size_t(i)];
    return s;
  };
  if (dt_w2_ > 0) {
    for (int k = 0; k < frames; ++k) {
      LoadPlane(rhs_.data() + k * n, &work_);
      Transform(work_, false);
      StorePlane(work_, volume_.data() + k * n);
    }
    TransformFrames(&volume_, false);
    for (int k = 0; k < frames; ++k) {
      const double lt = dt_w2_ * (2.0 - 2.0 * std::cos(std::numbers::pi * k / frames));
      for (int y = 0; y < h; ++y) {
        const double* e = eigen_.ptr<double>(y);
        for (int xx = 0; xx < w; ++xx) {
          double& v = volume_[size_t(k * n + int64_t(y) * w + xx)];
          const double ev = e[xx] + lt;
          v = ev > 0 ? v / ev : 0.0;
        }
      }
    }
    volume_[0] = sum_c(0, op_->unknowns()) / std::sqrt(double(op_->unknowns()));
    TransformFrames(&volume_, true);
    for (int k = 0; k < frames; ++k) {
      LoadPlane(volume_.data() + k * n, &work_);
      Transform(work_, true);
      float* out = x + k * n;
      StorePlane(work_, out);
    }
  } else {
    for (int k = 0; k < frames; ++k) {
      LoadPlane(rhs_.data() + k * n, &work_);
      Transform(work_, false);
      for (int y = 0; y < h; ++y) {
        double* row = work_.ptr<double>(y);
        const double* e = eigen_.ptr<double>(y);
        for (int xx = 0; xx < w; ++xx) row[xx] = e[xx] > 0 ? row[xx] / e[xx] : 0.0;
      }
      work_.at<double>(0, 0) = sum_c(k * n, (k + 1) * n) / std::sqrt(double(n));
      Transform(work_, true);
      float* out = x + k * n;
      StorePlane(work_, out);
    }
  }
  summary.iterations = 0;
  if (diagnostics_) {
    if (residuals_.empty()) AllocateDiagnostics();  // turned on after Compute
    summary.initial_residual = 1.0;
    summary.final_residual = RelativeNormalResidual(*op_, system, x, &rhs_, &r_, &scratch_);
    summary.objective = L2Objective(*op_, system, x, residuals_.data());
  }
  const bool finite = internal::AllFinite(x, op_->unknowns());
  summary.termination = finite ? Termination::kConverged : Termination::kFailure;
  summary.message = finite ? "Exact DCT solve." : "The DCT solve produced non-finite values.";
  summary.seconds = stopwatch.Seconds();
  return summary;
}

}  // namespace tgpt

namespace tgpt {

std::unique_ptr<Solver> NewDctSolver(const SolverOptions&) {
  return std::make_unique<internal::PerChannelSolver<DctSolver>>([] { return DctSolver(); });
}

}  // namespace tgpt
