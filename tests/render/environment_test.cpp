// Environment maps (render/environment.h): the lat-long mapping both ways
// and its orientation, the sampling density against its definition (exact,
// normalised, the histogram of samples, zero variance for a grey map), files
// and scene keys with one-line errors; then renders against analytic
// answers: a diffuse plane under a map with a sun (albedo E / π, E the
// map's exact irradiance), and a camera seeing the map's pixels directly.
#include "render/environment.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "render/path_tracer.h"
#include "tests/render/image_util.h"
#include "tests/render/scene_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

using testing::WriteImage;
constexpr double kPi = std::numbers::pi;

Environment Make(int w, int h, const std::vector<float>& rgb, double rotate = 0) {
  Environment e;
  const Status s = Environment::FromPixels(w, h, rgb, Vec3(1, 1, 1), rotate, &e);
  EXPECT_TRUE(s.ok()) << s.message();
  return e;
}

// A w x h map of seeded random colours in [0, 1), with `black` pixels
// (every seventh) black in all channels.
std::vector<float> RandomMap(int w, int h, bool black) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> rgb(size_t(w) * h * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = u(rng);
  if (black) {
    for (size_t p = 0; p < size_t(w) * h; p += 7) rgb[3 * p] = rgb[3 * p + 1] = rgb[3 * p + 2] = 0;
  }
  return rgb;
}

// The solid angle of a pixel of row j of a w x h map.
double PixelSolidAngle(int j, int w, int h) {
  return 2 * kPi / w * (std::cos(kPi * j / h) - std::cos(kPi * (j + 1) / h));
}

TEST(Environment, PixelsAndDirectionsMapBothWays) {
  for (const double rotate : {0.0, 37.0, -200.0}) {
    const Environment e = Make(16, 8, RandomMap(16, 8, false), rotate);
    for (int j = 0; j < 8; ++j) {
      for (int i = 0; i < 16; ++i) {
        int column = -1, row = -1;
        e.PixelOf(e.DirectionOf(i + 0.5, j + 0.5), &column, &row);
        EXPECT_EQ(column, i) << rotate;
        EXPECT_EQ(row, j) << rotate;
      }
    }
  }
  // The orientation the header documents: the middle is -z, three quarters
  // across is +x, the top row the zenith; a rotation of 90 degrees turns
  // the middle to +x.
  const Environment e = Make(16, 8, RandomMap(16, 8, false));
  auto near = [](const Vec3& a, const Vec3& b) { return Length(a - b) < 1e-12; };
  EXPECT_TRUE(near(e.DirectionOf(8, 4), Vec3(0, 0, -1)));
  EXPECT_TRUE(near(e.DirectionOf(12, 4), Vec3(1, 0, 0)));
  EXPECT_TRUE(near(e.DirectionOf(0, 4), Vec3(0, 0, 1)));
  EXPECT_TRUE(near(e.DirectionOf(3, 0), Vec3(0, 1, 0)));
  const Environment turned = Make(16, 8, RandomMap(16, 8, false), 90);
  EXPECT_TRUE(near(turned.DirectionOf(8, 4), Vec3(1, 0, 0)));
  // A direction that is not finite sees nothing and is never sampled.
  const Vec3 nan(std::nan(""), 0, 1);
  EXPECT_EQ(e.Radiance(nan).MaxComponent(), 0);
  EXPECT_EQ(e.Pdf(nan), 0);
}

