// Image textures for albedo and reflectance: read with OpenImageIO (through
// the module of render/image_file.h, loaded on the first read), kept as
// linear RGB in a box-filtered mip pyramid, looked up trilinearly with
// repeat wrapping.
//
// Lookup(u, v, w) filters over a footprint of w texture periods (uv units):
// the level is l = log2(w N), N the larger side of the finest level, and
// the answer is the linear blend of bilinear lookups at floor(l) and
// floor(l) + 1 (level 0 for l <= 0, the 1x1 top for l beyond it). A texel
// (i, j) of level k covers uv [i, i + 1) x [j, j + 1) / (W_k, H_k) (levels
// halve while both sides are even; a side that is not a power of two ends
// the pyramid with a 1x1 level of the exact mean); v = 0 is
// the image's top row, v = 1 its bottom (the OBJ and pbrt convention turned
// to image rows: v grows down the image).
//
// Files: any format OpenImageIO reads (PNG, JPEG, EXR, TIFF, PPM, ...); 1
// channel is grey, 2 grey and alpha, 3 or more RGB (alpha ignored, not
// multiplied in). Integer images are decoded from the sRGB curve unless
// their colour space (OpenImageIO's oiio:ColorSpace) says linear, or a
// gamma (then v^gamma); float images are taken as linear. Every value must
// be finite and in [0, 1] (an albedo), sides at most kMaxTextureSide, no
// volume images.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "io/status.h"
#include "render/math.h"

namespace tgpt {

inline constexpr int kMaxTextureSide = 16384;

/// Reads an image file as linear RGB (the decoding above: grey replicated,
/// alpha ignored, integer images from sRGB or their tagged gamma), row-major
/// from the top row; `what` ("texture", "environment map") and the path
/// begin every error. Values are not range-checked here.
Status ReadLinearRgb(const std::string& path,
                     const char* what,
                     int max_side,
                     int* width,
                     int* height,
                     std::vector<float>* rgb);

class Texture {
 public:
  /// Reads `path`; an error names the file and what is wrong with it.
  static Status Load(const std::string& path, std::shared_ptr<const Texture>* out);
  /// A texture from linear RGB texels, row-major from the top row (tests).
  static Status FromPixels(int width,
                           int height,
                           std::vector<float> rgb,
                           std::shared_ptr<const Texture>* out);

  /// The filtered colour at (u, v) over a footprint of `width` uv units.
  Vec3 Lookup(double u, double v, double width) const;
  int levels() const { return int(levels_.size()); }

 private:
  Texture() = default;  // through Load or FromPixels only: never empty
  struct Level {
    int width = 0, height = 0;
    std::vector<float> rgb;  // 3 per texel, row-major from the top
  };
  Vec3 Bilinear(const Level& level, double u, double v) const;
  std::vector<Level> levels_;
};

}  // namespace tgpt
