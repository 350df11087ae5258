#include "io/sequence.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <filesystem>
#include <set>

namespace tgpt {
namespace {

namespace fs = std::filesystem;

// Frame lists longer than this are treated as typos ("1-1000000000").
constexpr int64_t kMaxFrames = 1000000;

bool ParseNonNegative(std::string_view s, int* value) {
  if (s.empty()) return false;
  for (char c : s) {
    if (c < '0' || c > '9') return false;
  }
  auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), *value);
  return ec == std::errc() && end == s.data() + s.size();
}

}  // namespace

Status SequencePattern::Parse(const std::string& pattern, SequencePattern* out) {
  SequencePattern p;
  p.text_ = pattern;
  if (pattern.empty()) return Status::Error("empty file pattern");
  const size_t percent = pattern.find('%');
  const size_t hash = pattern.find('#');
  if (percent != std::string::npos && hash != std::string::npos) {
    return Errorf("{}: pattern mixes '%' and '#' placeholders", pattern);
  }
  if (percent != std::string::npos) {
    // %d or %0Nd
    size_t i = percent + 1;
    int digits = 0;
    if (i < pattern.size() && pattern[i] == '0') {
      ++i;
      size_t start = i;
      while (i < pattern.size() && std::isdigit(static_cast<unsigned char>(pattern[i]))) ++i;
      if (i == start ||
          !ParseNonNegative(std::string_view(pattern).substr(start, i - start), &digits) ||
          digits < 1 || digits > 9) {
        return Errorf("{}: malformed placeholder; use %d or %0Nd with N in 1-9", pattern);
      }
    }
    if (i >= pattern.size() || pattern[i] != 'd') {
      return Errorf("{}: malformed placeholder; use %d or %0Nd with N in 1-9", pattern);
    }
    p.prefix_ = pattern.substr(0, percent);
    p.suffix_ = pattern.substr(i + 1);
    p.digits_ = digits;
    p.has_placeholder_ = true;
  } else if (hash != std::string::npos) {
    size_t end = hash;
    while (end < pattern.size() && pattern[end] == '#') ++end;
    p.prefix_ = pattern.substr(0, hash);
    p.suffix_ = pattern.substr(end);
    p.digits_ = int(end - hash);
    p.has_placeholder_ = true;
    if (p.digits_ > 9) return Errorf("{}: more than 9 '#' in the placeholder", pattern);
  }
  if (p.has_placeholder_ &&
      (p.suffix_.find('%') != std::string::npos || p.suffix_.find('#') != std::string::npos)) {
    return Errorf("{}: pattern has more than one placeholder", pattern);
  }
  *out = std::move(p);
  return Status::Ok();
}

std::string SequencePattern::Path(int frame) const {
  if (!has_placeholder_) return text_;
  return fmt::format("{}{:0{}d}{}", prefix_, frame, digits_, suffix_);
}

Status SequencePattern::ListFrames(std::vector<int>* frames) const {
  frames->clear();
  if (!has_placeholder_) {
    std::error_code ec;
    if (fs::exists(text_, ec)) frames->push_back(0);
    return Status::Ok();
  }
  // "dir/name." splits into the folder "dir" and the file-name head "name.";
  // "dir/" has an empty head.
  const fs::path prefix_path(prefix_);
  const std::string head = prefix_path.filename().string();
  fs::path folder = prefix_path.parent_path();
  if (folder.empty()) folder = ".";
  std::error_code ec;
  fs::directory_iterator it(folder, ec);
  if (ec) return Errorf("{}: cannot list folder '{}': {}", text_, folder.string(), ec.message());
  for (const fs::directory_entry& entry : it) {
    const std::string name = entry.path().filename().string();
    if (name.size() <= head.size() + suffix_.size()) continue;
    if (name.compare(0, head.size(), head) != 0) continue;
    if (name.compare(name.size() - suffix_.size(), suffix_.size(), suffix_) != 0) continue;
    const std::string_view digits =
        std::string_view(name).substr(head.size(), name.size() - head.size() - suffix_.size());
    int frame = 0;
    if (!ParseNonNegative(digits, &frame)) continue;
    // Only the padding this pattern writes: frame 7 of "%04d" is "0007", not "07".
    if (fs::path(Path(frame)).filename().string() != name) continue;
    frames->push_back(frame);
  }
  std::sort(frames->begin(), frames->end());
  frames->erase(std::unique(frames->begin(), frames->end()), frames->end());
  return Status::Ok();
}

