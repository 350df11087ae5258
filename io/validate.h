// Validation of frame contents: non-finite values and value ranges.
//
// A NaN or Inf in the input would spread through every solver, so consumers
// reject them by default, with counts per channel; --sanitize sets them to 0
// and reports the same counts.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "io/frame_buffers.h"
#include "io/status.h"

namespace tgpt {

/// Statistics of one channel.
struct ChannelStats {
  std::string channel;
  int64_t nan_count = 0;
  int64_t inf_count = 0;
  double min = 0;  // over finite values; 0 when there are none
  double max = 0;
  double mean = 0;

  int64_t non_finite() const { return nan_count + inf_count; }
};

/// Statistics of every channel of `frame`, sorted by channel name.
std::vector<ChannelStats> ComputeChannelStats(const FrameBuffers& frame);

/// Checks `channels` of `frame` (read from `path`) for NaN and Inf. With
/// `sanitize`, sets them to 0 and appends a one-line report to `report`;
/// without, returns an error with the counts. Returns the total found.
Status CheckFinite(const std::string& path,
                   const std::vector<std::string>& channels,
                   bool sanitize,
                   FrameBuffers* frame,
                   std::string* report);

/// The same check for a reader that offers no --sanitize (tgpt metrics): an
/// error with the counts where `channels` of `frame` hold NaN or Inf.
Status RequireFinite(const std::string& path,
                     const std::vector<std::string>& channels,
                     const FrameBuffers& frame);

}  // namespace tgpt
