#include "io/validate.h"

#include <oneapi/tbb/parallel_for.h>

#include <cmath>
#include <limits>

namespace tgpt {
namespace {

ChannelStats StatsOf(const std::string& name, std::span<const float> plane) {
  ChannelStats s;
  s.channel = name;
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  double sum = 0;
  int64_t finite = 0;
  for (float v : plane) {
    if (std::isnan(v)) {
      ++s.nan_count;
    } else if (std::isinf(v)) {
      ++s.inf_count;
    } else {
      lo = std::min(lo, double(v));
      hi = std::max(hi, double(v));
      sum += v;
      ++finite;
    }
  }
  if (finite > 0) {
    s.min = lo;
    s.max = hi;
    s.mean = sum / double(finite);
  }
  return s;
}

}  // namespace

std::vector<ChannelStats> ComputeChannelStats(const FrameBuffers& frame) {
  const std::vector<std::string> names = frame.ChannelNames();
  std::vector<ChannelStats> stats(names.size());
  tbb::parallel_for(size_t(0), names.size(), [&](size_t i) {
    stats[i] = StatsOf(names[i], frame.Channel(names[i]));
  });
  return stats;
}

namespace {

// Counts `channels`' NaN and Inf in `frame`; *counts lists them per
// channel. Returns the total.
int64_t CountNonFinite(const std::vector<std::string>& channels,
                       const FrameBuffers& frame,
                       std::string* counts) {
  int64_t total = 0;
  for (const std::string& name : channels) {
    int64_t nan = 0, inf = 0;
    for (float v : frame.Channel(name)) {
      if (!std::isfinite(v)) (std::isnan(v) ? nan : inf) += 1;
    }
    if (nan + inf > 0) {
      *counts += fmt::format("{}{} {} NaN {} Inf", counts->empty() ? "" : ", ", name, nan, inf);
      total += nan + inf;
    }
  }
  return total;
}

}  // namespace

Status CheckFinite(const std::string& path,
                   const std::vector<std::string>& channels,
                   bool sanitize,
                   FrameBuffers* frame,
                   std::string* report) {
  std::string counts;
  const int64_t total = CountNonFinite(channels, *frame, &counts);
  if (total == 0) return Status::Ok();
  if (!sanitize) {
    return Errorf(
        "{}: {} non-finite values ({}); use --sanitize to set them to 0", path, total, counts);
  }
  for (const std::string& name : channels) {
    for (float& v : frame->Channel(name)) {
      if (!std::isfinite(v)) v = 0.0f;
    }
  }
  if (report != nullptr) {
    *report += fmt::format("{}: set {} non-finite values to 0 ({})\n", path, total, counts);
  }
  return Status::Ok();
}

Status RequireFinite(const std::string& path,
                     const std::vector<std::string>& channels,
                     const FrameBuffers& frame) {
  std::string counts;
  const int64_t total = CountNonFinite(channels, frame, &counts);
  if (total == 0) return Status::Ok();
  return Errorf("{}: {} non-finite values ({})", path, total, counts);
}

}  // namespace tgpt
