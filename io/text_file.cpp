#include "io/text_file.h"

#include <filesystem>
#include <fstream>
#include <iterator>

namespace tgpt {

Status ReadTextFile(const std::string& path, std::string_view what, std::string* text) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (ec || !fs::exists(status)) return Errorf("{}: cannot open {}", path, what);
  if (!fs::is_regular_file(status)) return Errorf("{}: not a regular file", path);
  std::ifstream in(path, std::ios::binary);
  if (!in) return Errorf("{}: cannot open {}", path, what);
  try {
    text->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  } catch (const std::exception& e) {
    return Errorf("{}: cannot read {} ({})", path, what, e.what());
  }
  if (in.bad()) return Errorf("{}: cannot read {}", path, what);
  return Status::Ok();
}

}  // namespace tgpt
