cmake_minimum_required(VERSION 3.25)
project(gmmx VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Communication-efficient 3D exploration with Gaussian mixture model maps")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# The static pieces also go into libgmmx.so and the Python module (cmake/GmmxInstall.cmake).
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GMMX_WITH_OPENCL "Build the OpenCL backend (needs an ICD loader and opencl.hpp)" ON)
option(GMMX_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GMMX_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(GMMX_NATIVE "Compile for the build machine's CPU (-march=native); OFF: x86-64-v2, the fallback's AVX2/AVX-512 variants chosen at run time" ON)
option(GMMX_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(GMMX_BUILD_PYTHON "Build the Python module (needs pybind11: Debian python3-pybind11)" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GmmxTargets)
include(GmmxEmbedKernels)
include(GmmxBuildInfo)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(embree 3 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nanoflann REQUIRED)
find_package(octomap REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(BZip2 REQUIRED)  # .bz2 point clouds (pipeline/io)
find_path(RANDOM123_INCLUDE_DIR Random123/philox.h REQUIRED)
include(GmmxIsa)

if(GMMX_WITH_OPENCL)
  find_package(OpenCL 1.2 REQUIRED)
  find_path(OPENCL_HPP_INCLUDE_DIR CL/opencl.hpp REQUIRED)
endif()

# kernels/: device code and per-element math shared by OpenCL C and C++.
add_library(gmmx_kernels INTERFACE)
# Installed, the include root is include/gmmx ("pipeline/x.h" as inside the tree); include/ is
# there too so that users may write <gmmx/pipeline/x.h>.
target_include_directories(gmmx_kernels INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
                           $<BUILD_INTERFACE:${RANDOM123_INCLUDE_DIR}>
                           $<INSTALL_INTERFACE:include/gmmx> $<INSTALL_INTERFACE:include>)
file(GLOB GMMX_CL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cl)
file(GLOB GMMX_CL_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.h)
gmmx_embed_kernels(gmmx_kernel_sources
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/kernel_sources.cpp
  SOURCES ${GMMX_CL_SOURCES} ${GMMX_CL_HEADERS})

# fallback/: CPU bodies of every kernel, compiled once per ISA level (GMMX_FALLBACK_ISAS) into
# gmmx::fallback::isa_<level>; fallback/dispatch.cpp picks the variant at run time (cmake/GmmxIsa.cmake).
file(GLOB GMMX_FALLBACK_SOURCES CONFIGURE_DEPENDS fallback/*.cpp)
list(FILTER GMMX_FALLBACK_SOURCES EXCLUDE REGEX "/dispatch\\.cpp$")
gmmx_add_isa_variants(gmmx_fallback SOURCES ${GMMX_FALLBACK_SOURCES} DISPATCH fallback/dispatch.cpp
                      LINK gmmx_kernels Eigen3::Eigen TBB::tbb OpenMP::OpenMP_CXX)
# The sampling loop (kernels/gmm_sample.h) vectorises only when sqrt need not set errno and float
# compares may be assumed not to trap (its argument is never negative; no result changes). GCC 12
# ignores no-math-errno in a #pragma GCC optimize, so per file here.
set_source_files_properties(fallback/gmm_sample.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")

# runtime/: kernel API, backend selection, OpenCL context and program cache, thread budget, timers.
file(GLOB GMMX_RUNTIME_SOURCES CONFIGURE_DEPENDS runtime/*.cpp)
list(FILTER GMMX_RUNTIME_SOURCES EXCLUDE REGEX "/build_info\\.cpp$")  # in gmmx_build_info_values below
add_library(gmmx_runtime STATIC ${GMMX_RUNTIME_SOURCES} ${CMAKE_CURRENT_BINARY_DIR}/generated/kernel_sources.cpp)
target_link_libraries(gmmx_runtime PUBLIC gmmx_kernels Eigen3::Eigen TBB::tbb Threads::Threads
                                   PRIVATE gmmx_fallback)
if(GMMX_WITH_OPENCL)
  target_compile_definitions(gmmx_runtime PUBLIC GMMX_HAVE_OPENCL=1
    CL_HPP_TARGET_OPENCL_VERSION=120 CL_HPP_MINIMUM_OPENCL_VERSION=120 CL_HPP_ENABLE_EXCEPTIONS=1
    CL_TARGET_OPENCL_VERSION=120)
  target_include_directories(gmmx_runtime PRIVATE ${OPENCL_HPP_INCLUDE_DIR})
  target_link_libraries(gmmx_runtime PRIVATE OpenCL::OpenCL)
endif()
target_compile_definitions(gmmx_runtime PRIVATE GMMX_RANDOM123_INCLUDE_DIR="${RANDOM123_INCLUDE_DIR}")
gmmx_set_target_properties(gmmx_runtime)
# runtime/build_info.cpp and the source revision, an object library of their own: the revision
# changes with every commit, and only what calls rt::build_info() links them (the CLI, libgmmx.so,
# the Python module, test_config), so a commit relinks only those.
gmmx_build_info(gmmx_build_info_values OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/build_info_values.cpp)
target_sources(gmmx_build_info_values PRIVATE runtime/build_info.cpp)
target_link_libraries(gmmx_build_info_values PRIVATE gmmx_runtime gmmx_fallback)
target_compile_definitions(gmmx_build_info_values PRIVATE GMMX_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
                           GMMX_NATIVE_BUILD=$<BOOL:${GMMX_NATIVE}>)

# pipeline/: the system. It sees runtime/ only.
file(GLOB_RECURSE GMMX_PIPELINE_SOURCES CONFIGURE_DEPENDS pipeline/*.cpp)
list(FILTER GMMX_PIPELINE_SOURCES EXCLUDE REGEX "/pipeline/ros/")  # optional: cmake/GmmxRos.cmake
list(FILTER GMMX_PIPELINE_SOURCES EXCLUDE REGEX "/pipeline/team/dds/")  # optional: cmake/GmmxDds.cmake
add_library(gmmx_pipeline STATIC ${GMMX_PIPELINE_SOURCES})
target_link_libraries(gmmx_pipeline PUBLIC gmmx_runtime Eigen3::Eigen TBB::tbb nlohmann_json::nlohmann_json
                                    PRIVATE embree nanoflann::nanoflann ${OCTOMAP_LIBRARIES} ZLIB::ZLIB BZip2::BZip2)
target_include_directories(gmmx_pipeline PRIVATE ${OCTOMAP_INCLUDE_DIRS})
target_compile_definitions(gmmx_pipeline PRIVATE GMMX_VERSION_STRING="${PROJECT_VERSION}")
gmmx_set_target_properties(gmmx_pipeline)
include(GmmxRos)
# Link format v2's decoder must compute bit for bit what its encoder computed (docs/map.md).
set_source_files_properties(pipeline/map/link_v2.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
include(GmmxDds)

# tools/: the gmmx command line.
file(GLOB GMMX_CLI_SOURCES CONFIGURE_DEPENDS tools/gmmx/*.cpp)
if(NOT GMMX_HAVE_DDS)
  list(FILTER GMMX_CLI_SOURCES EXCLUDE REGEX "/cmd_(robot|base|team)\\.cpp$")
endif()
add_executable(gmmx ${GMMX_CLI_SOURCES})
target_link_libraries(gmmx PRIVATE gmmx_pipeline gmmx_build_info_values CLI11::CLI11 nlohmann_json::nlohmann_json)
if(GMMX_HAVE_ROSBAG)
  target_link_libraries(gmmx PRIVATE gmmx_ros_bag)
endif()
if(GMMX_HAVE_DDS)
  target_link_libraries(gmmx PRIVATE gmmx_team)
endif()
gmmx_set_target_properties(gmmx)

if(GMMX_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GMMX_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# The installed package: libgmmx.so, headers, CMake and pkg-config files, scripts (cmake/GmmxInstall.cmake).
include(GmmxInstall)
if(GMMX_BUILD_PYTHON)
  add_subdirectory(python)
endif()
include(GmmxPackage)
