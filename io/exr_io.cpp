#include "io/exr_io.h"

#include <ImfChannelList.h>
#include <ImfDoubleAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <ImfMatrixAttribute.h>
#include <ImfOutputFile.h>
#include <ImfStringAttribute.h>
#include <ImfThreading.h>
#include <oneapi/tbb/task_arena.h>
#include <openexr.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>

#include "io/atomic_file.h"

namespace tgpt {
namespace {

namespace fs = std::filesystem;

// Attribute names of docs/format.md.
constexpr const char* kAttrFormatVersion = "tgpt:formatVersion";
constexpr const char* kAttrFrame = "tgpt:frame";
constexpr const char* kAttrSpp = "tgpt:spp";
constexpr const char* kAttrAuxSpp = "tgpt:auxSpp";
constexpr const char* kAttrSeed = "tgpt:seed";
constexpr const char* kAttrScene = "tgpt:scene";
constexpr const char* kAttrMode = "tgpt:mode";
constexpr const char* kAttrWorldToCamera = "worldToCamera";
constexpr const char* kAttrWorldToNdc = "worldToNDC";
constexpr const char* kAttrMotionConvention = "tgpt:motionConvention";
constexpr const char* kAttrReconstruction = "tgpt:reconstruction";
constexpr const char* kAttrWindow = "tgpt:window";
constexpr const char* kAttrInputs = "tgpt:inputs";
constexpr const char* kAttrGradients = "tgpt:gradients";
constexpr const char* kAttrPrimal = "tgpt:primal";
constexpr const char* kAttrDtMotion = "tgpt:dtMotion";

// The typed integer and string attributes, each with the FrameMetadata field
// it is read into and written from (TakeAttribute, InsertMetadata).
template <typename T>
struct Field {
  const char* name;
  std::optional<T> FrameMetadata::*field;
};
constexpr Field<int> kIntFields[] = {
    {kAttrFormatVersion, &FrameMetadata::format_version},
    {kAttrFrame, &FrameMetadata::frame},
    {kAttrSpp, &FrameMetadata::spp},
    {kAttrAuxSpp, &FrameMetadata::aux_spp},
    {kAttrSeed, &FrameMetadata::seed},
    {kAttrWindow, &FrameMetadata::window},
};
constexpr Field<std::string> kStringFields[] = {
    {kAttrScene, &FrameMetadata::scene},
    {kAttrMode, &FrameMetadata::mode},
    {kAttrMotionConvention, &FrameMetadata::motion_convention},
    {kAttrReconstruction, &FrameMetadata::reconstruction},
    {kAttrInputs, &FrameMetadata::inputs},
    {kAttrGradients, &FrameMetadata::gradients},
    {kAttrPrimal, &FrameMetadata::primal},
    {kAttrDtMotion, &FrameMetadata::dt_motion},
};

const char* CompressionName(exr_compression_t c) {
  switch (c) {
    case EXR_COMPRESSION_NONE:
      return "none";
    case EXR_COMPRESSION_RLE:
      return "rle";
    case EXR_COMPRESSION_ZIPS:
      return "zips";
    case EXR_COMPRESSION_ZIP:
      return "zip";
    case EXR_COMPRESSION_PIZ:
      return "piz";
    case EXR_COMPRESSION_PXR24:
      return "pxr24";
    case EXR_COMPRESSION_B44:
      return "b44";
    case EXR_COMPRESSION_B44A:
      return "b44a";
    case EXR_COMPRESSION_DWAA:
      return "dwaa";
    case EXR_COMPRESSION_DWAB:
      return "dwab";
    default:
      return "unknown";
  }
}

// Collects the core library's last error message instead of printing it.
struct CoreErrors {
  std::string last;
};

void CoreErrorHandler(exr_const_context_t ctxt, exr_result_t, const char* msg) {
  void* user = nullptr;
  if (exr_get_user_data(ctxt, &user) == EXR_ERR_SUCCESS && user != nullptr && msg != nullptr) {
    static_cast<CoreErrors*>(user)->last = msg;
  }
}

// Owns an OpenEXRCore read context.
class CoreContext {
 public:
  ~CoreContext() {
    if (ctxt_ != nullptr) exr_finish(&ctxt_);
  }
  exr_context_t* get() { return &ctxt_; }
  exr_context_t ctxt() const { return ctxt_; }

