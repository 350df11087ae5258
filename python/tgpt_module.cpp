// The `tgpt` Python module (pybind11): frames as dicts of numpy arrays, the
// reconstruction with the CLI's solvers, options and summaries, and metrics.
//
//   frame = tgpt.read_frame("f.0001.exr")            # {"R": (H, W) float32, ...}
//   tgpt.write_frame("g.0001.exr", frame, tgpt.read_metadata("f.0001.exr"))
//   summary = tgpt.reconstruct("in.####.exr", "out.####.exr", solver="cg", temporal=True)
//   out, summary = tgpt.solve([frame0, frame1], solver="irls", temporal=True)
//   tgpt.metrics(reference, test)                    # {"relMSE": ..., "MSE": ..., "SSIM": ...}
//
// Every function that can fail on input raises tgpt.Error with the CLI's
// message (one line naming the file or option). Solves release the GIL.
// Summaries are the objects of the CLI's --json (reconstruct/report.h),
// converted to Python dicts (NaN stays a float).
//
// Paths are what os.fspath gives (str, bytes or os.PathLike), taken to the
// byte as os.fsencode makes them. Text from files (channel names,
// attributes, paths in summaries) that is not UTF-8 comes back as
// os.fsdecode makes it (surrogateescape), and goes back in unchanged. A NUL
// in a path or a name is refused: C would cut the string there.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "io/atomic_file.h"
#include "io/exr_io.h"
#include "io/layer_map.h"
#include "io/sequence.h"
#include "io/stopwatch.h"
#include "io/validate.h"
#include "metrics/metrics.h"
#include "reconstruct/report.h"
#include "reconstruct/sequence_reconstructor.h"

namespace py = pybind11;

