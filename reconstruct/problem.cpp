#include "reconstruct/problem.h"

#include <cmath>

namespace tgpt {
namespace {

Status CheckPlane(const std::vector<float>& plane, int64_t size, const char* name, bool optional) {
  if (optional && plane.empty()) return Status::Ok();
  if (int64_t(plane.size()) != size) {
    return Errorf("problem: {} has {} values, expected {}", name, plane.size(), size);
  }
  for (float v : plane) {
    if (!std::isfinite(v)) return Errorf("problem: {} has a non-finite value", name);
  }
  return Status::Ok();
}

Status CheckWeights(const std::vector<float>& w, int64_t size, const char* name) {
  TGPT_RETURN_IF_ERROR(CheckPlane(w, size, name, true));
  for (float v : w) {
    if (v < 0) return Errorf("problem: {} has a negative weight", name);
  }
  return Status::Ok();
}

// w = 1 / sqrt(max(var, floor * mean positive var)), or empty when no variance is positive.
std::vector<float> InverseStdDev(std::span<const float> variance, double floor_fraction) {
  double sum = 0;
  int64_t count = 0;
  for (float v : variance) {
    if (v > 0 && std::isfinite(v)) {
      sum += v;
      ++count;
    }
  }
  if (count == 0) return {};
  const double floor = std::max(floor_fraction * sum / double(count), 1e-30);
  std::vector<float> w(variance.size());
  for (size_t i = 0; i < w.size(); ++i) {
    const double v = std::isfinite(variance[i]) ? std::max(double(variance[i]), floor) : floor;
    w[i] = float(1.0 / std::sqrt(v));
  }
  return w;
}

void Append(std::vector<float>* dst, std::span<const float> src) {
  dst->insert(dst->end(), src.begin(), src.end());
}

}  // namespace

Status ScreenedPoissonProblem::Validate() const {
  if (width < 1 || height < 1 || frames < 1) {
    return Errorf("problem: empty size {}x{}x{}", width, height, frames);
  }
  if (!std::isfinite(alpha) || alpha < 0) return Errorf("problem: alpha {} is not >= 0", alpha);
  if (!std::isfinite(beta) || beta < 0) return Errorf("problem: beta {} is not >= 0", beta);
  if (channels.empty()) return Status::Error("problem: no channels");
  const int64_t n = unknowns();
  const int64_t nt = pixels_per_frame() * (frames - 1);
  if (has_temporal()) {
    TGPT_RETURN_IF_ERROR(CheckPlane(dt_valid, nt, "dt.valid", false));
    TGPT_RETURN_IF_ERROR(CheckPlane(forward_u, nt, "forward.u", false));
    TGPT_RETURN_IF_ERROR(CheckPlane(forward_v, nt, "forward.v", false));
  }
  for (const ChannelTerms& c : channels) {
    TGPT_RETURN_IF_ERROR(CheckPlane(c.color, n, "colour", false));
    TGPT_RETURN_IF_ERROR(CheckPlane(c.gx, n, "dx", false));
    TGPT_RETURN_IF_ERROR(CheckPlane(c.gy, n, "dy", false));
    TGPT_RETURN_IF_ERROR(CheckWeights(c.w_color, n, "colour weight"));
    TGPT_RETURN_IF_ERROR(CheckWeights(c.w_gx, n, "dx weight"));
    TGPT_RETURN_IF_ERROR(CheckWeights(c.w_gy, n, "dy weight"));
    if (has_temporal()) {
      TGPT_RETURN_IF_ERROR(CheckPlane(c.dt, nt, "dt", false));
      TGPT_RETURN_IF_ERROR(CheckWeights(c.w_dt, nt, "dt weight"));
    }
  }
  return Status::Ok();
}

std::vector<Layer> RequiredLayers(const ProblemOptions& options) {
  std::vector<Layer> layers = {Layer::kColor, Layer::kDx, Layer::kDy};
  if (options.weights == WeightMode::kVariance) {
    layers.insert(layers.end(), {Layer::kVariance, Layer::kDxVariance, Layer::kDyVariance});
  }
  if (options.temporal) {
    layers.insert(layers.end(), {Layer::kDt, Layer::kDtValid, Layer::kForward});
    if (options.weights == WeightMode::kVariance) layers.push_back(Layer::kDtVariance);
  }
  return layers;
}

std::vector<Layer> FeatureLayers(bool temporal) {
  std::vector<Layer> layers = {Layer::kAlbedo, Layer::kNormal, Layer::kDepth};
  if (temporal) layers.insert(layers.end(), {Layer::kForward, Layer::kBackward});
  return layers;
}

std::vector<Layer> OptionalLayers() { return {Layer::kEmitted}; }

bool SplitsEmitted(const FrameMetadata& metadata, bool has_emitted_layer) {
  return has_emitted_layer && metadata.gradients == kGradientsOfIndirect;
}

Status BuildProblem(const std::vector<const FrameBuffers*>& frames,
                    const ProblemOptions& options,
                    ScreenedPoissonProblem* problem) {
  if (frames.empty()) return Status::Error("problem: no frames");
  ScreenedPoissonProblem p;
  p.width = frames[0]->width();
  p.height = frames[0]->height();
  p.frames = int(frames.size());
  p.alpha = options.alpha;
  p.beta = options.beta;
  p.channels.resize(3);
  const bool temporal = options.temporal && p.frames > 1;
  const bool variance = options.weights == WeightMode::kVariance;
  for (size_t k = 0; k < frames.size(); ++k) {
    const FrameBuffers& f = *frames[k];
    if (f.width() != p.width || f.height() != p.height) {
      return Errorf("problem: frame {} is {}x{}, expected {}x{}",
                    k,
                    f.width(),
                    f.height(),
                    p.width,
                    p.height);
    }
    for (Layer layer : RequiredLayers(options)) {
      if (!f.HasLayer(layer))
        return Errorf("problem: frame {} lacks layer '{}'", k, LayerName(layer));
    }
    const bool links = temporal && k + 1 < frames.size();
    if (links) {
      Append(&p.dt_valid, f.Channel("dt.valid"));
      Append(&p.forward_u, f.Channel("forward.u"));
      Append(&p.forward_v, f.Channel("forward.v"));
    }
    const bool split = SplitsEmitted(f.metadata(), f.HasLayer(Layer::kEmitted));
    for (int c = 0; c < 3; ++c) {
      ChannelTerms& t = p.channels[c];
      const size_t begin = t.color.size();
      Append(&t.color, f.LayerPlanes(Layer::kColor)[c]);
      if (split) {
        // C - E: the part of the colour the gradients describe.
        std::span<const float> e = f.LayerPlanes(Layer::kEmitted)[c];
        for (size_t i = 0; i < e.size(); ++i) t.color[begin + i] -= e[i];
      }
      Append(&t.gx, f.LayerPlanes(Layer::kDx)[c]);
      Append(&t.gy, f.LayerPlanes(Layer::kDy)[c]);
      if (links) Append(&t.dt, f.LayerPlanes(Layer::kDt)[c]);
      if (variance) {
        auto weights = [&](Layer layer, std::vector<float>* w) {
          std::vector<float> plane = InverseStdDev(f.LayerPlanes(layer)[c], options.variance_floor);
          if (plane.empty()) plane.assign(size_t(p.pixels_per_frame()), 1.0f);
          Append(w, plane);
        };
        weights(Layer::kVariance, &t.w_color);
        weights(Layer::kDxVariance, &t.w_gx);
        weights(Layer::kDyVariance, &t.w_gy);
        if (links) weights(Layer::kDtVariance, &t.w_dt);
      }
    }
  }
  TGPT_RETURN_IF_ERROR(p.Validate());
  *problem = std::move(p);
  return Status::Ok();
}

}  // namespace tgpt
