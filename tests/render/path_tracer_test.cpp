// Statistical and exact checks of the path tracer, on tiny images with fixed
// seeds. Statistical bounds come from the variance layer the renderer
// writes: the mean over pixels of (mean - expected) has standard deviation
// sqrt(sum of variances) / pixels.
#include "render/path_tracer.h"

#include <gtest/gtest.h>
#include <oneapi/tbb/global_control.h>

#include <fstream>

#include "tests/render/scene_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

// Mean of channel c over the pixels where mask(i), and its standard error.
void MeanAndError(const FrameBuffers& f,
                  int c,
                  const std::function<bool(size_t)>& mask,
                  double* mean,
                  double* error,
                  int* count) {
  double sum = 0, var = 0;
  int n = 0;
  for (size_t i = 0; i < size_t(f.pixel_count()); ++i) {
    if (!mask(i)) continue;
    sum += f.LayerPlanes(Layer::kColor)[c][i];
    var += f.LayerPlanes(Layer::kVariance)[c][i];
    ++n;
  }
  *mean = sum / n;
  *error = std::sqrt(var) / n;
  *count = n;
}

// Renders frame 0 and returns the mean of channel 0 over all pixels, with
// its standard error.
void RenderMean(const SceneDescription& scene,
                const RenderOptions& o,
                double* mean,
                double* error) {
  FrameBuffers f;
  RenderStats stats;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &f, &stats).ok());
  int n;
  MeanAndError(
      f, 0, [](size_t) { return true; }, mean, error, &n);
}

const char* kFurnace = R"({
  "width": 24, "height": 24, "frames": 1, "environment": [1, 1, 1],
  "camera": [{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 20}],
  "materials": {"m": MATERIAL},
  "objects": [{"shape": "sphere", "segments": 128, "material": "m"}]
})";

std::string Furnace(const std::string& material) {
  std::string s = kFurnace;
  s.replace(s.find("MATERIAL"), 8, material);
  return s;
}

TEST(PathTracer, WhiteFurnaceDiffuseSphereIsExact) {
  // A convex diffuse object of albedo 0.5 in a uniform environment of
  // radiance 1 reflects exactly 0.5 everywhere.
  testing::ScratchDir dir;
  const SceneDescription scene =
      testing::LoadSceneText(dir, Furnace(R"({"type": "diffuse", "albedo": [0.5, 0.25, 0.75]})"));
  RenderOptions o;
  o.spp = 64;
  FrameBuffers f;
  RenderStats stats;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &f, &stats).ok());
  const auto depth = f.Channel("depth.Z");
  const double expected[3] = {0.5, 0.25, 0.75};
  for (int c = 0; c < 3; ++c) {
    double mean, error;
    int n;
    MeanAndError(
        f, c, [&](size_t i) { return depth[i] < 1e9f; }, &mean, &error, &n);
    ASSERT_GT(n, 100);
    EXPECT_LT(std::abs(mean - expected[c]), 4 * error + 1e-6)
        << "channel " << c << ": " << mean << " +- " << error;
    EXPECT_GT(error, 0);  // the estimate really is noisy
  }
  // Background pixels see the environment exactly, with zero variance.
  for (size_t i = 0; i < size_t(f.pixel_count()); ++i) {
    if (depth[i] < 1e9f) continue;
    EXPECT_EQ(f.Channel("R")[i], 1.0f);
    EXPECT_EQ(f.Channel("Variance.R")[i], 0.0f);
  }
}

TEST(PathTracer, WhiteFurnaceMirrorAndGlass) {
  testing::ScratchDir dir;
  RenderOptions o;
  o.spp = 64;
  o.path.max_depth = 64;
  o.path.rr_depth = 64;
  for (const auto& [material, expected] :
       {std::pair{std::string(R"({"type": "mirror", "reflectance": [0.8, 0.8, 0.8]})"), 0.8},
        std::pair{std::string(R"({"type": "glass", "ior": 1.5})"), 1.0}}) {
    const SceneDescription scene = testing::LoadSceneText(dir, Furnace(material));
    FrameBuffers f;
    RenderStats stats;
    ASSERT_TRUE(RenderFrame(scene, 0, o, &f, &stats).ok());
    const auto depth = f.Channel("depth.Z");
    double mean, error;
    int n;
    MeanAndError(
        f, 0, [&](size_t i) { return depth[i] < 1e9f; }, &mean, &error, &n);
    // A lossless dielectric conserves energy; paths still inside after 64
    // bounces are lost, a bias far below 1e-3.
    EXPECT_LT(std::abs(mean - expected), 4 * error + 1e-3)
        << material << ": " << mean << " +- " << error;
  }
}