 private:
  exr_context_t ctxt_ = nullptr;
};

std::string Printable(const exr_attribute_t& a) {
  switch (a.type) {
    case EXR_ATTR_INT:
      return fmt::format("{}", a.i);
    case EXR_ATTR_FLOAT:
      return fmt::format("{}", a.f);
    case EXR_ATTR_DOUBLE:
      return fmt::format("{}", a.d);
    case EXR_ATTR_STRING:
      return a.string != nullptr && a.string->str != nullptr
                 ? std::string(a.string->str, size_t(std::max(0, a.string->length)))
                 : std::string();
    case EXR_ATTR_V2I:
      return fmt::format("({}, {})", a.v2i->x, a.v2i->y);
    case EXR_ATTR_V2F:
      return fmt::format("({}, {})", a.v2f->x, a.v2f->y);
    case EXR_ATTR_V3F:
      return fmt::format("({}, {}, {})", a.v3f->x, a.v3f->y, a.v3f->z);
    case EXR_ATTR_BOX2I:
      return fmt::format(
          "({}, {}) - ({}, {})", a.box2i->min.x, a.box2i->min.y, a.box2i->max.x, a.box2i->max.y);
    case EXR_ATTR_COMPRESSION:
      return CompressionName(exr_compression_t(a.uc));
    case EXR_ATTR_LINEORDER:
      return fmt::format("{}", int(a.uc));
    case EXR_ATTR_M44F: {
      std::string s;
      for (int i = 0; i < 16; ++i) s += fmt::format("{}{}", i ? " " : "", a.m44f->m[i]);
      return s;
    }
    case EXR_ATTR_M44D: {
      std::string s;
      for (int i = 0; i < 16; ++i) s += fmt::format("{}{}", i ? " " : "", a.m44d->m[i]);
      return s;
    }
    case EXR_ATTR_CHLIST:
      return fmt::format("{} channels", a.chlist->num_channels);
    default:
      return fmt::format("<{}>", a.type_name != nullptr ? a.type_name : "unknown");
  }
}

// Stores one attribute in the typed metadata, or as printable text.
void TakeAttribute(const exr_attribute_t& a, FrameHeader* header) {
  const std::string name = a.name != nullptr ? a.name : "";
  FrameMetadata& m = header->metadata;
  auto as_matrix = [&](std::optional<std::array<float, 16>>* out) {
    if (a.type == EXR_ATTR_M44F) {
      std::array<float, 16> v;
      for (int i = 0; i < 16; ++i) v[i] = a.m44f->m[i];
      *out = v;
      return true;
    }
    if (a.type == EXR_ATTR_M44D) {
      std::array<float, 16> v;
      for (int i = 0; i < 16; ++i) v[i] = float(a.m44d->m[i]);
      *out = v;
      return true;
    }
    return false;
  };
  bool typed = false;
  if (a.type == EXR_ATTR_INT) {
    for (const Field<int>& f : kIntFields) {
      if (name != f.name) continue;
      m.*f.field = a.i;
      typed = true;
      break;
    }
  } else if (a.type == EXR_ATTR_STRING) {
    for (const Field<std::string>& f : kStringFields) {
      if (name != f.name) continue;
      m.*f.field = Printable(a);
      typed = true;
      break;
    }
  } else if (name == kAttrWorldToCamera) {
    typed = as_matrix(&m.world_to_camera);
  } else if (name == kAttrWorldToNdc) {
    typed = as_matrix(&m.world_to_ndc);
  }
  // The structural attributes are reported through FrameHeader's own fields.
  static const std::vector<std::string> structural = {"channels", "compression", "dataWindow"};
  if (!typed && std::find(structural.begin(), structural.end(), name) == structural.end()) {
    header->other_attributes[name] = Printable(a);
  }
}

Status CheckMagic(const std::string& path, int64_t* file_bytes) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return Errorf("{}: no such file", path);
  if (!fs::is_regular_file(path, ec)) return Errorf("{}: not a regular file", path);
  *file_bytes = int64_t(fs::file_size(path, ec));
  if (ec) return Errorf("{}: cannot read the file size: {}", path, ec.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) return Errorf("{}: cannot open the file for reading", path);
  unsigned char magic[4] = {0, 0, 0, 0};
  in.read(reinterpret_cast<char*>(magic), 4);
  if (in.gcount() < 4) return Errorf("{}: not an OpenEXR file (only {} bytes)", path, *file_bytes);
  // OpenEXR's magic number 20000630, little-endian.
  if (magic[0] != 0x76 || magic[1] != 0x2f || magic[2] != 0x31 || magic[3] != 0x01) {
    return Errorf("{}: not an OpenEXR file (bad magic number)", path);
  }
  return Status::Ok();
}

}  // namespace

