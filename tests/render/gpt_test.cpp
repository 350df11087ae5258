// Unbiasedness of the gradient-domain estimates: gpt's dx, dy, dt and
// primal against independent high-spp pt renders, with aggregate z-scores
// bounded from the stored variances: z = sum(estimate - reference) /
// sqrt(sum of the variances of both), |z| < 4. dx and dy are also summed
// per line across their direction (columns for dx, rows for dy), where the
// differences do not telescope.
#include <gtest/gtest.h>

#include <fstream>

#include "motion/warp.h"
#include "render/path_tracer.h"
#include "tests/render/image_util.h"
#include "tests/render/scene_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

constexpr int kSize = 20;

// A sphere of `material` on a diffuse floor under an area light of
// `light_emission`, in `environment`.
std::string SphereScene(const std::string& material,
                        const std::string& extra = "",
                        const std::string& environment = "[0.2, 0.2, 0.25]",
                        const std::string& light_emission = "[6, 6, 6]") {
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 2, "fps": 24, "environment": {3},
    "camera": [{{"position": [0, 1.0, 3.0], "look_at": [0, 0.5, 0], "fov": 35}}],
    "materials": {{"floor": {{"type": "diffuse", "albedo": [0.6, 0.5, 0.4]}}, "m": {1},
                   "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "floor", "transform": [{{"scale": [6, 1, 6]}}]}},
      {{"shape": "sphere", "segments": 48, "material": "m", "transform": [{{"translate": [0, 0.5, 0], "scale": [0.5, 0.5, 0.5]}}]}},
      {{"shape": "quad", "material": "light", "emission": {4},
        "transform": [{{"time": 0, "translate": [0.6, 2.2, 0.6], "rotate": [180, 0, 0]}},
                      {{"time": 1, "translate": [-0.6, 2.2, 0.6], "rotate": [180, 0, 0]}}]}}{2}
    ]}})",
                     kSize,
                     material,
                     extra,
                     environment,
                     light_emission);
}

struct Renders {
  FrameBuffers gpt, ref0, ref1;
  bool very_direct = false;  // gpt was rendered with the very-direct split
};

Renders Render(const SceneDescription& scene,
               int gpt_spp,
               int ref_spp,
               double shift_roughness = PathOptions().shift_roughness,
               bool very_direct = false,
               bool mis_primal = true,
               DtMode dt = DtMode::kOffsetPaths) {
  Renders r;
  r.very_direct = very_direct;
  RenderOptions g;
  g.mode = RenderMode::kGpt;
  g.dt = dt;
  g.mis_primal = mis_primal;
  g.path.shift_roughness = shift_roughness;
  g.path.very_direct = very_direct;
  g.spp = gpt_spp;
  g.seed = 11;
  RenderOptions p;
  p.spp = ref_spp;
  p.seed = 12;  // independent of the gpt streams
  RenderStats stats;
  EXPECT_TRUE(RenderFrame(scene, 0, g, &r.gpt, &stats).ok());
  EXPECT_TRUE(RenderFrame(scene, 0, p, &r.ref0, &stats).ok());
  EXPECT_TRUE(RenderFrame(scene, 1, p, &r.ref1, &stats).ok());
  return r;
}

// What gpt's dx, dy and dt are differences of, channel c of a pt
// reference: the colour, or with the very-direct split the colour minus the
// light seen directly (the emitted layer).
std::vector<float> GradientTarget(const FrameBuffers& f, int c, bool very_direct) {
  const auto color = f.LayerPlanes(Layer::kColor)[c], e = f.LayerPlanes(Layer::kEmitted)[c];
  std::vector<float> out(color.size());
  for (size_t i = 0; i < out.size(); ++i) out[i] = very_direct ? color[i] - e[i] : color[i];
  return out;
}

// Aggregate z over pixels i where `use(i)`: estimate(i) against reference(i).
double AggregateZ(const std::function<bool(size_t)>& use,
                  const std::function<double(size_t)>& estimate,
                  const std::function<double(size_t)>& reference,
                  const std::function<double(size_t)>& variance,
                  int* count) {
  double diff = 0, var = 0;
  *count = 0;
  for (size_t i = 0; i < size_t(kSize * kSize); ++i) {
    if (!use(i)) continue;
    diff += estimate(i) - reference(i);
    var += variance(i);
    ++*count;
  }
  return var > 0 ? diff / std::sqrt(var) : (diff == 0 ? 0 : 1e9);
}

// z of the sums over each line of pixels: per column (`by_column`) or per
// row, over the pixels where `use(i)`. Unlike the sum over the whole image,
// a line across the direction of a difference does not telescope, so an
// error in proportion to the gradient (a wrong scale, a missing share of a
// pair) shows. Returns their largest magnitude and mean square.
struct LineZ {
  double max_z = 0, mean_z2 = 0;
};

LineZ LinesZ(bool by_column,
             const std::function<bool(size_t)>& use,
             const std::function<double(size_t)>& estimate,
             const std::function<double(size_t)>& reference,
             const std::function<double(size_t)>& variance) {
  LineZ l;
  int lines = 0;
  for (size_t k = 0; k < size_t(kSize); ++k) {
    auto on_line = [&](size_t i) { return (by_column ? i % kSize : i / kSize) == k && use(i); };
    int count = 0;
    const double z = AggregateZ(on_line, estimate, reference, variance, &count);
    if (count == 0) continue;
    l.max_z = std::max(l.max_z, std::abs(z));
    l.mean_z2 += z * z;
    ++lines;
  }
  if (lines > 0) l.mean_z2 /= lines;
  return l;
}