TEST(PathTracer, ClosedEmissiveRoomIsExactWithRussianRoulette) {
  // Inside a closed box whose walls all emit L_e and reflect with albedo a
  // (the box mirrored, so that its faces face in), a path of at most D
  // vertices sees L = L_e (1 + a + ... + a^(D-1)) whatever it hits: next-event
  // estimation, MIS and, from the third bounce on, Russian roulette must add
  // up to it. Long paths (D = 64) lean on the roulette most.
  testing::ScratchDir dir;
  const double a = 0.8, le = 1.0;
  const SceneDescription scene = testing::LoadSceneText(dir, R"({
    "width": 12, "height": 12, "frames": 1,
    "camera": [{"position": [0.1, -0.2, 0.3], "look_at": [0.5, 0.3, -1], "fov": 70}],
    "materials": {"wall": {"type": "diffuse", "albedo": [0.8, 0.8, 0.8]}},
    "objects": [{"shape": "box", "material": "wall", "emission": [1, 1, 1],
                 "transform": [{"scale": [-2, 1.6, 2.4]}]}]
  })");
  for (const RenderMode mode : {RenderMode::kPt, RenderMode::kGpt}) {
    for (const int depth : {8, 64}) {
      RenderOptions o;
      o.mode = mode;
      o.spp = 64;
      o.path.max_depth = depth;
      ASSERT_EQ(o.path.rr_depth, 3);
      double mean = 0, error = 0;
      RenderMean(scene, o, &mean, &error);
      const double expected = le * (1 - std::pow(a, depth)) / (1 - a);
      EXPECT_LT(std::abs(mean - expected), 4 * error)
          << (mode == RenderMode::kPt ? "pt" : "gpt") << ", max depth " << depth << ": " << mean
          << " +- " << error << " vs " << expected;
      EXPECT_GT(error, 0);
    }
  }
}

TEST(PathTracer, AreaLightOverDiffuseFloorMatchesTheFormFactor) {
  // A square light of side 2a at height h over a diffuse floor of albedo rho:
  // directly below its centre, L = rho * L_e * F with the form factor of a
  // differential area to a parallel square, 4 corner terms of
  // (1/2pi) [x/sqrt(1+x^2) atan(y/sqrt(1+x^2)) + y/sqrt(1+y^2) atan(x/sqrt(1+y^2))], x = y = a/h.
  testing::ScratchDir dir;
  const double a = 0.5, h = 1.0, rho = 0.6, le = 3.0;
  const double x = a / h;
  const double corner =
      (x / std::sqrt(1 + x * x) * std::atan(x / std::sqrt(1 + x * x))) * 2 / (2 * std::numbers::pi);
  const double expected = rho * le * 4 * corner;
  const SceneDescription scene = testing::LoadSceneText(dir, R"({
    "width": 16, "height": 16, "frames": 1,
    "camera": [{"position": [0, 0.6, 1.0], "look_at": [0, 0, 0], "fov": 1}],
    "materials": {"floor": {"type": "diffuse", "albedo": [0.6, 0.6, 0.6]}, "light": {"type": "diffuse", "albedo": [0, 0, 0]}},
    "objects": [
      {"shape": "quad", "material": "floor", "transform": [{"scale": [20, 1, 20]}]},
      {"shape": "quad", "material": "light", "emission": [3, 3, 3], "transform": [{"translate": [0, 1, 0], "rotate": [180, 0, 0]}]}
    ]})");
  RenderOptions o;
  o.spp = 256;
  o.path.max_depth = 2;  // direct light only: the floor sees nothing else
  double mean = 0, error = 0;
  RenderMean(scene, o, &mean, &error);
  // The view spans about 0.02 units, where the irradiance is flat to 1e-4.
  EXPECT_LT(std::abs(mean - expected), 4 * error + 1e-3 * expected)
      << mean << " +- " << error << " vs " << expected;
}

// The shipped Cornell box at w x h pixels.
SceneDescription SmallCornell(int w, int h) {
  SceneDescription scene;
  EXPECT_TRUE(LoadScene(std::string(TGPT_SOURCE_DIR) + "/data/scenes/cornell.json", &scene).ok());
  scene.width = w;
  scene.height = h;
  return scene;
}

TEST(PathTracer, SameImageWhateverTheThreadCount) {
  testing::ScratchDir dir;
  const SceneDescription scene = SmallCornell(40, 32);
  RenderOptions o;
  o.spp = 4;
  FrameBuffers one, two;
  RenderStats stats;
  // gpt mode too: its offsets, packets and dt layers.
  for (RenderMode mode : {RenderMode::kGpt, RenderMode::kPt}) {
    o.mode = mode;
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
      ASSERT_TRUE(RenderFrame(scene, 3, o, &one, &stats).ok());
    }
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
      ASSERT_TRUE(RenderFrame(scene, 3, o, &two, &stats).ok());
    }
    EXPECT_EQ(one.HasLayer(Layer::kDt), mode == RenderMode::kGpt);
    for (const std::string& name : one.ChannelNames()) {
      ASSERT_EQ(
          0,
          std::memcmp(
              one.Channel(name).data(), two.Channel(name).data(), one.Channel(name).size() * 4))
          << name;
    }
  }
  // Another seed gives another image.
  o.seed = 2;
  FrameBuffers other;
  ASSERT_TRUE(RenderFrame(scene, 3, o, &other, &stats).ok());
  EXPECT_NE(
      0,
      std::memcmp(one.Channel("R").data(), other.Channel("R").data(), one.Channel("R").size() * 4));
}

