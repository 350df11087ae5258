// The one entry point of the image reader module (libtgpt_image_oiio.so,
// render/image_file_oiio.cpp), which reads texture and environment-map
// files with OpenImageIO.
//
// Why a module: OpenImageIO's shared library pulls in some 260 others
// (codecs, DICOM, video, ...), and loading them took about 0.3 s at every
// start of every tgpt process, whether or not it read an image
// (docs/scenes.md, Performance). ReadLinearRgb (render/texture.h) loads the
// module with dlopen the first time a scene has a texture or an environment
// map; other processes never load it.
//
// The module and its callers are built together from one tree, so the
// signature may use C++ types; extern "C" only fixes the symbol's name. The
// module also exports its kImageModuleAbi, and a module of another ABI is
// refused rather than called.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace tgpt {

/// Reads `path` as linear RGB with the decoding of render/texture.h, row-major
/// from the top row, each side at most `max_side`. On failure returns false and
/// sets *error to what went wrong, without the path ("cannot read it (...)").
using ReadImageFn = bool (*)(const char* path,
                             int max_side,
                             int* width,
                             int* height,
                             std::vector<float>* rgb,
                             std::string* error);

/// The module's file name, the names of its ReadImageFn and of its ABI
/// function, and the ABI (raised whenever ReadImageFn changes).
inline constexpr const char* kImageModuleName = "libtgpt_image_oiio.so";
inline constexpr const char* kReadImageSymbol = "TgptReadLinearRgb";
inline constexpr const char* kImageModuleAbiSymbol = "TgptImageModuleAbi";
inline constexpr int kImageModuleAbi = 1;
using ImageModuleAbiFn = int (*)();

namespace internal {
/// Where the binary `exe` (/proc/self/exe, symlinks resolved) looks for the
/// module, in order, each folder once: its own folder; for a binary in a
/// folder named as the install's bindir (`bin`), the install layout's
/// <bindir>/../<libdir>/tgpt (where `cmake --install` puts it); for a
/// binary inside the build tree `build_root`, the folder the module was
/// built into, `built_into` (both resolved as exe is). So a copy in /tmp/x
/// looks in /tmp/x alone, and an installed tgpt in <prefix>/bin and
/// <prefix>/<libdir>/tgpt.
std::vector<std::filesystem::path> ImageModuleFolders(const std::filesystem::path& exe,
                                                      const std::filesystem::path& build_root,
                                                      const std::filesystem::path& built_into);
/// Loads the module from the first of `folders` that holds one (dlopen,
/// RTLD_LOCAL): its ReadImageFn, or nullptr with *error set to one line.
/// ReadLinearRgb calls it once, with ImageModuleFolders of the running
/// binary.
ReadImageFn LoadImageModuleFrom(const std::vector<std::filesystem::path>& folders,
                                std::string* error);
}  // namespace internal

}  // namespace tgpt

/// The module's exports (render/image_file_oiio.cpp).
extern "C" __attribute__((visibility("default"))) bool TgptReadLinearRgb(const char* path,
                                                                         int max_side,
                                                                         int* width,
                                                                         int* height,
                                                                         std::vector<float>* rgb,
                                                                         std::string* error);
extern "C" __attribute__((visibility("default"))) int TgptImageModuleAbi();
