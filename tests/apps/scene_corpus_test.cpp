// A corpus of mutated scene files against `tgpt render`: each of the shipped
// scenes (the textured one under an environment map), with one of its values deleted, retyped, set
// to an extreme (NaN, +-1e308, 2^63, ...) or the file truncated, must render (exit 0) or give a
// one-line `tgpt: error:` naming the file (exit 1): never a signal, an uncaught exception or a
// hang. The mutations are drawn with a fixed seed, so a failure names a file that the next run
// makes again.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <oneapi/tbb/parallel_for.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "tests/render/image_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Every value's JSON pointer under `j` (objects' members and arrays'
// elements, the root excluded).
void Pointers(const json& j, const json::json_pointer& at, std::vector<json::json_pointer>* out) {
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      out->push_back(at / it.key());
      Pointers(*it, at / it.key(), out);
    }
  } else if (j.is_array()) {
    for (size_t i = 0; i < j.size(); ++i) {
      out->push_back(at / i);
      Pointers(j[i], at / i, out);
    }
  }
}

// The text of one mutation of `scene`. Values JSON cannot hold (NaN, an
// overflowing literal) are spliced into the text as a marker's replacement.
std::string Mutate(const json& scene, std::mt19937& rng) {
  std::vector<json::json_pointer> pointers;
  Pointers(scene, json::json_pointer(), &pointers);
  const json::json_pointer p = pointers[rng() % pointers.size()];
  json m = scene;
  const char* kMarker = "\"@@MUTATION@@\"";
  const std::vector<std::string> literals = {"NaN", "1e999", "-1e999", "Infinity"};
  switch (rng() % 12) {
    case 0: {  // delete the value
      json& parent = m[p.parent_pointer()];
      if (parent.is_object()) {
        parent.erase(p.back());
      } else {
        parent.erase(size_t(std::stoul(p.back())));
      }
      return m.dump();
    }
    case 1:
      m[p] = nullptr;
      return m.dump();
    case 2:
      m[p] = "text";
      return m.dump();
    case 3:
      m[p] = json::array();
      return m.dump();
    case 4:
      m[p] = json::object();
      return m.dump();
    case 5:
      m[p] = (rng() % 2 ? 1e308 : -1e308);
      return m.dump();
    case 6:
      m[p] = uint64_t(1) << 63;
      return m.dump();
    case 7:
      m[p] = (rng() % 2 ? -1 : 0);
      return m.dump();
    case 8:
      m[p] = 1e-320;
      return m.dump();
    case 9:
      m[p] = json::array({1, 2});
      return m.dump();
    case 10: {  // a literal JSON cannot hold
      m[p] = "@@MUTATION@@";
      std::string text = m.dump();
      text.replace(
          text.find(kMarker), std::string(kMarker).size(), literals[rng() % literals.size()]);
      return text;
    }
    default: {  // truncated
      const std::string text = scene.dump();
      return text.substr(0, rng() % text.size());
    }
  }
}

TEST(SceneCorpus, MutatedScenesRenderOrGiveOneLineErrors) {
  testing::ScratchDir dir;
  std::vector<json> scenes;
  const fs::path data = fs::path(TGPT_SOURCE_DIR) / "data" / "scenes";
  for (const char* name : {"cornell", "indirect_room", "mirror_glass_pan", "thin_bars"}) {
    std::ifstream in(data / (std::string(name) + ".json"));
    scenes.push_back(json::parse(in));
  }
  // The textured scene (its textures and OBJ mesh beside the mutated files)
  // under an environment map, so that the texture, mesh and map keys are
  // mutated too.
  {
    std::ifstream in(data / "textured.json");
    json textured = json::parse(in);
    fs::copy(data / "textured", dir.path() / "textured");
    std::vector<float> sky;
    for (int j = 0; j < 4; ++j) {
      for (int i = 0; i < 8; ++i) {
        for (float v : {0.2f + 0.1f * float(i == 5), 0.3f, 0.4f - 0.1f * float(j)})
          sky.push_back(v);
      }
    }
    testing::WriteImage(dir.File("sky.exr"), 8, 4, 3, OIIO::TypeDesc::HALF, sky);
    textured["environment"] = {{"map", "sky.exr"}, {"scale", {1, 0.9, 0.8}}, {"rotate", 20}};
    scenes.push_back(textured);
  }
  constexpr int kFiles = 360;
  std::mt19937 rng(20261220);
  std::vector<std::string> files;
  for (int k = 0; k < kFiles; ++k) {
    const std::string file = dir.File(fmt::format("s{:03d}.json", k));
    std::ofstream(file) << Mutate(scenes[size_t(k) % scenes.size()], rng);
    files.push_back(file);
  }
  std::vector<testing::CommandResult> results(files.size());
  tbb::parallel_for(size_t(0), files.size(), [&](size_t k) {
    // Small frames, one sample, one frame, one thread: the scene's checks and
    // Embree's build are what is exercised. Every fourth file keeps the
    // scene's own size, so that mutated sizes are read too.
    const std::string size = k % 4 == 3 ? "" : " --width 12 --height 9";
    results[k] = testing::RunCommand(
        fmt::format("timeout 60 '{}' render '{}' --out '{}' --frames 0 --spp 1 --mode pt "
                    "--aux-spp 0 --threads 1 --quiet{}",
                    TGPT_BINARY,
                    files[k],
                    dir.File(fmt::format("o{:03d}.%04d.exr", k)),
                    size));
  });
  int rendered = 0;
  for (size_t k = 0; k < files.size(); ++k) {
    const testing::CommandResult& r = results[k];
    const std::string text = testing::ReadFileBytes(files[k]);
    ASSERT_TRUE(r.exit_code == 0 || r.exit_code == 1)
        << files[k] << ": exit " << r.exit_code << " (124: a hang; 128+: a signal)\n"
        << r.err << "\n"
        << text;
    if (r.exit_code == 0) {
      ++rendered;
      continue;
    }
    EXPECT_EQ(r.err.rfind("tgpt: error: ", 0), 0u) << files[k] << ": " << r.err << "\n" << text;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << files[k] << ": " << r.err;
    EXPECT_NE(r.err.find(files[k]), std::string::npos) << files[k] << ": " << r.err;
  }
  // Some mutations are harmless (a name, a deleted optional key): the
  // corpus is not all errors.
  EXPECT_GT(rendered, 0);
}

}  // namespace
}  // namespace tgpt
