#include "reconstruct/problem.h"

#include <algorithm>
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

// The largest of `w` (1 when empty: uniform).
double MaxWeight(const std::vector<float>& w) {
  return w.empty() ? 1.0 : double(*std::max_element(w.begin(), w.end()));
}

// Each term's largest squared row weight, (factor w)^2, which the solvers
// store in float, is at most kMaxSquaredWeight (beta 0: no temporal term).
Status CheckSquaredWeights(const ChannelTerms& c, double alpha, double beta) {
  struct Term {
    const char* name;
    double factor;
    const std::vector<float>& weights;
    const char* remedy;
  };
  const Term terms[] = {{"colour", alpha, c.w_color, "lower alpha or raise"},
                        {"dx", 1.0, c.w_gx, "raise"},
                        {"dy", 1.0, c.w_gy, "raise"},
                        {"dt", beta, c.w_dt, "lower beta (or beta_zero) or raise"}};
  for (const Term& t : terms) {
    const double largest = t.factor * MaxWeight(t.weights);
    const double square = largest * largest;
    if (square > kMaxSquaredWeight) {
      return Errorf(
          "problem: the {} term's largest squared weight, {:.3g}, is beyond {:g}, past which "
          "the solvers' float arithmetic can overflow; {} the variance floor",
          t.name,
          square,
          kMaxSquaredWeight,
          t.remedy);
    }
  }
  return Status::Ok();
}

}  // namespace

Status CheckTermWeight(std::string_view name, double value) {
  if (value >= 0 && value <= kMaxTermWeight) return Status::Ok();
  return Errorf("{} {}: must be in [0, {:g}]", name, value, kMaxTermWeight);
}

Status ScreenedPoissonProblem::Validate() const {
  if (width < 1 || height < 1 || frames < 1) {
    return Errorf("problem: empty size {}x{}x{}", width, height, frames);
  }
  TGPT_RETURN_IF_ERROR(CheckTermWeight("problem: alpha", alpha));
  TGPT_RETURN_IF_ERROR(CheckTermWeight("problem: beta", beta));
  if (channels.empty()) return Status::Error("problem: no channels");
  const int64_t n = unknowns();
  const int64_t nt = pixels_per_frame() * (frames - 1);
  if (has_temporal()) {
    if (nt > kMaxTemporalRows) {
      return Errorf("problem: {} temporal rows ({}x{}, {} frames) exceed the {} of one window",
                    nt,
                    width,
                    height,
                    frames,
                    kMaxTemporalRows);
    }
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
    TGPT_RETURN_IF_ERROR(CheckSquaredWeights(c, alpha, has_temporal() ? beta : 0.0));
  }
  return Status::Ok();
}

std::vector<Layer> RequiredLayers(const ProblemOptions& options) {
  std::vector<Layer> layers = {Layer::kColor};
  if (options.weights == WeightMode::kVariance) layers.push_back(Layer::kVariance);
  if (options.temporal) layers.push_back(Layer::kForward);
  return layers;
}

Status FrameLayers(const ProblemOptions& options,
                   const std::vector<Layer>& present,
                   std::vector<Layer>* layers) {
  auto has = [&](Layer l) { return std::find(present.begin(), present.end(), l) != present.end(); };
  const bool variance = options.weights == WeightMode::kVariance;
  std::vector<Layer> out;
  auto need = [&](Layer l, std::string_view why) -> Status {
    if (!has(l)) return Errorf("missing layer '{}' ({})", LayerName(l), why);
    out.push_back(l);
    return Status::Ok();
  };
  for (Layer l : RequiredLayers(options)) {
    TGPT_RETURN_IF_ERROR(need(l,
                              variance && l == Layer::kVariance ? "variance weights"
                              : l == Layer::kForward            ? "temporal terms"
                                                                : "every reconstruction"));
  }
  if (has(Layer::kDx) || has(Layer::kDy)) {
    TGPT_RETURN_IF_ERROR(need(Layer::kDx, "the frame has dy"));
    TGPT_RETURN_IF_ERROR(need(Layer::kDy, "the frame has dx"));
    if (variance) {
      TGPT_RETURN_IF_ERROR(need(Layer::kDxVariance, "variance weights with dx"));
      TGPT_RETURN_IF_ERROR(need(Layer::kDyVariance, "variance weights with dy"));
    }
  }
  if (options.temporal) {
    if (has(Layer::kDt) || has(Layer::kDtValid)) {
      TGPT_RETURN_IF_ERROR(need(Layer::kDt, "the frame has dt.valid"));
      TGPT_RETURN_IF_ERROR(need(Layer::kDtValid, "the frame has dt"));
      if (variance) TGPT_RETURN_IF_ERROR(need(Layer::kDtVariance, "variance weights with dt"));
    } else {
      TGPT_RETURN_IF_ERROR(need(Layer::kBackward,
                                "temporal terms without dt.valid take their mask from the motion"));
    }
    // Depth sharpens computed masks; a frame without dt.valid uses it.
    if (has(Layer::kDepth) && !has(Layer::kDtValid)) out.push_back(Layer::kDepth);
  }
  for (Layer l : OptionalLayers()) {
    if (has(l)) out.push_back(l);
  }
  *layers = std::move(out);
  return Status::Ok();
}