TEST(Environment, TheDensityIsExactNormalisedAndWhatSampleDraws) {
  constexpr int kW = 12, kH = 6;
  const std::vector<float> rgb = RandomMap(kW, kH, true);
  const Environment e = Make(kW, kH, rgb);
  // The density is constant in each pixel and integrates to 1.
  double total = 0;
  std::vector<double> probability(kW * kH);
  for (int j = 0; j < kH; ++j) {
    for (int i = 0; i < kW; ++i) {
      const double pdf = e.Pdf(e.DirectionOf(i + 0.5, j + 0.5));
      EXPECT_DOUBLE_EQ(pdf, e.Pdf(e.DirectionOf(i + 0.1, j + 0.9)));
      probability[size_t(j * kW + i)] = pdf * PixelSolidAngle(j, kW, kH);
      total += probability[size_t(j * kW + i)];
      const float* p = &rgb[size_t(j * kW + i) * 3];
      // Proportional to the largest channel times the solid angle.
      const double weight = std::max({p[0], p[1], p[2]}) * PixelSolidAngle(j, kW, kH);
      EXPECT_NEAR(probability[size_t(j * kW + i)], weight / (4 * kPi * e.MeanMaxRadiance()), 1e-12);
    }
  }
  EXPECT_NEAR(total, 1, 1e-12);
  // Samples carry the density and radiance of their direction, and fall in
  // each pixel as often as its probability says (chi-square over the
  // pixels that are not black, fixed seed, at its 99.9% point).
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  constexpr int kSamples = 200000;
  std::vector<int> count(kW * kH, 0);
  for (int k = 0; k < kSamples; ++k) {
    const EnvironmentSample s = e.Sample(u(rng), u(rng));
    ASSERT_NEAR(Length(s.direction), 1, 1e-12);
    ASSERT_EQ(s.pdf, e.Pdf(s.direction));
    const Vec3 l = e.Radiance(s.direction);
    ASSERT_EQ(s.radiance.x, l.x);
    int i = 0, j = 0;
    e.PixelOf(s.direction, &i, &j);
    ++count[size_t(j * kW + i)];
  }
  double chi2 = 0;
  int cells = 0;
  for (size_t p = 0; p < count.size(); ++p) {
    if (probability[p] == 0) {
      EXPECT_EQ(count[p], 0) << "a black pixel was sampled";
      continue;
    }
    const double expected = kSamples * probability[p];
    chi2 += (count[p] - expected) * (count[p] - expected) / expected;
    ++cells;
  }
  EXPECT_GT(cells, 50);
  // The 99.9% point of chi-square with k = cells - 1 degrees of freedom
  // (Wilson-Hilferty): k (1 - 2/9k + 3.09 sqrt(2/9k))^3.
  const double k = cells - 1, a = 2 / (9 * k);
  EXPECT_LT(chi2, k * std::pow(1 - a + 3.09 * std::sqrt(a), 3)) << cells << " pixels";
  // Uniform directions see the density average 1 / 4π (MC, 4 sigma).
  double sum = 0, sum2 = 0;
  std::normal_distribution<double> g;
  for (int k = 0; k < kSamples; ++k) {
    const double p = 4 * kPi * e.Pdf(Normalize(Vec3(g(rng), g(rng), g(rng))));
    sum += p;
    sum2 += p * p;
  }
  const double mean = sum / kSamples, sd = std::sqrt((sum2 / kSamples - mean * mean) / kSamples);
  EXPECT_NEAR(mean, 1, 4 * sd);
}

TEST(Environment, AGreyMapIsSampledWithZeroVariance) {
  // L / pdf is the map's integral ∫ L dω for every sample when L is grey.
  std::vector<float> rgb = RandomMap(20, 10, true);
  for (size_t p = 0; p < rgb.size(); p += 3) rgb[p + 1] = rgb[p + 2] = rgb[p];
  const Environment e = Make(20, 10, rgb, 15);
  double integral = 0;
  for (int j = 0; j < 10; ++j) {
    for (int i = 0; i < 20; ++i)
      integral += rgb[size_t(j * 20 + i) * 3] * PixelSolidAngle(j, 20, 10);
  }
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < 1000; ++k) {
    const EnvironmentSample s = e.Sample(u(rng), u(rng));
    ASSERT_GT(s.pdf, 0);
    EXPECT_NEAR(s.radiance.y / s.pdf, integral, 1e-9 * integral);
  }
}

TEST(Environment, FilesAreReadScaledAndCheckedWithOneLineErrors) {
  testing::ScratchDir dir;
  WriteImage(dir.File("sky.exr"), 2, 1, 3, OIIO::TypeDesc::FLOAT, {1, 2, 3, 4, 5, 6});
  Environment e;
  Status s = Environment::Load(dir.File("sky.exr"), Vec3(2, 1, 0.5), 0, &e);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(e.is_sampled() && !e.is_black());
  const Vec3 left = e.Radiance(e.DirectionOf(0.5, 0.5)),
             right = e.Radiance(e.DirectionOf(1.5, 0.5));
  EXPECT_EQ(left.x, 2);
  EXPECT_EQ(left.z, 1.5);
  EXPECT_EQ(right.y, 5);
  // All black: nothing to see or sample.
  WriteImage(dir.File("black.exr"), 2, 2, 3, OIIO::TypeDesc::HALF, std::vector<float>(12, 0));
  ASSERT_TRUE(Environment::Load(dir.File("black.exr"), Vec3(1, 1, 1), 0, &e).ok());
  EXPECT_TRUE(e.is_black());
  EXPECT_FALSE(e.is_sampled());
  for (const auto& [name, values] : {std::pair{"nan.exr", std::vector<float>{1, std::nanf(""), 1}},
                                     {"negative.exr", {1, -0.5f, 1}},
                                     {"huge.exr", {1, 3e38f, 1}}}) {
    WriteImage(dir.File(name), 1, 1, 3, OIIO::TypeDesc::FLOAT, values);
    const Vec3 scale = std::string(name) == "huge.exr" ? Vec3(10, 10, 10) : Vec3(1, 1, 1);
    s = Environment::Load(dir.File(name), scale, 0, &e);
    EXPECT_FALSE(s.ok()) << name;
    EXPECT_NE(s.message().find(name), std::string::npos) << s.message();
    EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
  }
  s = Environment::Load(dir.File("missing.exr"), Vec3(1, 1, 1), 0, &e);
  EXPECT_NE(s.message().find("missing.exr"), std::string::npos) << s.message();
  EXPECT_FALSE(Environment::FromPixels(1, 1, {1, 1, 1}, Vec3(-1, 1, 1), 0, &e).ok());
  EXPECT_FALSE(Environment::FromPixels(2, 1, {1, 1, 1}, Vec3(1, 1, 1), 0, &e).ok());
}

