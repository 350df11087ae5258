// Sliding windows for long sequences (Manzi et al. 2016).
//
// A sequence is solved in windows of `window` consecutive frames, starting
// every `step` frames (10 and 5 by default, as in the reference
// implementation); the last window ends at the last frame. Frames solved by
// several windows are blended with Hann weights, which fall towards a
// window's ends where its temporal terms see only one side. Peak memory grows
// with the window, not with the sequence, and a window reads only its frames.
#pragma once

#include <vector>

#include "io/status.h"

namespace tgpt {

/// Frames [begin, end) of a sequence, as indices into its frame list.
struct FrameWindow {
  int begin = 0;
  int end = 0;
  int size() const { return end - begin; }
};

/// The windows covering `frames` frames; every frame is in at least one.
Status PlanWindows(int frames, int window, int step, std::vector<FrameWindow>* windows);

/// The Hann blending weight of position `t` in a window of `size` frames:
/// sin^2(pi (t + 1/2) / size), positive everywhere, 1 for a single frame.
double HannWeight(int t, int size);

}  // namespace tgpt
