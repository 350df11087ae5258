cmake_minimum_required(VERSION 3.25)
project(tgpt VERSION 0.1.0 LANGUAGES CXX)

# tgpt: temporal gradient-domain rendering. Data flows one way:
#   render/ -> EXR frames -> io/ -> reconstruct/ (+ motion/) -> EXR frames and video.
# One library target per module, one executable (apps/), GoogleTest under tests/.

option(TGPT_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TGPT_BUILD_BENCHMARKS "Build the Google Benchmark programs under bench/" ON)
option(TGPT_BUILD_PYTHON "Build the tgpt Python module (pybind11) under python/" ON)
# The Python module links the static libraries into a shared object.
if(TGPT_BUILD_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()
set(TGPT_SANITIZE "" CACHE STRING "Comma-separated sanitizers, e.g. address,undefined")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# -fno-math-errno: nothing in tgpt reads errno after a math function, and
# without it GCC keeps a branch to libm beside every square root, which stops
# the solvers' row loops (irls' weights, admm's shrinkage) from vectorising.
# The square root is IEEE-exact either way. The flag also lets GCC treat libm
# calls as pure, e.g. merge sin and cos of one angle into sincos (the
# renderer's BSDF and environment sampling), which glibc computes with the
# same code; frames and reconstructions were cmp-identical with and without it.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG -fno-math-errno")

# -ffp-contract=off: GCC contracts a * b + c into one fused multiply-add by
# default in C++ too, wherever the target has FMA (-march=native, x86-64-v3,
# a function's target attribute). Off, a product and a sum round as written
# whatever the CPU flags, so a build for a newer CPU gives the same bits, and
# code written for two instruction sets to give the same bits (the feature
# regression's AVX2 loop) does. Plain x86-64 has no FMA: its code is unchanged.
add_compile_options(-Wall -Wextra -ffp-contract=off)
# Link-time optimisation of Release builds: the renderer's inner loop calls
# across its files (bsdf, shift, vertex, the Embree wrapper) on every bounce
# of every offset path; inlining across them makes a gpt sample 2-5% faster
# and a pt sample 0-2.5% (docs/scenes.md, Performance). The tests link the
# same optimised libraries, so they test the code that ships. IEEE semantics
# are kept (no -ffast-math, no FMA contraction: above), so the output is
# bit-identical to a build without it.
option(TGPT_LTO "Build Release with link-time optimisation when the compiler supports it" ON)
if(TGPT_LTO AND NOT TGPT_SANITIZE)
  include(CheckIPOSupported)
  check_ipo_supported(RESULT tgpt_ipo_supported OUTPUT tgpt_ipo_output LANGUAGES CXX)
  if(tgpt_ipo_supported)
    set(CMAKE_INTERPROCEDURAL_OPTIMIZATION_RELEASE ON)
  else()
    message(STATUS "tgpt: link-time optimisation not supported: ${tgpt_ipo_output}")
  endif()
endif()
if(TGPT_SANITIZE)
  add_compile_options(-fsanitize=${TGPT_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${TGPT_SANITIZE})
  add_compile_definitions(TGPT_SANITIZED)
endif()

# Debian bookworm packages only (scripts/install-deps.sh), through their CMake configs.
find_package(OpenEXR 3.1 CONFIG REQUIRED)
find_package(OpenImageIO CONFIG REQUIRED)
find_package(Eigen3 3.4 CONFIG REQUIRED)
find_package(Ceres 2.1 CONFIG REQUIRED)
find_package(OpenCV 4.6 CONFIG REQUIRED COMPONENTS core imgproc video)
find_package(TBB CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(embree 3.13 CONFIG REQUIRED)
find_package(tinyobjloader CONFIG REQUIRED)

# Headers are included from the repository root: #include "io/frame.h".
function(tgpt_add_library name)
  add_library(${name} STATIC ${ARGN})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
endfunction()

tgpt_add_library(tgpt_io
  io/atomic_file.cpp
  io/frame_buffers.cpp
  io/exr_io.cpp
  io/layer_map.cpp
  io/memory.cpp
  io/sequence.cpp
  io/text_file.cpp
  io/validate.cpp
  io/video.cpp)
target_link_libraries(tgpt_io PUBLIC OpenEXR::OpenEXR OpenEXR::OpenEXRCore fmt::fmt TBB::tbb
  PRIVATE opencv_core opencv_imgproc nlohmann_json::nlohmann_json)

# The global operator new of io/large_pages.h, linked into tgpt, the tests
# and the benchmarks (the executables) and not into the Python module, whose
# host process keeps its own.
add_library(tgpt_large_pages OBJECT io/large_pages.cpp)
target_include_directories(tgpt_large_pages PUBLIC ${PROJECT_SOURCE_DIR})

tgpt_add_library(tgpt_motion
  motion/warp.cpp)
target_link_libraries(tgpt_motion PUBLIC tgpt_io)

tgpt_add_library(tgpt_reconstruct
  reconstruct/problem.cpp
  reconstruct/poisson_operator.cpp
  reconstruct/solver_types.cpp
  reconstruct/solver.cpp
  reconstruct/preconditioner.cpp
  reconstruct/dct_solver.cpp
  reconstruct/multigrid.cpp
  reconstruct/cg_solver.cpp
  reconstruct/irls_solver.cpp
  reconstruct/ceres_solver.cpp
  reconstruct/admm_solver.cpp
  reconstruct/pdhg_solver.cpp
  reconstruct/feature_regression.cpp
  reconstruct/reconstruct_frame.cpp
  reconstruct/report.cpp
  reconstruct/temporal_window.cpp
  reconstruct/sequence_reconstructor.cpp)
target_link_libraries(tgpt_reconstruct
  PUBLIC tgpt_io tgpt_motion Eigen3::Eigen TBB::tbb fmt::fmt opencv_core nlohmann_json::nlohmann_json
  PRIVATE Ceres::ceres)

tgpt_add_library(tgpt_render
  render/scene.cpp
  render/bsdf.cpp
  render/embree_scene.cpp
  render/environment.cpp
  render/integrator.cpp
  render/shift.cpp
  render/texture.cpp
  render/path_tracer.cpp)
target_link_libraries(tgpt_render PUBLIC tgpt_io embree TBB::tbb PRIVATE ${CMAKE_DL_LIBS} tgpt_motion tinyobjloader::tinyobjloader nlohmann_json::nlohmann_json)
# Image files (textures, environment maps) are read by a module that links
# OpenImageIO, loaded on demand, so that a process reading none does not load
# OpenImageIO's ~260 libraries (0.3 s at every start; render/image_file.h).
# It is looked for beside the running binary, then (for a binary in a
# folder named as the bindir) in the install layout's <bindir>/../<libdir>/tgpt
# (TGPT_IMAGE_MODULE_FROM_BIN, relative to the binary's folder, so an install
# under any --prefix finds it, as long as the install dirs are relative), then
# (for a binary inside the build tree) where it was built
# (internal::ImageModuleFolders, render/image_file.h).
include(GNUInstallDirs)
file(RELATIVE_PATH TGPT_IMAGE_MODULE_FROM_BIN
  "${CMAKE_INSTALL_FULL_BINDIR}" "${CMAKE_INSTALL_FULL_LIBDIR}/tgpt")
string(REGEX REPLACE "/+$" "" tgpt_bindir "${CMAKE_INSTALL_FULL_BINDIR}")
get_filename_component(TGPT_INSTALL_BINDIR_NAME "${tgpt_bindir}" NAME)
add_library(tgpt_image_oiio MODULE render/image_file_oiio.cpp)
set_target_properties(tgpt_image_oiio PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}" CXX_VISIBILITY_PRESET hidden)
target_include_directories(tgpt_image_oiio PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(tgpt_image_oiio PRIVATE OpenImageIO::OpenImageIO fmt::fmt)
add_dependencies(tgpt_render tgpt_image_oiio)
set_source_files_properties(render/texture.cpp PROPERTIES
  COMPILE_DEFINITIONS "TGPT_IMAGE_MODULE_DIR=\"$<TARGET_FILE_DIR:tgpt_image_oiio>\";TGPT_IMAGE_MODULE_FROM_BIN=\"${TGPT_IMAGE_MODULE_FROM_BIN}\";TGPT_INSTALL_BINDIR_NAME=\"${TGPT_INSTALL_BINDIR_NAME}\";TGPT_BUILD_ROOT=\"${CMAKE_BINARY_DIR}\"")

tgpt_add_library(tgpt_metrics
  metrics/metrics.cpp)
target_link_libraries(tgpt_metrics PUBLIC tgpt_io PRIVATE opencv_core opencv_imgproc opencv_video)

add_executable(tgpt
  apps/tgpt.cpp
  apps/cli_util.cpp
  apps/render_settings.cpp
  apps/info_command.cpp
  apps/render_command.cpp
  apps/reconstruct_command.cpp
  apps/metrics_command.cpp
  apps/video_command.cpp
  apps/farm_command.cpp)
target_link_libraries(tgpt PRIVATE tgpt_large_pages tgpt_io tgpt_render tgpt_reconstruct tgpt_metrics CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)
# `cmake --install build [--prefix P]`: the binary and its image reader (the
# component "tgpt"; the Python module, python/, is the component "python").
install(TARGETS tgpt RUNTIME DESTINATION "${CMAKE_INSTALL_BINDIR}" COMPONENT tgpt)
install(TARGETS tgpt_image_oiio LIBRARY DESTINATION "${CMAKE_INSTALL_LIBDIR}/tgpt" COMPONENT tgpt)

if(TGPT_BUILD_TESTS)
  enable_testing()
  find_package(GTest CONFIG REQUIRED)
  include(GoogleTest)
  # Scratch folders, random frames and running tgpt, shared by every test.
  add_library(tgpt_test_util STATIC tests/test_util.cpp)
  target_link_libraries(tgpt_test_util PUBLIC tgpt_io)
  target_include_directories(tgpt_test_util PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_definitions(tgpt_test_util PUBLIC
    TGPT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    TGPT_BINARY="$<TARGET_FILE:tgpt>")
  # tgpt_add_test(tests/io/sequence_test.cpp tgpt_io): one GoogleTest binary per source file.
  function(tgpt_add_test source)
    get_filename_component(name ${source} NAME_WE)
    add_executable(${name} ${PROJECT_SOURCE_DIR}/${source})
    target_link_libraries(${name} PRIVATE ${ARGN} tgpt_large_pages tgpt_test_util GTest::gtest_main)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
    add_dependencies(${name} tgpt)
  endfunction()
  add_subdirectory(tests)
endif()

if(TGPT_BUILD_PYTHON)
  # Debian's interpreter, the one python3-numpy and python3-pytest are for
  # (not a python3 that happens to come first on the PATH).
  if(NOT PYTHON_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(PYTHON_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(pybind11 2.10 CONFIG)
  if(pybind11_FOUND)
    add_subdirectory(python)
  else()
    message(WARNING "pybind11 not found (Debian: pybind11-dev): the Python module is not built")
  endif()
endif()

if(TGPT_BUILD_BENCHMARKS)
  find_package(benchmark CONFIG REQUIRED)
  # The denoiser baselines: non-local means (photo) and opencv-contrib's joint bilateral (ximgproc).
  find_package(OpenCV 4.6 CONFIG REQUIRED COMPONENTS imgcodecs photo ximgproc)
  add_subdirectory(bench)
endif()
