#include "render/scene.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>

#include "render/path_tracer.h"
#include "tests/render/scene_util.h"
#include "tests/test_util.h"

namespace tgpt {
namespace {

TEST(Scene, ShippedScenesLoad) {
  for (const char* name :
       {"cornell", "mirror_glass_pan", "thin_bars", "indirect_room", "textured"}) {
    SceneDescription s;
    Status st = LoadScene(fmt::format("{}/data/scenes/{}.json", TGPT_SOURCE_DIR, name), &s);
    ASSERT_TRUE(st.ok()) << st.message();
    EXPECT_EQ(s.width, 256);
    EXPECT_GE(s.frames, 24);
    bool light = false;
    for (const Object& o : s.objects) light = light || o.is_emissive();
    EXPECT_TRUE(light) << name;
    if (std::string(name) == "textured") {
      int textured = 0;
      for (const Material& m : s.materials) textured += m.texture != nullptr;
      EXPECT_EQ(textured, 3);
      bool mesh_uvs = false;
      for (const Object& o : s.objects)
        mesh_uvs = mesh_uvs || (o.name == "torus" && !o.mesh.uvs.empty());
      EXPECT_TRUE(mesh_uvs) << "the torus OBJ's texture coordinates";
    }
  }
}

TEST(Scene, KeyframesInterpolateAndHold) {
  Object o;
  o.keys = {{0.0, {0, 0, 0}, {0, 0, 0}, {1, 1, 1}}, {1.0, {2, 0, 0}, {0, 90, 0}, {1, 1, 1}}};
  EXPECT_NEAR(o.TransformAt(0.5).Point({0, 0, 0}).x, 1.0, 1e-12);
  EXPECT_NEAR(o.TransformAt(-1).Point({0, 0, 0}).x, 0.0, 1e-12);
  EXPECT_NEAR(o.TransformAt(7).Point({0, 0, 0}).x, 2.0, 1e-12);
  // 90 degrees about y maps +x to -z.
  const Vec3 r = o.TransformAt(1).Vector({1, 0, 0});
  EXPECT_NEAR(r.z, -1.0, 1e-12);
  const Mat4 m = o.TransformAt(0.3);
  const Vec3 p = m.AffineInverse().Point(m.Point({0.3, -2, 5}));
  EXPECT_NEAR(p.y, -2, 1e-12);
}

TEST(Scene, TheBoundingRadiusHoldsTheObjectsAtEveryTimeAboutTheirCentre) {
  // A unit box far from the origin: the sphere is about its centre (the
  // cube's half-diagonal, from the mesh's largest |p| = sqrt(3)/2), not the
  // origin. Sliding 10 along x between two keys: half the swept length
  // plus that, the same whatever the frame.
  testing::ScratchDir dir;
  auto scene = [&](const std::string& transform) {
    return testing::LoadSceneText(dir,
                                  fmt::format(R"({{
  "width": 8, "height": 8, "frames": 4,
  "camera": [{{"position": [0, 1, 3], "look_at": [0, 0, 0]}}],
  "materials": {{"m": {{"type": "diffuse"}}}},
  "objects": [{{"shape": "box", "material": "m", "transform": {}}}]
}})",
                                              transform));
  };
  const double half_diagonal = std::sqrt(3.0) / 2;
  EXPECT_NEAR(scene(R"([{"translate": [500, 500, 500]}])").BoundingRadius(),
              std::sqrt(3.0) * half_diagonal,
              1e-9);
  const SceneDescription moving = scene(
      R"([{"time": 0, "translate": [0, 0, 0]}, {"time": 1, "translate": [10, 0, 0], "scale": [2, 2, 2]}])");
  const double x = 5 + 2 * half_diagonal, yz = 2 * half_diagonal;
  EXPECT_NEAR(moving.BoundingRadius(), std::sqrt(x * x + 2 * yz * yz), 1e-9);
}

