#include "render/scene.h"

#include <tiny_obj_loader.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>

#include "io/sequence.h"
#include "io/text_file.h"

namespace tgpt {
namespace {

using nlohmann::json;

// Errors while parsing carry the JSON path of the key at fault.
struct ParseError {
  std::string key;
  std::string message;
};

Vec3 ReadVec3(const json& j, const std::string& key) {
  if (!j.is_array() || j.size() != 3) throw ParseError{key, "expected an array of 3 numbers"};
  Vec3 v;
  for (int i = 0; i < 3; ++i) {
    if (!j[size_t(i)].is_number()) throw ParseError{key, "expected an array of 3 numbers"};
  }
  v = {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
  if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
    throw ParseError{key, "non-finite value"};
  for (double c : {v.x, v.y, v.z}) {
    if (std::abs(c) > kMaxSceneValue) {
      throw ParseError{
          key, fmt::format("{:g} is outside [-{:g}, {:g}]", c, kMaxSceneValue, kMaxSceneValue)};
    }
  }
  return v;
}

// A radiance: three numbers, none negative.
Vec3 ReadRadiance(const json& j, const std::string& key) {
  const Vec3 v = ReadVec3(j, key);
  if (v.x < 0 || v.y < 0 || v.z < 0) throw ParseError{key, "must be >= 0"};
  return v;
}

double ReadNumber(const json& j, const std::string& key, double lo, double hi) {
  if (!j.is_number()) throw ParseError{key, "expected a number"};
  const double v = j.get<double>();
  if (!(v >= lo && v <= hi))
    throw ParseError{key, fmt::format("{} is outside [{}, {}]", v, lo, hi)};
  return v;
}

int ReadInt(const json& j, const std::string& key, int lo, int hi) {
  if (!j.is_number_integer()) throw ParseError{key, "expected an integer"};
  const int64_t v = j.get<int64_t>();
  if (v < lo || v > hi) throw ParseError{key, fmt::format("{} is outside [{}, {}]", v, lo, hi)};
  return int(v);
}

void CheckKeys(const json& j,
               const std::string& where,
               std::initializer_list<const char*> allowed) {
  if (!j.is_object()) throw ParseError{where, "expected an object"};
  for (const auto& [k, v] : j.items()) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || k == a;
    if (!ok) throw ParseError{where.empty() ? k : where + "." + k, "unknown key"};
  }
}

template <typename Key>
void CheckTimes(const std::vector<Key>& keys, const std::string& where) {
  for (size_t i = 1; i < keys.size(); ++i) {
    if (!(keys[i].time > keys[i - 1].time)) {
      throw ParseError{fmt::format("{}[{}].time", where, i), "keyframe times must increase"};
    }
  }
}

// The textures of a scene by file, so that materials sharing one read it once.
using TextureCache = std::map<std::string, std::shared_ptr<const Texture>>;

Material ReadMaterial(const std::string& name,
                      const json& j,
                      const std::string& where,
                      const std::filesystem::path& folder,
                      TextureCache* textures) {
  CheckKeys(
      j, where, {"type", "albedo", "reflectance", "roughness", "ior", "texture", "texture_scale"});
  Material m;
  m.name = name;
  if (!j.contains("type") || !j["type"].is_string())
    throw ParseError{where + ".type", "missing material type"};
  const std::string type = j["type"];
  if (type == "diffuse") {
    m.type = MaterialType::kDiffuse;
  } else if (type == "glossy") {
    m.type = MaterialType::kGlossy;
  } else if (type == "mirror") {
    m.type = MaterialType::kMirror;
  } else if (type == "glass") {
    m.type = MaterialType::kGlass;
  } else {
    throw ParseError{
        where + ".type",
        fmt::format("unknown material type '{}' (diffuse, glossy, mirror, glass)", type)};
  }
  if (j.contains("texture")) {
    if (!j["texture"].is_string()) throw ParseError{where + ".texture", "expected a file name"};
    const std::string file = (folder / j["texture"].get<std::string>()).string();
    auto [it, added] = textures->try_emplace(file);
    if (added) {
      if (Status s = Texture::Load(file, &it->second); !s.ok()) {
        textures->erase(it);
        throw ParseError{where + ".texture", s.message()};
      }
    }
    m.texture = it->second;
    m.albedo = Vec3(1, 1, 1);  // the texture alone, unless albedo scales it
    if (j.contains("texture_scale")) {
      m.texture_scale = ReadNumber(j["texture_scale"], where + ".texture_scale", 1e-6, 1e6);
    }
  } else if (j.contains("texture_scale")) {
    throw ParseError{where + ".texture_scale", "needs a texture"};
  }
  if (m.texture && m.type == MaterialType::kGlass) {
    throw ParseError{where + ".texture", "glass takes no texture"};
  }
  if (j.contains("albedo")) m.albedo = ReadVec3(j["albedo"], where + ".albedo");
  if (j.contains("reflectance")) m.albedo = ReadVec3(j["reflectance"], where + ".reflectance");
  if (m.albedo.x < 0 || m.albedo.y < 0 || m.albedo.z < 0 || m.albedo.MaxComponent() > 1) {
    throw ParseError{where + ".albedo", "must be in [0, 1]"};
  }
  if (j.contains("roughness"))
    m.roughness = ReadNumber(j["roughness"], where + ".roughness", 1e-4, 1.0);
  if (j.contains("ior")) m.ior = ReadNumber(j["ior"], where + ".ior", 1.0001, 4.0);
  return m;
}

// An OBJ file's attributes, read through checks: every index in range,
// positions finite, normals finite and not 0, texture coordinates within
// ±1e6, each failure a
// ParseError naming the file under `key`. (Positions are checked once
// transformed, by EmbreeScene::Build: kMaxWorldCoordinate.)
class ObjAttributes {
 public:
  ObjAttributes(const tinyobj::attrib_t& a,
                const std::filesystem::path& file,
                const std::string& key)
      : a_(a), file_(file.string()), key_(key) {}
  size_t positions() const { return a_.vertices.size() / 3; }
  size_t normals() const { return a_.normals.size() / 3; }
  size_t texcoords() const { return a_.texcoords.size() / 2; }

