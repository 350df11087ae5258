#include "render/texture.h"

#include <dlfcn.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iterator>
#include <mutex>

#include "render/image_file.h"

namespace tgpt {
namespace {

// The image reader module, loaded once (render/image_file.h), from the
// folders internal::ImageModuleFolders gives for the running binary and
// this build; nullptr with *error set when it cannot be loaded.
ReadImageFn LoadImageModule(std::string* error) {
  static std::once_flag once;
  static ReadImageFn read = nullptr;
  static std::string failure;
  std::call_once(once, [] {
    std::error_code ec;
    const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (ec) {
      failure = fmt::format(
          "cannot find the running binary (/proc/self/exe: {}), so not the "
          "image reader beside it",
          ec.message());
      return;
    }
    read = internal::LoadImageModuleFrom(
        internal::ImageModuleFolders(exe, TGPT_BUILD_ROOT, TGPT_IMAGE_MODULE_DIR), &failure);
  });
  if (!read) *error = failure;
  return read;
}

// Whether path lies inside folder (both absolute and normal).
bool IsWithin(const std::filesystem::path& path, const std::filesystem::path& folder) {
  const auto [f, p] = std::mismatch(folder.begin(), folder.end(), path.begin(), path.end());
  return f == folder.end() || (f->empty() && std::next(f) == folder.end());
}

// The folder with its symlinks resolved (as /proc/self/exe has them), or
// as given where it does not exist.
std::filesystem::path Resolved(const std::filesystem::path& folder) {
  std::error_code ec;
  const auto resolved = std::filesystem::weakly_canonical(folder, ec);
  return ec ? folder.lexically_normal() : resolved;
}

// f mod n, in [0, n), for f an integer-valued double (a floored texel
// coordinate). For f in [-n, 2n), where nearly every lookup falls, without
// a division: fmod and two integer remainders cost about as much as the
// rest of a bilinear lookup. Elsewhere fmod keeps the int conversion in
// range for any finite f; an infinite f (a finite uv times a side can
// overflow only past the scene's validated ranges) reads texel 0.
int WrapFloor(double f, int n) {
  if (f >= 0 && f < n) return int(f);
  if (f >= -n && f < 0) return int(f) + n;
  if (f >= n && f < 2.0 * n) return int(f) - n;
  if (!std::isfinite(f)) return 0;
  const int i = int(std::fmod(f, double(n)));  // in (-n, n)
  return i < 0 ? i + n : i;
}

}  // namespace

namespace internal {

std::vector<std::filesystem::path> ImageModuleFolders(const std::filesystem::path& exe,
                                                      const std::filesystem::path& build_root,
                                                      const std::filesystem::path& built_into) {
  const std::filesystem::path folder = exe.parent_path();
  std::vector<std::filesystem::path> folders = {folder};
  auto add = [&](const std::filesystem::path& f) {
    if (std::find(folders.begin(), folders.end(), f) == folders.end()) folders.push_back(f);
  };
  // The install layout, only for a binary in a folder named as the
  // install's bindir is (`bin`): a tgpt copied to /tmp/x must not load
  // /tmp/lib/tgpt/..., which another user may have put there.
  if (folder.filename() == TGPT_INSTALL_BINDIR_NAME) {
    add((folder / TGPT_IMAGE_MODULE_FROM_BIN).lexically_normal());
  }
  // The build tree, only for a binary inside it (tgpt and the tests there).
  if (IsWithin(exe.lexically_normal(), Resolved(build_root))) add(Resolved(built_into));
  return folders;
}

ReadImageFn LoadImageModuleFrom(const std::vector<std::filesystem::path>& folders,
                                std::string* error) {
  for (const auto& folder : folders) {
    const std::string path = (folder / kImageModuleName).string();
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) continue;
    void* module = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!module) {
      *error = fmt::format("cannot load {}: {}", path, FirstLine(dlerror()));
      return nullptr;
    }
    const auto abi = reinterpret_cast<ImageModuleAbiFn>(dlsym(module, kImageModuleAbiSymbol));
    const auto read = reinterpret_cast<ReadImageFn>(dlsym(module, kReadImageSymbol));
    if (!abi || !read || abi() != kImageModuleAbi) {
      *error = fmt::format(
          "{} is not this tgpt's image reader (ABI {} expected)", path, kImageModuleAbi);
      return nullptr;
    }
    return read;
  }
  std::string looked;
  for (const auto& folder : folders) {
    if (!looked.empty()) looked += ", ";
    looked += folder.string();
  }
  *error =
      fmt::format("the image reader {} is not installed (looked in {})", kImageModuleName, looked);
  return nullptr;
}

}  // namespace internal