// Whether two frames have the same channels, bit for bit.
void ExpectSameBits(const FrameBuffers& a, const FrameBuffers& b, const std::string& what) {
  ASSERT_EQ(a.ChannelNames(), b.ChannelNames()) << what;
  for (const std::string& name : a.ChannelNames()) {
    ASSERT_EQ(
        0, std::memcmp(a.Channel(name).data(), b.Channel(name).data(), a.Channel(name).size() * 4))
        << what << ": " << name;
  }
}

// A frame's bits do not depend on what the renderer rendered before it: in
// a sequence, frame k reuses the replays into it that the call for frame
// k-1 traced; on its own (or after another frame) it traces them itself.
// The first and last frames, odd spp, one pair (spp 2), aux features, the
// very-direct split, --no-dt and pt.
TEST(PathTracer, FramesOfASequenceAreTheFramesRenderedAlone) {
  const SceneDescription scene = SmallCornell(24, 20);
  const int last = scene.frames - 1;
  RenderOptions gpt;
  gpt.mode = RenderMode::kGpt;
  gpt.spp = 5;  // odd: with --dt replay 2 replayed, 3 own
  gpt.aux_spp = 0;
  RenderOptions replay = gpt;
  replay.dt = DtMode::kReplay;
  RenderOptions direct = replay;
  direct.spp = 2;
  direct.aux_spp = 8;
  direct.path.very_direct = true;
  RenderOptions no_dt = gpt;
  no_dt.temporal_gradients = false;
  RenderOptions pt;
  pt.spp = 3;
  for (const auto& [what, o] :
       std::vector<std::pair<std::string, RenderOptions>>{{"gpt", gpt},
                                                          {"replay", replay},
                                                          {"replay, very direct, aux", direct},
                                                          {"no dt", no_dt},
                                                          {"pt", pt}}) {
    const std::vector<int> frames = {0, 1, 2, last - 1, last};
    std::vector<FrameBuffers> alone(frames.size());
    RenderStats stats;
    for (size_t k = 0; k < frames.size(); ++k) {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
      ASSERT_TRUE(RenderFrame(scene, frames[k], o, &alone[k], &stats).ok());
    }
    SequenceRenderer renderer(scene, o);
    for (size_t k = 0; k < frames.size(); ++k) {
      FrameBuffers f;
      ASSERT_TRUE(renderer.Render(frames[k], &f, &stats).ok());
      ExpectSameBits(f, alone[k], fmt::format("{}: frame {} in sequence", what, frames[k]));
    }
    // Out of order: frame 1 after the last.
    FrameBuffers f;
    ASSERT_TRUE(renderer.Render(1, &f, &stats).ok());
    ExpectSameBits(f, alone[1], what + ": frame 1 after the last");
    EXPECT_FALSE(renderer.Render(last + 1, &f, &stats).ok());
    EXPECT_FALSE(renderer.Render(-1, &f, &stats).ok());
    // And after the refused calls, with the films of the calls before.
    ASSERT_TRUE(renderer.Render(2, &f, &stats).ok());
    ExpectSameBits(f, alone[2], what + ": frame 2 after refused calls");
  }
}

// dt costs no paths in a sequence: a frame rendered after its predecessor
// traces its spp samples' paths (its bucket B, and bucket A's replays into
// the next frame in place of its own, which the call before traced), about
// what a render without dt traces. A frame rendered on its own traces its
// own bucket A as well.
TEST(PathTracer, InASequenceTemporalGradientsCostNoPaths) {
  const SceneDescription scene = SmallCornell(40, 32);
  RenderOptions o;
  o.mode = RenderMode::kGpt;
  o.spp = 4;
  o.dt = DtMode::kReplay;
  RenderStats stats, no_dt, alone;
  FrameBuffers f;
  SequenceRenderer renderer(scene, o);
  ASSERT_TRUE(renderer.Render(2, &f, &stats).ok());
  ASSERT_TRUE(renderer.Render(3, &f, &stats).ok());
  ASSERT_TRUE(RenderFrame(scene, 3, o, &f, &alone).ok());
  o.temporal_gradients = false;
  o.dt = DtMode::kOffsetPaths;
  ASSERT_TRUE(RenderFrame(scene, 3, o, &f, &no_dt).ok());
  EXPECT_NEAR(double(stats.paths) / double(no_dt.paths), 1.0, 0.02);
  EXPECT_NEAR(double(alone.paths) / double(no_dt.paths), 1.5, 0.05);
  // --dt offsets traces one temporal offset per sample where dt is valid.
  o.temporal_gradients = true;
  RenderStats offsets;
  ASSERT_TRUE(RenderFrame(scene, 3, o, &f, &offsets).ok());
  int64_t valid = 0;
  for (float v : f.Channel("dt.valid")) valid += v > 0;
  EXPECT_EQ(offsets.paths, no_dt.paths + valid * o.spp);
}

