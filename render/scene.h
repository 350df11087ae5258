// Animated scene descriptions (docs/scenes.md): loading, keyframes, camera.
//
// A scene is a JSON file: image size, frame count and fps, a keyframed
// pinhole camera, named materials, and objects (built-in quad, box and
// sphere, or OBJ meshes) with keyframed transforms and optional emission.
// Frame k is at time k / fps; keyframes interpolate linearly and hold their
// first and last values outside their range.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "io/status.h"
#include "render/environment.h"
#include "render/math.h"
#include "render/texture.h"

namespace tgpt {

/// A triangle mesh in object space.
struct Mesh {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;  // per vertex, or empty for flat shading
  // Texture coordinates (u, v) per vertex, or empty: then every point has
  // uv (0, 0). v grows down the texture image (render/texture.h).
  std::vector<std::array<double, 2>> uvs;
  std::vector<std::array<uint32_t, 3>> triangles;
};

enum class MaterialType { kDiffuse, kGlossy, kMirror, kGlass };

struct Material {
  std::string name;
  MaterialType type = MaterialType::kDiffuse;
  Vec3 albedo{0.7, 0.7, 0.7};  // diffuse albedo, or glossy and mirror reflectance (F0)
  // An image that multiplies albedo at each point (at uv times
  // texture_scale), or null.
  std::shared_ptr<const Texture> texture;
  double texture_scale = 1;
  double roughness = 0.2;  // GGX alpha, glossy only
  double ior = 1.5;        // glass only
};

struct TransformKey {
  double time = 0;
  Vec3 translate{0, 0, 0};
  Vec3 rotate{0, 0, 0};  // Euler degrees, applied X, Y, Z
  Vec3 scale{1, 1, 1};
};

struct Object {
  std::string name;
  Mesh mesh;
  int material = 0;
  Vec3 emission{0, 0, 0};  // radiance emitted from the front faces
  std::vector<TransformKey> keys;
  /// Object to world at `time`.
  Mat4 TransformAt(double time) const;
  bool is_emissive() const { return emission.MaxComponent() > 0; }
};

struct CameraKey {
  double time = 0;
  Vec3 position{0, 0, 5};
  Vec3 look_at{0, 0, 0};
  Vec3 up{0, 1, 0};
  double fov = 40;  // vertical field of view, degrees
};

struct Ray {
  Vec3 origin, direction;
};

/// A pinhole camera at one time. Film coordinates are pixels, x right and
/// y down, (0, 0) the top-left corner of the top-left pixel.
class Camera {
 public:
  Camera(const CameraKey& key, int width, int height);
  Ray GenerateRay(double px, double py) const;
  /// The angle a pixel subtends at the centre of the image (radians, small
  /// angles): the spread of a pixel's cone of rays for texture filtering.
  double PixelAngle() const { return 2 * tan_half_fov_ / height_; }
  /// The film position of a world point; false when it is behind the camera.
  bool Project(const Vec3& world, double* px, double* py) const;
  /// The film position of a direction (a point at infinity).
  bool ProjectDirection(const Vec3& direction, double* px, double* py) const;
  const Vec3& position() const { return position_; }
  /// Whether `other` is this camera bit for bit, so that the same film
  /// position gives the same ray.
  bool SameBits(const Camera& other) const;
  Mat4 WorldToCamera() const;
  Mat4 WorldToNdc() const;

 private:
  Vec3 position_, right_, up_, forward_;
  double tan_half_fov_, aspect_;
  int width_, height_;
};

struct SceneDescription {
  std::string path;  // the scene file
  // The scene file and every file it reads (textures, meshes, the
  // environment map): the inputs no output of a render may overwrite.
  std::vector<std::string> files;
  int width = 256;
  int height = 256;
  int frames = 24;
  double fps = 24;
  Environment environment;  // black unless the scene gives one
  std::vector<Material> materials;
  std::vector<Object> objects;
  std::vector<CameraKey> camera;

  double Time(int frame) const { return frame / fps; }
  Camera CameraAt(double time) const;
  /// The radius of a sphere about the centre of a box that holds every
  /// object at every time: per object its keyframes' translations widened
  /// by max_k |scale_k| times the mesh's largest |p| (rotation keeps
  /// lengths, and keyframes interpolate linearly, so the bound holds between
  /// them); 1 for an empty scene. The same for every frame, so that what
  /// depends on it (the environment map's share of light samples) does not
  /// change from frame to frame.
  double BoundingRadius() const;
};

/// The largest magnitude a scene's vectors (positions, look-at points,
/// translations, rotations, scales, colours, emission) may have. Rendering
/// works in float and Embree refuses rays beyond about 1.8e18, so a camera at
/// 1e20 or a scale of 1e300 is an error here rather than an abort later.
inline constexpr double kMaxSceneValue = 1e12;

/// The largest world-space coordinate a transformed vertex may have
/// (EmbreeScene::Build): a mesh of large coordinates times a large scale.
inline constexpr double kMaxWorldCoordinate = 1e15;

/// Loads a scene; an error names the file and the key at fault.
Status LoadScene(const std::string& path, SceneDescription* scene);

/// The frames of `scene` that `spec` names (an oiiotool frame list; empty:
/// every frame of the scene); an error names --frames and the scene's range.
Status SceneFrames(const SceneDescription& scene,
                   const std::string& spec,
                   std::vector<int>* frames);

/// Built-in shapes in object space: a unit quad in the XZ plane facing +Y,
/// a unit cube centred at the origin, a unit sphere.
Mesh MakeQuad();
Mesh MakeBox();
Mesh MakeSphere(int segments);

}  // namespace tgpt