void CheckGradientsAndPrimal(const Renders& r, const std::string& what) {
  for (int c = 0; c < 3; ++c) {
    const auto ref = r.ref0.LayerPlanes(Layer::kColor)[c];
    const std::vector<float> ref_g = GradientTarget(r.ref0, c, r.very_direct);
    // Var(C - E) <= Var(C) where E is a directly seen light of albedo 0.
    const auto ref_var = r.ref0.LayerPlanes(Layer::kVariance)[c];
    const auto dx = r.gpt.LayerPlanes(Layer::kDx)[c],
               dxv = r.gpt.LayerPlanes(Layer::kDxVariance)[c];
    const auto dy = r.gpt.LayerPlanes(Layer::kDy)[c],
               dyv = r.gpt.LayerPlanes(Layer::kDyVariance)[c];
    const auto col = r.gpt.LayerPlanes(Layer::kColor)[c],
               colv = r.gpt.LayerPlanes(Layer::kVariance)[c];
    int n = 0;
    const double zx = AggregateZ([](size_t i) { return i % kSize + 1 < kSize; },
                                 [&](size_t i) { return dx[i]; },
                                 [&](size_t i) { return ref_g[i + 1] - ref_g[i]; },
                                 [&](size_t i) { return dxv[i] + ref_var[i] + ref_var[i + 1]; },
                                 &n);
    EXPECT_LT(std::abs(zx), 4.0) << what << " dx channel " << c;
    EXPECT_EQ(n, kSize * (kSize - 1));
    // Lines across each difference: columns for dx, rows for dy. Fixed
    // seeds; for Gaussian z over 19 or 20 lines the bounds are p < 1e-3
    // events, and at 128 spp they leave room for the heavy tails of the
    // glass's caustics, while a 20% error of scale breaks them in every
    // scene but the glass, and a 50% error (a missing half of each pair) in
    // every scene.
    const LineZ lx = LinesZ(
        true,
        [](size_t i) { return i % kSize + 1 < kSize; },
        [&](size_t i) { return dx[i]; },
        [&](size_t i) { return ref_g[i + 1] - ref_g[i]; },
        [&](size_t i) { return dxv[i] + ref_var[i] + ref_var[i + 1]; });
    const LineZ ly = LinesZ(
        false,
        [](size_t i) { return i / kSize + 1 < kSize; },
        [&](size_t i) { return dy[i]; },
        [&](size_t i) { return ref_g[i + kSize] - ref_g[i]; },
        [&](size_t i) { return dyv[i] + ref_var[i] + ref_var[i + kSize]; });
    EXPECT_LT(lx.max_z, 4.5) << what << " dx by column, channel " << c;
    EXPECT_LT(lx.mean_z2, 3.0) << what << " dx by column, channel " << c;
    EXPECT_LT(ly.max_z, 4.5) << what << " dy by row, channel " << c;
    EXPECT_LT(ly.mean_z2, 3.0) << what << " dy by row, channel " << c;
    const double zy = AggregateZ([](size_t i) { return i / kSize + 1 < kSize; },
                                 [&](size_t i) { return dy[i]; },
                                 [&](size_t i) { return ref_g[i + kSize] - ref_g[i]; },
                                 [&](size_t i) { return dyv[i] + ref_var[i] + ref_var[i + kSize]; },
                                 &n);
    EXPECT_LT(std::abs(zy), 4.0) << what << " dy channel " << c;
    const double zp = AggregateZ([](size_t) { return true; },
                                 [&](size_t i) { return col[i]; },
                                 [&](size_t i) { return ref[i]; },
                                 [&](size_t i) { return colv[i] + ref_var[i]; },
                                 &n);
    EXPECT_LT(std::abs(zp), 4.0) << what << " primal channel " << c;
  }
  // The last column has no dx and the last row no dy.
  for (int y = 0; y < kSize; ++y)
    EXPECT_EQ(r.gpt.Channel("dx.G")[size_t(y * kSize + kSize - 1)], 0.0f);
}

// Each material exercises a different part of the hybrid shift: diffuse and
// rough glossy reconnect (to the light, the floor or the environment); a
// glossy sphere below the roughness threshold, the mirror and the glass copy
// half vectors (delta lobes: the same reflection or refraction lobe); at the
// silhouettes the two paths see vertices of different kinds and the shift is
// refused.
TEST(Gpt, GradientsAreUnbiasedForEachMaterial) {
  testing::ScratchDir dir;
  for (const std::string material :
       {R"({"type": "diffuse", "albedo": [0.7, 0.3, 0.2]})",
        R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.2})",
        R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.0005})",
        R"({"type": "mirror", "reflectance": [0.9, 0.9, 0.9]})",
        R"({"type": "glass", "ior": 1.5})"}) {
    const Renders r = Render(testing::LoadSceneText(dir, SphereScene(material)), 128, 1024);
    CheckGradientsAndPrimal(r, material);
  }
}

// Textures change a vertex's albedo, not its kind: offsets read the texture
// at their own points, so a texture's edges are gradients like any other. A
// sphere with an 8x8 checkerboard of two colours (about two pixels a check
// here), diffuse, rough and smooth glossy, and mirror, as an 8-bit PPM
// (decoded from sRGB).
TEST(Gpt, GradientsAreUnbiasedOnTexturedSurfaces) {
  testing::ScratchDir dir;
  {
    std::ofstream ppm(dir.File("checker.ppm"), std::ios::binary);
    ppm << "P6\n8 8\n255\n";
    for (int y = 0; y < 8; ++y) {
      for (int x = 0; x < 8; ++x) {
        const bool odd = (x + y) % 2 == 1;
        const unsigned char rgb[3] = {odd ? (unsigned char)230 : (unsigned char)40,
                                      (unsigned char)120,
                                      odd ? (unsigned char)30 : (unsigned char)200};
        ppm.write(reinterpret_cast<const char*>(rgb), 3);
      }
    }
  }
  // Rough vertices reconnect; a smooth glossy and a mirror sphere copy half
  // vectors and take the same delta lobe, their offsets reading the
  // texture at their own points.
  for (
      const std::string material :
      {R"({"type": "diffuse", "texture": "checker.ppm"})",
       R"({"type": "glossy", "texture": "checker.ppm", "reflectance": [0.9, 0.9, 0.9], "roughness": 0.2})",
       R"({"type": "glossy", "texture": "checker.ppm", "reflectance": [0.9, 0.9, 0.9], "roughness": 0.0005})",
       R"({"type": "mirror", "texture": "checker.ppm"})"}) {
    const SceneDescription scene = testing::LoadSceneText(dir, SphereScene(material));
    ASSERT_TRUE(scene.materials[1].texture || scene.materials[0].texture ||
                scene.materials[2].texture);
    const Renders r = Render(scene, 128, 1024);
    CheckGradientsAndPrimal(r, material);
  }
}

// A free-standing panel (one two-sided quad, no thickness) on a floor,
// seen edge-on from above, so that the pixels on either side of its line
// see the floor on its two sides along the contact line, lit by a light
// above both. A base path from the floor on one side that bounces onto the
// panel has offsets, in the pixels across the line, on the floor on the
// other side: their reconnection reaches the panel's point from behind.
// The light, at height 3, is 3 deep along z and light_width wide along x,
// centred on x = light_x.
std::string PanelScene(double light_x = 0, double light_width = 3, double panel_emission = 0) {
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 2, "fps": 24, "environment": [0, 0, 0],
    "camera": [{{"position": [0, 2.2, 0.3], "look_at": [0, 0, 0], "fov": 30}}],
    "materials": {{"floor": {{"type": "diffuse", "albedo": [0.6, 0.5, 0.4]}},
                   "panel": {{"type": "diffuse", "albedo": [0.8, 0.8, 0.8]}},
                   "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "floor", "transform": [{{"scale": [6, 1, 6]}}]}},
      {{"shape": "quad", "material": "panel", "emission": [{3}, {3}, {3}],
        "transform": [{{"translate": [0, 0.5, 0], "rotate": [0, 0, 90], "scale": [1, 1, 2]}}]}},
      {{"shape": "quad", "material": "light", "emission": [4, 4, 4],
        "transform": [{{"translate": [{1}, 3, 0], "rotate": [180, 0, 0], "scale": [{2}, 1, 3]}}]}}
    ]}})",
                     kSize,
                     light_x,
                     light_width,
                     panel_emission);
}