  uint32_t VertexIndex(int v) const {
    if (v < 0 || size_t(v) >= positions()) Fail("has a bad vertex index");
    return uint32_t(v);
  }
  Vec3 Position(int v) const {
    const size_t k = 3 * size_t(VertexIndex(v));
    const Vec3 p(a_.vertices[k], a_.vertices[k + 1], a_.vertices[k + 2]);
    if (!std::isfinite(p.x + p.y + p.z)) Fail("has a vertex that is not finite");
    return p;
  }
  Vec3 Normal(int n) const {
    if (n < 0 || size_t(n) >= normals()) Fail("has a bad normal index");
    const size_t k = 3 * size_t(n);
    const Vec3 v(a_.normals[k], a_.normals[k + 1], a_.normals[k + 2]);
    // (Finite numbers in the text can still parse to NaN in tinyobj: 0e500.)
    if (!std::isfinite(Length(v))) Fail("has a normal that is not finite");
    if (!(Length(v) > 0)) Fail("has a zero normal");
    return v;
  }
  // OBJ's v grows up the image; the mesh's grows down (render/texture.h),
  // so v is flipped.
  std::array<double, 2> Uv(int t) const {
    if (t < 0 || size_t(t) >= texcoords()) Fail("has a bad texture coordinate index");
    const double u = a_.texcoords[2 * size_t(t)], v = a_.texcoords[2 * size_t(t) + 1];
    if (!(std::abs(u) <= 1e6 && std::abs(v) <= 1e6))
      Fail("has a texture coordinate that is not finite or beyond ±1e6");
    return {u, 1 - v};
  }
  [[noreturn]] void Fail(const std::string& what) const {
    throw ParseError{key_, fmt::format("mesh '{}' {}", file_, what)};
  }