std::vector<Layer> FeatureLayers(bool temporal) {
  std::vector<Layer> layers = {Layer::kAlbedo, Layer::kNormal, Layer::kDepth};
  if (temporal) layers.insert(layers.end(), {Layer::kForward, Layer::kBackward});
  return layers;
}

std::vector<Layer> OptionalLayers() { return {Layer::kEmitted}; }

std::vector<Layer> OptionalFeatureLayers() { return {Layer::kVariance}; }

Status ParseWeightMode(std::string_view name, WeightMode* mode) {
  if (name == "uniform") {
    *mode = WeightMode::kUniform;
  } else if (name == "variance") {
    *mode = WeightMode::kVariance;
  } else {
    return Errorf("--weights '{}': use uniform or variance", name);
  }
  return Status::Ok();
}

const char* WeightModeName(WeightMode mode) {
  return mode == WeightMode::kVariance ? "variance" : "uniform";
}

bool SplitsEmitted(const FrameMetadata& metadata, bool has_emitted_layer) {
  return has_emitted_layer && metadata.gradients == kGradientsOfIndirect;
}

namespace {

// dt.valid of the link from frame k to k + 1 computed from the motion:
// forward-backward consistency, and matching depth where both frames have it.
Status MaskFromMotion(const FrameBuffers& k,
                      const FrameBuffers& next,
                      const OcclusionOptions& options,
                      std::vector<float>* mask) {
  const int w = k.width(), h = k.height();
  auto field = [&](const FrameBuffers& f, const char* u, const char* v) {
    MotionField m{w, h, {}, {}};
    m.u.assign(f.Channel(u).begin(), f.Channel(u).end());
    m.v.assign(f.Channel(v).begin(), f.Channel(v).end());
    return m;
  };
  const bool depth = k.HasLayer(Layer::kDepth) && next.HasLayer(Layer::kDepth);
  std::vector<uint8_t> valid;
  TGPT_RETURN_IF_ERROR(
      CorrespondenceMask(field(k, "forward.u", "forward.v"),
                         field(next, "backward.u", "backward.v"),
                         depth ? k.Channel("depth.Z") : std::span<const float>(),
                         depth ? next.Channel("depth.Z") : std::span<const float>(),
                         options,
                         &valid));
  mask->insert(mask->end(), valid.begin(), valid.end());
  return Status::Ok();
}

// What one frame of a problem brings: gradients, a link to the next frame
// (temporal terms), dt for that link (else its target is 0), and an emitted
// layer the colour leaves out.
struct FrameContents {
  bool gradients = false, links = false, dt = false, split = false;
};

// Frame k's link to frame `next`: its dt.valid (the renderer's, or from the
// motion of frames without dt, an error when `next` has no backward motion)
// and the forward motion the temporal rows follow (rounded to whole pixels
// where the renderer paired whole pixels for dt).
Status AppendLink(const FrameBuffers& f,
                  const FrameBuffers& next,
                  size_t k,
                  const FrameContents& has,
                  const ProblemOptions& options,
                  ScreenedPoissonProblem* p) {
  if (has.dt) {
    Append(&p->dt_valid, f.Channel("dt.valid"));
  } else {
    if (!next.HasLayer(Layer::kBackward)) {
      return Errorf("problem: frame {} has no dt.valid and frame {} no backward motion", k, k + 1);
    }
    TGPT_RETURN_IF_ERROR(MaskFromMotion(f, next, options.occlusion, &p->dt_valid));
  }
  const size_t begin = p->forward_u.size();
  Append(&p->forward_u, f.Channel("forward.u"));
  Append(&p->forward_v, f.Channel("forward.v"));
  if (has.dt && f.metadata().dt_motion == kDtMotionWholePixels) {
    // dt pairs whole pixels: the rows tap the pixel the renderer paired.
    for (size_t i = begin; i < p->forward_u.size(); ++i) {
      p->forward_u[i] = WholePixelMotion(p->forward_u[i]);
      p->forward_v[i] = WholePixelMotion(p->forward_v[i]);
    }
  }
  return Status::Ok();
}

// Channel c of frame f's terms, appended to t: the colour (less the emitted
// light where the gradients leave it out), the gradients, the link's dt,
// and their weights, dense here (BuildProblem drops them when all are 1).
void AppendChannelTerms(const FrameBuffers& f,
                        int c,
                        const FrameContents& has,
                        const ProblemOptions& options,
                        std::span<const float> zeros,
                        std::span<const float> ones,
                        ChannelTerms* t) {
  const bool variance = options.weights == WeightMode::kVariance;
  const size_t begin = t->color.size();
  Append(&t->color, f.LayerPlanes(Layer::kColor)[c]);
  if (has.split) {
    // C - E: the part of the colour the gradients describe.
    std::span<const float> e = f.LayerPlanes(Layer::kEmitted)[c];
    for (size_t i = 0; i < e.size(); ++i) t->color[begin + i] -= e[i];
  }
  Append(&t->gx, has.gradients ? f.LayerPlanes(Layer::kDx)[c] : zeros);
  Append(&t->gy, has.gradients ? f.LayerPlanes(Layer::kDy)[c] : zeros);
  if (has.links) Append(&t->dt, has.dt ? f.LayerPlanes(Layer::kDt)[c] : zeros);
  auto weights = [&](Layer layer, std::vector<float>* w) {
    std::vector<float> plane = InverseStdDev(f.LayerPlanes(layer)[c], options.variance_floor);
    Append(w, plane.empty() ? ones : plane);
  };
  const size_t color_begin = t->w_color.size();
  if (variance) weights(Layer::kVariance, &t->w_color);
  if (!has.gradients) {
    Append(&t->w_gx, zeros);
    Append(&t->w_gy, zeros);
  } else if (variance) {
    weights(Layer::kDxVariance, &t->w_gx);
    weights(Layer::kDyVariance, &t->w_gy);
  } else {
    Append(&t->w_gx, ones);
    Append(&t->w_gy, ones);
  }
  if (!has.links) return;
  if (variance && has.dt) {
    weights(Layer::kDtVariance, &t->w_dt);
  } else if (variance) {
    // Target 0: the colour's weight (the data term's balance is kept);
    // beta_zero is applied by BuildProblem.
    t->w_dt.insert(t->w_dt.end(), t->w_color.begin() + long(color_begin), t->w_color.end());
  } else {
    Append(&t->w_dt, ones);  // without variance weights, dt or target 0
  }
}

}  // namespace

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
  const size_t n = size_t(p.pixels_per_frame());
  const std::vector<float> zeros(n, 0.0f), ones(n, 1.0f);
  // Whether every gradient and temporal weight is 1 (then they stay empty,
  // which the dct and the preconditioners take as uniform).
  bool uniform_gradients = !variance, uniform_temporal = !variance;
  int with_gradients = 0, with_dt = 0, target_zero = 0;
  std::vector<bool> zero_links;  // per link: target 0 (no dt)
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
    std::vector<Layer> layers;
    if (Status s = FrameLayers(options, f.Layers(), &layers); !s.ok()) {
      return Errorf("problem: frame {}: {}", k, s.message());
    }
    FrameContents has;
    has.gradients = f.HasLayer(Layer::kDx);
    has.links = temporal && k + 1 < frames.size();
    has.dt = has.links && f.HasLayer(Layer::kDt);
    has.split = SplitsEmitted(f.metadata(), f.HasLayer(Layer::kEmitted));
    with_gradients += has.gradients;
    if (has.links && !has.dt) uniform_temporal = false;
    if (!has.gradients) uniform_gradients = false;
    if (has.links) {
      TGPT_RETURN_IF_ERROR(AppendLink(f, *frames[k + 1], k, has, options, &p));
      with_dt += has.dt;
      target_zero += !has.dt;
      zero_links.push_back(!has.dt);
    }
    for (int c = 0; c < 3; ++c) AppendChannelTerms(f, c, has, options, zeros, ones, &p.channels[c]);
  }
  if (target_zero > 0) {
    // Each link carries its own weight, beta (dt) or beta_zero (target 0),
    // so either may be 0 without the other.
    p.beta = 1.0;
    for (ChannelTerms& t : p.channels) {
      for (size_t k = 0; k < zero_links.size(); ++k) {
        const float scale = float(zero_links[k] ? options.beta_zero : options.beta);
        for (size_t i = k * n; i < (k + 1) * n; ++i) t.w_dt[i] *= scale;
      }
    }
  }
  for (ChannelTerms& t : p.channels) {
    if (uniform_gradients) t.w_gx.clear(), t.w_gy.clear();
    if (uniform_temporal) t.w_dt.clear();
  }
  p.terms = {"data"};
  if (with_gradients > 0) p.terms.insert(p.terms.end(), {"dx", "dy"});
  if (with_dt > 0) p.terms.push_back("dt");
  if (target_zero > 0) p.terms.push_back("dt=0");
  TGPT_RETURN_IF_ERROR(p.Validate());
  *problem = std::move(p);
  return Status::Ok();
}

}  // namespace tgpt