std::string MapScene(const std::string& environment) {
  return fmt::format(R"({{
  "width": 8, "height": 8, "frames": 1, "environment": {},
  "camera": [{{"position": [0, 1, 3], "look_at": [0, 0, 0]}}],
  "materials": {{"m": {{"type": "diffuse"}}}},
  "objects": [{{"shape": "quad", "material": "m"}}]
}})",
                     environment);
}

TEST(Environment, SceneKeysLoadAndErrorsNameThem) {
  testing::ScratchDir dir;
  WriteImage(dir.File("sky.exr"), 4, 2, 3, OIIO::TypeDesc::HALF, std::vector<float>(24, 0.5f));
  const SceneDescription scene = testing::LoadSceneText(
      dir, MapScene(R"({"map": "sky.exr", "scale": [2, 2, 4], "rotate": 30})"));
  EXPECT_TRUE(scene.environment.is_sampled());
  EXPECT_EQ(scene.environment.Radiance(Vec3(0, 1, 0)).z, 2);
  const std::string path = dir.File("scene.json");
  for (const auto& [environment, key] :
       {std::pair{R"({"scale": 2})", "environment.map"},
        {R"({"map": "nothing.exr"})", "environment.map"},
        {R"({"map": "sky.exr", "scale": -1})", "environment.scale"},
        {R"({"map": "sky.exr", "scale": [1, 1]})", "environment.scale"},
        {R"({"map": "sky.exr", "rotate": "left"})", "environment.rotate"},
        {R"({"map": "sky.exr", "tint": 1})", "environment"},
        {R"("sky.exr")", "environment"}}) {
    std::ofstream(path) << MapScene(environment);
    SceneDescription s;
    const Status status = LoadScene(path, &s);
    EXPECT_FALSE(status.ok()) << environment;
    EXPECT_NE(status.message().find(key), std::string::npos) << status.message();
    EXPECT_EQ(status.message().find('\n'), std::string::npos) << status.message();
  }
}

using testing::RenderPt;