TEST(Scene, CameraProjectsItsOwnRays) {
  const Camera cam(CameraKey{0, {1, 2, 3}, {0, 0, 0}, {0, 1, 0}, 50}, 64, 48);
  for (auto [px, py] : {std::pair{0.5, 0.5}, std::pair{32.0, 24.0}, std::pair{63.2, 10.7}}) {
    const Ray r = cam.GenerateRay(px, py);
    double qx, qy;
    ASSERT_TRUE(cam.Project(r.origin + r.direction * 7.0, &qx, &qy));
    EXPECT_NEAR(qx, px, 1e-9);
    EXPECT_NEAR(qy, py, 1e-9);
  }
}

TEST(Scene, BadScenesNameTheFileAndKey) {
  testing::ScratchDir dir;
  const std::string good_camera = R"("camera": [{"position": [0, 0, 4], "look_at": [0, 0, 0]}])";
  const std::string materials = R"("materials": {"m": {"type": "diffuse"}})";
  struct Case {
    std::string json, message;
  };
  const std::vector<Case> cases = {
      {"{", "not valid JSON"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "mesh", "file": "nope.obj", "material": "m"}]})",
       "key 'objects[0].file': mesh"},
      // (A folder of that name is made below.)
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "mesh", "file": "folder.obj", "material": "m"}]})",
       "folder.obj' is not a regular file"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "quad", "material": "wood"}]})",
       "key 'objects[0].material': unknown material 'wood'"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "quad", "material": "m", "transform": [{"time": 1}, {"time": 0.5}]}]})",
       "key 'objects[0].transform[1].time': keyframe times must increase"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "quad", "material": "m", "transform": [{"translate": [1, 2]}]}]})",
       "key 'objects[0].transform[0].translate': expected an array of 3 numbers"},
      {"{" + good_camera +
           R"(, "materials": {"m": {"type": "velvet"}}, "objects": [{"shape": "quad", "material": "m"}]})",
       "key 'materials.m.type': unknown material type 'velvet'"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "torus", "material": "m"}]})",
       "key 'objects[0].shape': unknown shape 'torus'"},
      {"{" + materials + R"(, "objects": [{"shape": "quad", "material": "m"}]})", "key 'camera'"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "quad", "material": "m", "colour": 1}]})",
       "key 'objects[0].colour': unknown key"},
      {"{" + good_camera + "," + materials +
           R"(, "environment": [0.5, -0.1, 0], "objects": [{"shape": "quad", "material": "m"}]})",
       "key 'environment': must be >= 0"},
      // Values a float cannot trace: refused here, not an abort in Embree.
      {R"({"camera": [{"position": [0, 1, 1e20], "look_at": [0, 0, 0]}],)" + materials +
           R"(, "objects": [{"shape": "quad", "material": "m"}]})",
       "key 'camera[0].position': 1e+20 is outside [-1e+12, 1e+12]"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "quad", "material": "m", "transform": [{"scale": [1e300, 1, 1]}]}]})",
       "key 'objects[0].transform[0].scale': 1e+300 is outside"},
      {"{" + good_camera + "," + materials +
           R"(, "objects": [{"shape": "quad", "material": "m", "emission": [1e13, 0, 0]}]})",
       "key 'objects[0].emission': 1e+13 is outside"},
  };
  std::filesystem::create_directory(dir.File("folder.obj"));
  for (const Case& c : cases) {
    const std::string path = dir.File("bad.json");
    std::ofstream(path) << c.json;
    SceneDescription s;
    Status st = LoadScene(path, &s);
    ASSERT_FALSE(st.ok()) << c.json;
    EXPECT_NE(st.message().find(path), std::string::npos) << st.message();
    EXPECT_NE(st.message().find(c.message), std::string::npos) << st.message();
  }
  SceneDescription s;
  EXPECT_FALSE(LoadScene(dir.File("missing.json"), &s).ok());
  // A folder opens as a stream, and its first read threw an error that
  // named no file ("basic_filebuf::underflow").
  std::filesystem::create_directory(dir.File("folder.json"));
  const Status st = LoadScene(dir.File("folder.json"), &s);
  EXPECT_EQ(st.message(), dir.File("folder.json") + ": not a regular file");
}