 private:
  const tinyobj::attrib_t& a_;
  const std::string file_, key_;
};

// The tokens of one OBJ line, split as tinyobj splits them: at spaces and
// tabs, up to a token that starts with '#' (a comment).
void ObjTokens(std::string_view line, std::vector<std::string_view>* tokens) {
  tokens->clear();
  for (size_t i = 0; i < line.size();) {
    if (line[i] == ' ' || line[i] == '\t') {
      ++i;
      continue;
    }
    if (line[i] == '#') break;
    const size_t j = std::min(line.find_first_of(" \t", i), line.size());
    tokens->push_back(line.substr(i, j - i));
    i = j;
  }
}

// Why `token` is not a number finite in float, or empty when it is one. A
// number below double's smallest (1e-999) is 0, as tinyobj and a float
// read it.
std::string_view ObjNumberFault(std::string_view token) {
  // from_chars takes no '+' (and "+-5" is no number).
  if (token.size() > 1 && token[0] == '+' && token[1] != '+' && token[1] != '-')
    token.remove_prefix(1);
  double value = 0;
  const auto [next, error] = std::from_chars(token.data(), token.data() + token.size(), value);
  const bool out_of_range = error == std::errc::result_out_of_range;
  if ((error != std::errc() && !out_of_range) || next != token.data() + token.size() ||
      std::isnan(value))
    return "is not a number";
  // (Out of range, from_chars leaves `value` as it was.)
  if (out_of_range) {
    return std::abs(std::strtod(std::string(token).c_str(), nullptr)) < 1
               ? ""
               : "is out of float's range";
  }
  return std::abs(value) <= std::numeric_limits<float>::max() ? "" : "is out of float's range";
}

// Every number of the OBJ text's v, vn and vt lines is one, finite in
// float, and each line has the numbers it needs (v and vn 3, vt 1); a
// ParseError names the file and the line otherwise. Lines end as tinyobj
// ends them, at \n, \r\n or a lone \r. Why: tinyobj reads a token that is
// not a number as its leading digits or 0 ("1,5" as 1, "nan" as 0, a
// missing z as 0), and one past float range as infinity, so a typo would
// move a vertex unseen.
void CheckObjNumbers(std::string_view text, const std::string& file, const std::string& key) {
  std::vector<std::string_view> tokens;
  int line_number = 0;
  for (size_t start = 0; start < text.size();) {
    size_t end = text.find_first_of("\r\n", start);
    if (end == std::string_view::npos) end = text.size();
    ObjTokens(text.substr(start, end - start), &tokens);
    start = end + (text.compare(end, 2, "\r\n") == 0 ? 2 : 1);
    ++line_number;
    auto fail = [&](const std::string& what) {
      throw ParseError{key, fmt::format("mesh '{}' line {}: {}", file, line_number, what)};
    };
    const std::string_view kind = tokens.empty() ? "" : tokens[0];
    const size_t needed = kind == "v" || kind == "vn" ? 3 : kind == "vt" ? 1 : 0;
    if (needed == 0) continue;
    if (tokens.size() - 1 < needed) {
      fail(fmt::format("'{}' needs {} numbers, has {}", kind, needed, tokens.size() - 1));
    }
    for (size_t t = 1; t < tokens.size(); ++t) {
      if (const std::string_view fault = ObjNumberFault(tokens[t]); !fault.empty())
        fail(fmt::format("'{}' {}", tokens[t], fault));
    }
  }
}

Mesh LoadObj(const std::filesystem::path& file, const std::string& key) {
  tinyobj::ObjReader reader;
  tinyobj::ObjReaderConfig config;
  config.triangulate = true;
  std::error_code ec;
  if (!std::filesystem::exists(file, ec))
    throw ParseError{key, fmt::format("mesh '{}' does not exist", file.string())};
  if (!std::filesystem::is_regular_file(file, ec))
    throw ParseError{key, fmt::format("mesh '{}' is not a regular file", file.string())};
  std::string text;
  if (Status s = ReadTextFile(file.string(), "the mesh", &text); !s.ok())
    throw ParseError{key, s.message()};
  CheckObjNumbers(text, file.string(), key);
  // Materials come from the scene, so no .mtl file is read.
  if (!reader.ParseFromString(text, "", config)) {
    const std::string e = FirstLine(reader.Error());
    throw ParseError{key, fmt::format("cannot read mesh '{}': {}", file.string(), e)};
  }
  const ObjAttributes attrib(reader.GetAttrib(), file, key);
  // Vertex normals (vn) shade the mesh smoothly when every corner of every
  // face has one; a vertex is then a (position, normal) pair. Otherwise the
  // mesh is shaded flat, by its faces. Texture coordinates (vt) likewise:
  // when every corner has one, a vertex is a (position, normal, uv) triple.
  bool smooth = attrib.normals() > 0, textured = attrib.texcoords() > 0;
  for (const tinyobj::shape_t& shape : reader.GetShapes()) {
    for (const tinyobj::index_t& i : shape.mesh.indices) {
      smooth = smooth && i.normal_index >= 0;
      textured = textured && i.texcoord_index >= 0;
    }
  }
  Mesh mesh;
  const bool shared = !smooth && !textured;  // a vertex per position
  if (shared) {
    for (size_t v = 0; v < attrib.positions(); ++v)
      mesh.positions.push_back(attrib.Position(int(v)));
  }
  std::map<std::array<int, 3>, uint32_t> vertex_of;  // (position, normal, uv) -> vertex
  // The mesh's vertex at one face corner.
  auto corner = [&](const tinyobj::index_t& i) {
    if (shared) return attrib.VertexIndex(i.vertex_index);
    const auto [it, added] = vertex_of.try_emplace(
        {i.vertex_index, smooth ? i.normal_index : -1, textured ? i.texcoord_index : -1},
        uint32_t(mesh.positions.size()));
    if (added) {
      mesh.positions.push_back(attrib.Position(i.vertex_index));
      if (smooth) mesh.normals.push_back(Normalize(attrib.Normal(i.normal_index)));
      if (textured) mesh.uvs.push_back(attrib.Uv(i.texcoord_index));
    }
    return it->second;
  };
  for (const tinyobj::shape_t& shape : reader.GetShapes()) {
    const auto& idx = shape.mesh.indices;
    for (size_t f = 0; f + 2 < idx.size(); f += 3)
      mesh.triangles.push_back({corner(idx[f]), corner(idx[f + 1]), corner(idx[f + 2])});
  }
  if (mesh.triangles.empty()) attrib.Fail("has no triangles");
  return mesh;
}

// "environment": a constant radiance [r, g, b], or a lat-long map
// {"map": file, "scale": s or [r, g, b], "rotate": degrees about +y}.
Environment ReadEnvironment(const json& j, const std::filesystem::path& folder) {
  if (!j.is_object()) return Environment(ReadRadiance(j, "environment"));
  CheckKeys(j, "environment", {"map", "scale", "rotate"});
  if (!j.contains("map") || !j["map"].is_string()) {
    throw ParseError{"environment.map", "expected a file name"};
  }
  Vec3 scale(1, 1, 1);
  if (j.contains("scale")) {
    scale = j["scale"].is_number()
                ? Vec3(1, 1, 1) * ReadNumber(j["scale"], "environment.scale", 0, kMaxSceneValue)
                : ReadRadiance(j["scale"], "environment.scale");
  }
  const double rotate =
      j.contains("rotate") ? ReadNumber(j["rotate"], "environment.rotate", -3600, 3600) : 0.0;
  Environment e;
  const std::string file = (folder / j["map"].get<std::string>()).string();
  if (Status s = Environment::Load(file, scale, rotate, &e); !s.ok()) {
    throw ParseError{"environment.map", s.message()};
  }
  return e;
}

// One camera keyframe, camera[i] (`where`).
CameraKey ReadCameraKey(const json& k, const std::string& where) {
  CheckKeys(k, where, {"time", "position", "look_at", "up", "fov"});
  CameraKey key;
  if (k.contains("time")) key.time = ReadNumber(k["time"], where + ".time", -1e9, 1e9);
  if (!k.contains("position")) throw ParseError{where + ".position", "missing"};
  if (!k.contains("look_at")) throw ParseError{where + ".look_at", "missing"};
  key.position = ReadVec3(k["position"], where + ".position");
  key.look_at = ReadVec3(k["look_at"], where + ".look_at");
  if (k.contains("up")) key.up = ReadVec3(k["up"], where + ".up");
  if (k.contains("fov")) key.fov = ReadNumber(k["fov"], where + ".fov", 1, 170);
  if (Length(key.look_at - key.position) == 0)
    throw ParseError{where + ".look_at", "equals the position"};
  if (Length(Cross(key.look_at - key.position, key.up)) < 1e-9)
    throw ParseError{where + ".up", "is parallel to the view"};
  return key;
}

// The mesh of object o (`where`): a built-in shape, or an OBJ file, which
// joins `files`.
Mesh ReadShape(const json& o,
               const std::string& where,
               const std::filesystem::path& folder,
               std::vector<std::string>* files) {
  if (!o.contains("shape") || !o["shape"].is_string())
    throw ParseError{where + ".shape", "missing shape"};
  const std::string shape = o["shape"];
  if (shape == "quad") return MakeQuad();
  if (shape == "box") return MakeBox();
  if (shape == "sphere") {
    return MakeSphere(o.contains("segments") ? ReadInt(o["segments"], where + ".segments", 4, 1024)
                                             : 64);
  }
  if (shape == "mesh") {
    if (!o.contains("file") || !o["file"].is_string())
      throw ParseError{where + ".file", "missing mesh file"};
    Mesh mesh = LoadObj(folder / o["file"].get<std::string>(), where + ".file");
    files->push_back((folder / o["file"].get<std::string>()).string());
    return mesh;
  }
  throw ParseError{where + ".shape",
                   fmt::format("unknown shape '{}' (quad, box, sphere, mesh)", shape)};
}

// The transform keyframes of an object (`where`), at least one.
std::vector<TransformKey> ReadTransformKeys(const json& o, const std::string& where) {
  if (!o.contains("transform")) return {TransformKey()};
  const json& t = o["transform"];
  if (!t.is_array() || t.empty())
    throw ParseError{where + ".transform", "expected a non-empty array of keyframes"};
  std::vector<TransformKey> keys;
  for (size_t k = 0; k < t.size(); ++k) {
    const std::string kw = fmt::format("{}.transform[{}]", where, k);
    CheckKeys(t[k], kw, {"time", "translate", "rotate", "scale"});
    TransformKey key;
    if (t[k].contains("time")) key.time = ReadNumber(t[k]["time"], kw + ".time", -1e9, 1e9);
    if (t[k].contains("translate")) key.translate = ReadVec3(t[k]["translate"], kw + ".translate");
    if (t[k].contains("rotate")) key.rotate = ReadVec3(t[k]["rotate"], kw + ".rotate");
    if (t[k].contains("scale")) key.scale = ReadVec3(t[k]["scale"], kw + ".scale");
    if (key.scale.x == 0 || key.scale.y == 0 || key.scale.z == 0)
      throw ParseError{kw + ".scale", "must not be 0"};
    keys.push_back(key);
  }
  CheckTimes(keys, where + ".transform");
  return keys;
}

// objects[i] (`where`), of the scene's materials (read before it).
Object ReadObject(const json& o,
                  size_t i,
                  const std::string& where,
                  const std::filesystem::path& folder,
                  SceneDescription* s) {
  CheckKeys(o, where, {"name", "shape", "file", "segments", "material", "emission", "transform"});
  Object obj;
  obj.name = o.contains("name") && o["name"].is_string() ? o["name"].get<std::string>()
                                                         : fmt::format("object{}", i);
  obj.mesh = ReadShape(o, where, folder, &s->files);
  if (!o.contains("material") || !o["material"].is_string())
    throw ParseError{where + ".material", "missing"};
  const std::string material = o["material"];
  obj.material = -1;
  for (size_t m = 0; m < s->materials.size(); ++m) {
    if (s->materials[m].name == material) obj.material = int(m);
  }
  if (obj.material < 0)
    throw ParseError{where + ".material", fmt::format("unknown material '{}'", material)};
  if (s->materials[size_t(obj.material)].texture && obj.mesh.uvs.empty()) {
    throw ParseError{where + ".material",
                     fmt::format("material '{}' has a texture and the mesh has no texture "
                                 "coordinates (vt on every face corner)",
                                 material)};
  }
  if (o.contains("emission")) {
    obj.emission = ReadRadiance(o["emission"], where + ".emission");
    // Emitters are rough vertices for the gradient shifts (render/integrator.h).
    if (obj.is_emissive() && s->materials[size_t(obj.material)].type != MaterialType::kDiffuse) {
      throw ParseError{where + ".emission",
                       fmt::format("an emitter needs a diffuse material, not '{}'", material)};
    }
  }
  obj.keys = ReadTransformKeys(o, where);
  return obj;
}

void Parse(const json& j, const std::filesystem::path& folder, SceneDescription* s) {
  CheckKeys(j,
            "",
            {"name",
             "width",
             "height",
             "frames",
             "fps",
             "environment",
             "camera",
             "materials",
             "objects"});
  if (j.contains("width")) s->width = ReadInt(j["width"], "width", 1, 16384);
  if (j.contains("height")) s->height = ReadInt(j["height"], "height", 1, 16384);
  if (j.contains("frames")) s->frames = ReadInt(j["frames"], "frames", 1, 100000);
  if (j.contains("fps")) s->fps = ReadNumber(j["fps"], "fps", 1e-3, 1e4);
  if (j.contains("environment")) {
    s->environment = ReadEnvironment(j["environment"], folder);
    const json& e = j["environment"];  // a colour, or an object with its map
    if (e.is_object() && e.contains("map")) {
      s->files.push_back((folder / e["map"].get<std::string>()).string());
    }
  }
  if (!j.contains("camera") || !j["camera"].is_array() || j["camera"].empty()) {
    throw ParseError{"camera", "expected a non-empty array of camera keyframes"};
  }
  for (size_t i = 0; i < j["camera"].size(); ++i)
    s->camera.push_back(ReadCameraKey(j["camera"][i], fmt::format("camera[{}]", i)));
  CheckTimes(s->camera, "camera");
  if (!j.contains("materials") || !j["materials"].is_object())
    throw ParseError{"materials", "expected an object"};
  TextureCache textures;
  for (const auto& [name, m] : j["materials"].items()) {
    s->materials.push_back(ReadMaterial(name, m, "materials." + name, folder, &textures));
  }
  for (const auto& [file, texture] : textures) s->files.push_back(file);
  if (!j.contains("objects") || !j["objects"].is_array() || j["objects"].empty()) {
    throw ParseError{"objects", "expected a non-empty array"};
  }
  for (size_t i = 0; i < j["objects"].size(); ++i) {
    s->objects.push_back(ReadObject(j["objects"][i], i, fmt::format("objects[{}]", i), folder, s));
  }
}

template <typename Key>
void Bracket(const std::vector<Key>& keys, double time, size_t* a, size_t* b, double* t) {
  if (time <= keys.front().time || keys.size() == 1) {
    *a = *b = 0, *t = 0;
    return;
  }
  if (time >= keys.back().time) {
    *a = *b = keys.size() - 1, *t = 0;
    return;
  }
  size_t i = 1;
  while (keys[i].time < time) ++i;
  *a = i - 1, *b = i;
  *t = (time - keys[i - 1].time) / (keys[i].time - keys[i - 1].time);
}

}  // namespace

Mat4 Object::TransformAt(double time) const {
  size_t a, b;
  double t;
  Bracket(keys, time, &a, &b, &t);
  const Vec3 tr = Lerp(t, keys[a].translate, keys[b].translate);
  const Vec3 ro = Lerp(t, keys[a].rotate, keys[b].rotate);
  const Vec3 sc = Lerp(t, keys[a].scale, keys[b].scale);
  return Mat4::Translate(tr) * Mat4::RotateXyz(ro) * Mat4::Scale(sc);
}

double SceneDescription::BoundingRadius() const {
  // A box holding every object at every time: per object, its keyframes'
  // translations (the translation stays in their hull) widened by the
  // largest scale times the mesh's largest |p| (rotation keeps lengths).
  Vec3 lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
  for (const Object& o : objects) {
    double extent = 0;
    for (const Vec3& p : o.mesh.positions) extent = std::max(extent, Length(p));
    double scale = o.keys.empty() ? 1.0 : 0.0;
    for (const TransformKey& k : o.keys) {
      scale = std::max({scale, std::abs(k.scale.x), std::abs(k.scale.y), std::abs(k.scale.z)});
    }
    const double r = scale * extent;
    const std::vector<TransformKey> identity(1);
    for (const TransformKey& k : o.keys.empty() ? identity : o.keys) {
      const Vec3& t = k.translate;
      lo = {std::min(lo.x, t.x - r), std::min(lo.y, t.y - r), std::min(lo.z, t.z - r)};
      hi = {std::max(hi.x, t.x + r), std::max(hi.y, t.y + r), std::max(hi.z, t.z + r)};
    }
  }
  const double radius = hi.x >= lo.x ? 0.5 * Length(hi - lo) : 0.0;
  return radius > 0 ? radius : 1.0;
}

Camera SceneDescription::CameraAt(double time) const {
  size_t a, b;
  double t;
  Bracket(camera, time, &a, &b, &t);
  CameraKey k;
  k.position = Lerp(t, camera[a].position, camera[b].position);
  k.look_at = Lerp(t, camera[a].look_at, camera[b].look_at);
  k.up = Lerp(t, camera[a].up, camera[b].up);
  k.fov = camera[a].fov * (1 - t) + camera[b].fov * t;
  return Camera(k, width, height);
}

Camera::Camera(const CameraKey& key, int width, int height)
    : position_(key.position),
      tan_half_fov_(std::tan(0.5 * key.fov * std::numbers::pi / 180.0)),
      aspect_(double(width) / height),
      width_(width),
      height_(height) {
  forward_ = Normalize(key.look_at - key.position);
  right_ = Normalize(Cross(forward_, key.up));
  up_ = Cross(right_, forward_);
}

bool Camera::SameBits(const Camera& o) const {
  auto same = [](const auto& a, const auto& b) { return std::memcmp(&a, &b, sizeof(a)) == 0; };
  return same(position_, o.position_) && same(right_, o.right_) && same(up_, o.up_) &&
         same(forward_, o.forward_) && same(tan_half_fov_, o.tan_half_fov_) &&
         same(aspect_, o.aspect_) && width_ == o.width_ && height_ == o.height_;
}

Ray Camera::GenerateRay(double px, double py) const {
  const double x = (2.0 * px / width_ - 1.0) * aspect_ * tan_half_fov_;
  const double y = (1.0 - 2.0 * py / height_) * tan_half_fov_;
  return {position_, Normalize(forward_ + right_ * x + up_ * y)};
}

bool Camera::ProjectDirection(const Vec3& d, double* px, double* py) const {
  const double z = Dot(d, forward_);
  if (!(z > 1e-12)) return false;
  const double x = Dot(d, right_) / z, y = Dot(d, up_) / z;
  *px = (x / (aspect_ * tan_half_fov_) + 1.0) * 0.5 * width_;
  *py = (1.0 - y / tan_half_fov_) * 0.5 * height_;
  return true;
}

bool Camera::Project(const Vec3& world, double* px, double* py) const {
  return ProjectDirection(world - position_, px, py);
}

Mat4 Camera::WorldToCamera() const {
  // Camera space: x right, y up, z backwards (looking down -z), as OpenEXR's convention.
  Mat4 m;
  const Vec3 back = -forward_;
  const Vec3 rows[3] = {right_, up_, back};
  for (int r = 0; r < 3; ++r) {
    m(r, 0) = rows[r].x, m(r, 1) = rows[r].y, m(r, 2) = rows[r].z;
    m(r, 3) = -Dot(rows[r], position_);
  }
  return m;
}

Mat4 Camera::WorldToNdc() const {
  // OpenGL-style projection with near 0.1 and far 1000.
  const double n = 0.1, f = 1000.0;
  Mat4 p;
  p(0, 0) = 1.0 / (aspect_ * tan_half_fov_);
  p(1, 1) = 1.0 / tan_half_fov_;
  p(2, 2) = -(f + n) / (f - n);
  p(2, 3) = -2.0 * f * n / (f - n);
  p(3, 2) = -1.0;
  p(3, 3) = 0.0;
  return p * WorldToCamera();
}

Mesh MakeQuad() {
  Mesh m;
  m.positions = {{-0.5, 0, -0.5}, {0.5, 0, -0.5}, {0.5, 0, 0.5}, {-0.5, 0, 0.5}};
  m.uvs = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};  // u along x, v along z
  // Counter-clockwise seen from +Y.
  m.triangles = {{0, 2, 1}, {0, 3, 2}};
  return m;
}