// Per-pixel z over the pixels i where `use(i)`, with AggregateZ's
// arguments: their largest magnitude and mean square. A pixel whose
// variances are 0 must match exactly; it does not count in the mean.
LineZ PixelZs(const std::function<bool(size_t)>& use,
              const std::function<double(size_t)>& estimate,
              const std::function<double(size_t)>& reference,
              const std::function<double(size_t)>& variance) {
  LineZ l;
  int n = 0;
  for (size_t i = 0; i < size_t(kSize * kSize); ++i) {
    if (!use(i)) continue;
    const double var = variance(i), diff = estimate(i) - reference(i);
    if (!(var > 0)) {
      if (diff != 0) l.max_z = 1e9;
      continue;
    }
    const double z = diff / std::sqrt(var);
    l.max_z = std::max(l.max_z, std::abs(z));
    l.mean_z2 += z * z;
    ++n;
  }
  if (n > 0) l.mean_z2 /= n;
  return l;
}

// PixelZs of dx (`dx`) or dy against the reference's differences of channel c.
LineZ PixelsZ(const Renders& r, int c, bool dx) {
  const std::vector<float> ref = GradientTarget(r.ref0, c, r.very_direct);
  const auto ref_var = r.ref0.LayerPlanes(Layer::kVariance)[c];
  const auto g = r.gpt.LayerPlanes(dx ? Layer::kDx : Layer::kDy)[c];
  const auto v = r.gpt.LayerPlanes(dx ? Layer::kDxVariance : Layer::kDyVariance)[c];
  const size_t step = dx ? 1 : size_t(kSize);
  return PixelZs([&](size_t i) { return dx ? i % kSize + 1 < kSize : i / kSize + 1 < kSize; },
                 [&](size_t i) { return g[i]; },
                 [&](size_t i) { return ref[i + step] - ref[i]; },
                 [&](size_t i) { return v[i] + ref_var[i] + ref_var[i + step]; });
}

// Per-pixel z of dx and dy in every channel: no pixel beyond 5, and a
// mean square near 1 (0.6-1.5: the stored variances are neither too small
// nor too large).
void CheckGradientsPerPixel(const Renders& r, const std::string& what) {
  for (int c = 0; c < 3; ++c) {
    for (const bool dx : {true, false}) {
      const LineZ z = PixelsZ(r, c, dx);
      EXPECT_LT(z.max_z, 5.0) << what << (dx ? " dx" : " dy") << " channel " << c;
      EXPECT_LT(z.mean_z2, 1.5) << what << (dx ? " dx" : " dy") << " channel " << c;
      EXPECT_GT(z.mean_z2, 0.6) << what << (dx ? " dx" : " dy") << " channel " << c;
    }
  }
}

TEST(Gpt, TheShippedTexturedSceneHasUnbiasedGradientsPerPixelAndPerLine) {
  // data/scenes/textured.json at 20 x 20: texture edges on the floor, the
  // OBJ torus and the glossy ball. Measured: per-pixel largest z 2.8-3.4,
  // mean square 0.92-1.22.
  SceneDescription scene;
  ASSERT_TRUE(LoadScene(fmt::format("{}/data/scenes/textured.json", TGPT_SOURCE_DIR), &scene).ok());
  scene.width = scene.height = kSize;
  const Renders r = Render(scene, 128, 1024);
  CheckGradientsAndPrimal(r, "textured.json");
  CheckGradientsPerPixel(r, "textured.json");
}

// Environment maps: next-event estimation towards the map (chosen by power
// against the area light, or alone), its MIS weights against BSDF sampling,
// offsets reconnecting to the sampled direction (Jacobian 1) or escaping
// with the base (the same pixel of the map), and offsets of the camera rays
// seeing their own pixels of it. A 32 x 16 sky brighter towards the zenith
// and the -x side, a dim ground, and a 2 x 1 pixel sun up to the right,
// 60, about 100 times the sky near it: shadows with sharp edges on the floor, and the sun in
// the mirror.
void WriteSky(const testing::ScratchDir& dir) {
  constexpr int kW = 32, kH = 16;
  std::vector<float> rgb;
  for (int j = 0; j < kH; ++j) {
    for (int i = 0; i < kW; ++i) {
      const double c = std::cos(std::numbers::pi * (j + 0.5) / kH);
      const bool sun = j == 4 && (i == 22 || i == 23);
      for (double v : {0.15 + 0.3 * c + 0.2 * (i < kW / 2), 0.2 + 0.3 * c, 0.4 + 0.4 * c}) {
        rgb.push_back(sun ? 60.0f : c > 0 ? float(v) : 0.05f);
      }
    }
  }
  testing::WriteImage(dir.File("sky.exr"), kW, kH, 3, OIIO::TypeDesc::HALF, rgb);
}

TEST(Gpt, GradientsAreUnbiasedUnderAnEnvironmentMap) {
  testing::ScratchDir dir;
  WriteSky(dir);
  const std::string sky = R"({"map": "sky.exr"})";
  for (const auto& [material, light] :
       {std::pair{R"({"type": "diffuse", "albedo": [0.7, 0.3, 0.2]})", "[6, 6, 6]"},
        {R"({"type": "diffuse", "albedo": [0.7, 0.3, 0.2]})", "[0, 0, 0]"},
        {R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.2})", "[0, 0, 0]"},
        {R"({"type": "mirror", "reflectance": [0.9, 0.9, 0.9]})", "[0, 0, 0]"}}) {
    const SceneDescription scene =
        testing::LoadSceneText(dir, SphereScene(material, "", sky, light));
    ASSERT_TRUE(scene.environment.is_sampled());
    const Renders r = Render(scene, 128, 1024);
    const std::string what = fmt::format("{} under the sky, light {}", material, light);
    CheckGradientsAndPrimal(r, what);
    CheckGradientsPerPixel(r, what);
  }
}

TEST(Gpt, GradientsAreUnbiasedAcrossAFreeStandingPanel) {
  // Lit from above both sides, the pairs that reach the panel from behind
  // lose as much on one side as on the other; lit from one side only (the
  // light over x > 0.2, which the panel's -x face cannot see), they lose
  // the lit side's share. Before the same-face check of PlanShift, the
  // one-sided panel's dx failed the per-column bound in all of 6 seeds
  // (largest column z 5.4-7.3), while the per-pixel z stayed below 4.4.
  testing::ScratchDir dir;
  // The panel that is itself a light (one-sided) is the same case for
  // next-event estimation: an offset across the line reaches the light
  // point from behind.
  for (const auto& [light_x, width, emission, what] :
       {std::tuple{0.0, 3.0, 0.0, "panel lit from above"},
        {1.2, 2.0, 0.0, "panel lit from one side"},
        {1.2, 2.0, 3.0, "panel that emits from one face"}}) {
    const Renders r =
        Render(testing::LoadSceneText(dir, PanelScene(light_x, width, emission)), 128, 1024);
    CheckGradientsAndPrimal(r, what);
    // Measured with the fix: largest 2.4-3.5, mean square 0.85-1.11 over
    // four seeds.
    CheckGradientsPerPixel(r, what);
  }
}