TEST(Scene, RenderingAnEmptyDescriptionIsAnError) {
  // Regression: a scene that failed to load crashed RenderFrame.
  SceneDescription empty;
  FrameBuffers f;
  RenderStats stats;
  EXPECT_FALSE(RenderFrame(empty, 0, RenderOptions(), &f, &stats).ok());
}

TEST(RenderCommand, WritesFramesAndRefusesBadInput) {
  testing::ScratchDir dir;
  const std::string scene = std::string(TGPT_SOURCE_DIR) + "/data/scenes/cornell.json";
  auto r = testing::RunTgpt(
      fmt::format("render '{}' --frames 0-1 --spp 2 --width 24 --height 16 --out '{}' --json -",
                  scene,
                  dir.File("c.%04d.exr")));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Its stderr is not a terminal: no progress bar, and nothing else.
  EXPECT_EQ(r.err, "");
  for (const char* key : {"\"paths_per_second\"", "\"seconds\"", "\"spp\"", "\"rays\""})
    EXPECT_NE(r.out.find(key), std::string::npos) << key << " in " << r.out;
  EXPECT_NE(r.out.find("\"dt\": \"none\""), std::string::npos) << r.out;  // pt
  EXPECT_EQ(r.out.find("\"primal\""), std::string::npos) << r.out;
  // The summary names where dt came from.
  for (const auto& [flags, dt] : {std::pair{"", "offsets"},
                                  std::pair{"--dt replay", "replay"},
                                  std::pair{"--no-dt", "none"}}) {
    const auto g = testing::RunTgpt(fmt::format(
        "render '{}' --mode gpt {} --frames 0 --spp 2 --width 8 --height 8 --out '{}' --json -",
        scene,
        flags,
        dir.File("g.%04d.exr")));
    ASSERT_EQ(g.exit_code, 0) << g.err;
    EXPECT_NE(g.out.find(fmt::format("\"dt\": \"{}\"", dt)), std::string::npos) << g.out;
    EXPECT_NE(g.out.find("\"primal\": \"mis\""), std::string::npos) << g.out;
  }
  auto info = testing::RunTgpt(fmt::format("info '{}'", dir.File("c.0001.exr")));
  EXPECT_NE(info.out.find("24x16"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("layers: color forward backward albedo N depth Variance"),
            std::string::npos)
      << info.out;
  EXPECT_NE(info.out.find("tgpt:mode = pt"), std::string::npos) << info.out;
  for (const std::string& args :
       {fmt::format("render '{}' --spp 0 --out '{}'", scene, dir.File("x.%04d.exr")),
        fmt::format("render '{}' --mode bdpt --out '{}'", scene, dir.File("x.%04d.exr")),
        fmt::format(
            "render '{}' --mode gpt --primal both --out '{}'", scene, dir.File("x.%04d.exr")),
        fmt::format("render '{}' --frames 2-1 --out '{}'", scene, dir.File("x.%04d.exr")),
        fmt::format("render '{}' --frames 23-24 --out '{}'", scene, dir.File("x.%04d.exr")),
        fmt::format("render '{}' --out '{}'", dir.File("none.json"), dir.File("x.%04d.exr"))}) {
    auto bad = testing::RunTgpt(args);
    EXPECT_EQ(bad.exit_code, 1) << args;
    EXPECT_EQ(bad.err.rfind("tgpt: error: ", 0), 0u) << bad.err;
    EXPECT_EQ(std::count(bad.err.begin(), bad.err.end(), '\n'), 1) << bad.err;
  }
}

TEST(RenderCommand, SameFilesWhateverTheThreadCount) {
  // Byte for byte: no timing or other run-dependent attribute in the files.
  // --dt replay too, whose frames share samples across the sequence
  // (render/path_tracer.h: SequenceRenderer).
  testing::ScratchDir dir;
  const std::string scene = std::string(TGPT_SOURCE_DIR) + "/data/scenes/cornell.json";
  for (const char* dt : {"offsets", "replay"}) {
    for (int threads : {1, 2}) {
      auto r = testing::RunTgpt(
          fmt::format("render '{}' --mode gpt --dt {} --frames 0-2 --spp 2 --width 20 --height 12 "
                      "--threads {} --out '{}' --quiet",
                      scene,
                      dt,
                      threads,
                      dir.File(fmt::format("{}{}.%04d.exr", dt, threads))));
      ASSERT_EQ(r.exit_code, 0) << r.err;
    }
    auto bytes = testing::ReadFileBytes;
    for (const char* frame : {"0000", "0001", "0002"}) {
      const std::string a = bytes(dir.File(fmt::format("{}1.{}.exr", dt, frame)));
      EXPECT_GT(a.size(), 1000u);
      EXPECT_TRUE(a == bytes(dir.File(fmt::format("{}2.{}.exr", dt, frame)))) << dt << " " << frame;
    }
  }
}

}  // namespace
}  // namespace tgpt

