// Image files for the renderer tests: textures and environment maps written
// with OpenImageIO.
#pragma once

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace tgpt::testing {

/// Writes `values` (w x h x channels floats, row-major from the top) to
/// `path` in the format its extension names, stored as `type`.
inline void WriteImage(const std::string& path,
                       int w,
                       int h,
                       int channels,
                       OIIO::TypeDesc type,
                       const std::vector<float>& values) {
  auto out = OIIO::ImageOutput::create(path);
  ASSERT_TRUE(out) << OIIO::geterror();
  OIIO::ImageSpec spec(w, h, channels, type);
  ASSERT_TRUE(out->open(path, spec));
  ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, values.data()));
  out->close();
}

}  // namespace tgpt::testing
