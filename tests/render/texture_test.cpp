// Image textures (render/texture.h): exact bilinear values at texel centres,
// repeat wrapping, the mip pyramid's means and level choice, sRGB decoding
// of 8-bit files, and one-line errors for files that are not albedos; then
// a textured quad rendered under a uniform environment (each pixel is the
// texture times the radiance) and a fine checkerboard seen from afar (the
// mip levels average it rather than alias).
#include "render/texture.h"

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <fstream>

#include "render/image_file.h"
#include "render/path_tracer.h"
#include "tests/render/image_util.h"
#include "tests/render/scene_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

std::shared_ptr<const Texture> Make(int w, int h, std::vector<float> rgb) {
  std::shared_ptr<const Texture> t;
  const Status s = Texture::FromPixels(w, h, std::move(rgb), &t);
  EXPECT_TRUE(s.ok()) << s.message();
  return t;
}

// A w x h checkerboard of 0 and 1 texels (grey).
std::vector<float> Checker(int w, int h) {
  std::vector<float> rgb;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) rgb.push_back(float((x + y) % 2));
    }
  }
  return rgb;
}

TEST(Texture, BilinearIsExactAtTexelCentresAndWraps) {
  // 2 x 1 texels: red | blue.
  const auto t = Make(2, 1, {1, 0, 0, 0, 0, 1});
  EXPECT_EQ(t->levels(), 2);
  const Vec3 red = t->Lookup(0.25, 0.5, 0), blue = t->Lookup(0.75, 0.5, 0);
  EXPECT_DOUBLE_EQ(red.x, 1);
  EXPECT_DOUBLE_EQ(red.z, 0);
  EXPECT_DOUBLE_EQ(blue.z, 1);
  // Halfway between the centres, and across the wrap at u = 0 / 1.
  EXPECT_DOUBLE_EQ(t->Lookup(0.5, 0.5, 0).x, 0.5);
  EXPECT_DOUBLE_EQ(t->Lookup(0.0, 0.5, 0).x, 0.5);
  EXPECT_DOUBLE_EQ(t->Lookup(1.25, 0.5, 0).x, 1);
  EXPECT_DOUBLE_EQ(t->Lookup(-0.75, 0.5, 0).x, 1);
  EXPECT_DOUBLE_EQ(t->Lookup(1e5 + 0.75, 0.5, 0).z, 1);
}

TEST(Texture, BilinearWrapsLikeTheRepeatedImageEverywhere) {
  // Odd sides (and a side of one texel), distinct texels, and uv on a grid
  // of eighths from -3 to 3, then around 2^28 and 2^40 periods away on
  // either side (exact in double, like u * w - 0.5; at 2^40 past int's
  // range in texels), so that every lookup must equal, bit for bit, an
  // independent bilinear blend of texels taken modulo the sides: inside
  // [0, 1), at the seams, a few periods away and far away.
  for (const auto& [w, h] : {std::pair{5, 3}, std::pair{1, 4}}) {
    std::vector<float> rgb;
    for (int i = 0; i < w * h * 3; ++i) rgb.push_back(float((i * 37) % 101) / 100.0f);
    const auto t = Make(w, h, rgb);
    auto texel = [&](int64_t x, int64_t y, int c) {
      x = ((x % w) + w) % w;
      y = ((y % h) + h) % h;
      return double(rgb[size_t((y * w + x) * 3 + c)]);
    };
    for (const double far : {0.0, 0x1p28, -0x1p28, 0x1p40, -0x1p40}) {
      for (int a = -24; a <= 24; ++a) {
        for (int b = -24; b <= 24; ++b) {
          const double u = far + a / 8.0, v = -far + b / 8.0;
          const double x = u * w - 0.5, y = v * h - 0.5;
          const int64_t ix = int64_t(std::floor(x)), iy = int64_t(std::floor(y));
          const double tx = x - double(ix), ty = y - double(iy);
          const Vec3 got = t->Lookup(u, v, 0);
          for (int c = 0; c < 3; ++c) {
            const double want =
                (texel(ix, iy, c) * (1 - tx) + texel(ix + 1, iy, c) * tx) * (1 - ty) +
                (texel(ix, iy + 1, c) * (1 - tx) + texel(ix + 1, iy + 1, c) * tx) * ty;
            ASSERT_EQ(got[c], want)
                << w << "x" << h << " u " << u << " v " << v << " channel " << c;
          }
        }
      }
    }
  }
}