// --dt offsets records frame k's base paths where the camera is the same in
// frame k+1 (Pass::record_base_paths), and the temporal offsets replay them
// (TraceReplay): with nothing moving, every ray of a replay is a recorded
// one whose answer no object can have changed, so the temporal offsets make
// no Embree query at all, and their roulette is their base paths', so every
// dt sample is exactly 0. Without the record each temporal offset would
// trace its path again, about as many rays as its base path.
TEST(PathTracer, OffsetsUnderAStaticCameraReplayTheRecordedPaths) {
  SceneDescription scene = SmallCornell(40, 32);
  for (Object& object : scene.objects) object.keys.resize(1);  // nothing moves
  RenderOptions o;
  o.mode = RenderMode::kGpt;
  o.spp = 4;
  RenderStats with_dt, no_dt;
  FrameBuffers f, g;
  ASSERT_TRUE(RenderFrame(scene, 3, o, &f, &with_dt).ok());
  o.temporal_gradients = false;
  ASSERT_TRUE(RenderFrame(scene, 3, o, &g, &no_dt).ok());
  int64_t valid = 0;
  for (float v : f.Channel("dt.valid")) valid += v > 0;
  ASSERT_GT(valid, f.width() * f.height() / 2);
  for (int c = 0; c < 3; ++c) {
    for (float v : f.Channel(std::string("dt.") + "RGB"[c])) ASSERT_EQ(v, 0.0f);
  }
  // The temporal offsets are traced (one per sample where dt is valid)...
  EXPECT_EQ(with_dt.paths, no_dt.paths + valid * o.spp);
  // ... and the rays beyond --no-dt's are dt.valid's visibility tests in
  // the next frame, at most one per pixel (VisibleInNext), where a traced
  // temporal offset would add about a base path's (a pt sample's) per
  // sample.
  const int64_t pixels = int64_t(f.width()) * f.height();
  RenderStats pt;
  o.mode = RenderMode::kPt;
  ASSERT_TRUE(RenderFrame(scene, 3, o, &g, &pt).ok());
  const double rays_per_path = double(pt.rays) / double(pt.paths);
  ASSERT_GT(rays_per_path, 2);
  EXPECT_LE(with_dt.rays - no_dt.rays, pixels)
      << "a traced temporal offset adds about " << rays_per_path * valid * o.spp;
}

// The header says how dt pairs pixels only for --dt replay; with --dt
// offsets one sample per pixel has no spread, so dt's variance is 0 there
// as the other layers' is (with --dt replay one pair's is its square).
TEST(PathTracer, OffsetsFramesKeepTheirDtMotionAndOneSampleVariance) {
  const SceneDescription scene = SmallCornell(16, 12);
  RenderOptions o;
  o.mode = RenderMode::kGpt;
  o.spp = 1;
  RenderStats stats;
  FrameBuffers f;
  ASSERT_TRUE(RenderFrame(scene, 2, o, &f, &stats).ok());
  EXPECT_FALSE(f.metadata().dt_motion);
  for (float v : f.Channel("dtVariance.G")) EXPECT_EQ(v, 0.0f);
  o.spp = 2;
  o.dt = DtMode::kReplay;
  ASSERT_TRUE(RenderFrame(scene, 2, o, &f, &stats).ok());
  EXPECT_EQ(f.metadata().dt_motion, std::string(kDtMotionWholePixels));
}

// --dt replay needs two samples, and dt layers to be for: with pt or
// --no-dt it would be ignored, so it is refused rather than dropped.
TEST(PathTracer, ReplaysNeedTwoSamplesAndDtLayers) {
  RenderOptions o;
  o.mode = RenderMode::kGpt;
  o.spp = 1;
  EXPECT_TRUE(o.Validate().ok());  // --dt offsets
  o.dt = DtMode::kReplay;
  const Status s = o.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), "--spp 1: --dt replay needs >= 2");
  o.spp = 2;
  EXPECT_TRUE(o.Validate().ok());
  const std::string ignored = "--dt replay: needs --mode gpt with dt layers (not --no-dt)";
  o.temporal_gradients = false;
  EXPECT_EQ(o.Validate().message(), ignored);
  o.mode = RenderMode::kPt;
  o.temporal_gradients = true;
  EXPECT_EQ(o.Validate().message(), ignored);
  o.dt = DtMode::kOffsetPaths;  // the default, whatever the mode
  EXPECT_TRUE(o.Validate().ok());
  o.temporal_gradients = false;
  EXPECT_TRUE(o.Validate().ok());
}