namespace tgpt {
namespace {

TEST(Scene, ObjMeshRendersLikeTheBuiltInShape) {
  // The unit quad as an OBJ file, with the built-in quad's triangles.
  testing::ScratchDir dir;
  std::ofstream(dir.File("quad.obj")) << "v -0.5 0 -0.5\nv 0.5 0 -0.5\nv 0.5 0 0.5\nv -0.5 0 0.5\n"
                                         "f 1 3 2\nf 1 4 3\n";
  const std::string scene = R"({
    "width": 16, "height": 16, "frames": 1, "environment": [0.3, 0.3, 0.3],
    "camera": [{"position": [0, 2, 2], "look_at": [0, 0, 0], "fov": 40}],
    "materials": {"m": {"type": "diffuse", "albedo": [0.7, 0.6, 0.5]}},
    "objects": [{SHAPE, "material": "m", "transform": [{"rotate": [0, 30, 0]}]}]})";
  auto load = [&](const std::string& shape, SceneDescription* s) {
    std::string text = scene;
    text.replace(text.find("SHAPE"), 5, shape);
    std::ofstream(dir.File("scene.json")) << text;
    return LoadScene(dir.File("scene.json"), s);
  };
  SceneDescription builtin, obj;
  ASSERT_TRUE(load(R"("shape": "quad")", &builtin).ok());
  ASSERT_TRUE(load(R"("shape": "mesh", "file": "quad.obj")", &obj).ok());
  RenderOptions o;
  o.spp = 8;
  FrameBuffers a, b;
  RenderStats stats;
  ASSERT_TRUE(RenderFrame(builtin, 0, o, &a, &stats).ok());
  ASSERT_TRUE(RenderFrame(obj, 0, o, &b, &stats).ok());
  // The same triangles in the same order: the same paths, the same image.
  int covered = 0;
  for (size_t i = 0; i < a.Channel("R").size(); ++i) {
    EXPECT_EQ(a.Channel("depth.Z")[i], b.Channel("depth.Z")[i]);
    EXPECT_EQ(a.Channel("G")[i], b.Channel("G")[i]);
    covered += a.Channel("depth.Z")[i] < 1e9f;
  }
  EXPECT_GT(covered, 30);
}

