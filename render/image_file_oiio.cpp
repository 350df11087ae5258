// The image reader module (render/image_file.h): OpenImageIO, loaded on
// demand so that processes which read no image do not load it.

#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

#include <cmath>
#include <string>
#include <type_traits>
#include <vector>

#include "io/status.h"
#include "render/image_file.h"

namespace {

// The sRGB curve's inverse (IEC 61966-2-1).
float SrgbToLinear(float c) {
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

// How an image's values decode to linear: float images and those whose
// colour space says linear are linear; integer images tagged with a gamma
// (OpenImageIO's "GammaX.Y", a PNG's gAMA chunk) decode by that power; the
// rest (sRGB, or untagged) by the sRGB curve.
enum class Encoding { kLinear, kGamma, kSrgb };
Encoding EncodingOf(const OIIO::ImageSpec& spec, float* gamma) {
  const std::string space = spec.get_string_attribute("oiio:ColorSpace");
  if (spec.format.is_floating_point() || OIIO::Strutil::iequals(space, "linear")) {
    return Encoding::kLinear;
  }
  if (OIIO::Strutil::istarts_with(space, "gamma")) {
    *gamma = spec.get_float_attribute("oiio:Gamma", 2.2f);
    return *gamma > 0 ? Encoding::kGamma : Encoding::kSrgb;
  }
  return Encoding::kSrgb;
}

}  // namespace

// The declarations of render/image_file.h, and the pointer types the loader
// casts them to, must agree.
static_assert(std::is_same_v<decltype(&TgptReadLinearRgb), tgpt::ReadImageFn>);
static_assert(std::is_same_v<decltype(&TgptImageModuleAbi), tgpt::ImageModuleAbiFn>);

extern "C" int TgptImageModuleAbi() { return tgpt::kImageModuleAbi; }

extern "C" bool TgptReadLinearRgb(const char* path,
                                  int max_side,
                                  int* width,
                                  int* height,
                                  std::vector<float>* rgb,
                                  std::string* error) {
  // Alpha is ignored, and must not be multiplied into the colour.
  OIIO::ImageSpec config;
  config.attribute("oiio:UnassociatedAlpha", 1);
  auto in = OIIO::ImageInput::open(path, &config);
  if (!in) {
    *error = "cannot read it (" + tgpt::FirstLine(OIIO::geterror()) + ")";
    return false;
  }
  const OIIO::ImageSpec spec = in->spec();
  if (spec.depth > 1) {
    *error = "a volume image (depth " + std::to_string(spec.depth) + ")";
    return false;
  }
  if (spec.width < 1 || spec.height < 1 || spec.width > max_side || spec.height > max_side ||
      spec.nchannels < 1) {
    *error = std::to_string(spec.width) + "x" + std::to_string(spec.height) + " with " +
             std::to_string(spec.nchannels) + " channels (each side must be in 1.." +
             std::to_string(max_side) + ")";
    return false;
  }
  std::vector<float> pixels(size_t(spec.width) * spec.height * size_t(spec.nchannels));
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, pixels.data())) {
    *error = "cannot read its pixels (" + tgpt::FirstLine(in->geterror()) + ")";
    return false;
  }
  in->close();
  float gamma = 1;
  const Encoding encoding = EncodingOf(spec, &gamma);
  const int nc = spec.nchannels;
  rgb->assign(size_t(spec.width) * spec.height * 3, 0.0f);
  for (size_t i = 0; i < size_t(spec.width) * spec.height; ++i) {
    for (int c = 0; c < 3; ++c) {
      // Grey (and grey + alpha) replicate their first channel.
      const float v = pixels[i * size_t(nc) + size_t(nc >= 3 ? c : 0)];
      (*rgb)[i * 3 + size_t(c)] = encoding == Encoding::kSrgb    ? SrgbToLinear(v)
                                  : encoding == Encoding::kGamma ? std::pow(v, gamma)
                                                                 : v;
    }
  }
  *width = spec.width;
  *height = spec.height;
  return true;
}