TEST(Gpt, GradientsOfTheVeryDirectSplitAreUnbiased) {
  // With PathOptions::very_direct, dx and dy are differences of colour -
  // emitted; checked where the light is seen directly and in the glass.
  testing::ScratchDir dir;
  for (const std::string material :
       {R"({"type": "diffuse", "albedo": [0.7, 0.3, 0.2]})", R"({"type": "glass", "ior": 1.5})"}) {
    const SceneDescription scene = testing::LoadSceneText(dir, SphereScene(material));
    const Renders r = Render(scene, 128, 1024, PathOptions().shift_roughness, true);
    EXPECT_EQ(r.gpt.metadata().gradients, std::string(kGradientsOfIndirect));
    CheckGradientsAndPrimal(r, material + " (very direct)");
  }
}

TEST(Gpt, GradientsAreUnbiasedWhateverTheRoughnessThreshold) {
  // With the threshold above the sphere's alpha, its vertices are shifted by
  // half-vector copy and refused against the rough floor; with 0, even a
  // near-mirror glossy sphere reconnects.
  testing::ScratchDir dir;
  const SceneDescription rough = testing::LoadSceneText(
      dir, SphereScene(R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.2})"));
  CheckGradientsAndPrimal(Render(rough, 128, 1024, 0.5), "alpha 0.2, threshold 0.5");
  const SceneDescription sharp = testing::LoadSceneText(
      dir, SphereScene(R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.02})"));
  CheckGradientsAndPrimal(Render(sharp, 128, 1024, 0.0), "alpha 0.02, threshold 0");
}

// PixelZs of the primal (green) against the reference. Unlike the
// aggregate, it sees shares of the MIS-combined primal added to the wrong
// pixel.
LineZ PrimalPixelsZ(const Renders& r) {
  const auto col = r.gpt.Channel("G"), colv = r.gpt.Channel("Variance.G");
  const auto ref = r.ref0.Channel("G"), refv = r.ref0.Channel("Variance.G");
  return PixelZs([](size_t) { return true; },
                 [&](size_t i) { return col[i]; },
                 [&](size_t i) { return ref[i]; },
                 [&](size_t i) { return double(colv[i]) + refv[i]; });
}

TEST(Gpt, MisPrimalIsUnbiasedAndLessNoisyThanTheBasePaths) {
  // The colour of gpt frames combines each pixel's base paths with its
  // neighbours' offsets that land in it (MIS over the pairs); with
  // --primal base it is the base paths alone, pt's estimator.
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(
      dir, SphereScene(R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.2})"));
  const Renders mis = Render(scene, 128, 1024);
  const Renders base = Render(scene, 128, 1024, PathOptions().shift_roughness, false, false);
  EXPECT_EQ(mis.gpt.metadata().primal, std::string(kPrimalMis));
  EXPECT_EQ(base.gpt.metadata().primal, std::string(kPrimalBase));
  CheckGradientsAndPrimal(base, "base primal");
  double var_mis = 0, var_base = 0;
  for (const float v : mis.gpt.Channel("Variance.G")) var_mis += v;
  for (const float v : base.gpt.Channel("Variance.G")) var_base += v;
  // Measured 2.2x lower here (3x on the Cornell box's colour relMSE).
  EXPECT_LT(var_mis, var_base / 1.5);
  for (const Renders* r : {&mis, &base}) {
    const LineZ z = PrimalPixelsZ(*r);
    const char* what = r == &mis ? "mis" : "base";
    EXPECT_LT(z.max_z, 5.0) << what;
    EXPECT_LT(z.mean_z2, 1.5) << what;
    EXPECT_GT(z.mean_z2, 0.6) << what;
  }
  // The base primal is pt's colour for the same seed and samples when no
  // roulette runs (in gpt mode the roulette follows the brightest path of
  // each pair, so with it the base paths end elsewhere: the same estimator,
  // another draw).
  RenderOptions g, p;
  g.mode = RenderMode::kGpt;
  g.mis_primal = false;
  g.spp = p.spp = 4;
  g.seed = p.seed = 3;
  g.path.rr_depth = p.path.rr_depth = g.path.max_depth + 1;
  FrameBuffers fg, fp;
  RenderStats stats;
  ASSERT_TRUE(RenderFrame(scene, 0, g, &fg, &stats).ok());
  ASSERT_TRUE(RenderFrame(scene, 0, p, &fp, &stats).ok());
  for (const char* c : {"R", "G", "B", "Variance.G"}) {
    const auto a = fg.Channel(c), b = fp.Channel(c);
    EXPECT_TRUE(std::equal(a.begin(), a.end(), b.begin())) << c;
  }
}

TEST(Gpt, StoredVariancesMatchTheSpreadOverSeeds) {
  // The bounds of the tests above rest on the stored variances: the spread of
  // dx, dy and the primal over independent seeds must match their mean.
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(
      dir, SphereScene(R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.2})"));
  constexpr int kSeeds = 24;
  const size_t n = size_t(kSize * kSize);
  for (const std::string channel : {"dx.G", "dy.G", "G"}) {
    const std::string var_channel =
        channel == "G" ? "Variance.G" : (channel == "dx.G" ? "dxVariance.G" : "dyVariance.G");
    std::vector<double> sum(n), sum2(n), stored(n);
    for (int s = 0; s < kSeeds; ++s) {
      RenderOptions g;
      g.mode = RenderMode::kGpt;
      g.spp = 16;
      g.seed = uint32_t(1000 + s);
      g.temporal_gradients = false;
      FrameBuffers f;
      RenderStats stats;
      ASSERT_TRUE(RenderFrame(scene, 0, g, &f, &stats).ok());
      const auto v = f.Channel(channel), var = f.Channel(var_channel);
      for (size_t i = 0; i < n; ++i)
        sum[i] += v[i], sum2[i] += double(v[i]) * v[i], stored[i] += var[i];
    }
    double empirical = 0, claimed = 0;
    for (size_t i = 0; i < n; ++i) {
      const double m = sum[i] / kSeeds;
      empirical += (sum2[i] / kSeeds - m * m) * kSeeds / (kSeeds - 1);
      claimed += stored[i] / kSeeds;
    }
    EXPECT_GT(empirical / claimed, 0.7) << channel;
    EXPECT_LT(empirical / claimed, 1.4) << channel;
  }
}

// Frame `frame` of `scene` in gpt mode at 2 spp, dt from `dt` (none when
// `temporal` is false).
FrameBuffers RenderGpt2(const SceneDescription& scene, int frame, DtMode dt, bool temporal = true) {
  RenderOptions g;
  g.mode = RenderMode::kGpt;
  g.spp = 2;
  g.dt = dt;
  g.temporal_gradients = temporal;
  FrameBuffers f;
  RenderStats stats;
  EXPECT_TRUE(RenderFrame(scene, frame, g, &f, &stats).ok());
  return f;
}

