// Scenes for the renderer tests: JSON text written to a scratch folder and loaded.
#pragma once

#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "render/path_tracer.h"
#include "render/scene.h"
#include "tests/test_util.h"

namespace tgpt::testing {

/// Writes `json` as scene.json in `dir` and loads it; a load error fails the test.
inline SceneDescription LoadSceneText(const ScratchDir& dir, const std::string& json) {
  const std::string path = dir.File("scene.json");
  std::ofstream(path) << json;
  SceneDescription scene;
  Status s = LoadScene(path, &scene);
  EXPECT_TRUE(s.ok()) << s.message();
  return scene;
}

/// Renders frame 0 of `scene` in pt mode at `spp` samples per pixel; a
/// render error fails the test.
inline FrameBuffers RenderPt(const SceneDescription& scene, int spp, uint32_t seed = 1) {
  RenderOptions o;
  o.spp = spp;
  o.seed = seed;
  FrameBuffers f;
  RenderStats stats;
  const Status s = RenderFrame(scene, 0, o, &f, &stats);
  EXPECT_TRUE(s.ok()) << s.message();
  return f;
}

}  // namespace tgpt::testing
