// The primal-domain baselines of the equal-time comparisons: denoisers a
// user would run on path-traced frames instead of a gradient-domain solve.
//
//   denoise nlm|bilateral|deflicker IN.%04d.exr OUT.%04d.exr FRAMES
//
// - nlm: OpenCV's non-local means (fastNlMeansDenoisingColored) on the
//   tonemapped image. The tonemap is Reinhard x / (1 + x) then the sRGB
//   OETF, 8 bits; it is inverted afterwards, so nothing clips. The filter
//   strength h is the frame's own noise: the mean standard deviation of the
//   colour estimate (from the variance layer) carried through the tonemap,
//   in 8-bit units. Highlights above 4 (where 8 bits are too coarse) keep
//   their input. Nothing is tuned per scene.
// - bilateral: opencv-contrib's joint bilateral filter (ximgproc) on the
//   albedo-demodulated colour, guided by albedo luminance, the camera-space
//   normal and log depth, then remodulated by the albedo; radius 4 pixels,
//   sigma_space 3. Fixed for every scene.
// - deflicker: ffmpeg's deflicker filter (5-frame arithmetic mean of the
//   frame luminance), the naive temporal baseline, on the same 8-bit
//   tonemapped frames written as PNGs (FRAMES must be consecutive).
//
// Prints the seconds spent filtering (not reading or writing EXRs) as JSON.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/photo.hpp>
#include <opencv2/ximgproc/edge_filter.hpp>
#include <string>

#include "io/exr_io.h"
#include "io/sequence.h"
#include "io/stopwatch.h"

namespace {

using tgpt::FrameBuffers;
using tgpt::Layer;

float Encode(float x) {  // linear -> [0, 1): Reinhard, then the sRGB OETF
  const float r = std::max(0.0f, x) / (1.0f + std::max(0.0f, x));
  return r <= 0.0031308f ? 12.92f * r : 1.055f * std::pow(r, 1.0f / 2.4f) - 0.055f;
}

float Decode(float v) {
  const float r = v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
  const float c = std::min(r, 0.999f);
  return c / (1.0f - c);
}

cv::Mat ToneMapped(const FrameBuffers& f) {
  const size_t n = size_t(f.width()) * f.height();
  const auto color = f.LayerPlanes(Layer::kColor);
  cv::Mat image(f.height(), f.width(), CV_8UC3);
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      image.data[3 * i + size_t(c)] =
          uint8_t(std::lround(255.0f * std::clamp(Encode(color[c][i]), 0.0f, 1.0f)));
    }
  }
  return image;
}

void FromToneMapped(const cv::Mat& image, FrameBuffers* f) {
  const size_t n = size_t(f->width()) * f->height();
  auto color = f->LayerPlanes(Layer::kColor);
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) color[c][i] = Decode(image.data[3 * i + size_t(c)] / 255.0f);
  }
}

void Nlm(FrameBuffers* f) {
  const int w = f->width(), h = f->height();
  const size_t n = size_t(w) * h;
  auto color = f->LayerPlanes(Layer::kColor);
  // OpenCV takes BGR; the channel order does not matter to the filter.
  const cv::Mat image = ToneMapped(*f);
  double sigma = 0;
  const bool has_variance = f->HasLayer(Layer::kVariance);
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      if (has_variance) {
        const float x = color[c][i], sd = std::sqrt(f->LayerPlanes(Layer::kVariance)[c][i]);
        sigma += 255.0 * std::abs(Encode(x + sd) - Encode(x));
      }
    }
  }
  const float strength = float(std::max(1.0, sigma / (3.0 * double(n))));
  cv::Mat out;
  cv::fastNlMeansDenoisingColored(image, out, strength, strength, 7, 21);
  // 8 bits cannot hold highlights (at Reinhard 0.8, x ~ 4, one step is ~10%):
  // they keep their input value, as a user would mask them.
  const std::vector<float> before(color[0].begin(), color[0].end()),
      before_g(color[1].begin(), color[1].end()), before_b(color[2].begin(), color[2].end());
  FromToneMapped(out, f);
  for (size_t i = 0; i < n; ++i) {
    if (std::max({before[i], before_g[i], before_b[i]}) > 4.0f) {
      color[0][i] = before[i], color[1][i] = before_g[i], color[2][i] = before_b[i];
    }
  }
}

// Black albedo (emitters, the environment) is not demodulated: the guide's
// albedo channel keeps those pixels among themselves.
float Demodulation(float albedo) { return albedo < 0.02f ? 1.0f : albedo; }

void Bilateral(FrameBuffers* f) {
  const int w = f->width(), h = f->height();
  const size_t n = size_t(w) * h;
  auto color = f->LayerPlanes(Layer::kColor);
  auto albedo = f->LayerPlanes(Layer::kAlbedo);
  auto normal = f->LayerPlanes(Layer::kNormal);
  const auto depth = f->Channel("depth.Z");
  const std::array<float, 16> m = f->metadata().world_to_camera.value_or(
      std::array<float, 16>{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1});
  cv::Mat src(h, w, CV_32FC3), guide(h, w, CV_32FC3), dst;
  auto* s = reinterpret_cast<float*>(src.data);
  auto* g = reinterpret_cast<float*>(guide.data);
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) s[3 * i + size_t(c)] = color[c][i] / Demodulation(albedo[c][i]);
    // The guide, in units of its tolerance (sigma 1): albedo luminance (0.1),
    // the camera-space normal's y (0.3) and log depth (0.05). ximgproc's
    // guide has at most three channels; the normal's x is left out, so
    // walls facing left and right share it (their depth differs).
    const float nx = normal[0][i], ny = normal[1][i], nz = normal[2][i];
    const float luma = 0.2126f * albedo[0][i] + 0.7152f * albedo[1][i] + 0.0722f * albedo[2][i];
    g[3 * i + 0] = luma / 0.1f;
    g[3 * i + 1] = (m[4] * nx + m[5] * ny + m[6] * nz) / 0.3f;
    g[3 * i + 2] = std::log(std::max(depth[i], 1e-6f)) / 0.05f;
  }
  cv::ximgproc::jointBilateralFilter(guide, src, dst, 9, 1.0, 3.0);
  const auto* d = reinterpret_cast<const float*>(dst.data);
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) color[c][i] = d[3 * i + size_t(c)] * Demodulation(albedo[c][i]);
  }
}