Status ParseFrameList(std::string_view spec, std::vector<int>* frames) {
  frames->clear();
  if (spec.empty()) return Status::Error("empty frame list");
  std::set<int> seen;
  size_t start = 0;
  while (true) {
    const size_t comma = spec.find(',', start);
    const std::string_view item = spec.substr(
        start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    auto bad = [&](std::string_view why) {
      return Errorf("frame list '{}': '{}' {}", spec, item, why);
    };
    if (item.empty()) return bad("is empty (expected N, A-B or A-BxS)");
    int first = 0, last = 0, step = 1;
    const size_t dash = item.find('-');
    if (dash == std::string_view::npos) {
      if (!ParseNonNegative(item, &first)) return bad("is not a frame number");
      last = first;
    } else {
      const std::string_view a = item.substr(0, dash);
      std::string_view b = item.substr(dash + 1);
      const size_t x = b.find('x');
      if (x != std::string_view::npos) {
        if (!ParseNonNegative(b.substr(x + 1), &step) || step < 1) {
          return bad("has a bad step (expected A-BxS with S >= 1)");
        }
        b = b.substr(0, x);
      }
      if (!ParseNonNegative(a, &first) || !ParseNonNegative(b, &last)) {
        return bad("is not a range A-B of non-negative frame numbers");
      }
      if (last < first) return bad("is a descending range");
    }
    if (int64_t(frames->size()) + (int64_t(last) - first) / step + 1 > kMaxFrames) {
      return Errorf("frame list '{}' has more than {} frames", spec, kMaxFrames);
    }
    for (int64_t f = first; f <= last; f += step) {
      if (!seen.insert(int(f)).second)
        return Errorf("frame list '{}' names frame {} twice", spec, f);
      frames->push_back(int(f));
    }
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return Status::Ok();
}

Status ResolveFrames(const SequencePattern& pattern,
                     const std::string& frame_list,
                     std::vector<int>* frames) {
  if (!frame_list.empty()) {
    if (pattern.is_single_file()) {
      return Errorf("{}: --frames needs a pattern with %04d or ####", pattern.text());
    }
    return ParseFrameList(frame_list, frames);
  }
  TGPT_RETURN_IF_ERROR(pattern.ListFrames(frames));
  if (frames->empty()) return Errorf("{}: no matching files", pattern.text());
  return Status::Ok();
}

Status FrameSequence::Open(const SequencePattern& pattern,
                           const std::vector<int>& frames,
                           const std::vector<Layer>& required_layers,
                           FrameSequence* out,
                           const std::string& layers,
                           std::string_view needed_by) {
  FrameSequence seq;
  if (frames.empty()) return Errorf("{}: no frames to read", pattern.text());
  for (int frame : frames) {
    const std::string path = pattern.Path(frame);
    std::error_code ec;
    if (!fs::exists(path, ec)) {
      return Errorf("{}: no such file (frame {} of sequence {})", path, frame, pattern.text());
    }
    FrameHeader header;
    TGPT_RETURN_IF_ERROR(ReadFrameHeader(path, &header));
    if (seq.headers_.empty())
      TGPT_RETURN_IF_ERROR(LayerMap::ForFile(path, header, layers, &seq.map_));
    TGPT_RETURN_IF_ERROR(seq.map_.MapHeader(path, &header));
    for (Layer layer : required_layers) {
      if (!header.HasLayer(layer)) {
        std::string missing;
        for (std::string_view c : LayerChannels(layer)) {
          if (!header.HasChannel(c)) missing += fmt::format("{}{}", missing.empty() ? "" : " ", c);
        }
        return Errorf("{}: missing layer '{}' (channels {}){}",
                      path,
                      LayerName(layer),
                      missing,
                      needed_by.empty() ? "" : fmt::format(" ({})", needed_by));
      }
    }
    if (!seq.headers_.empty() && (header.width != seq.width_ || header.height != seq.height_)) {
      return Errorf("{}: size {}x{} differs from {}x{} of {}",
                    path,
                    header.width,
                    header.height,
                    seq.width_,
                    seq.height_,
                    seq.paths_.front());
    }
    seq.width_ = header.width;
    seq.height_ = header.height;
    seq.frames_.push_back(frame);
    seq.paths_.push_back(path);
    seq.headers_.push_back(std::move(header));
  }
  *out = std::move(seq);
  return Status::Ok();
}

Status FrameSequence::Read(int index,
                           FrameBuffers* frame,
                           const std::vector<std::string>& channels) const {
  TGPT_RETURN_IF_ERROR(ReadMappedFrame(paths_[index], map_, frame, channels));
  if (frame->width() != width_ || frame->height() != height_) {
    return Errorf("{}: size changed while reading", paths_[index]);
  }
  return Status::Ok();
}

Status CheckOutputsAreNotInputs(const std::vector<std::string>& inputs,
                                const std::vector<std::string>& outputs) {
  std::set<std::string> input_set;
  for (const std::string& in : inputs) {
    std::error_code ec;
    input_set.insert(fs::weakly_canonical(in, ec).string());
  }
  for (const std::string& out : outputs) {
    std::error_code ec;
    if (input_set.count(fs::weakly_canonical(out, ec).string())) {
      return Errorf("{}: refusing to overwrite an input of this run", out);
    }
  }
  return Status::Ok();
}

}  // namespace tgpt
