// tgpt metrics: error and flicker metrics of a sequence against a reference.
#include <iostream>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/sequence.h"
#include "metrics/metrics.h"

namespace tgpt {
namespace {

struct MetricsArgs {
  std::string ref, test, frames, json;
  bool quiet = false;
};

int RunMetrics(const MetricsArgs& a) {
  SequencePattern ref_pattern, test_pattern;
  if (Status s = SequencePattern::Parse(a.ref, &ref_pattern); !s.ok()) return ReportError(s);
  if (Status s = SequencePattern::Parse(a.test, &test_pattern); !s.ok()) return ReportError(s);
  std::vector<int> frames;
  if (Status s = ResolveFrames(test_pattern, a.frames, &frames); !s.ok()) return ReportError(s);
  FrameSequence ref, test;
  if (Status s = FrameSequence::Open(ref_pattern, frames, {Layer::kColor}, &ref); !s.ok())
    return ReportError(s);
  if (Status s = FrameSequence::Open(test_pattern, frames, {Layer::kColor}, &test); !s.ok())
    return ReportError(s);
  if (ref.width() != test.width() || ref.height() != test.height()) {
    return ReportError(Errorf("{}: size {}x{} differs from the reference's {}x{}",
                              test.path(0),
                              test.width(),
                              test.height(),
                              ref.width(),
                              ref.height()));
  }
  std::vector<std::string> read = ref.paths();
  read.insert(read.end(), test.paths().begin(), test.paths().end());
  if (Status s = CheckJsonPath(a.json, read, {}); !s.ok()) return ReportError(s);
  nlohmann::json report = {{"command", "metrics"},
                           {"ref", a.ref},
                           {"test", a.test},
                           {"frames", nlohmann::json::array()}};
  double sum_rel = 0, sum_mse = 0, sum_ssim = 0, sum_t = 0, sum_tof = 0;
  double sum_floor = 0, sum_t_floor = 0;
  int pairs = 0, floors = 0, t_floors = 0;
  const std::vector<std::string> rgb = {"R", "G", "B"};
  // The reference's noise floor needs its Variance layer, where it has one.
  std::vector<std::string> ref_channels = rgb;
  bool ref_variance = true;
  for (int i = 0; i < ref.size() && ref_variance; ++i) {
    for (const char* v : {"Variance.R", "Variance.G", "Variance.B"})
      ref_variance = ref_variance && ref.header(i).HasChannel(v);
  }
  if (ref_variance)
    ref_channels.insert(ref_channels.end(), {"Variance.R", "Variance.G", "Variance.B"});
  FrameBuffers prev_ref, prev_test;
  ProgressBar progress("metrics", test.size(), a.quiet);
  for (int i = 0; i < test.size(); ++i) {
    FrameBuffers r, t;
    if (Status s = ref.Read(i, &r, ref_channels); !s.ok()) return ReportError(s);
    if (Status s = test.Read(i, &t, rgb); !s.ok()) return ReportError(s);
    FrameMetrics m;
    if (Status s = CompareFrames(t, r, &m); !s.ok())
      return ReportError(Errorf("{}: {}", test.path(i), s.message()));
    nlohmann::json fj = {
        {"frame", test.frame_number(i)}, {"relMSE", m.rel_mse}, {"MSE", m.mse}, {"SSIM", m.ssim}};
    if (m.rel_mse_floor >= 0) {
      fj["relMSE_reference_floor"] = m.rel_mse_floor;
      sum_floor += m.rel_mse_floor;
      ++floors;
    }
    const bool consecutive = i > 0 && test.frame_number(i) == test.frame_number(i - 1) + 1;
    if (consecutive) {
      PairMetrics p;
      if (Status s = CompareFramePairs(prev_test, t, prev_ref, r, &p); !s.ok())
        return ReportError(s);
      fj["temporal_relMSE"] = p.temporal_rel_mse;
      fj["tOF"] = p.tof;
      if (p.temporal_rel_mse_floor >= 0) {
        fj["temporal_relMSE_reference_floor"] = p.temporal_rel_mse_floor;
        sum_t_floor += p.temporal_rel_mse_floor;
        ++t_floors;
      }
      sum_t += p.temporal_rel_mse;
      sum_tof += p.tof;
      ++pairs;
    }
    sum_rel += m.rel_mse, sum_mse += m.mse, sum_ssim += m.ssim;
    report["frames"].push_back(fj);
    prev_ref = std::move(r);
    prev_test = std::move(t);
    progress.Update(i + 1);
  }
  progress.Finish();
  const double n = test.size();
  nlohmann::json mean = {{"relMSE", sum_rel / n}, {"MSE", sum_mse / n}, {"SSIM", sum_ssim / n}};
  if (pairs > 0) {
    mean["temporal_relMSE"] = sum_t / pairs;
    mean["tOF"] = sum_tof / pairs;
  }
  if (floors > 0) mean["relMSE_reference_floor"] = sum_floor / floors;
  if (t_floors > 0) mean["temporal_relMSE_reference_floor"] = sum_t_floor / t_floors;
  report["mean"] = mean;
  // With --json - the JSON owns stdout; the one-line summary goes to stderr.
  std::ostream& text = a.json == "-" ? std::cerr : std::cout;
  text << fmt::format("{} frames: relMSE {:.6g}  MSE {:.6g}  SSIM {:.4f}",
                      test.size(),
                      sum_rel / n,
                      sum_mse / n,
                      sum_ssim / n);
  if (pairs > 0)
    text << fmt::format("  temporal relMSE {:.6g}  tOF {:.4f}", sum_t / pairs, sum_tof / pairs);
  if (floors > 0) {
    text << fmt::format("  (reference noise floor: relMSE {:.3g}", sum_floor / floors);
    if (t_floors > 0) text << fmt::format(", temporal {:.3g}", sum_t_floor / t_floors);
    text << ")";
  }
  text << "\n";
  if (!a.json.empty()) {
    if (Status s = WriteJson(a.json, report); !s.ok()) return ReportError(s);
  }
  return 0;
}

}  // namespace

void AddMetricsCommand(CLI::App& app, CommandRunner* run) {
  auto a = std::make_shared<MetricsArgs>();
  CLI::App* cmd = app.add_subcommand(
      "metrics", "relMSE, MSE, SSIM, the flicker metric and tOF against a reference");
  cmd->add_option("--ref", a->ref, "Reference frames, e.g. 'ref.%04d.exr'")->required();
  cmd->add_option("--test", a->test, "Frames to score, e.g. 'rec.%04d.exr'")->required();
  cmd->add_option(
      "--frames", a->frames, "Frames: 1-10, 1-10x2, 3,5,7 (default: all test frames on disk)");
  cmd->add_option("--json", a->json, "Write per-frame and mean metrics as JSON ('-' for stdout)");
  cmd->add_flag("--quiet", a->quiet, "No progress bar");
  cmd->callback([a, run] { *run = [a] { return RunMetrics(*a); }; });
}

}  // namespace tgpt