bool FrameHeader::HasChannel(std::string_view name) const {
  return std::find(channels.begin(), channels.end(), name) != channels.end();
}

bool FrameHeader::HasLayer(Layer layer) const {
  for (std::string_view c : LayerChannels(layer)) {
    if (!HasChannel(c)) return false;
  }
  return true;
}

std::vector<Layer> FrameHeader::Layers() const {
  std::vector<Layer> layers;
  for (Layer layer : AllLayers()) {
    if (HasLayer(layer)) layers.push_back(layer);
  }
  return layers;
}

namespace {

// ReadFrameHeader's checks of an opened header, called in this order; each
// error names `path`.

// The image: one part, not deep, a data window within the limits (its
// size out).
Status CheckImagePart(const std::string& path,
                      exr_context_t ctxt,
                      const ReadLimits& limits,
                      int64_t* width,
                      int64_t* height) {
  int parts = 0;
  if (exr_get_count(ctxt, &parts) != EXR_ERR_SUCCESS || parts < 1) {
    return Errorf("{}: damaged OpenEXR header: no image part", path);
  }
  if (parts != 1)
    return Errorf("{}: multi-part OpenEXR ({} parts); tgpt frames are single-part", path, parts);
  exr_storage_t storage;
  if (exr_get_storage(ctxt, 0, &storage) != EXR_ERR_SUCCESS) {
    return Errorf("{}: damaged OpenEXR header: no storage type", path);
  }
  if (storage == EXR_STORAGE_DEEP_SCANLINE || storage == EXR_STORAGE_DEEP_TILED) {
    return Errorf("{}: deep OpenEXR images are not supported", path);
  }
  exr_attr_box2i_t dw;
  if (exr_get_data_window(ctxt, 0, &dw) != EXR_ERR_SUCCESS) {
    return Errorf("{}: damaged OpenEXR header: no data window", path);
  }
  *width = int64_t(dw.max.x) - dw.min.x + 1;
  *height = int64_t(dw.max.y) - dw.min.y + 1;
  if (*width < 1 || *height < 1 || *width > limits.max_dimension ||
      *height > limits.max_dimension) {
    return Errorf("{}: unsupported data window {}x{}", path, *width, *height);
  }
  return Status::Ok();
}

// The channel list: full-resolution channels, their names (sorted) into
// header->channels (empty before: one name per channel), decoded within
// the read limit; *raw_bytes is what their pixels take in the file's own
// types, uncompressed.
Status ReadChannelList(const std::string& path,
                       exr_context_t ctxt,
                       int64_t width,
                       int64_t height,
                       const ReadLimits& limits,
                       FrameHeader* header,
                       int64_t* raw_bytes) {
  const exr_attr_chlist_t* chlist = nullptr;
  if (exr_get_channels(ctxt, 0, &chlist) != EXR_ERR_SUCCESS || chlist == nullptr ||
      chlist->num_channels < 1) {
    return Errorf("{}: damaged OpenEXR header: no channels", path);
  }
  *raw_bytes = 0;
  for (int i = 0; i < chlist->num_channels; ++i) {
    const exr_attr_chlist_entry_t& c = chlist->entries[i];
    if (c.x_sampling != 1 || c.y_sampling != 1) {
      return Errorf(
          "{}: channel '{}' is subsampled; tgpt needs full-resolution channels", path, c.name.str);
    }
    *raw_bytes += width * height * (c.pixel_type == EXR_PIXEL_HALF ? 2 : 4);
    header->channels.emplace_back(c.name.str, size_t(std::max(0, c.name.length)));
  }
  std::sort(header->channels.begin(), header->channels.end());
  const int64_t decoded_bytes = width * height * chlist->num_channels * int64_t(sizeof(float));
  if (decoded_bytes > limits.max_decoded_bytes) {
    return Errorf("{}: image of {}x{} with {} channels exceeds the {} GiB read limit",
                  path,
                  width,
                  height,
                  chlist->num_channels,
                  limits.max_decoded_bytes >> 30);
  }
  return Status::Ok();
}

// The compression (into header->compression), and a file large enough for
// the pixels the header claims and for its chunk offset table. Needs
// header->file_bytes (CheckMagic), header->channels (ReadChannelList), and
// the size and raw_bytes from the checks before it.
Status CheckPayloadFits(const std::string& path,
                        exr_context_t ctxt,
                        int64_t width,
                        int64_t height,
                        int64_t raw_bytes,
                        const ReadLimits& limits,
                        FrameHeader* header) {
  exr_compression_t compression;
  if (exr_get_compression(ctxt, 0, &compression) != EXR_ERR_SUCCESS) {
    return Errorf("{}: damaged OpenEXR header: no compression", path);
  }
  header->compression = CompressionName(compression);
  // A header that claims far more pixels than the file can hold is damaged
  // (or hostile); reject it before the decoder allocates for the claim.
  const double ratio = compression == EXR_COMPRESSION_NONE ? 1.0 : limits.max_compression_ratio;
  if (double(raw_bytes) > double(header->file_bytes) * ratio + double(limits.ratio_slack_bytes)) {
    return Errorf(
        "{}: truncated or damaged: the header claims {}x{} pixels in {} channels, "
        "more than {} bytes can hold",
        path,
        width,
        height,
        header->channels.size(),
        header->file_bytes);
  }
  int32_t chunks = 0;
  if (exr_get_chunk_count(ctxt, 0, &chunks) != EXR_ERR_SUCCESS || chunks < 1 ||
      int64_t(chunks) * 8 > header->file_bytes) {
    return Errorf("{}: truncated or damaged: the chunk offset table does not fit in the file",
                  path);
  }
  return Status::Ok();
}

}  // namespace