Mesh MakeBox() {
  Mesh m;
  for (int face = 0; face < 6; ++face) {
    const int axis = face / 2;
    const double sign = face % 2 == 0 ? 1.0 : -1.0;
    Vec3 n(0, 0, 0), u(0, 0, 0), v(0, 0, 0);
    (axis == 0 ? n.x : axis == 1 ? n.y : n.z) = sign;
    const int ua = (axis + 1) % 3, va = (axis + 2) % 3;
    (ua == 0 ? u.x : ua == 1 ? u.y : u.z) = 1;
    (va == 0 ? v.x : va == 1 ? v.y : v.z) = 1;
    if (sign < 0) std::swap(u, v);  // keep (u, v, n) right-handed
    // Each face shows the whole image upright and unmirrored seen from
    // outside: `right` and `down` are the image's directions on the face
    // (right x down = -n). The four sides stand up (down is -y); the top
    // reads as the quad does seen from above (down is +z, towards a camera
    // on +z), and the bottom as the box tipped forward shows it (down -z).
    const Vec3 right = axis == 1 ? Vec3(1, 0, 0) : Cross(Vec3(0, 1, 0), n);
    const Vec3 down = axis == 1 ? Vec3(0, 0, sign) : Vec3(0, -1, 0);
    const uint32_t base = uint32_t(m.positions.size());
    for (const auto& [a, b] :
         {std::pair{-1, -1}, std::pair{1, -1}, std::pair{1, 1}, std::pair{-1, 1}}) {
      const Vec3 p = n * 0.5 + u * (0.5 * a) + v * (0.5 * b);
      m.positions.push_back(p);
      m.uvs.push_back({Dot(p, right) + 0.5, Dot(p, down) + 0.5});
    }
    m.triangles.push_back({base, base + 1, base + 2});
    m.triangles.push_back({base, base + 2, base + 3});
  }
  return m;
}

