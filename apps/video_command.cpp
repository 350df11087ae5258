// tgpt video: tonemapped H.264 video of frame sequences, optionally side by side.
#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/sequence.h"
#include "io/video.h"

namespace tgpt {
namespace {

struct VideoArgs {
  std::string in, out, frames, side_by_side, labels;
  std::string tonemap = "filmic";
  double exposure = 0;
  double fps = 24;
  bool quiet = false;
};

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    const size_t comma = s.find(',', start);
    parts.push_back(
        s.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return parts;
}

// Opens every pattern's colour for the frames of the first (--frames, or all
// on disk), all of one size, since the panels are laid side by side.
Status OpenInputs(const std::vector<std::string>& patterns,
                  const std::string& frames_arg,
                  std::vector<FrameSequence>* inputs,
                  std::vector<int>* frames) {
  inputs->clear();
  inputs->resize(patterns.size());
  for (size_t i = 0; i < patterns.size(); ++i) {
    SequencePattern p;
    if (Status s = SequencePattern::Parse(patterns[i], &p); !s.ok()) return s;
    if (i == 0) {
      if (Status s = ResolveFrames(p, frames_arg, frames); !s.ok()) return s;
    }
    FrameSequence& in = (*inputs)[i];
    if (Status s = FrameSequence::Open(p, *frames, {Layer::kColor}, &in); !s.ok()) return s;
    const FrameSequence& first = (*inputs)[0];
    if (in.width() != first.width() || in.height() != first.height()) {
      return Errorf("{}: size {}x{} differs from {}'s {}x{}",
                    in.path(0),
                    in.width(),
                    in.height(),
                    first.path(0),
                    first.width(),
                    first.height());
    }
  }
  return Status::Ok();
}

int RunVideo(const VideoArgs& a) {
  Tonemap tonemap;
  if (!ParseTonemap(a.tonemap, &tonemap))
    return ReportError(Errorf("--tonemap '{}': use filmic, reinhard or clamp", a.tonemap));
  if (!std::isfinite(a.exposure)) return ReportError(Status::Error("--exposure must be finite"));
  if (a.in.empty() == a.side_by_side.empty()) {
    return ReportError(Status::Error("give exactly one of --in or --side-by-side"));
  }
  const std::vector<std::string> patterns =
      a.in.empty() ? Split(a.side_by_side) : std::vector<std::string>{a.in};
  const std::vector<std::string> labels =
      a.labels.empty() ? std::vector<std::string>() : Split(a.labels);
  if (!labels.empty() && labels.size() != patterns.size()) {
    return ReportError(
        Errorf("--labels has {} labels for {} inputs", labels.size(), patterns.size()));
  }
  std::vector<FrameSequence> inputs;
  std::vector<int> frames;
  if (Status s = OpenInputs(patterns, a.frames, &inputs, &frames); !s.ok()) return ReportError(s);
  std::vector<std::string> read;
  for (const FrameSequence& s : inputs) read.insert(read.end(), s.paths().begin(), s.paths().end());
  if (Status s = CheckOutputsAreNotInputs(read, {a.out}); !s.ok()) return ReportError(s);
  const int panel_w = inputs[0].width(), h = inputs[0].height();
  const int w = panel_w * int(patterns.size());
  VideoWriter writer;
  if (Status s = writer.Open(a.out, w, h, a.fps); !s.ok()) return ReportError(s);
  Rgb8Image panel, image;
  image.width = w;
  image.height = h;
  image.rgb.assign(size_t(w) * h * 3, 0);
  ProgressBar progress("video", int(frames.size()), a.quiet);
  const std::vector<std::string> rgb = {"R", "G", "B"};
  for (size_t f = 0; f < frames.size(); ++f) {
    for (size_t i = 0; i < inputs.size(); ++i) {
      FrameBuffers frame;
      if (Status s = inputs[i].Read(int(f), &frame, rgb); !s.ok()) return ReportError(s, &progress);
      if (Status s = ToDisplay(frame, a.exposure, tonemap, &panel); !s.ok())
        return ReportError(s, &progress);
      if (!labels.empty()) BurnLabel(labels[i], &panel);
      for (int y = 0; y < h; ++y) {
        std::copy_n(panel.rgb.data() + size_t(y) * panel_w * 3,
                    size_t(panel_w) * 3,
                    image.rgb.data() + (size_t(y) * w + size_t(i) * panel_w) * 3);
      }
    }
    if (Status s = writer.Write(image); !s.ok()) return ReportError(s, &progress);
    progress.Update(int(f) + 1);
  }
  progress.Finish();
  if (Status s = writer.Finish(); !s.ok()) return ReportError(s);
  return 0;
}

}  // namespace

void AddVideoCommand(CLI::App& app, CommandRunner* run) {
  auto a = std::make_shared<VideoArgs>();
  CLI::App* cmd =
      app.add_subcommand("video", "Tonemapped 8-bit H.264 MP4 of frame sequences (ffmpeg)");
  cmd->add_option("--in", a->in, "Frames, e.g. 'rec.%04d.exr'");
  cmd->add_option("--side-by-side",
                  a->side_by_side,
                  "Comma-separated patterns shown left to right, instead of --in");
  cmd->add_option("--labels", a->labels, "Comma-separated labels burned into each panel");
  cmd->add_option("--out", a->out, "Output .mp4")->required();
  cmd->add_option("--frames", a->frames, "Frames: 1-10, 1-10x2, 3,5,7 (default: all on disk)");
  cmd->add_option("--exposure", a->exposure, "Exposure in stops (default 0)");
  cmd->add_option(
      "--tonemap", a->tonemap, "filmic (default), reinhard or clamp; then the sRGB OETF");
  cmd->add_option("--fps", a->fps, "Frames per second (default 24)");
  cmd->add_flag("--quiet", a->quiet, "No progress bar");
  cmd->callback([a, run] { *run = [a] { return RunVideo(*a); }; });
}

}  // namespace tgpt