// The other gpt-only options are refused in pt mode too, not ignored.
TEST(PathTracer, GptOnlyOptionsAreRefusedInPtMode) {
  RenderOptions o;
  o.path.very_direct = true;
  EXPECT_EQ(o.Validate().message(),
            "--very-direct: needs --mode gpt (it leaves light out of the gradients)");
  o.mode = RenderMode::kGpt;
  EXPECT_TRUE(o.Validate().ok());
  o = RenderOptions{};
  o.mis_primal = false;
  EXPECT_EQ(o.Validate().message(),
            "--primal base: needs --mode gpt (a pt frame's colour is its paths alone)");
  o.mode = RenderMode::kGpt;
  EXPECT_TRUE(o.Validate().ok());
}

// Camera at z = D looking down -z at a plane z = 0 that fills the view;
// fov 60 degrees, 32 x 32 pixels: focal length f = 16 / tan(30 deg) pixels.
constexpr double kD = 4.0;
const double kFocal = 16.0 / std::tan(std::numbers::pi / 6);

TEST(PathTracer, RayCountIsExactOnAFloorUnderTheSky) {
  // A diffuse wall filling the view under a constant sky, no emitters: a pt
  // sample traces the camera ray and one bounce that escapes (2 rays); in
  // gpt mode each offset adds its camera ray and its environment
  // reconnection (2 more). Plus one motion ray per pixel and, with more
  // aux samples than spp, one ray per aux sample. One frame, so no dt.
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(dir, R"({
    "width": 8, "height": 6, "frames": 1, "environment": [1, 1, 1],
    "camera": [{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 30}],
    "materials": {"m": {"type": "diffuse"}},
    "objects": [{"shape": "quad", "material": "m", "transform": [{"rotate": [90, 0, 0], "scale": [20, 1, 20]}]}]})");
  const int64_t w = 8, h = 6, spp = 3;
  const int64_t offsets = 2 * (w - 1) * h + 2 * w * (h - 1);
  for (RenderMode mode : {RenderMode::kPt, RenderMode::kGpt}) {
    RenderOptions o;
    o.mode = mode;
    o.spp = int(spp);
    FrameBuffers f;
    RenderStats stats;
    for (int aux : {0, 2, 3, 16}) {
      o.aux_spp = aux;
      ASSERT_TRUE(RenderFrame(scene, 0, o, &f, &stats).ok());
      const int64_t expected = w * h +
                               spp * (2 * w * h + (mode == RenderMode::kGpt ? 2 * offsets : 0)) +
                               (aux > spp ? aux * w * h : 0);
      EXPECT_EQ(stats.rays, expected)
          << (mode == RenderMode::kGpt ? "gpt" : "pt") << " aux " << aux;
    }
  }
}