TEST(Texture, WideFootprintsReadTheMipMeans) {
  const auto t = Make(64, 32, Checker(64, 32));
  EXPECT_EQ(t->levels(), 7);  // 64x32 ... 1x1
  // A footprint of one texel reads level 0: a 0 or 1 texel at its centre.
  EXPECT_DOUBLE_EQ(t->Lookup(0.5 / 64, 0.5 / 32, 1.0 / 64).x, 0);
  EXPECT_DOUBLE_EQ(t->Lookup(1.5 / 64, 0.5 / 32, 1.0 / 64).x, 1);
  // Two texels or more: level >= 1, where every texel is a 2x2 mean.
  for (double u : {0.1, 0.37, 0.9}) {
    EXPECT_NEAR(t->Lookup(u, 0.3, 2.0 / 64).x, 0.5, 1e-6) << u;
    EXPECT_NEAR(t->Lookup(u, 0.3, 1.0).x, 0.5, 1e-6) << u;
    EXPECT_NEAR(t->Lookup(u, 0.3, 1e9).x, 0.5, 1e-6) << u;
  }
  // Between one and two texels the two levels blend linearly in log2.
  const double v = t->Lookup(1.5 / 64, 0.5 / 32, std::sqrt(2.0) / 64).x;
  EXPECT_NEAR(v, 0.5 * 1 + 0.5 * 0.5, 1e-6);
}

TEST(Texture, ASideNotAPowerOfTwoEndsThePyramidWithTheExactMean) {
  // 3 x 2 texels: the 2x2 box levels would misalign; level 0, then the mean.
  const auto t = Make(3,
                      2,
                      {0,
                       0,
                       0,
                       0.3f,
                       0.3f,
                       0.3f,
                       0.6f,
                       0.6f,
                       0.6f,
                       0.9f,
                       0.9f,
                       0.9f,
                       0.3f,
                       0.3f,
                       0.3f,
                       0.9f,
                       0.9f,
                       0.9f});
  EXPECT_EQ(t->levels(), 2);
  EXPECT_NEAR(t->Lookup(0.3, 0.6, 1.0).x, 0.5, 1e-6);  // (0 + .3 + .6 + .9 + .3 + .9) / 6
  EXPECT_NEAR(t->Lookup(0.5 / 3, 0.25, 0).x, 0, 1e-6);
}

TEST(Texture, ValuesOutsideAnAlbedosRangeAreErrors) {
  std::shared_ptr<const Texture> t;
  EXPECT_FALSE(Texture::FromPixels(1, 1, {0.5f, 1.5f, 0.5f}, &t).ok());
  EXPECT_FALSE(Texture::FromPixels(1, 1, {0.5f, std::nanf(""), 0.5f}, &t).ok());
  EXPECT_FALSE(Texture::FromPixels(1, 1, {0.5f, -0.1f, 0.5f}, &t).ok());
  EXPECT_FALSE(Texture::FromPixels(0, 1, {}, &t).ok());
  EXPECT_FALSE(Texture::FromPixels(2, 1, {0.5f, 0.5f, 0.5f}, &t).ok());
}

using testing::WriteImage;

TEST(Texture, EightBitFilesAreDecodedFromSrgbAndFloatFilesAreLinear) {
  testing::ScratchDir dir;
  // 128 / 255 in sRGB is 0.2158605 linear.
  const float code = 128.0f / 255.0f;
  WriteImage(dir.File("grey.png"), 1, 1, 1, OIIO::TypeDesc::UINT8, {code});
  std::shared_ptr<const Texture> t;
  ASSERT_TRUE(Texture::Load(dir.File("grey.png"), &t).ok());
  EXPECT_NEAR(t->Lookup(0.5, 0.5, 0).y, 0.2158605, 1e-5);
  WriteImage(dir.File("rgb.exr"), 1, 1, 3, OIIO::TypeDesc::HALF, {0.25f, 0.5f, 0.75f});
  ASSERT_TRUE(Texture::Load(dir.File("rgb.exr"), &t).ok());
  EXPECT_DOUBLE_EQ(t->Lookup(0.5, 0.5, 0).x, 0.25);
  EXPECT_DOUBLE_EQ(t->Lookup(0.5, 0.5, 0).z, 0.75);
  // Errors name the file.
  WriteImage(dir.File("bright.exr"), 1, 1, 3, OIIO::TypeDesc::HALF, {0.25f, 2.0f, 0.75f});
  Status s = Texture::Load(dir.File("bright.exr"), &t);
  EXPECT_NE(s.message().find("bright.exr"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("[0, 1]"), std::string::npos) << s.message();
  s = Texture::Load(dir.File("missing.png"), &t);
  EXPECT_NE(s.message().find("missing.png"), std::string::npos) << s.message();
  std::ofstream(dir.File("junk.png")) << "not a png";
  s = Texture::Load(dir.File("junk.png"), &t);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("junk.png"), std::string::npos) << s.message();
}