TEST(Gpt, NoDtSkipsTheTemporalLayers) {
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(dir, SphereScene(R"({"type": "diffuse"})"));
  const FrameBuffers f = RenderGpt2(scene, 0, DtMode::kOffsetPaths, false);
  EXPECT_TRUE(f.HasLayer(Layer::kDx));
  EXPECT_FALSE(f.HasLayer(Layer::kDt));
  EXPECT_FALSE(f.HasLayer(Layer::kDtValid));
}

// dt in channel c against the pt references' I_1(pair(i)) - I_0(i) over
// the pixels where use(i): the aggregate z (*n pixels), and the mean square
// of the per-pixel z, which a wrong pair at a few pixels breaks.
struct DtZ {
  double z = 0, mean_z2 = 0;
  int n = 0;
};

DtZ DtAgainstReferences(const Renders& r,
                        int c,
                        const std::function<bool(size_t)>& use,
                        const std::function<size_t(size_t)>& pair) {
  const auto dt = r.gpt.LayerPlanes(Layer::kDt)[c], dtv = r.gpt.LayerPlanes(Layer::kDtVariance)[c];
  const std::vector<float> a = GradientTarget(r.ref0, c, r.very_direct),
                           b = GradientTarget(r.ref1, c, r.very_direct);
  const auto av = r.ref0.LayerPlanes(Layer::kVariance)[c],
             bv = r.ref1.LayerPlanes(Layer::kVariance)[c];
  auto expected = [&](size_t i) { return b[pair(i)] - a[i]; };
  auto variance = [&](size_t i) { return dtv[i] + av[i] + bv[pair(i)]; };
  DtZ d;
  d.z = AggregateZ(
      use, [&](size_t i) { return dt[i]; }, expected, variance, &d.n);
  for (size_t i = 0; i < dt.size(); ++i) {
    if (use(i) && variance(i) > 0) d.mean_z2 += std::pow(dt[i] - expected(i), 2) / variance(i);
  }
  if (d.n > 0) d.mean_z2 /= d.n;
  return d;
}

// dt = I_1(p) - I_0(p) against two pt frames, where only the light moves.
void CheckTemporalGradientUnderAMovingLight(const Renders& r, const std::string& what) {
  for (size_t i = 0; i < size_t(kSize * kSize); ++i) {
    ASSERT_EQ(r.gpt.Channel("forward.u")[i], 0.0f) << what;
    ASSERT_EQ(r.gpt.Channel("dt.valid")[i], 1.0f) << what;
  }
  for (int c = 0; c < 3; ++c) {
    const DtZ d = DtAgainstReferences(
        r, c, [](size_t) { return true; }, [](size_t i) { return i; });
    EXPECT_LT(std::abs(d.z), 4.0) << what << " channel " << c;
  }
}

// Both sources of dt (--dt offsets and replay).
const std::vector<DtMode> kDtModes = {DtMode::kOffsetPaths, DtMode::kReplay};

TEST(Gpt, TemporalGradientIsUnbiasedUnderAMovingLight) {
  // Static geometry and camera, moving light: forward = 0, so
  // dt = I_1(p) - I_0(p), against the difference of two pt frames, for
  // diffuse, glossy and specular content (the light seen in the mirror and
  // through the glass moves too).
  testing::ScratchDir dir;
  for (DtMode dt : kDtModes) {
    const std::string mode(DtModeName(dt));
    // 32 gpt spp against 1024-spp pt, in this dt mode.
    auto render = [&](const std::string& text, bool very_direct) {
      return Render(testing::LoadSceneText(dir, text),
                    32,
                    1024,
                    PathOptions().shift_roughness,
                    very_direct,
                    true,
                    dt);
    };
    for (const std::string material :
         {R"({"type": "diffuse", "albedo": [0.7, 0.7, 0.7]})",
          R"({"type": "glossy", "reflectance": [0.9, 0.8, 0.6], "roughness": 0.2})",
          R"({"type": "mirror", "reflectance": [0.9, 0.9, 0.9]})",
          R"({"type": "glass", "ior": 1.5})"}) {
      CheckTemporalGradientUnderAMovingLight(render(SphereScene(material), false),
                                             material + ", " + mode);
    }
    // Under an environment map with a sun (the light moves; the map does not).
    WriteSky(dir);
    CheckTemporalGradientUnderAMovingLight(
        render(SphereScene(R"({"type": "diffuse"})", "", R"({"map": "sky.exr"})"), false),
        "diffuse under the sky, " + mode);
    // dt of colour - emitted with the very-direct split (the moving light is in view).
    CheckTemporalGradientUnderAMovingLight(render(SphereScene(R"({"type": "diffuse"})"), true),
                                           "diffuse, very direct, " + mode);
  }
}

// dt against pt frames where the content moves exactly one pixel right
// between frames: dt(p) = I_1(p + (1, 0)) - I_0(p) where forward is (1, 0).
void CheckTemporalGradientOfContentMovingOnePixelRight(const std::string& scene) {
  testing::ScratchDir dir;
  for (DtMode dt : kDtModes) {
    SCOPED_TRACE(std::string(DtModeName(dt)));
    const Renders r = Render(testing::LoadSceneText(dir, scene),
                             32,
                             1024,
                             PathOptions().shift_roughness,
                             false,
                             true,
                             dt);
    int moving = 0;
    const auto valid = r.gpt.Channel("dt.valid");
    const auto fu = r.gpt.Channel("forward.u");
    auto use = [&](size_t i) {
      return valid[i] > 0.5f && std::abs(fu[i] - 1.0f) < 1e-3f && i % kSize + 1 < kSize;
    };
    for (int c = 0; c < 3; ++c) {
      const DtZ d = DtAgainstReferences(r, c, use, [](size_t i) { return i + 1; });
      EXPECT_LT(std::abs(d.z), 4.0) << "channel " << c;
      moving = d.n;
    }
    EXPECT_GT(moving, kSize * kSize * 2 / 5);  // the panel covers most of the view and moves
  }
}

// World units per pixel at depth 4 for the 40-degree camera.
const double kPixelAt4 = 4.0 * 2 * std::tan(20.0 * std::numbers::pi / 180) / kSize;

TEST(Gpt, TemporalGradientFollowsMovingContent) {
  // A fronto-parallel textured panel (two colours) slides right by exactly
  // one pixel per frame under a fixed light.
  CheckTemporalGradientOfContentMovingOnePixelRight(fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 2, "fps": 1, "environment": [0.1, 0.1, 0.1],
    "camera": [{{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 40}}],
    "materials": {{"a": {{"type": "diffuse", "albedo": [0.8, 0.2, 0.2]}}, "b": {{"type": "diffuse", "albedo": [0.2, 0.8, 0.3]}},
                   "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "a", "transform": [{{"time": 0, "translate": [-0.5, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}},
                                                     {{"time": 1, "translate": [{1}, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}}]}},
      {{"shape": "quad", "material": "b", "transform": [{{"time": 0, "translate": [0.5, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}},
                                                     {{"time": 1, "translate": [{2}, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}}]}},
      {{"shape": "quad", "material": "light", "emission": [4, 4, 4], "transform": [{{"translate": [0.5, 0.5, 2], "rotate": [-90, 0, 0]}}]}}
    ]}})",
                                                                kSize,
                                                                -0.5 + kPixelAt4,
                                                                0.5 + kPixelAt4));
}

