#include "reconstruct/temporal_window.h"

#include <cmath>
#include <numbers>

namespace tgpt {

Status PlanWindows(int frames, int window, int step, std::vector<FrameWindow>* windows) {
  windows->clear();
  if (frames < 1) return Status::Error("no frames to solve");
  if (window < 1) return Errorf("--window {}: must be >= 1", window);
  if (step < 1 || step > window)
    return Errorf("--step {}: must be in 1..{} (the window)", step, window);
  if (frames <= window) {
    windows->push_back({0, frames});
    return Status::Ok();
  }
  for (int begin = 0;; begin += step) {
    if (begin + window >= frames) {
      windows->push_back({frames - window, frames});
      break;
    }
    windows->push_back({begin, begin + window});
  }
  return Status::Ok();
}

double HannWeight(int t, int size) {
  const double s = std::sin(std::numbers::pi * (t + 0.5) / size);
  return s * s;
}

}  // namespace tgpt