namespace tgpt {
namespace {

// The Python exception every error becomes (registered in the module).
PyObject* g_error = nullptr;

struct PyError {
  std::string message;
};

void ThrowIfError(const Status& status) {
  if (!status.ok()) throw PyError{status.message()};
}

// C++ text as a str: UTF-8, with the bytes that are not decoded as
// os.fsdecode does.
py::str Text(std::string_view s) {
  PyObject* o = PyUnicode_DecodeUTF8(s.data(), Py_ssize_t(s.size()), "surrogateescape");
  if (!o) throw py::error_already_set();
  return py::reinterpret_steal<py::str>(o);
}

std::string TypeName(py::handle value) {
  return py::cast<std::string>(py::str(py::type::of(value).attr("__name__")));
}

PyError CannotUse(py::handle value, const std::string& what) {
  return PyError{fmt::format("{}: cannot use a {} here", what, TypeName(value))};
}

// A str or bytes as C++ text (a str as os.fsencode encodes it).
std::string TextArg(py::handle value, const std::string& what) {
  std::string s;
  if (PyUnicode_Check(value.ptr())) {
    PyObject* b = PyUnicode_AsEncodedString(value.ptr(), "utf-8", "surrogateescape");
    if (!b) {
      PyErr_Clear();  // a surrogate that no undecodable byte escapes
      throw PyError{fmt::format("{}: cannot be encoded as UTF-8", what)};
    }
    s = std::string(py::reinterpret_steal<py::bytes>(b));
  } else if (PyBytes_Check(value.ptr())) {
    s = std::string(py::reinterpret_borrow<py::bytes>(value));
  } else {
    throw CannotUse(value, what);
  }
  if (s.find('\0') != std::string::npos) {
    throw PyError{fmt::format("{}: contains a NUL byte", what)};
  }
  return s;
}

// A path: str, bytes or os.PathLike (os.fspath), as C++ text.
std::string PathArg(py::handle value, const std::string& what) {
  py::object path;
  try {
    path = py::module_::import("os").attr("fspath")(value);
  } catch (py::error_already_set& e) {
    if (!e.matches(PyExc_TypeError)) throw;  // KeyboardInterrupt, an __fspath__'s own error
    throw CannotUse(value, what);
  }
  return TextArg(path, what);
}

bool IsNumpyBool(py::handle value) {
  return py::isinstance(value, py::module_::import("numpy").attr("bool_"));
}

// Whether `value` is a sequence of things (a list, a tuple, a numpy
// array), and not a text, which Python would iterate letter by letter.
bool IsSequence(py::handle value) {
  return py::isinstance<py::iterable>(value) && !PyUnicode_Check(value.ptr()) &&
         !PyBytes_Check(value.ptr()) && !py::isinstance<py::dict>(value);
}

template <typename T>
struct IsOptional : std::false_type {};
template <typename T>
struct IsOptional<std::optional<T>> : std::true_type {};
template <typename T>
struct IsFloatArray : std::false_type {};
template <size_t N>
struct IsFloatArray<std::array<float, N>> : std::true_type {};

template <typename T>
T Cast(py::handle value, const std::string& what);

// A 4x4 matrix in row order: 16 numbers, 4 rows of 4, or a numpy array of
// ints or floats of shape (16,) or (4, 4). Each number is a Cast<float>, so
// a bool or a complex among them is refused (numpy would make it 1 or drop
// its imaginary part).
template <size_t N>
std::array<float, N> MatrixArg(py::handle value, const std::string& what) {
  constexpr size_t kSide = 4;
  static_assert(N == kSide * kSide);
  std::array<float, N> out;
  if (py::isinstance<py::array>(value)) {
    const auto a = py::reinterpret_borrow<py::array>(value);
    const char kind = a.dtype().kind();
    const bool flat = a.ndim() == 1 && size_t(a.shape(0)) == N;
    const bool square = a.ndim() == 2 && size_t(a.shape(0)) == kSide && size_t(a.shape(1)) == kSide;
    if (!flat && !square) throw PyError{fmt::format("{}: an array of shape (16,) or (4, 4)", what)};
    if (kind != 'i' && kind != 'u' && kind != 'f') {
      throw PyError{
          fmt::format("{}: an array of {}, not of numbers", what, std::string(py::str(a.dtype())))};
    }
    const auto f = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
    std::copy(f.data(), f.data() + N, out.begin());
    return out;
  }
  if (!py::isinstance<py::list>(value) && !py::isinstance<py::tuple>(value)) {
    throw CannotUse(value, what);
  }
  const size_t n = py::len(value);
  if (n == N) {
    for (size_t i = 0; i < N; ++i) {
      out[i] = Cast<float>(value[py::int_(i)], fmt::format("{}[{}]", what, i));
    }
  } else if (n == kSide) {
    for (size_t r = 0; r < kSide; ++r) {
      const py::object row = value[py::int_(r)];
      if (!IsSequence(row) || py::len(row) != kSide) {
        throw PyError{fmt::format("{}[{}]: not a row of {} numbers", what, r, kSide)};
      }
      for (size_t c = 0; c < kSide; ++c) {
        out[r * kSide + c] = Cast<float>(row[py::int_(c)], fmt::format("{}[{}][{}]", what, r, c));
      }
    }
  } else {
    throw PyError{fmt::format("{}: 16 numbers or 4 rows of 4, not {} entries", what, n)};
  }
  return out;
}

// py::cast, with a failure as a tgpt.Error naming `what`. Stricter than
// Python's truth: a flag is True or False (2 and "no" are not flags), a
// number is not True, and a count is an integer (not 5.7 or Decimal("5.7")).
template <typename T>
T Cast(py::handle value, const std::string& what) {
  if constexpr (IsOptional<T>::value) {
    return Cast<typename T::value_type>(value, what);
  } else if constexpr (IsFloatArray<T>::value) {
    return MatrixArg<std::tuple_size_v<T>>(value, what);
  } else if constexpr (std::is_same_v<T, std::string>) {
    return TextArg(value, what);
  } else {
    if constexpr (std::is_arithmetic_v<T>) {
      const bool is_bool = PyBool_Check(value.ptr()) || IsNumpyBool(value);
      if (is_bool != std::is_same_v<T, bool>) throw CannotUse(value, what);
      if (std::is_integral_v<T> && !is_bool && !PyIndex_Check(value.ptr())) {
        throw CannotUse(value, what);
      }
    } else if constexpr (std::is_base_of_v<py::object, T>) {
      // py::dict and py::list convert anything they can iterate: check first.
      if (!py::isinstance<T>(value)) throw CannotUse(value, what);
    }
    try {
      return py::cast<T>(value);
    } catch (const py::cast_error&) {
      // An int too large for the option (pybind11 says only that it failed).
      if (std::is_arithmetic_v<T> && PyIndex_Check(value.ptr())) {
        throw PyError{fmt::format("{}: out of range", what)};
      }
      throw CannotUse(value, what);
    }
  }
}

// A summary as Python objects. Directly rather than through json.loads of
// its text: JSON has no NaN, and its text must be UTF-8.
py::object ToPython(const nlohmann::json& j) {
  using Type = nlohmann::json::value_t;
  switch (j.type()) {
    case Type::boolean:
      return py::bool_(j.get<bool>());
    case Type::number_integer:
      return py::int_(j.get<int64_t>());
    case Type::number_unsigned:
      return py::int_(j.get<uint64_t>());
    case Type::number_float:
      return py::float_(j.get<double>());
    case Type::string:
      return Text(j.get_ref<const std::string&>());
    case Type::array: {
      py::list list;
      for (const nlohmann::json& e : j) list.append(ToPython(e));
      return list;
    }
    case Type::object: {
      py::dict dict;
      for (const auto& [key, value] : j.items()) dict[Text(key)] = ToPython(value);
      return dict;
    }
    default:  // null (and nlohmann's binary and discarded, which no summary holds)
      return py::none();
  }
}

// A frame as a dict of (H, W) float32 arrays, one per channel (copies).
py::dict FrameToDict(const FrameBuffers& frame) {
  py::dict d;
  for (const std::string& name : frame.ChannelNames()) {
    py::array_t<float> a({frame.height(), frame.width()});
    std::span<const float> plane = frame.Channel(name);
    std::copy(plane.begin(), plane.end(), a.mutable_data());
    d[Text(name)] = a;
  }
  return d;
}

// A dict of 2-D arrays (of any float dtype, cast to float32) as a frame.
FrameBuffers DictToFrame(const py::dict& d, const std::string& what) {
  int width = -1, height = -1;
  // What a file may hold (ReadLimits), checked on each array's shape before
  // it is converted (a copy): this also keeps the sides in int.
  const ReadLimits limits;
  int64_t bytes = 0;
  std::vector<std::pair<std::string, py::array_t<float, py::array::c_style | py::array::forcecast>>>
      planes;
  for (auto item : d) {
    const std::string name = Cast<std::string>(item.first, what + ": a channel name");
    const py::array raw = py::array::ensure(item.second);
    if (!raw || raw.ndim() != 2) {
      throw PyError{fmt::format("{}: channel '{}' is not a 2-D array", what, name)};
    }
    if (raw.dtype().kind() == 'c') {
      // float32 would keep the real part alone, silently.
      throw PyError{fmt::format("{}: channel '{}' is complex", what, name)};
    }
    if (raw.dtype().kind() != 'f') {
      // A frame holds float values: 8-bit codes cast to float would be
      // read as radiance 0..255, silently. (A mask is refused too: one rule
      // for every channel, whatever a layer map names it.)
      throw PyError{
          fmt::format("{}: channel '{}' is an array of {}, not of floats (convert it, "
                      "e.g. a.astype(np.float32))",
                      what,
                      name,
                      std::string(py::str(raw.dtype())))};
    }
    if (width < 0) {
      if (raw.shape(0) > limits.max_dimension || raw.shape(1) > limits.max_dimension) {
        throw PyError{fmt::format("{}: channel '{}' is {}x{}; a side may be at most {}",
                                  what,
                                  name,
                                  raw.shape(1),
                                  raw.shape(0),
                                  limits.max_dimension)};
      }
      height = int(raw.shape(0));
      width = int(raw.shape(1));
    } else if (raw.shape(0) != height || raw.shape(1) != width) {
      throw PyError{fmt::format("{}: channel '{}' is {}x{}, the others {}x{}",
                                what,
                                name,
                                raw.shape(1),
                                raw.shape(0),
                                width,
                                height)};
    }
    bytes += int64_t(width) * height * int64_t(sizeof(float));
    if (bytes > limits.max_decoded_bytes) {
      throw PyError{fmt::format("{}: {} channels of {}x{} exceed the {} GiB a frame may hold",
                                what,
                                planes.size() + 1,
                                width,
                                height,
                                limits.max_decoded_bytes >> 30)};
    }
    auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(raw);
    if (!a) throw PyError{fmt::format("{}: channel '{}' cannot be read as float32", what, name)};
    planes.emplace_back(name, std::move(a));
  }
  if (planes.empty()) throw PyError{fmt::format("{}: no channels", what)};
  FrameBuffers frame(width, height);
  for (auto& [name, a] : planes) {
    std::span<float> plane = frame.AddChannel(name);
    std::copy(a.data(), a.data() + plane.size(), plane.begin());
  }
  return frame;
}

py::dict MetadataToDict(const FrameHeader& header, const LayerMap& map) {
  const FrameMetadata& m = header.metadata;
  py::dict d;
  d["width"] = header.width;
  d["height"] = header.height;
  py::list channels;
  for (const std::string& c : header.channels) channels.append(Text(c));
  d["channels"] = channels;
  std::vector<std::string> layers;
  for (Layer l : header.Layers()) layers.emplace_back(LayerName(l));
  d["layers"] = layers;
  d["read_as"] = Text(map.description());
  auto put = [&](const char* key, const auto& value) {
    if (!value) return;
    if constexpr (std::is_same_v<std::decay_t<decltype(*value)>, std::string>) {
      d[key] = Text(*value);
    } else {
      d[key] = *value;
    }
  };
  put("format_version", m.format_version);
  put("frame", m.frame);
  put("spp", m.spp);
  put("aux_spp", m.aux_spp);
  put("seed", m.seed);
  put("scene", m.scene);
  put("mode", m.mode);
  put("world_to_camera", m.world_to_camera);
  put("world_to_ndc", m.world_to_ndc);
  put("motion_convention", m.motion_convention);
  put("reconstruction", m.reconstruction);
  put("window", m.window);
  put("inputs", m.inputs);
  put("gradients", m.gradients);
  put("primal", m.primal);
  put("dt_motion", m.dt_motion);
  return d;
}

template <typename T>
void Get(const py::dict& d, const char* key, std::optional<T>* out) {
  if (d.contains(key) && !d[key].is_none())
    *out = Cast<T>(d[key], fmt::format("metadata '{}'", key));
}

// A read_metadata dict as the attributes to write. Its keys that describe
// the frame rather than its attributes (width ... read_as) are not
// written, since the arrays decide them; any other key must be one that is
// read here, so that a misspelt one is not dropped unseen, and the counts
// and matrices must be what a renderer could have written.
FrameMetadata DictToMetadata(const py::dict& d) {
  FrameMetadata m;
  std::set<std::string> known = {"width", "height", "channels", "layers", "read_as"};
  const auto get = [&](const char* key, auto* out) {
    known.insert(key);
    Get(d, key, out);
  };
  get("format_version", &m.format_version);
  get("frame", &m.frame);
  get("spp", &m.spp);
  get("aux_spp", &m.aux_spp);
  get("seed", &m.seed);
  get("scene", &m.scene);
  get("mode", &m.mode);
  get("world_to_camera", &m.world_to_camera);
  get("world_to_ndc", &m.world_to_ndc);
  get("motion_convention", &m.motion_convention);
  get("reconstruction", &m.reconstruction);
  get("window", &m.window);
  get("inputs", &m.inputs);
  get("gradients", &m.gradients);
  get("primal", &m.primal);
  get("dt_motion", &m.dt_motion);
  for (auto item : d) {
    const std::string key = Cast<std::string>(item.first, "metadata: a key");
    if (!known.contains(key)) throw PyError{fmt::format("metadata: unknown key '{}'", key)};
  }
  auto at_least = [](const std::optional<int>& value, int least, const char* key) {
    if (value && *value < least)
      throw PyError{fmt::format("metadata '{}': {} is below {}", key, *value, least)};
  };
  at_least(m.frame, 0, "frame");
  at_least(m.spp, 0, "spp");  // 0: a reference made otherwise (bench/make_synthetic.cpp)
  at_least(m.aux_spp, 0, "aux_spp");
  at_least(m.window, 0, "window");
  for (const auto& [matrix, key] : {std::pair{&m.world_to_camera, "world_to_camera"},
                                    std::pair{&m.world_to_ndc, "world_to_ndc"}}) {
    if (!*matrix) continue;
    for (float v : **matrix) {
      if (!std::isfinite(v)) throw PyError{fmt::format("metadata '{}': not finite", key)};
    }
  }
  return m;
}

SolverSettings NoSolver() {
  SolverSettings s;
  s.solver.clear();
  return s;
}

// The reconstruction options, as keyword arguments with the CLI's names
// (the defaults are SequenceOptions' own).
struct Options {
  SolverSettings solver = NoSolver();    // solver.solver empty: not given
  std::optional<std::string> weights;    // not given: uniform (the default configuration may pick)
  std::optional<double> variance_floor;  // not given: SequenceOptions' (likewise)
  bool features = false;
  std::optional<double> beta;  // not given: SequenceOptions' (the default configuration may pick)
  SequenceOptions sequence;