TEST(Gpt, TemporalGradientFollowsACameraPan) {
  // The same panel held still, and the camera moving left by one pixel per
  // frame (the light stays): the panel moves one pixel right on the film,
  // and the floor, at other depths, by other amounts (left out).
  CheckTemporalGradientOfContentMovingOnePixelRight(fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 2, "fps": 1, "environment": [0.1, 0.1, 0.1],
    "camera": [{{"time": 0, "position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 40}},
               {{"time": 1, "position": [{1}, 0, 4], "look_at": [{1}, 0, 0], "fov": 40}}],
    "materials": {{"a": {{"type": "diffuse", "albedo": [0.8, 0.2, 0.2]}}, "b": {{"type": "diffuse", "albedo": [0.2, 0.8, 0.3]}},
                   "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "a", "transform": [{{"translate": [-0.5, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}}]}},
      {{"shape": "quad", "material": "b", "transform": [{{"translate": [0.5, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}}]}},
      {{"shape": "quad", "material": "b", "transform": [{{"translate": [0, -1.5, 0], "scale": [10, 1, 10]}}]}},
      {{"shape": "quad", "material": "light", "emission": [4, 4, 4], "transform": [{{"translate": [0.5, 0.5, 2], "rotate": [-90, 0, 0]}}]}}
    ]}})",
                                                                kSize,
                                                                -kPixelAt4));
}

// A fronto-parallel panel covering film x from 9 to 17 slides right by 4
// pixels a frame in front of a static wall: dt.valid is 0 exactly where the
// pixel has no correspondence in frame k+1 (the panel's pixels that leave
// the film, the wall's pixels that the panel covers) and 1 elsewhere.
TEST(Gpt, TemporalValidityFollowsOcclusionAndTheFilmEdge) {
  testing::ScratchDir dir;
  const double pixel = kPixelAt4;
  const double left = (9 - kSize / 2) * pixel, width = 8 * pixel;
  const std::string scene = fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 2, "fps": 1, "environment": [0.5, 0.5, 0.5],
    "camera": [{{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 40}}],
    "materials": {{"a": {{"type": "diffuse", "albedo": [0.8, 0.2, 0.2]}}, "b": {{"type": "diffuse", "albedo": [0.2, 0.8, 0.3]}}}},
    "objects": [
      {{"shape": "quad", "material": "b", "transform": [{{"translate": [0, 0, -1], "rotate": [90, 0, 0], "scale": [20, 1, 20]}}]}},
      {{"shape": "quad", "material": "a", "transform": [{{"time": 0, "translate": [{1}, 0, 0], "rotate": [90, 0, 0], "scale": [{3}, 1, 6]}},
                                                     {{"time": 1, "translate": [{2}, 0, 0], "rotate": [90, 0, 0], "scale": [{3}, 1, 6]}}]}}
    ]}})",
                                        kSize,
                                        left + width / 2,
                                        left + width / 2 + 4 * pixel,
                                        width);
  for (DtMode dt : kDtModes) {
    SCOPED_TRACE(std::string(DtModeName(dt)));
    const FrameBuffers f = RenderGpt2(testing::LoadSceneText(dir, scene), 0, dt);
    const auto valid = f.Channel("dt.valid");
    const auto fu = f.Channel("forward.u");
    int invalid = 0;
    for (int y = 0; y < kSize; ++y) {
      for (int x = 0; x < kSize; ++x) {
        const size_t i = size_t(y * kSize + x);
        const double cx = x + 0.5;
        const bool on_panel = cx > 9 && cx < 17;
        ASSERT_NEAR(fu[i], on_panel ? 4.0 : 0.0, 1e-3) << x << "," << y;
        // On the panel: still on the film at cx + 4. On the wall: not covered
        // by the panel's new extent, 13 to 21.
        const bool expected = on_panel ? cx + 4 <= kSize : !(cx > 13 && cx < 21);
        EXPECT_EQ(valid[i], expected ? 1.0f : 0.0f) << x << "," << y;
        invalid += !expected;
      }
    }
    EXPECT_EQ(invalid, 4 * kSize);  // columns 16 (the panel's last) and 17-19 (the wall's)
  }
}

// dt(p) against I_1(p') - I_0(p) at its pair p' = p + WholePixelMotion(
// forward(p)) (tgpt:dtMotion), over the pixels where dt is valid: the
// aggregate z per channel, and the mean square of the per-pixel z, which a
// wrong pair at a few pixels (a motion edge, a rounding) breaks. Returns
// the number of valid pixels whose motion is not a whole number of pixels.
int CheckDtAtWholePixelPairs(const Renders& r, const std::string& what) {
  EXPECT_EQ(r.gpt.metadata().dt_motion, std::string(kDtMotionWholePixels)) << what;
  const auto valid = r.gpt.Channel("dt.valid");
  const auto fu = r.gpt.Channel("forward.u"), fv = r.gpt.Channel("forward.v");
  std::vector<int64_t> pair(valid.size(), -1);
  int fractional = 0, n_valid = 0;
  for (size_t i = 0; i < valid.size(); ++i) {
    if (valid[i] == 0) continue;
    const int tx = int(i % kSize) + int(WholePixelMotion(fu[i])),
              ty = int(i / kSize) + int(WholePixelMotion(fv[i]));
    EXPECT_TRUE(tx >= 0 && ty >= 0 && tx < kSize && ty < kSize) << what << " pixel " << i;
    pair[i] = int64_t(ty) * kSize + tx;
    fractional += fu[i] != std::round(fu[i]) || fv[i] != std::round(fv[i]);
    ++n_valid;
  }
  EXPECT_GT(n_valid, kSize * kSize / 2) << what;
  for (int c = 0; c < 3; ++c) {
    const DtZ d = DtAgainstReferences(
        r, c, [&](size_t i) { return pair[i] >= 0; }, [&](size_t i) { return size_t(pair[i]); });
    EXPECT_LT(std::abs(d.z), 4.0) << what << " channel " << c;
    EXPECT_LT(d.mean_z2, 1.3) << what << " channel " << c << ": per-pixel mean z^2";
  }
  return fractional;
}