TEST(PathTracer, AuxSamplesGiveTheCoverageOfASubPixelEdge) {
  // A wall of albedo 0.8 under a black sky, its right edge at image column
  // 10.37: pixel column 10 is 37% covered, so its exact albedo is 0.296.
  // 64 aux samples on a lattice land within 0.8 / 64 = 0.0125 of it in every
  // row; the 64
  // random film positions of the paths have a standard error of
  // 0.8 sqrt(0.37 0.63 / 64) = 0.048, so their RMS error over the column is
  // about that (fixed seed). The aux samples change no other layer.
  testing::ScratchDir dir;
  const double edge = (10.37 - 16) * kD / kFocal;  // world x of the edge
  const SceneDescription scene = testing::LoadSceneText(dir,
                                                        fmt::format(R"({{
    "width": 32, "height": 32, "frames": 1,
    "camera": [{{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 60}}],
    "materials": {{"m": {{"type": "diffuse", "albedo": [0.8, 0.8, 0.8]}}}},
    "objects": [{{"shape": "quad", "material": "m",
      "transform": [{{"translate": [{}, 0, 0], "rotate": [90, 0, 0], "scale": [20, 1, 20]}}]}}]}})",
                                                                    edge - 10));
  RenderOptions o;
  o.spp = 64;
  o.aux_spp = 0;
  FrameBuffers paths, aux;
  RenderStats stats;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &paths, &stats).ok());
  EXPECT_FALSE(paths.metadata().aux_spp);
  o.aux_spp = 64;  // not more than spp: the paths' own
  ASSERT_TRUE(RenderFrame(scene, 0, o, &aux, &stats).ok());
  EXPECT_FALSE(aux.metadata().aux_spp);
  o.spp = 4;
  o.aux_spp = 64;
  FrameBuffers few;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &aux, &stats).ok());
  EXPECT_EQ(aux.metadata().aux_spp, 64);
  o.aux_spp = 0;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &few, &stats).ok());
  for (const char* c : {"R", "G", "B", "Variance.R", "depth.Z", "forward.u", "emitted.R"}) {
    EXPECT_EQ(0,
              std::memcmp(aux.Channel(c).data(), few.Channel(c).data(), few.Channel(c).size() * 4))
        << c;
  }
  double aux_e2 = 0, path_e2 = 0;
  for (int y = 0; y < 32; ++y) {
    const size_t at = size_t(y) * 32;
    EXPECT_NEAR(aux.Channel("albedo.R")[at + 9], 0.8f, 1e-6f);
    EXPECT_NEAR(aux.Channel("albedo.R")[at + 11], 0.0f, 1e-6f);
    EXPECT_NEAR(aux.Channel("albedo.R")[at + 10], 0.296, 0.0126) << "row " << y;
    aux_e2 += std::pow(aux.Channel("albedo.R")[at + 10] - 0.296, 2);
    path_e2 += std::pow(paths.Channel("albedo.R")[at + 10] - 0.296, 2);
  }
  EXPECT_LT(std::sqrt(aux_e2 / 32), 0.01);
  EXPECT_GT(std::sqrt(path_e2 / 32), 0.025);
  // The lattice's other projection: the same wall with its lower edge at
  // image row 10.37 (world y up, image y down), so row 10 is 37% covered.
  const SceneDescription rows =
      testing::LoadSceneText(dir,
                             fmt::format(R"({{
    "width": 32, "height": 32, "frames": 1,
    "camera": [{{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 60}}],
    "materials": {{"m": {{"type": "diffuse", "albedo": [0.8, 0.8, 0.8]}}}},
    "objects": [{{"shape": "quad", "material": "m",
      "transform": [{{"translate": [0, {}, 0], "rotate": [90, 0, 0], "scale": [20, 1, 20]}}]}}]}})",
                                         (16 - 10.37) * kD / kFocal + 10));
  o.spp = 4;
  o.aux_spp = 64;
  ASSERT_TRUE(RenderFrame(rows, 0, o, &aux, &stats).ok());
  for (int x = 0; x < 32; ++x) {
    EXPECT_NEAR(aux.Channel("albedo.R")[9 * 32 + x], 0.8f, 1e-6f);
    EXPECT_NEAR(aux.Channel("albedo.R")[10 * 32 + x], 0.296, 0.0126) << "column " << x;
    EXPECT_NEAR(aux.Channel("albedo.R")[11 * 32 + x], 0.0f, 1e-6f);
  }
}

TEST(PathTracer, MotionOfATranslatingQuadIsExact) {
  testing::ScratchDir dir;
  // 24 fps; the quad moves 0.24 units in x and 0.12 in y per second, so
  // 0.01 and 0.005 per frame: (0.01 f / D, -0.005 f / D) pixels (y down).
  const SceneDescription scene = testing::LoadSceneText(dir, R"({
    "width": 32, "height": 32, "frames": 3, "fps": 24,
    "camera": [{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 60}],
    "materials": {"m": {"type": "diffuse"}},
    "objects": [{"shape": "quad", "material": "m",
      "transform": [{"time": 0, "rotate": [90, 0, 0], "scale": [20, 1, 20]},
                    {"time": 1, "translate": [0.24, 0.12, 0], "rotate": [90, 0, 0], "scale": [20, 1, 20]}]}]})");
  RenderOptions o;
  o.spp = 1;
  FrameBuffers f;
  RenderStats stats;
  ASSERT_TRUE(RenderFrame(scene, 1, o, &f, &stats).ok());
  for (size_t i = 0; i < size_t(f.pixel_count()); ++i) {
    EXPECT_NEAR(f.Channel("forward.u")[i], 0.01 * kFocal / kD, 1e-4) << i;
    EXPECT_NEAR(f.Channel("forward.v")[i], -0.005 * kFocal / kD, 1e-4) << i;
    EXPECT_NEAR(f.Channel("backward.u")[i], -0.01 * kFocal / kD, 1e-4) << i;
    EXPECT_NEAR(f.Channel("backward.v")[i], 0.005 * kFocal / kD, 1e-4) << i;
    // Distance along the centre ray: D sqrt(1 + x^2 + y^2), x, y in focal units.
    const double x = (double(i % 32) + 0.5 - 16) / kFocal, y = (double(i / 32) + 0.5 - 16) / kFocal;
    EXPECT_NEAR(f.Channel("depth.Z")[i], kD * std::sqrt(1 + x * x + y * y), 1e-4) << i;
  }
}