using testing::RenderPt;

// A quad facing the camera and filling its view, under a uniform
// environment of radiance 1: a diffuse point reflects exactly its albedo
// (one bounce, cosine-weighted sampling), so each pixel is the texture at
// the points it covers.
std::string TexturedQuad(const std::string& texture, double scale, double distance) {
  return fmt::format(R"({{
  "width": 32, "height": 32, "frames": 1, "environment": [1, 1, 1],
  "camera": [{{"position": [0, {}, 0], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov": 30}}],
  "materials": {{"t": {{"type": "diffuse", "texture": "{}", "texture_scale": {}}}}},
  "objects": [{{"shape": "quad", "material": "t", "transform": [{{"scale": [1000, 1, 1000]}}]}}]
}})",
                     distance,
                     texture,
                     scale);
}

TEST(Texture, ATexturedQuadUnderTheSkyShowsItsTexture) {
  testing::ScratchDir dir;
  // 64 x 1 texels: 32 of 0.8/0.2/0.1, then 32 of 0.1/0.3/0.9. The quad is
  // 1000 wide (u = x / 1000 + 1/2), the scale 2000 makes one period 0.5
  // world units, and the camera at 0.933 with a 30-degree view sees
  // x in [-0.25, 0.25]: one half on each side of the image, their edges at
  // its middle and borders.
  std::vector<float> halves;
  for (int x = 0; x < 64; ++x) {
    const bool first = x < 32;
    for (float v : {first ? 0.8f : 0.1f, first ? 0.2f : 0.3f, first ? 0.1f : 0.9f}) {
      halves.push_back(v);
    }
  }
  WriteImage(dir.File("halves.exr"), 64, 1, 3, OIIO::TypeDesc::FLOAT, halves);
  const SceneDescription scene =
      testing::LoadSceneText(dir, TexturedQuad("halves.exr", 2000, 0.9330127018922193));
  const FrameBuffers f = RenderPt(scene, 4);
  const auto r = f.Channel("R"), b = f.Channel("B"), ar = f.Channel("albedo.R");
  // Which half lands on the image's left depends on the camera's handedness.
  const bool first_left = r[16 * 32 + 8] > 0.5f;
  for (int y = 2; y < 30; ++y) {
    for (int x : {4, 8, 12, 20, 24, 28}) {  // away from the halves' edges
      const size_t i = size_t(y) * 32 + x;
      const bool first = (x < 16) == first_left;
      EXPECT_NEAR(r[i], first ? 0.8 : 0.1, 1e-3) << x << "," << y;
      EXPECT_NEAR(b[i], first ? 0.1 : 0.9, 1e-3) << x << "," << y;
      EXPECT_NEAR(ar[i], first ? 0.8 : 0.1, 1e-3) << x << "," << y;
    }
  }
}

TEST(Texture, AFineCheckerboardFarAwayIsFilteredNotAliased) {
  // 256 x 256 texels of 0 and 1, repeated 400 times across a quad seen from
  // 1000 units: each pixel covers thousands of texels. One sample per pixel
  // reads one lookup, so without the mip levels every pixel would be a
  // random 0 or 1 (or a blend of neighbours); with them, the mean 0.5.
  testing::ScratchDir dir;
  const std::vector<float> checker = Checker(256, 256);
  WriteImage(dir.File("checker.exr"), 256, 256, 3, OIIO::TypeDesc::HALF, checker);
  const SceneDescription scene =
      testing::LoadSceneText(dir, TexturedQuad("checker.exr", 400, 1000));
  const FrameBuffers f = RenderPt(scene, 1);
  double sum = 0, sum2 = 0;
  const auto g = f.Channel("G");
  for (float v : g) {
    sum += v;
    sum2 += double(v) * v;
  }
  const double mean = sum / double(g.size());
  const double sd = std::sqrt(std::max(0.0, sum2 / double(g.size()) - mean * mean));
  EXPECT_NEAR(mean, 0.5, 0.01);
  EXPECT_LT(sd, 0.02);
}