// Two-coloured panels, a box turning about its vertical axis in front of
// them and a floor, under an area light: `panels` and `box` are the
// transforms' keyframes, `camera` the camera's.
std::string MovingContentScene(const std::string& camera,
                               const std::string& panel_shift,
                               const std::string& box_turn) {
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 2, "fps": 1, "environment": [0.1, 0.1, 0.12],
    "camera": {1},
    "materials": {{"a": {{"type": "diffuse", "albedo": [0.8, 0.2, 0.2]}}, "b": {{"type": "diffuse", "albedo": [0.2, 0.8, 0.3]}},
                   "c": {{"type": "diffuse", "albedo": [0.3, 0.3, 0.9]}}, "light": {{"type": "diffuse", "albedo": [0, 0, 0]}}}},
    "objects": [
      {{"shape": "quad", "material": "a", "transform": [{{"time": 0, "translate": [-0.5, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}},
                                                     {{"time": 1, "translate": [{2}, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}}]}},
      {{"shape": "quad", "material": "b", "transform": [{{"time": 0, "translate": [0.5, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}},
                                                     {{"time": 1, "translate": [{3}, 0, 0], "rotate": [90, 0, 0], "scale": [1, 1, 3]}}]}},
      {{"shape": "box", "material": "c", "transform": [{{"time": 0, "translate": [0.1, -0.3, 1], "rotate": [0, 10, 0], "scale": [0.6, 0.6, 0.6]}},
                                                    {{"time": 1, "translate": [0.1, -0.3, 1], "rotate": [0, {4}, 0], "scale": [0.6, 0.6, 0.6]}}]}},
      {{"shape": "quad", "material": "b", "transform": [{{"translate": [0, -1.5, 0], "scale": [10, 1, 10]}}]}},
      {{"shape": "quad", "material": "light", "emission": [4, 4, 4], "transform": [{{"translate": [0.5, 0.5, 2.5], "rotate": [-90, 0, 0]}}]}}
    ]}})",
                     kSize,
                     camera,
                     fmt::format("{}", -0.5 + std::stod(panel_shift) * kPixelAt4),
                     fmt::format("{}", 0.5 + std::stod(panel_shift) * kPixelAt4),
                     box_turn);
}

constexpr const char* kStillCamera =
    R"([{"position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 40}])";

TEST(Gpt, TemporalGradientPairsWholePixelsUnderSubPixelTurningAndZoomingMotion) {
  testing::ScratchDir dir;
  // `fractional`: the fewest pixels whose motion is not whole, so that the
  // case tests what it names (static content's motion is exactly 0, so the
  // turning box's case has only the box's pixels, about 30 of 400).
  struct Case {
    std::string what, camera, panel_shift, box_turn;
    int fractional;
  };
  for (const Case& c :
       std::vector<Case>{{"panels 0.3 px right", kStillCamera, "0.3", "10", kSize * kSize / 10},
                         {"panels 0.7 px right", kStillCamera, "0.7", "10", kSize * kSize / 10},
                         {"box turning 12 degrees", kStillCamera, "0", "22", kSize * kSize / 20},
                         {"camera zooming in",
                          R"([{"time": 0, "position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 40},
                {"time": 1, "position": [0, 0, 3.8], "look_at": [0, 0, 0], "fov": 38}])",
                          "0",
                          "10",
                          kSize * kSize / 10}}) {
    const Renders r =
        Render(testing::LoadSceneText(dir, MovingContentScene(c.camera, c.panel_shift, c.box_turn)),
               128,
               1024,
               PathOptions().shift_roughness,
               false,
               true,
               DtMode::kReplay);
    EXPECT_GT(CheckDtAtWholePixelPairs(r, c.what), c.fractional) << c.what;
  }
}

// Frame 1 rendered after frame 0 holds bucket A's replays of frame 0's
// numbers at its pairs' pixels and fresh numbers elsewhere: its colour, dx
// and dy are unbiased samples of frame 1 all the same.
TEST(Gpt, ReplayedSamplesAreUnbiasedSamplesOfTheirOwnFrame) {
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(
      dir,
      MovingContentScene(R"([{"time": 0, "position": [0, 0, 4], "look_at": [0, 0, 0], "fov": 40},
                             {"time": 1, "position": [0.1, 0, 3.8], "look_at": [0, 0, 0], "fov": 38}])",
                         "0.7",
                         "25"));
  RenderOptions g;
  g.mode = RenderMode::kGpt;
  g.spp = 128;
  g.seed = 11;
  g.dt = DtMode::kReplay;
  RenderOptions p;
  p.spp = 1024;
  p.seed = 12;
  Renders r;
  RenderStats stats;
  SequenceRenderer renderer(scene, g);
  FrameBuffers frame0;
  ASSERT_TRUE(renderer.Render(0, &frame0, &stats).ok());
  ASSERT_TRUE(renderer.Render(1, &r.gpt, &stats).ok());
  ASSERT_TRUE(RenderFrame(scene, 1, p, &r.ref0, &stats).ok());
  int paired = 0;
  for (float v : frame0.Channel("dt.valid")) paired += v > 0;
  EXPECT_GT(paired, kSize * kSize / 2);
  CheckGradientsAndPrimal(r, "frame 1 after frame 0");
}

// dt's variance layer against the spread of dt over renders with other
// seeds: the mean over pixels of the stored variances against that of the
// sample variances over the renders (both unbiased for the variance of dt).
// At spp 2 dt has one pair, and the layer is its square, whose mean is the
// variance plus the squared mean: at least the spread.
TEST(Gpt, DtVarianceLayerIsTheSpreadOfRepeatedRenders) {
  testing::ScratchDir dir;
  const SceneDescription scene =
      testing::LoadSceneText(dir, MovingContentScene(kStillCamera, "0.7", "22"));
  constexpr int kRenders = 24;
  const size_t n = size_t(kSize) * kSize;
  for (const auto& [dt, spp] : std::vector<std::pair<DtMode, int>>{
           {DtMode::kOffsetPaths, 8}, {DtMode::kReplay, 8}, {DtMode::kReplay, 2}}) {
    RenderOptions g;
    g.mode = RenderMode::kGpt;
    g.spp = spp;
    g.dt = dt;
    std::vector<double> sum(3 * n), sum2(3 * n), stored(3 * n);
    std::vector<float> valid;
    for (int k = 0; k < kRenders; ++k) {
      g.seed = uint32_t(100 + k);
      FrameBuffers f;
      RenderStats stats;
      ASSERT_TRUE(RenderFrame(scene, 0, g, &f, &stats).ok());
      const auto v = f.Channel("dt.valid");
      if (k == 0) valid.assign(v.begin(), v.end());
      ASSERT_TRUE(std::equal(v.begin(), v.end(), valid.begin()));  // from motion alone
      for (int c = 0; c < 3; ++c) {
        const auto dt = f.LayerPlanes(Layer::kDt)[c], dtv = f.LayerPlanes(Layer::kDtVariance)[c];
        for (size_t i = 0; i < n; ++i) {
          sum[c * n + i] += dt[i];
          sum2[c * n + i] += double(dt[i]) * dt[i];
          stored[c * n + i] += dtv[i];
          // One pair: the layer is the pair's square (0 where its paths agree).
          const double d2 = double(dt[i]) * dt[i];
          if (spp < 4 && v[i] > 0) {
            ASSERT_NEAR(dtv[i], d2, 1e-6 * d2) << i;
          }
        }
      }
    }
    for (int c = 0; c < 3; ++c) {
      double spread = 0, layer = 0;
      for (size_t i = 0; i < n; ++i) {
        if (valid[i] == 0) continue;
        const double m = sum[c * n + i] / kRenders;
        spread += (sum2[c * n + i] - kRenders * m * m) / (kRenders - 1);
        layer += stored[c * n + i] / kRenders;
      }
      const std::string what = fmt::format("{}, spp {} channel {}", DtModeName(dt), spp, c);
      EXPECT_GT(layer, 0) << what;
      if (spp > 3) {
        EXPECT_NEAR(layer / spread, 1.0, 0.2) << what;
      } else {
        EXPECT_GT(layer / spread, 0.9) << what;
      }
    }
  }
}