TEST(PathTracer, MotionOfAPanningCameraIsExact) {
  testing::ScratchDir dir;
  // The camera moves 0.48 units per second in +x (0.02 per frame): a static
  // plane moves by -0.02 f / D pixels.
  const SceneDescription scene = testing::LoadSceneText(dir, R"({
    "width": 32, "height": 32, "frames": 3, "fps": 24,
    "camera": [{"time": 0, "position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 60},
               {"time": 1, "position": [0.48, 0, 4], "look_at": [0.48, 0, 0], "fov": 60}],
    "materials": {"m": {"type": "diffuse"}},
    "objects": [{"shape": "quad", "material": "m", "transform": [{"rotate": [90, 0, 0], "scale": [20, 1, 20]}]}]})");
  RenderOptions o;
  o.spp = 1;
  FrameBuffers f;
  RenderStats stats;
  ASSERT_TRUE(RenderFrame(scene, 1, o, &f, &stats).ok());
  for (size_t i = 0; i < size_t(f.pixel_count()); ++i) {
    EXPECT_NEAR(f.Channel("forward.u")[i], -0.02 * kFocal / kD, 1e-4) << i;
    EXPECT_NEAR(f.Channel("forward.v")[i], 0.0, 1e-4) << i;
    EXPECT_NEAR(f.Channel("backward.u")[i], 0.02 * kFocal / kD, 1e-4) << i;
  }
}

TEST(PathTracer, MotionOfATurningAndZoomingCameraIsExact) {
  // The camera stays at the origin, turns right by 10 degrees and narrows
  // its fov from 40 to 30 degrees between frames 0 and 1. A pixel centre's
  // direction D = (x, y, -1) in frame 0's camera space (x, y on the image
  // plane at distance 1) lies in frame 1 at x1 = (D . r1) / (D . f1),
  // y1 = (D . u1) / (D . f1), with f1 = (sin a, 0, -cos a),
  // r1 = (cos a, 0, sin a), u1 = (0, 1, 0); whatever it hits, and whether
  // it hits at all.
  const double a = 10 * std::numbers::pi / 180;
  const double t0 = std::tan(20 * std::numbers::pi / 180),
               t1 = std::tan(15 * std::numbers::pi / 180);
  constexpr int kW = 24, kH = 16;
  for (const std::string& objects :
       {std::string(R"([{"shape": "box", "material": "m", "transform": [{"scale": [8, 6, 10]}]}])"),
        std::string(
            R"([{"shape": "quad", "material": "m", "transform": [{"translate": [0, 0, 5]}]}])")}) {
    testing::ScratchDir dir;
    const SceneDescription scene = testing::LoadSceneText(dir,
                                                          fmt::format(R"({{
      "width": {}, "height": {}, "frames": 2, "fps": 1,
      "camera": [{{"time": 0, "position": [0, 0, 0], "look_at": [0, 0, -1], "fov": 40}},
                 {{"time": 1, "position": [0, 0, 0], "look_at": [{}, 0, {}], "fov": 30}}],
      "materials": {{"m": {{"type": "diffuse"}}}},
      "objects": {}}})",
                                                                      kW,
                                                                      kH,
                                                                      std::sin(a),
                                                                      -std::cos(a),
                                                                      objects));
    RenderOptions o;
    o.spp = 1;
    FrameBuffers f;
    RenderStats stats;
    ASSERT_TRUE(RenderFrame(scene, 0, o, &f, &stats).ok());
    const double aspect = double(kW) / kH;
    for (int py = 0; py < kH; ++py) {
      for (int px = 0; px < kW; ++px) {
        const double x = (2 * (px + 0.5) / kW - 1) * aspect * t0,
                     y = (1 - 2 * (py + 0.5) / kH) * t0;
        const double z1 = x * std::sin(a) + std::cos(a);
        const double x1 = (x * std::cos(a) - std::sin(a)) / z1, y1 = y / z1;
        const double u1 = (x1 / (aspect * t1) + 1) * 0.5 * kW, v1 = (1 - y1 / t1) * 0.5 * kH;
        const size_t i = size_t(py * kW + px);
        EXPECT_NEAR(f.Channel("forward.u")[i], u1 - (px + 0.5), 1e-3) << px << "," << py;
        EXPECT_NEAR(f.Channel("forward.v")[i], v1 - (py + 0.5), 1e-3) << px << "," << py;
      }
    }
  }
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