TEST(Texture, ObjTextureCoordinatesMapLikeTheBuiltInQuads) {
  // The unit quad as an OBJ file with the built-in quad's uvs (OBJ's v grows
  // up the image, so it is written flipped): the same textured image.
  testing::ScratchDir dir;
  std::vector<float> ramp;
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 16; ++x) {
      for (float v : {x / 15.0f, y / 15.0f, 0.5f}) ramp.push_back(v);
    }
  }
  WriteImage(dir.File("ramp.exr"), 16, 16, 3, OIIO::TypeDesc::FLOAT, ramp);
  std::ofstream(dir.File("quad.obj")) << "v -0.5 0 -0.5\nv 0.5 0 -0.5\nv 0.5 0 0.5\nv -0.5 0 0.5\n"
                                         "vt 0 1\nvt 1 1\nvt 1 0\nvt 0 0\n"
                                         "f 1/1 3/3 2/2\nf 1/1 4/4 3/3\n";
  const std::string scene = R"({
    "width": 16, "height": 16, "frames": 1, "environment": [1, 1, 1],
    "camera": [{"position": [0, 1.5, 0.01], "look_at": [0, 0, 0], "fov": 30}],
    "materials": {"m": {"type": "diffuse", "texture": "ramp.exr"}},
    "objects": [{SHAPE, "material": "m", "transform": [{"rotate": [0, 30, 0]}]}]})";
  auto load = [&](const std::string& shape) {
    std::string text = scene;
    text.replace(text.find("SHAPE"), 5, shape);
    return testing::LoadSceneText(dir, text);
  };
  const SceneDescription builtin = load(R"("shape": "quad")");
  const SceneDescription obj = load(R"("shape": "mesh", "file": "quad.obj")");
  ASSERT_EQ(obj.objects[0].mesh.uvs.size(), 4u);
  const FrameBuffers a = RenderPt(builtin, 2), b = RenderPt(obj, 2);
  double spread = 0;
  for (size_t i = 0; i < a.Channel("R").size(); ++i) {
    EXPECT_EQ(a.Channel("R")[i], b.Channel("R")[i]) << i;
    EXPECT_EQ(a.Channel("G")[i], b.Channel("G")[i]) << i;
    spread = std::max(spread, double(std::abs(a.Channel("R")[i] - a.Channel("R")[0])));
  }
  EXPECT_GT(spread, 0.3);  // the ramp is there
}

// A w x h image of cols x rows solid blocks, block k (row-major from the
// top left) of colour Block(k).
Vec3 Block(int k) { return {0.1 + 0.1 * k, k % 2 ? 0.9 : 0.2, 0.8 - 0.1 * k}; }
std::vector<float> Blocks(int w, int h, int cols, int rows) {
  std::vector<float> rgb;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const Vec3 c = Block(y * rows / h * cols + x * cols / w);
      for (double v : {c.x, c.y, c.z}) rgb.push_back(float(v));
    }
  }
  return rgb;
}

// The colour at film pixel (x, y) of a 32 x 32 frame.
Vec3 PixelAt(const FrameBuffers& f, int x, int y) {
  const size_t i = size_t(y) * 32 + x;
  return {f.Channel("R")[i], f.Channel("G")[i], f.Channel("B")[i]};
}