TEST(Scene, ObjVertexNormalsShadeTheMesh) {
  // A quad facing +Y whose vertex normals all lean towards +X, turned by 90
  // degrees about Y: the normal layer shows the turned normal, (0, 1, -0.5)
  // normalised, over the whole quad. Without the "vn" lines it is flat.
  testing::ScratchDir dir;
  const std::string vertices =
      "v -0.5 0 -0.5\nv 0.5 0 -0.5\nv 0.5 0 0.5\nv -0.5 0 0.5\nvn 0.5 1 0\n";
  std::ofstream(dir.File("smooth.obj")) << vertices << "f 1//1 3//1 2//1\nf 1//1 4//1 3//1\n";
  std::ofstream(dir.File("flat.obj")) << vertices << "f 1 3 2\nf 1 4 3\n";
  for (const std::string mesh : {"smooth.obj", "flat.obj"}) {
    const SceneDescription s = testing::LoadSceneText(dir,
                                                      fmt::format(R"({{
      "width": 8, "height": 8, "frames": 1, "environment": [0.3, 0.3, 0.3],
      "camera": [{{"position": [0, 2, 0.01], "look_at": [0, 0, 0], "fov": 20}}],
      "materials": {{"m": {{"type": "diffuse"}}}},
      "objects": [{{"shape": "mesh", "file": "{}", "material": "m", "transform": [{{"rotate": [0, 90, 0]}}]}}]}})",
                                                                  mesh));
    RenderOptions o;
    o.spp = 1;
    FrameBuffers f;
    RenderStats stats;
    ASSERT_TRUE(RenderFrame(s, 0, o, &f, &stats).ok());
    const Vec3 expected = mesh == "flat.obj" ? Vec3(0, 1, 0) : Normalize(Vec3(0, 1, -0.5));
    for (size_t i = 0; i < f.Channel("N.X").size(); ++i) {
      ASSERT_LT(f.Channel("depth.Z")[i], 1e9f) << mesh << ": the quad fills the view";
      EXPECT_NEAR(f.Channel("N.X")[i], expected.x, 1e-5) << mesh;
      EXPECT_NEAR(f.Channel("N.Y")[i], expected.y, 1e-5) << mesh;
      EXPECT_NEAR(f.Channel("N.Z")[i], expected.z, 1e-5) << mesh;
    }
  }
}