TEST(Environment, ADiffusePlaneReflectsTheMapsExactIrradiance) {
  // A 32 x 16 sky brightening towards the zenith, varying with azimuth, a
  // dim ground, and a one-pixel sun 400 times the sky. A diffuse plane
  // facing +y sees the upper half, unoccluded: its radiance is albedo E / π
  // with E = Σ L_ij ∫ cos θ dω = Σ L_ij (2π / W) (cos² θ_top - cos² θ_bottom) / 2.
  // The sun makes next-event estimation and its MIS weights carry most of
  // the answer; a wrong density or weight moves the mean by far more than
  // the bound. An emitter under the plane, facing down, adds nothing to its
  // top but, with about the map's power, takes about half the light
  // samples, so the map's share of the choice is checked too (leaving it
  // out of the density moves the mean by a third).
  constexpr int kW = 32, kH = 16;
  std::vector<float> rgb(size_t(kW) * kH * 3);
  for (int j = 0; j < kH; ++j) {
    for (int i = 0; i < kW; ++i) {
      const double c = std::cos(kPi * (j + 0.5) / kH), a = 2 * kPi * i / kW;
      float* p = &rgb[size_t(j * kW + i) * 3];
      if (c > 0) {
        p[0] = float(0.2 + 0.3 * c + 0.1 * std::sin(a));
        p[1] = float(0.3 + 0.3 * c);
        p[2] = float(0.5 + 0.4 * c + 0.1 * std::cos(a));
      } else {
        p[0] = 0.1f, p[1] = 0.08f, p[2] = 0.05f;
      }
    }
  }
  float* sun = &rgb[size_t(3 * kW + 20) * 3];
  sun[0] = 200, sun[1] = 180, sun[2] = 150;
  testing::ScratchDir dir;
  WriteImage(dir.File("sky.exr"), kW, kH, 3, OIIO::TypeDesc::FLOAT, rgb);
  const Vec3 albedo(0.8, 0.6, 0.4);
  const SceneDescription scene = testing::LoadSceneText(dir, R"({
  "width": 16, "height": 16, "frames": 1, "environment": {"map": "sky.exr"},
  "camera": [{"position": [0, 3, 0.01], "look_at": [0, 0, 0], "fov": 30}],
  "materials": {"m": {"type": "diffuse", "albedo": [0.8, 0.6, 0.4]}},
  "objects": [{"shape": "quad", "material": "m", "transform": [{"scale": [1000, 1, 1000]}]},
              {"shape": "quad", "material": "m", "emission": [40, 40, 40],
               "transform": [{"translate": [0, -1, 0], "rotate": [180, 0, 0], "scale": [400, 1, 400]}]}]
})");
  double e[3] = {0, 0, 0};
  for (int j = 0; j < kH / 2; ++j) {
    const double c0 = std::cos(kPi * j / kH), c1 = std::cos(kPi * (j + 1) / kH);
    for (int i = 0; i < kW; ++i) {
      for (int c = 0; c < 3; ++c) {
        e[c] += rgb[size_t(j * kW + i) * 3 + size_t(c)] * (2 * kPi / kW) * (c0 * c0 - c1 * c1) / 2;
      }
    }
  }
  const FrameBuffers f = RenderPt(scene, 64);
  for (int c = 0; c < 3; ++c) {
    const auto color = f.LayerPlanes(Layer::kColor)[c], var = f.LayerPlanes(Layer::kVariance)[c];
    double diff = 0, v = 0;
    for (size_t i = 0; i < color.size(); ++i) {
      diff += color[i] - albedo[c] * e[c] / kPi;
      v += var[i];
    }
    EXPECT_LT(std::abs(diff / std::sqrt(v)), 4.0)
        << "channel " << c << ": mean " << albedo[c] * e[c] / kPi + diff / double(color.size())
        << ", expected " << albedo[c] * e[c] / kPi;
  }
}

TEST(Environment, TheCameraSeesTheMapsPixelsWhereTheHeaderSaysTheyAre) {
  // A 4 x 2 map of eight colours, each pixel a quarter of the azimuths and
  // a hemisphere. A narrow camera looking up towards +x, -z (azimuth 45
  // degrees) sees column 2, row 0 only; looking down towards -x, +z,
  // column 0, row 1; the map turned by 90 degrees shows column 1 up at +x, -z.
  testing::ScratchDir dir;
  std::vector<float> rgb;
  for (int p = 0; p < 8; ++p) {
    for (float v : {0.1f * (p + 1), 0.05f * p, 1.0f - 0.1f * p}) rgb.push_back(v);
  }
  WriteImage(dir.File("eight.exr"), 4, 2, 3, OIIO::TypeDesc::FLOAT, rgb);
  for (const auto& [look, rotate, pixel] :
       {std::tuple{"[1, 0.5, -1]", 0, 2}, {"[-1, -0.5, 1]", 0, 4}, {"[1, 0.5, -1]", 90, 1}}) {
    const SceneDescription scene = testing::LoadSceneText(dir,
                                                          fmt::format(R"({{
  "width": 8, "height": 8, "frames": 1,
  "environment": {{"map": "eight.exr", "rotate": {}}},
  "camera": [{{"position": [0, 0, 0], "look_at": {}, "fov": 20}}],
  "materials": {{"m": {{"type": "diffuse"}}}},
  "objects": [{{"shape": "quad", "material": "m", "transform": [{{"translate": [0, -50, 0]}}]}}]
}})",
                                                                      rotate,
                                                                      look));
    const FrameBuffers f = RenderPt(scene, 2);
    for (size_t i = 0; i < 64; ++i) {
      for (int c = 0; c < 3; ++c) {
        const float expected = rgb[size_t(pixel) * 3 + size_t(c)];
        EXPECT_FLOAT_EQ(f.LayerPlanes(Layer::kColor)[c][i], expected) << look << " " << rotate;
        EXPECT_FLOAT_EQ(f.LayerPlanes(Layer::kEmitted)[c][i], expected);
      }
    }
  }
}

}  // namespace
}  // namespace tgpt