Status ReadFrameHeader(const std::string& path, FrameHeader* header, const ReadLimits& limits) {
  *header = FrameHeader();
  TGPT_RETURN_IF_ERROR(CheckMagic(path, &header->file_bytes));

  // Parse the header with the core library, which validates each attribute
  // against the file size and our dimension limits without big allocations.
  CoreErrors errors;
  exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
  init.error_handler_fn = &CoreErrorHandler;
  init.user_data = &errors;
  init.max_image_width = limits.max_dimension;
  init.max_image_height = limits.max_dimension;
  init.max_tile_width = limits.max_dimension;
  init.max_tile_height = limits.max_dimension;
  CoreContext context;
  if (exr_start_read(context.get(), path.c_str(), &init) != EXR_ERR_SUCCESS) {
    return Errorf(
        "{}: damaged OpenEXR header: {}", path, errors.last.empty() ? "unreadable" : errors.last);
  }
  exr_context_t ctxt = context.ctxt();
  int64_t width = 0, height = 0, raw_bytes = 0;
  TGPT_RETURN_IF_ERROR(CheckImagePart(path, ctxt, limits, &width, &height));
  TGPT_RETURN_IF_ERROR(ReadChannelList(path, ctxt, width, height, limits, header, &raw_bytes));
  TGPT_RETURN_IF_ERROR(CheckPayloadFits(path, ctxt, width, height, raw_bytes, limits, header));
  header->width = int(width);
  header->height = int(height);

  int32_t attribute_count = 0;
  if (exr_get_attribute_count(ctxt, 0, &attribute_count) != EXR_ERR_SUCCESS) {
    return Errorf("{}: damaged OpenEXR header: attributes", path);
  }
  for (int32_t i = 0; i < attribute_count; ++i) {
    const exr_attribute_t* attribute = nullptr;
    if (exr_get_attribute_by_index(ctxt, 0, EXR_ATTR_LIST_SORTED_ORDER, i, &attribute) ==
            EXR_ERR_SUCCESS &&
        attribute != nullptr) {
      TakeAttribute(*attribute, header);
    }
  }
  return Status::Ok();
}