TEST(Scene, GeometryBeyondFloatRangeIsAnErrorNotAnAbort) {
  // Each value is allowed, their product is not: a mesh at 1e10 scaled by 1e10.
  testing::ScratchDir dir;
  testing::WriteFarScene(dir, "scene.json");
  SceneDescription s;
  ASSERT_TRUE(LoadScene(dir.File("scene.json"), &s).ok());
  auto r = testing::RunTgpt(fmt::format(
      "render '{}' --out '{}' --spp 1 --quiet", dir.File("scene.json"), dir.File("f.%04d.exr")));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  // The scene is named once, with the frame.
  EXPECT_NE(r.err.find("scene.json: frame 0: objects[0] ('far') has a vertex at (1e+20"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find("scene.json"), r.err.rfind("scene.json")) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

TEST(Scene, ObjWithABadIndexOrNumberIsAnError) {
  // tinyobj alone would read a token that is not a number as 0 and one
  // beyond float as infinity.
  testing::ScratchDir dir;
  for (const auto& [text, what] :
       {std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "bad vertex index"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//4\n", "bad normal index"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 0\nf 1//1 2//1 3//1\n", "zero normal"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1e999\nf 1//1 2//1 3//1\n",
                  "line 4: '1e999' is out of float's range"},
        std::pair{"v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n",
                  "line 2: '1e39' is out of float's range"},
        std::pair{"v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n", "line 2: 'nan' is not a number"},
        std::pair{"v 0 0 0\nv 1 0 -inf\nv 0 1 0\nf 1 2 3\n",
                  "line 2: '-inf' is out of float's range"},
        std::pair{"v 0 0 0\nv 1 0 +-5\nv 0 1 0\nf 1 2 3\n", "line 2: '+-5' is not a number"},
        // Lines end at a lone \r too, as tinyobj ends them.
        std::pair{"v 0 0 0\rv 1 0 nan\rv 0 1 0\rf 1 2 3\r", "line 2: 'nan' is not a number"},
        std::pair{"# c\rv 0 0 0\r\nv 1 0 1,5\nv 0 1 0\nf 1 2 3\n", "line 3: '1,5' is not a number"},
        // Numbers that are finite but that tinyobj reads as NaN.
        std::pair{"v 0 0 0\nv 1 0 0e500\nv 0 1 0\nf 1 2 3\n", "vertex that is not finite"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0e500 1\nf 1//1 2//1 3//1\n",
                  "normal that is not finite"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0e500 0\nf 1/1 2/1 3/1\n",
                  "texture coordinate that is not finite or beyond ±1e6"},
        // Tokens split at spaces and tabs alone, and '#' is a comment only
        // at a token's start, as in tinyobj (which reads "2\f3" as 2 and a
        // missing z as 0).
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 2\f3\nf 1 2 3\n", "line 3: '2\f3' is not a number"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 \f0\nf 1 2 3\n", "line 3: '\f0' is not a number"},
        std::pair{"v 0 0 0\nv 1 0 0#c\nv 0 1 0\nf 1 2 3\n", "line 2: '0#c' is not a number"},
        std::pair{"v 0 0 0\nv 1 # 0 0\nv 0 1 0\nf 1 2 3\n", "line 2: 'v' needs 3 numbers, has 1"},
        std::pair{"v 0 0 0\nv 1 0 +inf\nv 0 1 0\nf 1 2 3\n",
                  "line 2: '+inf' is out of float's range"},
        std::pair{"v 0 0 0\nv 1 0 0\n  v 0 1\nf 1 2 3\n", "line 3: 'v' needs 3 numbers, has 2"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0,5 1\nf 1/1 2/1 3/1\n",
                  "line 4: '0,5' is not a number"},
        std::pair{"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0\nf 1//1 2//1 3//1\n",
                  "line 4: 'vn' needs 3 numbers, has 2"},
        std::pair{"v 0 0 0\r\nv 1 0 0x1\r\nv 0 1 0\r\nf 1 2 3\r\n",
                  "line 2: '0x1' is not a number"}}) {
    std::ofstream(dir.File("bad.obj")) << text;
    std::ofstream(dir.File("scene.json")) << R"({"width": 4, "height": 4, "frames": 1,
      "camera": [{"position": [0, 0, 3], "look_at": [0, 0, 0], "fov": 40}],
      "materials": {"m": {"type": "diffuse"}},
      "objects": [{"shape": "mesh", "file": "bad.obj", "material": "m"}]})";
    SceneDescription s;
    const Status status = LoadScene(dir.File("scene.json"), &s);
    ASSERT_FALSE(status.ok()) << what;
    EXPECT_NE(status.message().find("objects[0].file"), std::string::npos) << status.message();
    EXPECT_NE(status.message().find("bad.obj"), std::string::npos) << status.message();
    EXPECT_NE(status.message().find(what), std::string::npos) << status.message();
  }
  // Numbers as exporters write them, Windows line ends, a comment, a
  // line that is not a vertex, and what follows the numbers a line needs.
  std::ofstream(dir.File("bad.obj"))
      << "  # made here\r\nv +1.5 -.5 1E-3 # a comment\r\nv\t+.5 0 1e-330 1\n"
         "v 0 1 0 0.5 0.5 0.5\nvt 0.5\n"
         "o tri\nf 1 2 3\n";
  SceneDescription s;
  const Status status = LoadScene(dir.File("scene.json"), &s);
  ASSERT_TRUE(status.ok()) << status.message();
  const Vec3& p = s.objects[0].mesh.positions[0];
  EXPECT_EQ(p.x, 1.5);
  EXPECT_EQ(p.y, -0.5);
  EXPECT_EQ(p.z, double(1e-3f));
  const Vec3& q = s.objects[0].mesh.positions[1];
  EXPECT_EQ(q.x, 0.5);
  EXPECT_EQ(q.z, 0.0);  // 1e-330 is below double's range, and read as 0
  EXPECT_EQ(s.objects[0].mesh.triangles.size(), 1u);
}

}  // namespace
}  // namespace tgpt
