// Writes a synthetic noisy frame sequence in the tgpt frame format, with a
// clean reference beside it: colour, dx, dy, dt (and their variances) of a
// pattern that changes in place (forward and backward motion 0, dt valid but
// in the last frame), as a gradient-domain renderer would sample them, and
// flat albedo, normal and depth. Used by the benchmarks.
//
//   make_synthetic OUT_DIR WIDTH HEIGHT FRAMES [SPP]
//   -> OUT_DIR/noisy.%04d.exr and OUT_DIR/ref.%04d.exr
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>

#include "io/exr_io.h"

namespace {

float Radiance(int c, double x, double y, double t) {
  const double cx = 0.5 + 0.25 * std::cos(t), cy = 0.5 + 0.2 * std::sin(t);
  const double r = std::hypot(x - cx, y - cy);
  const double disc = r < 0.18 ? 1.0 : 0.0;
  const double stripes = 0.5 + 0.5 * std::sin(40.0 * (x + 0.3 * y) + c);
  return float(0.15 + 0.6 * disc + 0.2 * stripes * (1.0 - disc) + 0.1 * c * y);
}

// A noisy frame's layers (zero): colour, gradients, dt and their variances,
// motion, and flat aux layers (one surface facing the camera, for
// --features); dt.valid is 1 but in the last frame.
tgpt::FrameBuffers NoisyLayout(int w, int h, bool has_next) {
  tgpt::FrameBuffers noisy(w, h);
  for (tgpt::Layer l : {tgpt::Layer::kColor,
                        tgpt::Layer::kDx,
                        tgpt::Layer::kDy,
                        tgpt::Layer::kVariance,
                        tgpt::Layer::kDxVariance,
                        tgpt::Layer::kDyVariance,
                        tgpt::Layer::kDt,
                        tgpt::Layer::kDtValid,
                        tgpt::Layer::kDtVariance,
                        tgpt::Layer::kForward,
                        tgpt::Layer::kBackward,
                        tgpt::Layer::kAlbedo,
                        tgpt::Layer::kNormal,
                        tgpt::Layer::kDepth}) {
    noisy.AddLayer(l);
  }
  for (const char* c : {"albedo.R", "albedo.G", "albedo.B"}) {
    for (float& v : noisy.Channel(c)) v = 0.5f;
  }
  for (float& v : noisy.Channel("N.Z")) v = 1.0f;
  for (float& v : noisy.Channel("depth.Z")) v = 1.0f;
  for (float& v : noisy.Channel("dt.valid")) v = has_next ? 1.0f : 0.0f;
  return noisy;
}

// Channel c of frame time t: the clean colour into `ref`, and its noisy
// samples (colour, dx, dy, and dt where there is a next frame, with their
// variances) into `noisy`, drawing from rng and g row by row (g is the
// sequence's: it keeps the second of each pair of normals it draws).
void SampleChannel(int c,
                   double t,
                   int spp,
                   bool has_next,
                   std::mt19937& rng,
                   std::normal_distribution<float>& g,
                   tgpt::FrameBuffers& noisy,
                   tgpt::FrameBuffers& ref) {
  const int w = noisy.width(), h = noisy.height();
  auto color = noisy.LayerPlanes(tgpt::Layer::kColor)[c];
  auto dx = noisy.LayerPlanes(tgpt::Layer::kDx)[c];
  auto dy = noisy.LayerPlanes(tgpt::Layer::kDy)[c];
  auto var = noisy.LayerPlanes(tgpt::Layer::kVariance)[c];
  auto dxv = noisy.LayerPlanes(tgpt::Layer::kDxVariance)[c];
  auto dyv = noisy.LayerPlanes(tgpt::Layer::kDyVariance)[c];
  auto dt = noisy.LayerPlanes(tgpt::Layer::kDt)[c];
  auto dtv = noisy.LayerPlanes(tgpt::Layer::kDtVariance)[c];
  auto truth = ref.LayerPlanes(tgpt::Layer::kColor)[c];
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      truth[size_t(y) * w + x] = Radiance(c, (x + 0.5) / w, (y + 0.5) / h, t);
    }
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * w + x;
      // Per-sample standard deviations: colour noise ~ intensity, with
      // rare fireflies; gradients of correlated paths are 4x less noisy.
      const double sample_sigma = 0.6 * truth[i] + 0.05;
      const double mean_var = sample_sigma * sample_sigma / spp;
      const float firefly = (rng() % 20000 == 0) ? 30.0f / spp : 0.0f;
      color[i] = truth[i] + float(std::sqrt(mean_var)) * g(rng) + firefly;
      var[i] = float(mean_var);
      dxv[i] = dyv[i] = float(mean_var / 16);
      if (x + 1 < w) dx[i] = truth[i + 1] - truth[i] + float(std::sqrt(mean_var) / 4) * g(rng);
      if (y + 1 < h) dy[i] = truth[i + w] - truth[i] + float(std::sqrt(mean_var) / 4) * g(rng);
      if (has_next) {
        const double next = Radiance(c, (x + 0.5) / w, (y + 0.5) / h, t + 0.1);
        dt[i] = float(next - truth[i]) + float(std::sqrt(mean_var) / 4) * g(rng);
        dtv[i] = float(mean_var / 16);
      }
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: make_synthetic OUT_DIR WIDTH HEIGHT FRAMES [SPP]\n");
    return 1;
  }
  const std::string dir = argv[1];
  const int w = std::atoi(argv[2]), h = std::atoi(argv[3]), frames = std::atoi(argv[4]);
  const int spp = argc > 5 ? std::atoi(argv[5]) : 16;
  if (w < 1 || h < 1 || frames < 1 || spp < 1) {
    std::fprintf(stderr, "tgpt: error: make_synthetic: sizes and spp must be >= 1\n");
    return 1;
  }
  std::filesystem::create_directories(dir);
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (int k = 0; k < frames; ++k) {
    const bool has_next = k + 1 < frames;
    tgpt::FrameBuffers noisy = NoisyLayout(w, h, has_next), ref(w, h);
    ref.AddLayer(tgpt::Layer::kColor);
    for (int c = 0; c < 3; ++c) SampleChannel(c, 0.1 * k, spp, has_next, rng, g, noisy, ref);
    for (tgpt::FrameBuffers* f : {&noisy, &ref}) {
      f->metadata().frame = k;
      f->metadata().spp = f == &noisy ? spp : 0;
      f->metadata().mode = "gpt";
      f->metadata().scene = "synthetic";
    }
    char name[64];
    std::snprintf(name, sizeof(name), "/noisy.%04d.exr", k);
    tgpt::Status s = tgpt::WriteFrame(dir + name, noisy);
    std::snprintf(name, sizeof(name), "/ref.%04d.exr", k);
    if (s.ok()) s = tgpt::WriteFrame(dir + name, ref);
    if (!s.ok()) {
      std::fprintf(stderr, "tgpt: error: %s\n", s.message().c_str());
      return 1;
    }
  }
  return 0;
}