  // What the user gave that the default configuration would otherwise pick
  // (weights already checked by Make).
  UserChoices Given() const {
    std::optional<WeightMode> mode;
    if (weights) {
      mode.emplace();
      ThrowIfError(ParseWeightMode(*weights, &*mode));
    }
    return {solver.max_iterations, beta, mode, variance_floor};
  }

  bool by_default() const {
    return solver.solver.empty() && !sequence.problem.temporal && !features;
  }

  SequenceOptions Make() const {
    SequenceOptions o = sequence;
    SolverSettings settings = solver;
    if (settings.solver.empty()) settings.solver = "irls";
    ThrowIfError(MakeSolverOptions(settings, &o.solver));
    if (weights) ThrowIfError(ParseWeightMode(*weights, &o.problem.weights));
    if (variance_floor) o.problem.variance_floor = *variance_floor;
    if (features) o.features = FeatureRegressionOptions{};
    if (beta) o.problem.beta = *beta;
    ThrowIfError(o.Validate());
    return o;
  }
};

template <typename T>
std::function<void(py::handle)> Set(T* field, std::string name) {
  return [field, name](py::handle value) { *field = Cast<T>(value, "option '" + name + "'"); };
}

// `not_here`: options of reconstruct() that solve() has no use for.
Options ParseKwargs(const py::kwargs& kwargs, const std::vector<std::string>& not_here = {}) {
  Options o;
  SolverSettings& v = o.solver;
  ProblemOptions& p = o.sequence.problem;
  const std::map<std::string, std::function<void(py::handle)>> setters = {
      {"solver", Set(&v.solver, "solver")},
      {"preset", Set(&v.preset, "preset")},
      {"preconditioner", Set(&v.preconditioner, "preconditioner")},
      {"loss", Set(&v.loss, "loss")},
      {"linear_solver", Set(&v.linear_solver, "linear_solver")},
      {"tol", Set(&v.tolerance, "tol")},
      {"max_iter", Set(&v.max_iterations, "max_iter")},
      {"p", Set(&v.p, "p")},
      {"weights", Set(&o.weights, "weights")},
      {"features", Set(&o.features, "features")},
      {"alpha", Set(&p.alpha, "alpha")},
      {"variance_floor", Set(&o.variance_floor, "variance_floor")},
      {"temporal", Set(&p.temporal, "temporal")},
      {"beta", Set(&o.beta, "beta")},
      {"beta_zero", Set(&p.beta_zero, "beta_zero")},
      {"window", Set(&o.sequence.window, "window")},
      {"step", Set(&o.sequence.step, "step")},
      {"sanitize", Set(&o.sequence.sanitize, "sanitize")},
      {"layers", [&o](py::handle value) { o.sequence.layers = PathArg(value, "option 'layers'"); }},
  };
  for (auto item : kwargs) {
    const std::string key = Cast<std::string>(item.first, "an option name");
    if (std::find(not_here.begin(), not_here.end(), key) != not_here.end()) {
      throw PyError{
          fmt::format("option '{}' is reconstruct()'s: solve() solves its frames as one "
                      "window, as given",
                      key)};
    }
    auto it = setters.find(key);
    if (it == setters.end()) throw PyError{fmt::format("unknown option '{}'", key)};
    if (!item.second.is_none()) it->second(item.second);
  }
  return o;
}

// A sequence of channel names (None: empty).
std::vector<std::string> NamesArg(py::handle value, const std::string& what) {
  std::vector<std::string> names;
  if (value.is_none()) return names;
  if (!IsSequence(value)) throw CannotUse(value, what);
  for (py::handle name : value) names.push_back(TextArg(name, what + ": a channel name"));
  return names;
}

py::dict ReadFramePy(py::handle path_arg, py::handle channels_arg, py::handle layers_arg) {
  const std::string path = PathArg(path_arg, "path");
  const std::vector<std::string> channels = NamesArg(channels_arg, "channels");
  // ReadMappedFrame reads every channel for an empty list.
  if (!channels_arg.is_none() && channels.empty())
    throw PyError{"channels: an empty list (None reads every channel)"};
  const std::string layers = PathArg(layers_arg, "layers");
  FrameBuffers frame;
  {
    py::gil_scoped_release release;
    FrameHeader header;
    LayerMap map;
    ThrowIfError(ReadFrameHeader(path, &header));
    ThrowIfError(LayerMap::ForFile(path, header, layers, &map));
    ThrowIfError(ReadMappedFrame(path, map, &frame, channels));
  }
  return FrameToDict(frame);
}

py::dict ReadMetadataPy(py::handle path_arg, py::handle layers_arg) {
  const std::string path = PathArg(path_arg, "path");
  const std::string layers = PathArg(layers_arg, "layers");
  FrameHeader header;
  LayerMap map;
  ThrowIfError(ReadFrameHeader(path, &header));
  ThrowIfError(LayerMap::ForFile(path, header, layers, &map));
  ThrowIfError(map.MapHeader(path, &header));
  return MetadataToDict(header, map);
}

void WriteFramePy(py::handle path_arg, py::handle channels, py::handle meta) {
  const std::string path = PathArg(path_arg, "path");
  FrameBuffers frame = DictToFrame(Cast<py::dict>(channels, path), path);
  if (!meta.is_none()) frame.metadata() = DictToMetadata(Cast<py::dict>(meta, "metadata"));
  py::gil_scoped_release release;
  ThrowIfError(WriteFrame(path, frame));
}

py::object ReconstructPy(py::handle in_arg,
                         py::handle out_arg,
                         py::handle frames_arg,
                         const py::kwargs& kwargs) {
  const std::string in = PathArg(in_arg, "input"), out = PathArg(out_arg, "output");
  const std::string frames_spec =
      frames_arg.is_none() ? "" : Cast<std::string>(frames_arg, "frames");
  const Options opts = ParseKwargs(kwargs);
  SequenceOptions options = opts.Make();
  nlohmann::json report;
  std::string default_configuration;
  {
    py::gil_scoped_release release;
    const Stopwatch stopwatch;
    SequencePattern in_pattern, out_pattern;
    ThrowIfError(SequencePattern::Parse(in, &in_pattern));
    ThrowIfError(SequencePattern::Parse(out, &out_pattern));
    std::vector<int> frames;
    ThrowIfError(ResolveFrames(in_pattern, frames_spec, &frames));
    if (frames.size() > 1 && out_pattern.is_single_file()) {
      throw PyError{
          fmt::format("out '{}': {} frames need a pattern with %04d or ####", out, frames.size())};
    }
    if (opts.by_default()) {
      FrameSequence first;
      ThrowIfError(FrameSequence::Open(in_pattern, {frames.front()}, {}, &first, options.layers));
      default_configuration = ApplyDefaultConfiguration(
          first.header(0), opts.Given(), &options, ConsecutiveFrames(frames));
    }
    SequenceReconstructor r;
    ThrowIfError(SequenceReconstructor::Open(in_pattern, frames, options, &r));
    std::vector<std::string> inputs, outputs;
    for (int i = 0; i < r.sequence().size(); ++i) {
      inputs.push_back(r.sequence().path(i));
      outputs.push_back(out_pattern.Path(r.sequence().frame_number(i)));
    }
    if (IsLayerMapFile(options.layers)) inputs.push_back(options.layers);
    ThrowIfError(CheckOutputsAreNotInputs(inputs, outputs));
    ThrowIfError(CheckFrameName(outputs.front()));
    ThrowIfError(CheckOutputFolder(outputs.front()));
    report = SequenceReportHeader(options, r.sequence(), opts.solver.preset, default_configuration);
    auto sink = [&](int index, FrameBuffers&& frame) {
      TGPT_RETURN_IF_ERROR(WriteFrame(outputs[size_t(index)], frame));
      report["outputs"].push_back({{"frame", r.sequence().frame_number(index)},
                                   {"input", inputs[size_t(index)]},
                                   {"output", outputs[size_t(index)]}});
      return Status::Ok();
    };
    auto on_window = [&](const WindowSolution& w) {
      report["windows"].push_back(WindowJson(r, w));
    };
    ThrowIfError(r.Run(sink, on_window));
    report["seconds"] = stopwatch.Seconds();
    report["memory"] = MemoryJson(options, r);
  }
  return ToPython(report);
}

// A sequence (IsSequence) as a list of its own.
py::list ListArg(py::handle value, const std::string& what) {
  if (!IsSequence(value)) throw CannotUse(value, what);
  return py::list(py::reinterpret_borrow<py::iterable>(value));
}

// solve's frames: each dict of `frames_in` as a frame, with its dict of
// `metadata` when given. Throws where there are none, or where the two
// lists' lengths differ.
std::vector<FrameBuffers> FramesArg(const py::list& frames_in,
                                    const std::optional<py::list>& metadata) {
  std::vector<FrameBuffers> frames;
  for (size_t k = 0; k < frames_in.size(); ++k) {
    const std::string what = fmt::format("frame {}", k);
    frames.push_back(DictToFrame(Cast<py::dict>(frames_in[k], what), what));
    if (metadata && k < metadata->size()) {
      frames.back().metadata() = DictToMetadata(Cast<py::dict>((*metadata)[k], "metadata " + what));
    }
  }
  if (frames.empty()) throw PyError{"solve: no frames"};
  if (metadata && metadata->size() != frames.size()) {
    throw PyError{fmt::format("solve: {} frames, {} metadata", frames.size(), metadata->size())};
  }
  return frames;
}

// The very-direct split: the solve is for C - E, and E is added back to its
// answer, as the CLI does (tgpt:gradients = "radiance - emitted" in the
// metadata). The emitted layer of each frame that splits; empty otherwise.
std::vector<FrameBuffers> EmittedToAddBack(const std::vector<FrameBuffers>& frames) {
  std::vector<FrameBuffers> kept(frames.size());
  for (size_t k = 0; k < frames.size(); ++k) {
    if (!SplitsEmitted(frames[k].metadata(), frames[k].HasLayer(Layer::kEmitted))) continue;
    kept[k] = FrameBuffers(frames[k].width(), frames[k].height());
    for (std::string_view c : LayerChannels(Layer::kEmitted)) {
      std::span<const float> src = frames[k].Channel(c);
      std::span<float> dst = kept[k].AddChannel(std::string(c));
      std::copy(src.begin(), src.end(), dst.begin());
    }
  }
  return kept;
}

// The answer's frames as [{R, G, B}] of (h, w) arrays, one per entry of
// `emitted` (EmittedToAddBack), each plus its emitted layer where the frame
// was split.
py::list SolutionToPython(const ReconstructResult& result,
                          const std::vector<FrameBuffers>& emitted,
                          int w,
                          int h) {
  const size_t n = size_t(w) * h;
  py::list out;
  const char* names[3] = {"R", "G", "B"};
  for (size_t k = 0; k < emitted.size(); ++k) {
    py::dict d;
    for (int c = 0; c < 3; ++c) {
      py::array_t<float> a({h, w});
      const float* src = result.channels[size_t(c)].data() + k * n;
      std::copy(src, src + n, a.mutable_data());
      if (emitted[k].HasLayer(Layer::kEmitted)) {
        const float* e = emitted[k].LayerPlanes(Layer::kEmitted)[size_t(c)].data();
        float* x = a.mutable_data();
        for (size_t i = 0; i < n; ++i) x[i] += e[i];
      }
      d[names[c]] = a;
    }
    out.append(d);
  }
  return out;
}

py::tuple SolvePy(py::handle frames_arg, py::handle metadata_arg, const py::kwargs& kwargs) {
  // The arguments' kinds and the keywords are checked before any frame is
  // copied, so that a misspelt option is reported at once.
  const py::list frames_in = ListArg(frames_arg, "frames");
  const std::optional<py::list> metadata =
      metadata_arg.is_none() ? std::nullopt : std::optional(ListArg(metadata_arg, "metadata"));
  const Options opts = ParseKwargs(kwargs, {"window", "step", "sanitize", "layers"});
  std::vector<FrameBuffers> frames = FramesArg(frames_in, metadata);
  SequenceOptions options = opts.Make();
  nlohmann::json report;
  if (opts.by_default()) {
    FrameHeader header;
    header.channels = frames[0].ChannelNames();
    // The list's frames are one window: consecutive.
    report["default_configuration"] =
        ApplyDefaultConfiguration(header, opts.Given(), &options, /*consecutive_frames=*/true);
  }
  if (frames.size() > 1 && !options.problem.temporal) {
    throw PyError{
        "solve: several frames need temporal=True (one window); solve frames one by one "
        "otherwise"};
  }
  // As a file's frames are checked: a NaN in a variance would pass into the
  // weights unseen.
  ThrowIfError(SequenceReconstructor::CheckFramesFinite(options, frames));
  // One per frame, so it also counts the answer's frames: the solve may
  // empty `frames`.
  const std::vector<FrameBuffers> emitted = EmittedToAddBack(frames);
  const int w = frames[0].width(), h = frames[0].height();
  ReconstructResult result;
  {
    // The GIL is released: another thread may grow the caller's list
    // meanwhile, but `frames` is a copy of it.
    py::gil_scoped_release release;
    ThrowIfError(SequenceReconstructor::SolveFrames(options, &frames, &result));
  }
  report.update(ResultJson(result));
  report["configuration"] = options.Fingerprint();
  py::list out = SolutionToPython(result, emitted, w, h);
  return py::make_tuple(out, ToPython(report));
}

// metrics(reference, test): one frame each (dicts), or equal-length lists
// of frames (then the flicker metrics of consecutive pairs too).
py::object MetricsPy(const py::object& reference, const py::object& test) {
  auto frames = [](const py::object& o, const char* what) {
    std::vector<FrameBuffers> v;
    if (py::isinstance<py::dict>(o)) {
      v.push_back(DictToFrame(py::cast<py::dict>(o), what));
    } else {
      for (auto f : ListArg(o, what)) v.push_back(DictToFrame(Cast<py::dict>(f, what), what));
    }
    if (v.empty()) throw PyError{fmt::format("metrics: no {} frames", what)};
    return v;
  };
  if (py::isinstance<py::dict>(reference) != py::isinstance<py::dict>(test)) {
    throw PyError{
        "metrics: one frame (a dict) against a list of frames; give both as dicts or both as "
        "lists"};
  }
  const std::vector<FrameBuffers> ref = frames(reference, "reference"), tst = frames(test, "test");
  if (ref.size() != tst.size()) {
    throw PyError{
        fmt::format("metrics: {} reference frames, {} test frames", ref.size(), tst.size())};
  }
  // As tgpt metrics: a NaN score would read as a measurement.
  for (size_t k = 0; k < ref.size(); ++k) {
    ThrowIfError(RequireFinite(fmt::format("reference[{}]", k), {"R", "G", "B"}, ref[k]));
    ThrowIfError(RequireFinite(fmt::format("test[{}]", k), {"R", "G", "B"}, tst[k]));
  }
  nlohmann::json j;
  double rel = 0, mse = 0, ssim = 0, t = 0, tof = 0;
  {
    py::gil_scoped_release release;
    for (size_t k = 0; k < ref.size(); ++k) {
      FrameMetrics m;
      ThrowIfError(CompareFrames(tst[k], ref[k], &m));
      rel += m.rel_mse, mse += m.mse, ssim += m.ssim;
      if (k + 1 < ref.size()) {
        PairMetrics p;
        ThrowIfError(CompareFramePairs(tst[k], tst[k + 1], ref[k], ref[k + 1], &p));
        t += p.temporal_rel_mse, tof += p.tof;
      }
    }
  }
  const double n = double(ref.size());
  j = {{"relMSE", rel / n}, {"MSE", mse / n}, {"SSIM", ssim / n}};
  if (ref.size() > 1) {
    j["temporal_relMSE"] = t / (n - 1);
    j["tOF"] = tof / (n - 1);
  }
  return ToPython(j);
}

// tgpt.Error, and the translator that raises it for a PyError.
void RegisterError(py::module_& m) {
  static py::exception<PyError> error(m, "Error", PyExc_RuntimeError);
  g_error = error.ptr();
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const PyError& e) {
      // A message may name a path that is not UTF-8: its bytes as \xNN.
      const std::string& m = e.message;
      PyObject* text = PyUnicode_DecodeUTF8(m.data(), Py_ssize_t(m.size()), "backslashreplace");
      if (text) {
        PyErr_SetObject(g_error, text);
        Py_DECREF(text);
      }
    }
  });
}

}  // namespace
}  // namespace tgpt