TEST(PathTracer, ShippedScenesMotionAgreesWithTheAnalyticMotion) {
  // Rebuild each pixel's centre point from its depth and the analytic
  // camera, move it with the analytic object motion (the scene's keyframes,
  // for the object the centre ray hits) and project it with the next frame's
  // camera; the renderer's forward motion must agree.
  for (const char* name :
       {"cornell", "mirror_glass_pan", "thin_bars", "indirect_room", "textured"}) {
    SceneDescription scene;
    ASSERT_TRUE(
        LoadScene(fmt::format("{}/data/scenes/{}.json", TGPT_SOURCE_DIR, name), &scene).ok());
    scene.width = 40;
    scene.height = 40;
    const int frame = 5;
    RenderOptions o;
    o.spp = 1;
    FrameBuffers f;
    RenderStats stats;
    ASSERT_TRUE(RenderFrame(scene, frame, o, &f, &stats).ok());
    EmbreeScene embree;
    ASSERT_TRUE(embree.Build(scene, scene.Time(frame)).ok());
    const Camera cam = scene.CameraAt(scene.Time(frame)),
                 next = scene.CameraAt(scene.Time(frame + 1));
    int checked = 0;
    for (int y = 0; y < 40; ++y) {
      for (int x = 0; x < 40; ++x) {
        const size_t i = size_t(y) * 40 + x;
        const Ray ray = cam.GenerateRay(x + 0.5, y + 0.5);
        const double depth = f.Channel("depth.Z")[i];
        if (depth > 1e9) continue;
        const SurfaceHit hit = embree.Intersect(ray);  // which object: motion is per object
        ASSERT_TRUE(hit.hit);
        const Vec3 p = ray.origin + ray.direction * depth;
        const Object& obj = scene.objects[size_t(hit.object)];
        const Vec3 moved = obj.TransformAt(scene.Time(frame + 1))
                               .Point(obj.TransformAt(scene.Time(frame)).AffineInverse().Point(p));
        double nx, ny;
        ASSERT_TRUE(next.Project(moved, &nx, &ny));
        // Depth is stored in float: 1e-7 relative, a few thousandths of a pixel here.
        EXPECT_NEAR(f.Channel("forward.u")[i], nx - (x + 0.5), 5e-3)
            << name << " " << x << "," << y;
        EXPECT_NEAR(f.Channel("forward.v")[i], ny - (y + 0.5), 5e-3)
            << name << " " << x << "," << y;
        ++checked;
      }
    }
    EXPECT_GT(checked, 800) << name;
  }
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

// A light quad facing the camera, partly in view, in front of a constant
// environment: everything the camera sees, it sees directly.
const char* kLightAndSky = R"({
  "width": 16, "height": 16, "frames": 1, "environment": [0.2, 0.3, 0.4],
  "camera": [{"position": [0, 0, 3], "look_at": [0, 0, 0], "fov": 30}],
  "materials": {"light": {"type": "diffuse", "albedo": [0, 0, 0]}},
  "objects": [{"shape": "quad", "material": "light", "emission": [5, 4, 3],
               "transform": [{"rotate": [90, 0, 0], "translate": [-0.3, 0.1, 0]}]}]
})";

TEST(PathTracer, EmittedLayerIsTheLightSeenDirectlyAndTheSplitLeavesItOut) {
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(dir, kLightAndSky);
  const double le[3] = {5, 4, 3}, env[3] = {0.2, 0.3, 0.4};
  FrameBuffers pt, gpt, full;
  RenderStats stats;
  RenderOptions o;
  o.spp = 16;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &pt, &stats).ok());
  o.mode = RenderMode::kGpt;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &full, &stats).ok());
  EXPECT_EQ(full.metadata().gradients, std::string(kGradientsOfRadiance));
  o.path.very_direct = true;
  ASSERT_TRUE(RenderFrame(scene, 0, o, &gpt, &stats).ok());
  EXPECT_EQ(gpt.metadata().gradients, std::string(kGradientsOfIndirect));
  // Without the split the light's edges are in the gradients.
  float largest = 0;
  for (float v : full.Channel("dx.R")) largest = std::max(largest, std::abs(v));
  EXPECT_GT(largest, 1.0f);
  int on_light = 0, on_sky = 0, edge = 0;
  for (int c = 0; c < 3; ++c) {
    const auto color = gpt.LayerPlanes(Layer::kColor)[c], e = gpt.LayerPlanes(Layer::kEmitted)[c];
    const auto e_pt = pt.LayerPlanes(Layer::kEmitted)[c];
    for (size_t i = 0; i < color.size(); ++i) {
      // The light has albedo 0 and the sky is all there is: C = E exactly.
      EXPECT_EQ(color[i], e[i]) << i;
      // The camera rays use the same numbers in both modes.
      EXPECT_EQ(e[i], e_pt[i]) << i;
      if (c != 0) continue;
      on_light += e[i] == float(le[c]);
      on_sky += e[i] == float(env[c]);
      edge += e[i] > float(env[c]) && e[i] < float(le[c]);
    }
    // Nothing but directly seen light: with the split every gradient is exactly 0.
    for (Layer layer : {Layer::kDx, Layer::kDy}) {
      const std::span<const float> g = gpt.LayerPlanes(layer)[c];
      for (float v : g) ASSERT_EQ(v, 0.0f) << LayerName(layer);
    }
  }
  EXPECT_GT(on_light, 20);
  EXPECT_GT(on_sky, 20);
  EXPECT_GT(edge, 4);  // pixels the light's border crosses
}

}  // namespace
}  // namespace tgpt
