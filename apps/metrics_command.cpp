// tgpt metrics: error and flicker metrics of a sequence against a reference.
#include <iostream>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/sequence.h"
#include "io/validate.h"
#include "metrics/metrics.h"

namespace tgpt {
namespace {

struct MetricsArgs {
  std::string ref, test, frames, json;
  bool quiet = false;
};

// The running sums of the per-frame and per-pair metrics, and their means.
struct MetricSums {
  double rel = 0, mse = 0, ssim = 0, temporal = 0, tof = 0, floor = 0, temporal_floor = 0;
  int frames = 0, pairs = 0, floors = 0, temporal_floors = 0;

  // Adds frame m's metrics to the sums and to its JSON entry fj.
  void AddFrame(const FrameMetrics& m, nlohmann::json* fj) {
    if (m.rel_mse_floor >= 0) {
      (*fj)["relMSE_reference_floor"] = m.rel_mse_floor;
      floor += m.rel_mse_floor;
      ++floors;
    }
    rel += m.rel_mse, mse += m.mse, ssim += m.ssim;
    ++frames;
  }
  // Adds the metrics of a frame and the one before it.
  void AddPair(const PairMetrics& p, nlohmann::json* fj) {
    (*fj)["temporal_relMSE"] = p.temporal_rel_mse;
    (*fj)["tOF"] = p.tof;
    if (p.temporal_rel_mse_floor >= 0) {
      (*fj)["temporal_relMSE_reference_floor"] = p.temporal_rel_mse_floor;
      temporal_floor += p.temporal_rel_mse_floor;
      ++temporal_floors;
    }
    temporal += p.temporal_rel_mse;
    tof += p.tof;
    ++pairs;
  }
  nlohmann::json Means() const {
    const double n = frames;
    nlohmann::json mean = {{"relMSE", rel / n}, {"MSE", mse / n}, {"SSIM", ssim / n}};
    if (pairs > 0) {
      mean["temporal_relMSE"] = temporal / pairs;
      mean["tOF"] = tof / pairs;
    }
    if (floors > 0) mean["relMSE_reference_floor"] = floor / floors;
    if (temporal_floors > 0)
      mean["temporal_relMSE_reference_floor"] = temporal_floor / temporal_floors;
    return mean;
  }
  // The one-line summary.
  std::string Summary() const {
    const double n = frames;
    std::string text = fmt::format(
        "{} frames: relMSE {:.6g}  MSE {:.6g}  SSIM {:.4f}", frames, rel / n, mse / n, ssim / n);
    if (pairs > 0)
      text += fmt::format("  temporal relMSE {:.6g}  tOF {:.4f}", temporal / pairs, tof / pairs);
    if (floors > 0) {
      text += fmt::format("  (reference noise floor: relMSE {:.3g}", floor / floors);
      if (temporal_floors > 0)
        text += fmt::format(", temporal {:.3g}", temporal_floor / temporal_floors);
      text += ")";
    }
    return text + "\n";
  }
};

// Opens the reference and test sequences' colour, of one size.
Status OpenSequences(const MetricsArgs& a, FrameSequence* ref, FrameSequence* test) {
  SequencePattern ref_pattern, test_pattern;
  TGPT_RETURN_IF_ERROR(SequencePattern::Parse(a.ref, &ref_pattern));
  TGPT_RETURN_IF_ERROR(SequencePattern::Parse(a.test, &test_pattern));
  // A single file takes no --frames, so it would be scored against the
  // reference's frame 0, whichever frame it is. (A single reference against
  // a sequence is a still, scored against every frame.)
  if (test_pattern.is_single_file() && !ref_pattern.is_single_file()) {
    return Errorf(
        "{}: one file, and --ref '{}' is a sequence: give the reference's frame as a file",
        a.test,
        a.ref);
  }
  std::vector<int> frames;
  TGPT_RETURN_IF_ERROR(ResolveFrames(test_pattern, a.frames, &frames));
  TGPT_RETURN_IF_ERROR(FrameSequence::Open(ref_pattern, frames, {Layer::kColor}, ref));
  TGPT_RETURN_IF_ERROR(FrameSequence::Open(test_pattern, frames, {Layer::kColor}, test));
  if (ref->width() != test->width() || ref->height() != test->height()) {
    return Errorf("{}: size {}x{} differs from the reference's {}x{}",
                  test->path(0),
                  test->width(),
                  test->height(),
                  ref->width(),
                  ref->height());
  }
  return Status::Ok();
}

// The reference's channels to read: its colour, and the Variance layer
// where every frame has one (its noise floor needs it).
std::vector<std::string> ReferenceChannels(const FrameSequence& ref) {
  std::vector<std::string> channels = {"R", "G", "B"};
  bool variance = true;
  for (int i = 0; i < ref.size() && variance; ++i) {
    for (const char* v : {"Variance.R", "Variance.G", "Variance.B"})
      variance = variance && ref.header(i).HasChannel(v);
  }
  if (variance) channels.insert(channels.end(), {"Variance.R", "Variance.G", "Variance.B"});
  return channels;
}

int RunMetrics(const MetricsArgs& a) {
  FrameSequence ref, test;
  if (Status s = OpenSequences(a, &ref, &test); !s.ok()) return ReportError(s);
  std::vector<std::string> read = ref.paths();
  read.insert(read.end(), test.paths().begin(), test.paths().end());
  if (Status s = CheckJsonPath(a.json, read, {}); !s.ok()) return ReportError(s);
  nlohmann::json report = {{"command", "metrics"},
                           {"ref", a.ref},
                           {"test", a.test},
                           {"frames", nlohmann::json::array()}};
  const std::vector<std::string> ref_channels = ReferenceChannels(ref);
  MetricSums sums;
  FrameBuffers prev_ref, prev_test;
  ProgressBar progress("metrics", test.size(), a.quiet);
  for (int i = 0; i < test.size(); ++i) {
    FrameBuffers r, t;
    if (Status s = ref.Read(i, &r, ref_channels); !s.ok()) return ReportError(s, &progress);
    if (Status s = test.Read(i, &t, {"R", "G", "B"}); !s.ok()) return ReportError(s, &progress);
    // A NaN or Inf would make every score NaN, and a reported NaN reads as
    // a measurement.
    // (The reference's variance only sets the noise floor, which skips
    // non-finite values.)
    Status finite = RequireFinite(ref.path(i), {"R", "G", "B"}, r);
    if (finite.ok()) finite = RequireFinite(test.path(i), {"R", "G", "B"}, t);
    if (!finite.ok()) return ReportError(finite, &progress);
    FrameMetrics m;
    if (Status s = CompareFrames(t, r, &m); !s.ok())
      return ReportError(Errorf("{}: {}", test.path(i), s.message()), &progress);
    nlohmann::json fj = {
        {"frame", test.frame_number(i)}, {"relMSE", m.rel_mse}, {"MSE", m.mse}, {"SSIM", m.ssim}};
    sums.AddFrame(m, &fj);
    if (i > 0 && test.frame_number(i) == test.frame_number(i - 1) + 1) {
      PairMetrics p;
      if (Status s = CompareFramePairs(prev_test, t, prev_ref, r, &p); !s.ok())
        return ReportError(s, &progress);
      sums.AddPair(p, &fj);
    }
    report["frames"].push_back(fj);
    prev_ref = std::move(r);
    prev_test = std::move(t);
    progress.Update(i + 1);
  }
  progress.Finish();
  report["mean"] = sums.Means();
  // With --json - the JSON owns stdout; the one-line summary goes to stderr.
  (a.json == "-" ? std::cerr : std::cout) << sums.Summary();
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