PYBIND11_MODULE(tgpt, m) {
  using namespace tgpt;
  m.doc() =
      "tgpt: temporal gradient-domain reconstruction. Frames are dicts of (H, W) float32 numpy "
      "arrays keyed by channel name (docs/format.md); errors raise tgpt.Error.";
  RegisterError(m);
  m.def("read_frame",
        &ReadFramePy,
        py::arg("path"),
        py::arg("channels") = py::none(),
        py::arg("layers") = "auto",
        "Reads an EXR frame as {channel: (H, W) float32}, under tgpt's channel names (layers: "
        "auto, tgpt, blender, blender:VIEWLAYER, nuke or a JSON layer map). channels: only "
        "these (not an empty list). Paths here and below: str, bytes or os.PathLike.");
  m.def("read_metadata",
        &ReadMetadataPy,
        py::arg("path"),
        py::arg("layers") = "auto",
        "The frame's size, channels, layers, how it is read (read_as) and its tgpt attributes.");
  m.def("write_frame",
        &WriteFramePy,
        py::arg("path"),
        py::arg("frame"),
        py::arg("metadata") = py::none(),
        "Writes {channel: 2-D float array} as a tgpt frame (FLOAT, ZIP, atomically) to a path "
        "ending in .exr, with the tgpt attributes of `metadata` (read_metadata's keys and no "
        "others; world_to_camera and world_to_ndc may also be 4 rows of 4, or a numpy array of "
        "shape (4, 4), in row order, and must be finite; frame, spp, aux_spp and window >= 0).");
  m.def("reconstruct",
        &ReconstructPy,
        py::arg("input"),
        py::arg("output"),
        py::arg("frames") = py::none(),
        "Reconstructs the sequence `input` ('dir/f.####.exr') into `output`, as tgpt reconstruct "
        "does, with its options as keywords (solver, preset, weights, alpha, variance_floor, "
        "temporal, beta, beta_zero, window, step, features, sanitize, layers, preconditioner, "
        "loss, linear_solver, tol, max_iter, p). Without solver, temporal and features: the "
        "default configuration. Returns the summary of --json.");
  m.def("solve",
        &SolvePy,
        py::arg("frames"),
        py::arg("metadata") = py::none(),
        "Solves frames held in memory (a list of frame dicts, consecutive; several need "
        "temporal=True) as one window, with reconstruct's keywords except window, step, "
        "sanitize and layers. metadata: one read_metadata dict per frame (its 'gradients' says "
        "whether the very-direct split applies, its 'spp' and 'aux_spp' whether feature "
        "guidance regresses on the albedo too, its 'dt_motion' whether the temporal rows tap "
        "the whole pixel dt pairs, as tgpt's renderer writes it). Returns ([{R, G, B}], "
        "summary).");
  m.def("metrics",
        &MetricsPy,
        py::arg("reference"),
        py::arg("test"),
        "relMSE, MSE and SSIM of test against reference (frame dicts), with the flicker metrics "
        "(temporal_relMSE, tOF) when both are lists of frames (both dicts or both lists).");
  m.def(
      "solvers",
      [] {
        std::vector<std::string> names;
        for (const SolverInfo& info : Solvers()) names.emplace_back(info.name);
        return names;
      },
      "The registered solver names.");
}