// ffmpeg's deflicker over the frames (consecutive) of `in`, written to
// `out` through 8-bit PNGs in a scratch folder beside them; *seconds: the
// time from the first PNG written to the last read back.
tgpt::Status Deflicker(const tgpt::SequencePattern& in,
                       const tgpt::SequencePattern& out,
                       const std::vector<int>& frames,
                       double* seconds) {
  for (size_t j = 1; j < frames.size(); ++j) {
    if (frames[j] != frames[j - 1] + 1)
      return tgpt::Status::Error("denoise: deflicker needs consecutive frames");
  }
  const std::filesystem::path tmp =
      std::filesystem::path(out.Path(frames[0])).parent_path() / ".deflicker";
  std::filesystem::create_directories(tmp);
  std::vector<FrameBuffers> f(frames.size());
  for (size_t j = 0; j < frames.size(); ++j) {
    TGPT_RETURN_IF_ERROR(tgpt::ReadFrame(in.Path(frames[j]), &f[j]));
  }
  const tgpt::Stopwatch start;
  char name[32];
  for (size_t j = 0; j < frames.size(); ++j) {
    std::snprintf(name, sizeof(name), "in.%04zu.png", j);
    cv::imwrite((tmp / name).string(), ToneMapped(f[j]));
  }
  const std::string command = "ffmpeg -y -loglevel error -i '" + (tmp / "in.%04d.png").string() +
                              "' -vf deflicker=size=5:mode=am '" + (tmp / "out.%04d.png").string() +
                              "'";
  if (std::system(command.c_str()) != 0)
    return tgpt::Status::Error("denoise: ffmpeg failed: " + command);
  for (size_t j = 0; j < frames.size(); ++j) {
    std::snprintf(name, sizeof(name), "out.%04zu.png", j + 1);  // ffmpeg numbers from 1
    const cv::Mat image = cv::imread((tmp / name).string(), cv::IMREAD_COLOR);
    if (image.empty() || image.cols != f[j].width() || image.rows != f[j].height())
      return tgpt::Status::Error("denoise: ffmpeg wrote no " + (tmp / name).string());
    FromToneMapped(image, &f[j]);
  }
  *seconds = start.Seconds();
  for (size_t j = 0; j < frames.size(); ++j) {
    TGPT_RETURN_IF_ERROR(tgpt::WriteFrame(out.Path(frames[j]), f[j]));
  }
  std::filesystem::remove_all(tmp);
  return tgpt::Status::Ok();
}

int Fail(const tgpt::Status& s) {
  std::fprintf(stderr, "tgpt: error: %s\n", s.message().c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr,
                 "usage: denoise nlm|bilateral|deflicker IN.%%04d.exr OUT.%%04d.exr FRAMES\n");
    return 1;
  }
  const std::string method = argv[1];
  if (method != "nlm" && method != "bilateral" && method != "deflicker") {
    std::fprintf(
        stderr, "tgpt: error: denoise: unknown method '%s' (nlm, bilateral, deflicker)\n", argv[1]);
    return 1;
  }
  tgpt::SequencePattern in, out;
  std::vector<int> frames;
  if (tgpt::Status s = tgpt::SequencePattern::Parse(argv[2], &in); !s.ok()) return Fail(s);
  if (tgpt::Status s = tgpt::SequencePattern::Parse(argv[3], &out); !s.ok()) return Fail(s);
  if (tgpt::Status s = tgpt::ParseFrameList(argv[4], &frames); !s.ok()) return Fail(s);
  if (frames.empty()) return Fail(tgpt::Status::Error("denoise: no frames"));
  double seconds = 0;
  if (method == "deflicker") {
    if (tgpt::Status s = Deflicker(in, out, frames, &seconds); !s.ok()) return Fail(s);
    std::printf("{\"method\": \"deflicker\", \"frames\": %zu, \"filter_seconds\": %.6f}\n",
                frames.size(),
                seconds);
    return 0;
  }
  for (int k : frames) {
    FrameBuffers f;
    if (tgpt::Status s = tgpt::ReadFrame(in.Path(k), &f); !s.ok()) return Fail(s);
    if (method == "bilateral" &&
        !(f.HasLayer(Layer::kAlbedo) && f.HasLayer(Layer::kNormal) && f.HasLayer(Layer::kDepth))) {
      return Fail(tgpt::Status::Error(in.Path(k) + ": bilateral needs albedo, N and depth layers"));
    }
    const tgpt::Stopwatch start;
    method == "nlm" ? Nlm(&f) : Bilateral(&f);
    seconds += start.Seconds();
    if (tgpt::Status s = tgpt::WriteFrame(out.Path(k), f); !s.ok()) return Fail(s);
  }
  std::printf("{\"method\": \"%s\", \"frames\": %zu, \"filter_seconds\": %.6f}\n",
              method.c_str(),
              frames.size(),
              seconds);
  return 0;
}