Mesh MakeSphere(int segments) {
  Mesh m;
  const int rings = std::max(2, segments / 2);
  for (int r = 0; r <= rings; ++r) {
    const double theta = std::numbers::pi * r / rings;
    for (int s = 0; s <= segments; ++s) {
      const double phi = 2 * std::numbers::pi * s / segments;
      const Vec3 p(
          std::sin(theta) * std::cos(phi), std::cos(theta), std::sin(theta) * std::sin(phi));
      m.positions.push_back(p);
      m.normals.push_back(p);
      // Longitude (decreasing, so that the image is unmirrored seen from
      // outside) and colatitude.
      m.uvs.push_back({1 - double(s) / segments, double(r) / rings});
    }
  }
  const int row = segments + 1;
  for (int r = 0; r < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      const uint32_t a = uint32_t(r * row + s), b = a + 1, c = a + uint32_t(row), d = c + 1;
      if (r > 0) m.triangles.push_back({a, b, c});
      if (r + 1 < rings) m.triangles.push_back({b, d, c});
    }
  }
  return m;
}

Status LoadScene(const std::string& path, SceneDescription* scene) {
  std::string text;
  TGPT_RETURN_IF_ERROR(ReadTextFile(path, "the scene file", &text));
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    return Errorf("{}: not valid JSON (byte {})", path, e.byte);
  } catch (const json::out_of_range&) {
    // A literal such as 1e999: the parser refuses it rather than give inf.
    return Errorf("{}: not valid JSON (a number beyond a double's range)", path);
  } catch (const json::exception& e) {
    return Errorf("{}: not valid JSON ({})", path, e.what());
  }
  SceneDescription s;
  s.path = path;
  s.files = {path};
  try {
    Parse(j, std::filesystem::path(path).parent_path(), &s);
  } catch (const ParseError& e) {
    return Errorf("{}: key '{}': {}", path, e.key, e.message);
  } catch (const std::exception& e) {
    return Errorf("{}: {}", path, e.what());
  }
  *scene = std::move(s);
  return Status::Ok();
}

Status SceneFrames(const SceneDescription& scene,
                   const std::string& spec,
                   std::vector<int>* frames) {
  std::vector<int> list;
  if (spec.empty()) {
    for (int f = 0; f < scene.frames; ++f) list.push_back(f);
  } else {
    TGPT_RETURN_IF_ERROR(ParseFrameList(spec, &list));
  }
  for (const int f : list) {
    if (f < 0 || f >= scene.frames) {
      return Errorf("--frames {}: {} has frames 0-{}", spec, scene.path, scene.frames - 1);
    }
  }
  *frames = std::move(list);
  return Status::Ok();
}

}  // namespace tgpt