TEST(Texture, BoxFacesAndTheSphereShowTheImageUprightAndUnmirrored) {
  // A 2 x 2 block image on a box under a uniform sky of 1 (a convex diffuse
  // object reflects exactly its albedo): seen from outside each side face
  // shows block 0 top left, 1 top right, 2 bottom left, 3 bottom right,
  // upright; the top face reads so from above with -z up the image, the
  // bottom from below with +z up. A sphere seen from +z shows the image's
  // right half (u from 1/2 at its left limb to 1 at its right), upright:
  // with 4 x 2 blocks, block 2 left of its centre and 3 right, above the
  // equator, and 6 and 7 below.
  testing::ScratchDir dir;
  WriteImage(dir.File("blocks.exr"), 64, 64, 3, OIIO::TypeDesc::FLOAT, Blocks(64, 64, 2, 2));
  WriteImage(dir.File("stripes.exr"), 64, 32, 3, OIIO::TypeDesc::FLOAT, Blocks(64, 32, 4, 2));
  auto render = [&](const std::string& shape,
                    const std::string& texture,
                    const std::string& position,
                    const std::string& up) {
    return RenderPt(testing::LoadSceneText(dir,
                                           fmt::format(R"({{
  "width": 32, "height": 32, "frames": 1, "environment": [1, 1, 1],
  "camera": [{{"position": {}, "look_at": [0, 0, 0], "up": {}, "fov": 30}}],
  "materials": {{"t": {{"type": "diffuse", "texture": "{}"}}}},
  "objects": [{{"shape": "{}", "material": "t"}}]
}})",
                                                       position,
                                                       up,
                                                       texture,
                                                       shape)),
                    4);
  };
  auto expect = [](const Vec3& got, const Vec3& want, const std::string& what) {
    EXPECT_NEAR(got.x, want.x, 2e-3) << what;
    EXPECT_NEAR(got.y, want.y, 2e-3) << what;
    EXPECT_NEAR(got.z, want.z, 2e-3) << what;
  };
  for (const auto& [position, up] : {std::pair{"[0, 0, 3]", "[0, 1, 0]"},
                                     {"[0, 0, -3]", "[0, 1, 0]"},
                                     {"[3, 0, 0]", "[0, 1, 0]"},
                                     {"[-3, 0, 0]", "[0, 1, 0]"},
                                     {"[0, 3, 0]", "[0, 0, -1]"},
                                     {"[0, -3, 0]", "[0, 0, 1]"}}) {
    const FrameBuffers f = render("box", "blocks.exr", position, up);
    // The face spans about +-12 pixels about the centre.
    const std::string what = std::string("box seen from ") + position;
    expect(PixelAt(f, 10, 10), Block(0), what + ", top left");
    expect(PixelAt(f, 21, 10), Block(1), what + ", top right");
    expect(PixelAt(f, 10, 21), Block(2), what + ", bottom left");
    expect(PixelAt(f, 21, 21), Block(3), what + ", bottom right");
  }
  const FrameBuffers f = render("sphere", "stripes.exr", "[0, 0, 3]", "[0, 1, 0]");
  expect(PixelAt(f, 13, 12), Block(2), "sphere, left of centre, above");
  expect(PixelAt(f, 19, 12), Block(3), "sphere, right of centre, above");
  expect(PixelAt(f, 13, 20), Block(6), "sphere, left of centre, below");
  expect(PixelAt(f, 19, 20), Block(7), "sphere, right of centre, below");
}

TEST(Texture, SceneErrorsNameTheMaterialsKey) {
  testing::ScratchDir dir;
  const std::string path = dir.File("scene.json");
  std::ofstream(path) << TexturedQuad("nothing.png", 1, 1);
  SceneDescription scene;
  Status s = LoadScene(path, &scene);
  EXPECT_NE(s.message().find("materials.t.texture"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("nothing.png"), std::string::npos) << s.message();
  std::ofstream(path) << R"({
  "width": 8, "height": 8, "frames": 1,
  "camera": [{"position": [0, 1, 3], "look_at": [0, 0, 0]}],
  "materials": {"t": {"type": "diffuse", "texture_scale": 2}},
  "objects": [{"shape": "quad", "material": "t"}]
})";
  s = LoadScene(path, &scene);
  EXPECT_NE(s.message().find("materials.t.texture_scale"), std::string::npos) << s.message();
  // Glass takes no texture; a textured material needs the mesh's uvs.
  WriteImage(dir.File("grey.exr"), 1, 1, 3, OIIO::TypeDesc::HALF, {0.5f, 0.5f, 0.5f});
  std::ofstream(dir.File("flat.obj")) << "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 3 2\n";
  for (const auto& [material, shape, key] :
       {std::tuple{R"({"type": "glass", "texture": "grey.exr"})",
                   R"("shape": "quad")",
                   "materials.t.texture"},
        {R"({"type": "diffuse", "texture": "grey.exr"})",
         R"("shape": "mesh", "file": "flat.obj")",
         "objects[0].material"}}) {
    std::ofstream(path) << fmt::format(R"({{
  "width": 8, "height": 8, "frames": 1,
  "camera": [{{"position": [0, 1, 3], "look_at": [0, 0, 0]}}],
  "materials": {{"t": {}}},
  "objects": [{{{}, "material": "t"}}]
}})",
                                       material,
                                       shape);
    s = LoadScene(path, &scene);
    EXPECT_NE(s.message().find(key), std::string::npos) << s.message();
  }
}

