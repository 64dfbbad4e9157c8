# libFuzzer targets for every decoder of gmmx (docs/input.md, "Fuzzing"). A separate project,
# configured with clang by tools/fuzz (the main build uses g++):
#   cmake -S tests/fuzz -B build/fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++
# Each target links the decoder sources it needs, built with ASan, UBSan and libFuzzer coverage.
cmake_minimum_required(VERSION 3.25)
project(gmmx_fuzz LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

include(CheckCXXSourceCompiles)
set(CMAKE_REQUIRED_FLAGS "-fsanitize=fuzzer")
check_cxx_source_compiles(
  "#include <cstddef>\n#include <cstdint>\nextern \"C\" int LLVMFuzzerTestOneInput(const std::uint8_t*, std::size_t) { return 0; }"
  GMMX_HAVE_LIBFUZZER)
unset(CMAKE_REQUIRED_FLAGS)
if(NOT GMMX_HAVE_LIBFUZZER)
  message(WARNING "gmmx fuzz: ${CMAKE_CXX_COMPILER} does not support -fsanitize=fuzzer (use Debian's clang): "
                  "the fuzz targets are skipped")
  return()
endif()

set(GMMX_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../..)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(BZip2 REQUIRED)

set(GMMX_FUZZ_SANITIZE -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)

# The decoders and what they call, nothing that needs a device, Embree or TBB at run time.
add_library(gmmx_decoders STATIC
  ${GMMX_ROOT}/pipeline/field_check.cpp
  ${GMMX_ROOT}/pipeline/io/input_limits.cpp
  ${GMMX_ROOT}/pipeline/io/text_fields.cpp
  ${GMMX_ROOT}/pipeline/io/ply_format.cpp
  ${GMMX_ROOT}/pipeline/io/point_cloud_io.cpp
  ${GMMX_ROOT}/pipeline/io/pcd_format.cpp
  ${GMMX_ROOT}/pipeline/io/lzf.cpp
  ${GMMX_ROOT}/pipeline/io/pointcloud2.cpp
  ${GMMX_ROOT}/pipeline/map/link.cpp
  ${GMMX_ROOT}/pipeline/map/link_v2.cpp
  ${GMMX_ROOT}/pipeline/mapping/gmm_json.cpp
  ${GMMX_ROOT}/pipeline/mapping/gmm_ops.cpp
  ${GMMX_ROOT}/pipeline/sim/mesh.cpp
  ${GMMX_ROOT}/pipeline/sim/file_source.cpp)
set_source_files_properties(${GMMX_ROOT}/pipeline/map/link_v2.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_include_directories(gmmx_decoders PUBLIC ${GMMX_ROOT})
target_link_libraries(gmmx_decoders PUBLIC Eigen3::Eigen TBB::tbb nlohmann_json::nlohmann_json BZip2::BZip2)
target_compile_options(gmmx_decoders PUBLIC ${GMMX_FUZZ_SANITIZE} -fsanitize=fuzzer-no-link -Wall -Wextra -Werror)
target_link_options(gmmx_decoders PUBLIC ${GMMX_FUZZ_SANITIZE})

# fuzz_<name> from fuzz_<source>.cpp with optional compile definitions.
function(gmmx_fuzz_target name source)
  add_executable(fuzz_${name} ${source})
  target_link_libraries(fuzz_${name} PRIVATE gmmx_decoders)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(fuzz_${name} PRIVATE ${ARGN})
endfunction()

gmmx_fuzz_target(link fuzz_link.cpp)
gmmx_fuzz_target(link_v2 fuzz_link_v2.cpp)
# Writes tests/fuzz/corpus/link_v2/ (range-coded seeds need the real encoder).
add_executable(make_link_v2_corpus make_link_v2_corpus.cpp)
target_link_libraries(make_link_v2_corpus PRIVATE gmmx_decoders)
gmmx_fuzz_target(pcd fuzz_cloud.cpp GMMX_FUZZ_FORMAT=Pcd)
gmmx_fuzz_target(ply_cloud fuzz_cloud.cpp GMMX_FUZZ_FORMAT=Ply)
gmmx_fuzz_target(xyz fuzz_cloud.cpp GMMX_FUZZ_FORMAT=Xyz)
gmmx_fuzz_target(kitti fuzz_cloud.cpp GMMX_FUZZ_FORMAT=KittiBin)
gmmx_fuzz_target(lzf fuzz_lzf.cpp)
gmmx_fuzz_target(bzip2 fuzz_bzip2.cpp)
gmmx_fuzz_target(obj fuzz_mesh.cpp GMMX_FUZZ_MESH=parse_obj)
gmmx_fuzz_target(ply_mesh fuzz_mesh.cpp GMMX_FUZZ_MESH=parse_ply_mesh)
gmmx_fuzz_target(poses fuzz_poses.cpp)
gmmx_fuzz_target(keyframe_json fuzz_keyframe_json.cpp)
gmmx_fuzz_target(pointcloud2 fuzz_pointcloud2.cpp)