Status ReadFrame(const std::string& path,
                 FrameBuffers* frame,
                 const std::vector<std::string>& channels,
                 const ReadLimits& limits) {
  FrameHeader header;
  TGPT_RETURN_IF_ERROR(ReadFrameHeader(path, &header, limits));
  std::vector<std::string> wanted = channels.empty() ? header.channels : channels;
  for (const std::string& c : wanted) {
    if (!header.HasChannel(c)) return Errorf("{}: missing channel '{}'", path, c);
  }
  FrameBuffers result(header.width, header.height);
  result.metadata() = header.metadata;
  result.other_attributes() = header.other_attributes;
  try {
    Imf::InputFile file(path.c_str());
    const Imath::Box2i dw = file.header().dataWindow();
    Imf::FrameBuffer fb;
    for (const std::string& c : wanted) {
      std::span<float> plane = result.AddChannel(c);
      fb.insert(
          c,
          Imf::Slice::Make(
              Imf::FLOAT, plane.data(), dw, sizeof(float), size_t(header.width) * sizeof(float)));
    }
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
  } catch (const std::bad_alloc&) {
    return Errorf("{}: damaged OpenEXR file: out of memory while decoding", path);
  } catch (const std::exception& e) {
    const std::string what = FirstLine(e.what());
    return Errorf("{}: truncated or damaged OpenEXR file: {}", path, what);
  }
  *frame = std::move(result);
  return Status::Ok();
}

namespace {

// The header attributes of `m` (docs/format.md), into an output header; the
// format version and the motion convention always, the rest where set.
void InsertMetadata(const FrameMetadata& m, Imf::Header* out) {
  Imf::Header& header = *out;
  for (const Field<int>& f : kIntFields) {
    if (const std::optional<int>& v = m.*f.field) header.insert(f.name, Imf::IntAttribute(*v));
  }
  for (const Field<std::string>& f : kStringFields) {
    if (const std::optional<std::string>& v = m.*f.field) {
      header.insert(f.name, Imf::StringAttribute(*v));
    }
  }
  if (!m.format_version) {
    header.insert(kAttrFormatVersion, Imf::IntAttribute(FrameMetadata::kCurrentFormatVersion));
  }
  if (!m.motion_convention) {
    header.insert(kAttrMotionConvention, Imf::StringAttribute(std::string(kMotionConvention)));
  }
  auto matrix = [](const std::array<float, 16>& v) {
    return Imf::M44fAttribute(Imath::M44f(v[0],
                                          v[1],
                                          v[2],
                                          v[3],
                                          v[4],
                                          v[5],
                                          v[6],
                                          v[7],
                                          v[8],
                                          v[9],
                                          v[10],
                                          v[11],
                                          v[12],
                                          v[13],
                                          v[14],
                                          v[15]));
  };
  if (m.world_to_camera) header.insert(kAttrWorldToCamera, matrix(*m.world_to_camera));
  if (m.world_to_ndc) header.insert(kAttrWorldToNdc, matrix(*m.world_to_ndc));
}

}  // namespace

Status CheckFrameName(const std::string& path) {
  return CheckOutputExtension(path, {".exr"}, "OpenEXR");
}

Status WriteFrame(const std::string& path, const FrameBuffers& frame) {
  TGPT_RETURN_IF_ERROR(CheckFrameName(path));
  if (frame.width() < 1 || frame.height() < 1) {
    return Errorf("{}: cannot write an empty {}x{} frame", path, frame.width(), frame.height());
  }
  const std::vector<std::string> names = frame.ChannelNames();
  if (names.empty()) return Errorf("{}: cannot write a frame with no channels", path);

  TGPT_RETURN_IF_ERROR(CheckOutputFolder(path));
  AtomicFile file(path);
  try {
    Imf::Header header(frame.width(), frame.height());
    header.compression() = Imf::ZIP_COMPRESSION;
    for (const std::string& name : names) header.channels().insert(name, Imf::Channel(Imf::FLOAT));
    InsertMetadata(frame.metadata(), &header);

    Imf::FrameBuffer fb;
    for (const std::string& name : names) {
      // OpenEXR's Slice takes a non-const pointer even for writing.
      float* plane = const_cast<float*>(frame.Channel(name).data());
      fb.insert(name,
                Imf::Slice(Imf::FLOAT,
                           reinterpret_cast<char*>(plane),
                           sizeof(float),
                           size_t(frame.width()) * sizeof(float)));
    }
    {
      Imf::OutputFile out(file.temp_path().c_str(), header);
      out.setFrameBuffer(fb);
      out.writePixels(frame.height());
    }
  } catch (const std::exception& e) {
    const std::string what = FirstLine(e.what());
    return Errorf("{}: cannot write: {}", path, what);
  }
  return file.Commit();
}

void SetExrThreads(int threads) {
  Imf::setGlobalThreadCount(threads > 0 ? threads
                                        : std::max(1, tbb::this_task_arena::max_concurrency()));
}

}  // namespace tgpt
