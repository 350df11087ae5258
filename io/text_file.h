// Reading a small text input whole (a scene file, a layer map), with
// one-line errors that name the file.
//
// Why not a bare std::ifstream: a folder opens as a stream on Linux and its
// first read throws from the stream buffer ("basic_filebuf::underflow"), an
// error that names no file, and a FIFO given by mistake blocks the reader.
#pragma once

#include <string>
#include <string_view>

#include "io/status.h"

namespace tgpt {

/// Reads the file at `path` into *text. `what` names it in errors ("the
/// scene file"): "PATH: cannot open WHAT" when it is missing or unreadable,
/// "PATH: not a regular file" for a folder, a FIFO or a device, and "PATH:
/// cannot read WHAT (REASON)" when a read fails.
Status ReadTextFile(const std::string& path, std::string_view what, std::string* text);

}  // namespace tgpt
