#include "metrics/metrics.h"

#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace tgpt {
namespace {

constexpr const char* kRgb[3] = {"R", "G", "B"};

Status CheckColour(const FrameBuffers& a, const FrameBuffers& b) {
  if (!a.HasLayer(Layer::kColor) || !b.HasLayer(Layer::kColor))
    return Status::Error("metrics: a frame lacks R, G, B");
  if (a.width() != b.width() || a.height() != b.height()) {
    return Errorf("metrics: sizes differ ({}x{} against {}x{})",
                  a.width(),
                  a.height(),
                  b.width(),
                  b.height());
  }
  // Files always have a pixel; frames from memory (Python) may not, and
  // OpenCV's blur for SSIM asserts on an empty image.
  if (a.pixel_count() == 0)
    return Errorf("metrics: the frames are empty ({}x{})", a.width(), a.height());
  return Status::Ok();
}

double Tonemap(double x) { return std::pow(std::clamp(x, 0.0, 1.0), 1.0 / 2.2); }

cv::Mat TonemappedChannel(const FrameBuffers& f, const char* c) {
  cv::Mat m(f.height(), f.width(), CV_32F);
  std::span<const float> p = f.Channel(c);
  for (int y = 0; y < f.height(); ++y) {
    for (int x = 0; x < f.width(); ++x)
      m.at<float>(y, x) = float(Tonemap(p[size_t(y) * f.width() + x]));
  }
  return m;
}

double Ssim(const cv::Mat& a, const cv::Mat& b) {
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  const cv::Size window(11, 11);
  cv::Mat mu_a, mu_b, aa, bb, ab;
  cv::GaussianBlur(a, mu_a, window, 1.5);
  cv::GaussianBlur(b, mu_b, window, 1.5);
  cv::GaussianBlur(a.mul(a), aa, window, 1.5);
  cv::GaussianBlur(b.mul(b), bb, window, 1.5);
  cv::GaussianBlur(a.mul(b), ab, window, 1.5);
  double sum = 0;
  for (int y = 0; y < a.rows; ++y) {
    for (int x = 0; x < a.cols; ++x) {
      const double ma = mu_a.at<float>(y, x), mb = mu_b.at<float>(y, x);
      const double va = aa.at<float>(y, x) - ma * ma, vb = bb.at<float>(y, x) - mb * mb;
      const double cov = ab.at<float>(y, x) - ma * mb;
      sum += ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
    }
  }
  return sum / double(a.rows * a.cols);
}

cv::Mat Luma8(const FrameBuffers& f) {
  cv::Mat m(f.height(), f.width(), CV_8U);
  for (int y = 0; y < f.height(); ++y) {
    for (int x = 0; x < f.width(); ++x) {
      const size_t i = size_t(y) * f.width() + x;
      const double l =
          0.2126 * f.Channel("R")[i] + 0.7152 * f.Channel("G")[i] + 0.0722 * f.Channel("B")[i];
      m.at<uint8_t>(y, x) = uint8_t(std::lround(255.0 * Tonemap(l)));
    }
  }
  return m;
}

cv::Mat Farneback(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat flow;
  // OpenCV's documented example parameters.
  cv::calcOpticalFlowFarneback(a, b, flow, 0.5, 3, 15, 3, 5, 1.2, 0);
  return flow;
}

}  // namespace

// E[n^2 / ((r + n)^2 + 0.01)] for n ~ N(0, variance): the share of a relMSE
// term that is the reference's own noise, by quadrature over +-5 sigma. The
// noisy r stands in for the true one.
double NoiseShare(double r, double variance) {
  if (!(variance > 0) || !std::isfinite(variance)) return 0;  // no usable variance
  constexpr int kNodes = 41;
  static const std::array<double, kNodes> weights = [] {
    std::array<double, kNodes> w;
    for (int k = 0; k < kNodes; ++k) {
      const double z = -5.0 + 10.0 * k / (kNodes - 1);
      w[size_t(k)] = std::exp(-0.5 * z * z);
    }
    double sum = 0;
    for (double x : w) sum += x;
    for (double& x : w) x /= sum;
    return w;
  }();
  const double sigma = std::sqrt(variance);
  double share = 0;
  for (int k = 0; k < kNodes; ++k) {
    const double n = sigma * (-5.0 + 10.0 * k / (kNodes - 1));
    share += weights[size_t(k)] * n * n / ((r + n) * (r + n) + 0.01);
  }
  return share;
}