// The command that renders one 8x8 frame of the textured scene with `binary`
// into `out` (a %04d pattern), and the end of a loader log to show on failure.
std::string TexturedRender(const std::string& binary, const std::string& out) {
  return fmt::format(
      "'{}' render '{}/data/scenes/textured.json' --frames 0 --spp 1 --width 8 --height 8 "
      "--out '{}' --quiet",
      binary,
      TGPT_SOURCE_DIR,
      out);
}
std::string Tail(const std::string& log) {
  return log.substr(log.size() > 2000 ? log.size() - 2000 : 0);
}

// OpenImageIO is loaded by the image module (render/image_file.h), and only
// by a process that reads an image: one that reads none starts without it,
// and one that renders a texture loads the module and, through it,
// OpenImageIO. The loader's own log (LD_DEBUG=libs) names every library a
// process loads.
TEST(ImageModule, OnlyAProcessThatReadsAnImageLoadsOpenImageIO) {
  testing::ScratchDir dir;
  const auto plain = testing::RunCommand(fmt::format("LD_DEBUG=libs '{}' --help", TGPT_BINARY));
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_NE(plain.err.find("libtbb"), std::string::npos) << "no loader log";
  EXPECT_EQ(plain.err.find("libOpenImageIO"), std::string::npos);
  EXPECT_EQ(plain.err.find("libtgpt_image_oiio"), std::string::npos);
  const auto textured =
      testing::RunCommand("LD_DEBUG=libs " + TexturedRender(TGPT_BINARY, dir.File("t.%04d.exr")));
  ASSERT_EQ(textured.exit_code, 0) << Tail(textured.err);
  EXPECT_NE(textured.err.find("libtgpt_image_oiio"), std::string::npos);
  EXPECT_NE(textured.err.find("libOpenImageIO"), std::string::npos);
}

// Where a binary looks for the module: beside itself; in the install
// layout only from a folder named as the bindir; in the build tree only from
// inside it, symlinks resolved (as /proc/self/exe has them). A copy in
// another folder looks nowhere else.
TEST(ImageModule, ABinaryLooksBesideItselfAndWhereItsLayoutSays) {
  namespace fs = std::filesystem;
  testing::ScratchDir dir;
  const fs::path root = fs::canonical(dir.path());
  const fs::path build = root / "build", built = build / "out";
  fs::create_directories(built);
  fs::create_directory_symlink(build, root / "link");
  const fs::path bin = root / "p" / TGPT_INSTALL_BINDIR_NAME;
  const auto folders = internal::ImageModuleFolders;
  using Folders = std::vector<fs::path>;
  EXPECT_EQ(folders(root / "x" / "tgpt", build, built), Folders{root / "x"});
  EXPECT_EQ(folders(bin / "tgpt", build, built),
            (Folders{bin, (bin / TGPT_IMAGE_MODULE_FROM_BIN).lexically_normal()}));
  EXPECT_EQ(folders(build / "tgpt", build, built), (Folders{build, built}));
  EXPECT_EQ(folders(built / "tgpt", build, built), Folders{built});  // each folder once
  EXPECT_EQ(folders(build / "tests" / "t", build, built), (Folders{build / "tests", built}));
  // A build tree named through a symlink is the same tree.
  EXPECT_EQ(folders(build / "tests" / "t", root / "link", root / "link" / "out"),
            (Folders{build / "tests", built}));
  // A sibling whose name starts with the build folder's is not inside it.
  const fs::path sibling = root / "build-other";
  EXPECT_EQ(folders(sibling / "tgpt", build, built), Folders{sibling});
}