Status Texture::FromPixels(int width,
                           int height,
                           std::vector<float> rgb,
                           std::shared_ptr<const Texture>* out) {
  if (width < 1 || height < 1 || width > kMaxTextureSide || height > kMaxTextureSide) {
    return Errorf("{}x{} texels: each side must be in 1..{}", width, height, kMaxTextureSide);
  }
  if (rgb.size() != size_t(width) * size_t(height) * 3) {
    return Errorf("{} values for {}x{} RGB texels", rgb.size(), width, height);
  }
  for (float v : rgb) {
    if (!std::isfinite(v) || v < 0 || v > 1) {
      return Errorf("a texel value {} is not in [0, 1] (an albedo)", v);
    }
  }
  std::shared_ptr<Texture> t(new Texture());
  t->levels_.push_back({width, height, std::move(rgb)});
  // Box-filtered 2x2 levels while each side halves exactly (or is 1), so
  // that every level covers [0, 1) as the first does; then, if that did
  // not reach 1x1 (a side not a power of two), the exact mean as the top.
  auto halves = [](int side) { return side == 1 || side % 2 == 0; };
  while ((t->levels_.back().width > 1 || t->levels_.back().height > 1) &&
         halves(t->levels_.back().width) && halves(t->levels_.back().height)) {
    const Level& fine = t->levels_.back();
    Level coarse{std::max(1, (fine.width + 1) / 2), std::max(1, (fine.height + 1) / 2), {}};
    coarse.rgb.resize(size_t(coarse.width) * coarse.height * 3);
    for (int y = 0; y < coarse.height; ++y) {
      for (int x = 0; x < coarse.width; ++x) {
        const int x0 = std::min(2 * x, fine.width - 1), x1 = std::min(2 * x + 1, fine.width - 1);
        const int y0 = std::min(2 * y, fine.height - 1), y1 = std::min(2 * y + 1, fine.height - 1);
        for (int c = 0; c < 3; ++c) {
          auto at = [&](int xx, int yy) {
            return fine.rgb[(size_t(yy) * fine.width + xx) * 3 + c];
          };
          coarse.rgb[(size_t(y) * coarse.width + x) * 3 + c] =
              0.25f * (at(x0, y0) + at(x1, y0) + at(x0, y1) + at(x1, y1));
        }
      }
    }
    t->levels_.push_back(std::move(coarse));
  }
  if (t->levels_.back().width > 1 || t->levels_.back().height > 1) {
    const Level& last = t->levels_.back();
    double mean[3] = {0, 0, 0};
    for (size_t i = 0; i < last.rgb.size(); ++i) mean[i % 3] += last.rgb[i];
    const double texels = double(last.width) * last.height;
    t->levels_.push_back(
        {1, 1, {float(mean[0] / texels), float(mean[1] / texels), float(mean[2] / texels)}});
  }
  *out = std::move(t);
  return Status::Ok();
}

Status ReadLinearRgb(const std::string& path,
                     const char* what,
                     int max_side,
                     int* width,
                     int* height,
                     std::vector<float>* rgb) {
  std::string error;
  const ReadImageFn read = LoadImageModule(&error);
  if (!read) return Errorf("{} '{}': cannot read it ({})", what, path, error);
  if (!read(path.c_str(), max_side, width, height, rgb, &error)) {
    return Errorf("{} '{}': {}", what, path, error);
  }
  return Status::Ok();
}

Status Texture::Load(const std::string& path, std::shared_ptr<const Texture>* out) {
  int width = 0, height = 0;
  std::vector<float> rgb;
  if (Status s = ReadLinearRgb(path, "texture", kMaxTextureSide, &width, &height, &rgb); !s.ok()) {
    return s;
  }
  if (Status s = FromPixels(width, height, std::move(rgb), out); !s.ok()) {
    return Errorf("texture '{}': {}", path, s.message());
  }
  return Status::Ok();
}

Vec3 Texture::Bilinear(const Level& level, double u, double v) const {
  const double x = u * level.width - 0.5, y = v * level.height - 0.5;
  // floor of a finite uv far outside [0, 1) stays exact enough in double.
  const double fx = std::floor(x), fy = std::floor(y);
  const double tx = x - fx, ty = y - fy;
  const int x0 = WrapFloor(fx, level.width), y0 = WrapFloor(fy, level.height);
  const int x1 = x0 + 1 < level.width ? x0 + 1 : 0, y1 = y0 + 1 < level.height ? y0 + 1 : 0;
  auto at = [&](int xx, int yy) {
    const float* p = &level.rgb[(size_t(yy) * level.width + xx) * 3];
    return Vec3(p[0], p[1], p[2]);
  };
  return (at(x0, y0) * (1 - tx) + at(x1, y0) * tx) * (1 - ty) +
         (at(x0, y1) * (1 - tx) + at(x1, y1) * tx) * ty;
}

Vec3 Texture::Lookup(double u, double v, double width) const {
  if (!std::isfinite(u) || !std::isfinite(v)) return Bilinear(levels_.back(), 0, 0);
  const double texels = width * std::max(levels_[0].width, levels_[0].height);
  const double l = texels > 1 ? std::log2(texels) : 0.0;
  const int top = int(levels_.size()) - 1;
  if (!(l < top)) return Bilinear(levels_[size_t(top)], u, v);
  const int k = int(l);
  const double t = l - k;
  const Vec3 fine = Bilinear(levels_[size_t(k)], u, v);
  return t > 0 ? fine * (1 - t) + Bilinear(levels_[size_t(k) + 1], u, v) * t : fine;
}

}  // namespace tgpt