Status CompareFrames(const FrameBuffers& test, const FrameBuffers& reference, FrameMetrics* m) {
  TGPT_RETURN_IF_ERROR(CheckColour(test, reference));
  double rel = 0, se = 0, ssim = 0;
  const int64_t n = test.pixel_count();
  for (const char* c : kRgb) {
    std::span<const float> x = test.Channel(c), r = reference.Channel(c);
    for (int64_t i = 0; i < n; ++i) {
      const double d = double(x[size_t(i)]) - r[size_t(i)];
      se += d * d;
      rel += d * d / (double(r[size_t(i)]) * r[size_t(i)] + 0.01);
    }
    ssim += Ssim(TonemappedChannel(test, c), TonemappedChannel(reference, c));
  }
  m->rel_mse = rel / double(3 * n);
  m->mse = se / double(3 * n);
  m->ssim = ssim / 3.0;
  m->rel_mse_floor = -1;
  if (reference.HasLayer(Layer::kVariance)) {
    double floor = 0;
    for (int c = 0; c < 3; ++c) {
      const auto r = reference.LayerPlanes(Layer::kColor)[c];
      const auto v = reference.LayerPlanes(Layer::kVariance)[c];
      for (int64_t i = 0; i < n; ++i) floor += NoiseShare(r[size_t(i)], v[size_t(i)]);
    }
    m->rel_mse_floor = floor / double(3 * n);
  }
  return Status::Ok();
}

Status CompareFramePairs(const FrameBuffers& test_k,
                         const FrameBuffers& test_next,
                         const FrameBuffers& reference_k,
                         const FrameBuffers& reference_next,
                         PairMetrics* m) {
  TGPT_RETURN_IF_ERROR(CheckColour(test_k, reference_k));
  TGPT_RETURN_IF_ERROR(CheckColour(test_next, reference_next));
  TGPT_RETURN_IF_ERROR(CheckColour(test_k, test_next));
  const int64_t n = test_k.pixel_count();
  double rel = 0;
  for (const char* c : kRgb) {
    for (int64_t i = 0; i < n; ++i) {
      const double dx = double(test_next.Channel(c)[size_t(i)]) - test_k.Channel(c)[size_t(i)];
      const double dr =
          double(reference_next.Channel(c)[size_t(i)]) - reference_k.Channel(c)[size_t(i)];
      rel += (dx - dr) * (dx - dr) / (dr * dr + 0.01);
    }
  }
  m->temporal_rel_mse = rel / double(3 * n);
  m->temporal_rel_mse_floor = -1;
  if (reference_k.HasLayer(Layer::kVariance) && reference_next.HasLayer(Layer::kVariance)) {
    double floor = 0;
    for (int c = 0; c < 3; ++c) {
      const auto rk = reference_k.LayerPlanes(Layer::kColor)[c];
      const auto rn = reference_next.LayerPlanes(Layer::kColor)[c];
      const auto vk = reference_k.LayerPlanes(Layer::kVariance)[c];
      const auto vn = reference_next.LayerPlanes(Layer::kVariance)[c];
      for (int64_t i = 0; i < n; ++i) {
        const double dr = double(rn[size_t(i)]) - rk[size_t(i)];
        floor += NoiseShare(dr, double(vk[size_t(i)]) + vn[size_t(i)]);
      }
    }
    m->temporal_rel_mse_floor = floor / double(3 * n);
  }
  const cv::Mat ft = Farneback(Luma8(test_k), Luma8(test_next));
  const cv::Mat fr = Farneback(Luma8(reference_k), Luma8(reference_next));
  double tof = 0;
  for (int y = 0; y < ft.rows; ++y) {
    for (int x = 0; x < ft.cols; ++x) {
      const cv::Vec2f a = ft.at<cv::Vec2f>(y, x), b = fr.at<cv::Vec2f>(y, x);
      tof += std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]);
    }
  }
  m->tof = tof / double(n);
  return Status::Ok();
}

}  // namespace tgpt