TEST(Gpt, LastFrameHasNoTemporalGradient) {
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(dir, SphereScene(R"({"type": "diffuse"})"));
  for (DtMode dt : kDtModes) {
    const FrameBuffers f = RenderGpt2(scene, 1, dt);  // frames: 2, so 1 is the last
    for (float v : f.Channel("dt.valid")) EXPECT_EQ(v, 0.0f);
    for (float v : f.Channel("dt.R")) EXPECT_EQ(v, 0.0f);
  }
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

// A furnace: a closed room of inward-facing quads and two moving boxes, every
// surface the same diffuse albedo a and emission L_e, a black environment
// that no ray reaches. The radiance leaving every point, and so every pixel,
// is L_e (1 + a + ... + a^(d-1)) at max depth d, in every frame: E[dx] =
// E[dy] = E[dt] = 0 at every pixel, and the primal is that constant. Unlike
// the tests above this needs no reference render, so it checks each pixel.
std::string FurnaceScene() {
  const std::string wall = R"("material": "w", "emission": [1, 1, 1], "transform": )";
  return fmt::format(R"({{
    "width": {0}, "height": {0}, "frames": 2, "fps": 24, "environment": [0, 0, 0],
    "camera": [{{"time": 0, "position": [0, 1, 1.5], "look_at": [0, 0.8, -1], "fov": 70}},
               {{"time": 1, "position": [0.2, 1.1, 1.4], "look_at": [0, 0.8, -1], "fov": 70}}],
    "materials": {{"w": {{"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}}}},
    "objects": [
      {{"shape": "quad", {1}[{{"scale": [4, 1, 4]}}]}},
      {{"shape": "quad", {1}[{{"translate": [0, 2, 0], "rotate": [180, 0, 0], "scale": [4, 1, 4]}}]}},
      {{"shape": "quad", {1}[{{"translate": [0, 1, -2], "rotate": [90, 0, 0], "scale": [4, 1, 2]}}]}},
      {{"shape": "quad", {1}[{{"translate": [0, 1, 2], "rotate": [-90, 0, 0], "scale": [4, 1, 2]}}]}},
      {{"shape": "quad", {1}[{{"translate": [-2, 1, 0], "rotate": [0, 0, -90], "scale": [2, 1, 4]}}]}},
      {{"shape": "quad", {1}[{{"translate": [2, 1, 0], "rotate": [0, 0, 90], "scale": [2, 1, 4]}}]}},
      {{"shape": "box", {1}[{{"time": 0, "translate": [-0.5, 0.3, -0.8], "scale": [0.6, 0.6, 0.6]}},
                             {{"time": 1, "translate": [-0.3, 0.3, -0.8], "scale": [0.6, 0.6, 0.6]}}]}},
      {{"shape": "box", {1}[{{"time": 0, "translate": [0.6, 0.8, -1.0], "rotate": [0, 20, 0], "scale": [0.5, 0.5, 0.5]}},
                             {{"time": 1, "translate": [0.6, 0.9, -1.0], "rotate": [0, 35, 0], "scale": [0.5, 0.5, 0.5]}}]}}
    ]}})",
                     kSize,
                     wall);
}

TEST(Gpt, FurnaceGradientsVanishAtEveryPixel) {
  testing::ScratchDir dir;
  const SceneDescription scene = testing::LoadSceneText(dir, FurnaceScene());
  for (const auto& [depth, dt] : std::vector<std::pair<int, DtMode>>{{1, DtMode::kOffsetPaths},
                                                                     {2, DtMode::kOffsetPaths},
                                                                     {3, DtMode::kOffsetPaths},
                                                                     {2, DtMode::kReplay},
                                                                     {3, DtMode::kReplay}}) {
    RenderOptions g;
    g.mode = RenderMode::kGpt;
    g.spp = 64;
    g.seed = 5;
    g.path.max_depth = depth;
    g.dt = dt;
    FrameBuffers f;
    RenderStats stats;
    ASSERT_TRUE(RenderFrame(scene, 0, g, &f, &stats).ok());
    double expected = 0;
    for (int k = 0; k < depth; ++k) expected += std::pow(0.5, k);
    const std::string what = fmt::format("max depth {}, {}", depth, DtModeName(dt));
    // The primal: the constant, each pixel within 5 of its standard errors
    // (exactly it at depth 1, where every camera ray sees L_e).
    const auto col = f.Channel("G"), colv = f.Channel("Variance.G");
    for (size_t i = 0; i < col.size(); ++i) {
      EXPECT_LE(std::abs(col[i] - expected), 5 * std::sqrt(colv[i]) + 1e-5)
          << what << " pixel " << i;
    }
    // Each gradient at each pixel: |mean| within 5 standard errors (a
    // zero-variance pixel must be 0 exactly), and the z-scores' mean square
    // near 1: the stored variances are the spread's (at depth 1 every
    // gradient is exactly 0).
    for (const char* layer : {"dx", "dy", "dt"}) {
      const auto g_ = f.Channel(fmt::format("{}.G", layer));
      const auto v = f.Channel(fmt::format("{}Variance.G", layer));
      const auto valid = f.Channel("dt.valid");
      double sum_z2 = 0;
      int64_t n = 0;
      for (size_t i = 0; i < g_.size(); ++i) {
        if (std::string(layer) == "dt" && valid[i] == 0) continue;
        if (v[i] <= 0) {
          EXPECT_LE(std::abs(g_[i]), 1e-5) << what << " " << layer << " pixel " << i;
          continue;
        }
        const double z = g_[i] / std::sqrt(double(v[i]));
        EXPECT_LT(std::abs(z), 5.0) << what << " " << layer << " pixel " << i;
        sum_z2 += z * z;
        ++n;
      }
      // Measured 0.96-1.12 at depths 2 and 3 (about 380 pixels each).
      if (n > 50) {
        EXPECT_LT(sum_z2 / double(n), 1.5) << what << " " << layer << " (" << n << " px)";
        EXPECT_GT(sum_z2 / double(n), 0.6) << what << " " << layer << " (" << n << " px)";
      }
    }
  }
}

}  // namespace
}  // namespace tgpt
