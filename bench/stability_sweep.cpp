// The stability sweep: every solver on alpha from 1e-6 to 1e6 and values
// scaled from 1e-8 to 1e8. Each cell says whether the output is finite (or
// the solver refused with an error) and how far it is from the dct answer
// (max relative difference), on a synthetic 64 x 64 RGB frame. The
// "+ features" row runs the feature regression on irls' answer, with flat
// aux layers (the frame has none), so it is the answer-guided fit alone.
//
//   build/bench/stability_sweep > out/bench/stability.md
#include <cmath>
#include <cstdio>

#include "bench/synthetic.h"
#include "reconstruct/feature_regression.h"
#include "reconstruct/reconstruct_frame.h"

namespace tgpt::bench {

// The feature regression on r's answer, with flat albedo, normal and depth.
Status Guide(const ScreenedPoissonProblem& p, ReconstructResult* r) {
  const size_t n = size_t(p.pixels_per_frame());
  const std::vector<float> half(n, 0.5f), zero(n, 0.0f), one(n, 1.0f);
  FeatureFrame f;
  for (int c = 0; c < 3; ++c) {
    f.color[size_t(c)] = p.channels[size_t(c)].color;
    f.albedo[size_t(c)] = half;
    f.normal[size_t(c)] = c == 2 ? one : zero;
  }
  f.depth = one;
  RegressionSummary summary;
  return RegressOnFeatures(
      FeatureRegressionOptions{}, p.width, p.height, std::span(&f, 1), r->channels, &summary);
}

int Main() {
  struct Config {
    std::string name;
    SolverOptions options;
    bool features = false;
  };
  std::vector<Config> configs;
  auto add = [&](const std::string& name, const std::string& kind, auto tweak) {
    SolverOptions o;
    o.solver = kind;
    tweak(&o);
    configs.push_back({name, o});
  };
  add("dct", "dct", [](SolverOptions*) {});
  for (PreconditionerType pc : {PreconditionerType::kNone,
                                PreconditionerType::kJacobi,
                                PreconditionerType::kDct,
                                PreconditionerType::kMultigrid}) {
    add(std::string("cg ") + PreconditionerName(pc), "cg", [pc](SolverOptions* o) {
      o->cg.preconditioner = pc;
      o->cg.max_iterations = 5000;
    });
  }
  add("irls default", "irls", [](SolverOptions*) {});
  add("irls L1D", "irls", [](SolverOptions* o) { IrlsPreset("L1D", &o->irls); });
  add("irls default + features", "irls", [](SolverOptions*) {});
  configs.back().features = true;
  add("admm", "admm", [](SolverOptions*) {});
  add("pdhg", "pdhg", [](SolverOptions*) {});
  add("ceres huber", "ceres", [](SolverOptions* o) { o->ceres.loss = CeresLoss::kHuber; });
  const double alphas[] = {1e-6, 1e-3, 0.2, 1e3, 1e6};
  const double scales[] = {1e-8, 1.0, 1e8};
  std::printf(
      "| solver | alpha | values x1e-8 | values x1 | values x1e8 |\n|---|---|---|---|---|\n");
  for (const Config& c : configs) {
    for (double alpha : alphas) {
      std::printf("| %s | %g |", c.name.c_str(), alpha);
      for (double scale : scales) {
        ScreenedPoissonProblem p = SyntheticProblem(64, 64, 1, false);
        p.alpha = alpha;
        for (ChannelTerms& t : p.channels) {
          for (std::vector<float>* v : {&t.color, &t.gx, &t.gy}) {
            for (float& x : *v) x = float(x * scale);
          }
        }
        SolverOptions dct;
        dct.solver = "dct";
        ReconstructResult ref, r;
        const bool ref_ok = SolveProblem(p, dct, &ref).ok();
        Status s = SolveProblem(p, c.options, &r);
        if (s.ok() && c.features) s = Guide(p, &r);
        if (!s.ok()) {
          std::printf(" error: %s |", s.message().c_str());
          continue;
        }
        bool finite = true;
        double err = 0, mag = 0;
        for (size_t ch = 0; ch < r.channels.size(); ++ch) {
          for (size_t i = 0; i < r.channels[ch].size(); ++i) {
            finite = finite && std::isfinite(r.channels[ch][i]);
            if (ref_ok) {
              err = std::max(err, double(std::abs(r.channels[ch][i] - ref.channels[ch][i])));
              mag = std::max(mag, double(std::abs(ref.channels[ch][i])));
            }
          }
        }
        if (!finite) {
          std::printf(" NON-FINITE |");
        } else {
          std::printf(" finite, %s, %.1e |",
                      TerminationName(r.summaries[0].termination),
                      mag > 0 ? err / mag : err);
        }
      }
      std::printf("\n");
    }
  }
  return 0;
}

}  // namespace tgpt::bench

int main() { return tgpt::bench::Main(); }