// An installed tgpt (`cmake --install --component tgpt` into a scratch
// prefix) loads the installed module, not the build tree's, and without it
// fails in one line rather than falling back to the build tree.
TEST(ImageModule, AnInstalledTgptLoadsTheInstalledModuleOnly) {
  namespace fs = std::filesystem;
  testing::ScratchDir scratch;
  // /proc/self/exe, which the loader's log names, is canonical.
  const fs::path prefix = fs::canonical(scratch.path());
  const fs::path build = fs::weakly_canonical(TGPT_BUILD_DIR);
  if (std::mismatch(build.begin(), build.end(), prefix.begin(), prefix.end()).first ==
      build.end()) {
    GTEST_SKIP() << "the scratch folder " << prefix << " is inside the build tree";
  }
  const auto install = testing::RunCommand(
      fmt::format("env -u DESTDIR -u CMAKE_INSTALL_MODE '{}' --install '{}' --prefix '{}' "
                  "--component tgpt",
                  TGPT_CMAKE_COMMAND,
                  TGPT_BUILD_DIR,
                  prefix.string()));
  ASSERT_EQ(install.exit_code, 0) << install.out << install.err;
  const fs::path bin = prefix / "bin";
  const fs::path lib = (bin / TGPT_IMAGE_MODULE_FROM_BIN).lexically_normal();
  const std::string module = (lib / kImageModuleName).string();
  ASSERT_TRUE(fs::exists(module)) << module;
  testing::ScratchDir out;
  const std::string render = TexturedRender((bin / "tgpt").string(), out.File("t.%04d.exr"));
  const auto textured = testing::RunCommand("LD_DEBUG=libs " + render);
  ASSERT_EQ(textured.exit_code, 0) << Tail(textured.err);
  const std::string built = std::string(TGPT_IMAGE_MODULE_DIR) + "/" + kImageModuleName;
  EXPECT_NE(textured.err.find(module), std::string::npos);
  EXPECT_EQ(textured.err.find(built), std::string::npos);
  EXPECT_TRUE(fs::exists(out.File("t.0000.exr")));

  fs::remove(module);
  const auto missing = testing::RunCommand(render);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_EQ(missing.err.rfind("tgpt: error: ", 0), 0u) << missing.err;
  EXPECT_EQ(missing.err.find('\n'), missing.err.size() - 1) << missing.err;
  EXPECT_NE(missing.err.find(
                fmt::format("is not installed (looked in {}, {})", bin.string(), lib.string())),
            std::string::npos)
      << missing.err;
}

// The module's loader: a folder without it, and a file of that name that is
// not a library, give one-line errors naming what is wrong; the build's own
// folder gives the reader, which reads as ReadLinearRgb does.
TEST(ImageModule, TheLoaderNamesWhatIsWrongInOneLine) {
  testing::ScratchDir dir;
  std::string error;
  EXPECT_EQ(internal::LoadImageModuleFrom({dir.path()}, &error), nullptr);
  EXPECT_NE(error.find(fmt::format("is not installed (looked in {})", dir.path().string())),
            std::string::npos)
      << error;
  std::ofstream(dir.File(kImageModuleName)) << "not a library";
  error.clear();
  EXPECT_EQ(internal::LoadImageModuleFrom({dir.path()}, &error), nullptr);
  EXPECT_NE(error.find("cannot load " + dir.File(kImageModuleName)), std::string::npos) << error;
  EXPECT_EQ(error.find('\n'), std::string::npos) << error;
  const ReadImageFn read = internal::LoadImageModuleFrom({TGPT_IMAGE_MODULE_DIR}, &error);
  ASSERT_NE(read, nullptr) << error;
  int w = 0, h = 0;
  std::vector<float> rgb;
  EXPECT_FALSE(read(dir.File("missing.png").c_str(), 64, &w, &h, &rgb, &error));
  EXPECT_EQ(error.rfind("cannot read it (", 0), 0u) << error;
  // The old texts, through ReadLinearRgb.
  const Status s = ReadLinearRgb(dir.File("missing.png"), "texture", 64, &w, &h, &rgb);
  EXPECT_EQ(s.message().rfind("texture '" + dir.File("missing.png") + "': cannot read it (", 0), 0u)
      << s.message();
  EXPECT_EQ(s.message().find("image reader"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace tgpt
