find_package(GTest REQUIRED)
include(GoogleTest)

# tests/reference/: slow, obviously correct double-precision implementations.
file(GLOB GMMX_REFERENCE_SOURCES CONFIGURE_DEPENDS reference/*.cpp)
if(GMMX_REFERENCE_SOURCES)
  add_library(gmmx_reference STATIC ${GMMX_REFERENCE_SOURCES})
  target_link_libraries(gmmx_reference PUBLIC gmmx_pipeline Eigen3::Eigen)
  target_include_directories(gmmx_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  gmmx_set_target_properties(gmmx_reference)
else()
  add_library(gmmx_reference INTERFACE)
endif()

# Shared test helpers (backend parameterisation, data paths).
add_library(gmmx_test_support STATIC support/test_support.cpp support/map_reference.cpp)
target_link_libraries(gmmx_test_support PUBLIC gmmx_pipeline GTest::gtest ${OCTOMAP_LIBRARIES})
target_include_directories(gmmx_test_support PRIVATE ${OCTOMAP_INCLUDE_DIRS})
target_include_directories(gmmx_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(gmmx_test_support PUBLIC
  GMMX_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  GMMX_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  GMMX_PYTHON="/usr/bin/python3"
  GMMX_CLI="$<TARGET_FILE:gmmx>")
gmmx_set_target_properties(gmmx_test_support)

# One executable per tests/test_*.cpp, so each suite builds and runs on its own.
file(GLOB GMMX_TEST_SOURCES CONFIGURE_DEPENDS test_*.cpp)
foreach(src IN LISTS GMMX_TEST_SOURCES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE gmmx_test_support gmmx_reference gmmx_pipeline
                        GTest::gtest GTest::gtest_main ${OCTOMAP_LIBRARIES} embree)
  target_include_directories(${name} PRIVATE ${OCTOMAP_INCLUDE_DIRS})
  add_dependencies(${name} gmmx)
  gmmx_set_target_properties(${name})
  # The coverage ground truth is cached (pipeline/sim/reachable.h): in the build tree, not the home.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600
                       ENVIRONMENT "GMMX_CACHE_DIR=${CMAKE_BINARY_DIR}/cache")
endforeach()
add_subdirectory(install)

# The CPU fallback's ISA variants (cmake/GmmxIsa.cmake): the kernels' reference tests on the CPU
# backend once more under each compiled level (GMMX_ISA=level); a level this CPU cannot run is
# reported as skipped. test_fallback_isa compares the variants with each other directly.
foreach(level IN LISTS GMMX_ISA_LEVELS)
  foreach(t test_em_step test_raytrace test_ray_box test_gmm_sample test_csqmi test_mapping_fit)
    add_test(NAME isa_${level}.${t} COMMAND ${t} "--gtest_filter=*/cpu:EmStepCpu.*:CsqmiMath.*:Kmeans.*")
    set_tests_properties(isa_${level}.${t} PROPERTIES ENVIRONMENT "GMMX_ISA=${level};GMMX_CACHE_DIR=${CMAKE_BINARY_DIR}/cache"
                         SKIP_REGULAR_EXPRESSION "GMMX_ISA=${level}: this CPU does not support" TIMEOUT 600)
  endforeach()
endforeach()
# A portable build has AVX code only inside the variants: no global function outside them uses it.
if(NOT GMMX_NATIVE AND "avx2" IN_LIST GMMX_ISA_LEVELS)
  add_test(NAME isa_no_avx_outside_variants COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_isa_leaks.py
           $<TARGET_FILE:gmmx> $<TARGET_FILE:gmmx_shared>)
endif()

# The include direction of the layout (kernels/ <- fallback/ <- runtime/ <- pipeline/, onboard never
# harness): the tree must pass, and each rule must catch a planted violation.
add_test(NAME layering COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layering.py ${PROJECT_SOURCE_DIR})
add_test(NAME layering_self_test COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layering.py --self-test)

# tests/fault/: a library preloaded ahead of the OpenCL ICD loader that makes chosen OpenCL calls
# fail (test_fault_injection). Not sanitized: it is loaded into the CLI before anything else.
if(GMMX_WITH_OPENCL)
  add_library(gmmx_cl_fault SHARED fault/cl_fault.cpp)
  target_include_directories(gmmx_cl_fault PRIVATE ${OpenCL_INCLUDE_DIRS})
  target_compile_definitions(gmmx_cl_fault PRIVATE CL_TARGET_OPENCL_VERSION=120)
  target_compile_options(gmmx_cl_fault PRIVATE -Wall -Wextra -Wpedantic -Werror)
  target_link_libraries(gmmx_cl_fault PRIVATE ${CMAKE_DL_LIBS})
  add_dependencies(test_fault_injection gmmx_cl_fault)
  target_compile_definitions(test_fault_injection PRIVATE GMMX_CL_FAULT_LIBRARY="$<TARGET_FILE:gmmx_cl_fault>")
else()
  target_compile_definitions(test_fault_injection PRIVATE GMMX_CL_FAULT_LIBRARY="")
endif()

# ROS bag tests (cmake/GmmxRos.cmake): the bag writer sees ROS and builds as C++17; without ROS the
# suites report their tests as skipped.
if(GMMX_HAVE_ROSBAG)
  add_library(gmmx_test_bag_writer STATIC support/bag_writer.cpp)
  set_target_properties(gmmx_test_bag_writer PROPERTIES CXX_STANDARD 17)
  target_include_directories(gmmx_test_bag_writer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_include_directories(gmmx_test_bag_writer SYSTEM PRIVATE ${GMMX_ROS_INCLUDE_DIRS})
  target_link_libraries(gmmx_test_bag_writer PUBLIC gmmx_ros_bag_reader PRIVATE ${GMMX_ROSBAG_LIBRARIES})
  gmmx_set_target_properties(gmmx_test_bag_writer)
  add_library(gmmx_test_drive_bag STATIC support/drive_bag.cpp)
  target_link_libraries(gmmx_test_drive_bag PUBLIC gmmx_test_bag_writer gmmx_test_support)
  gmmx_set_target_properties(gmmx_test_drive_bag)
  foreach(t test_map_bag test_pointcloud2)
    target_link_libraries(${t} PRIVATE gmmx_ros_bag gmmx_test_drive_bag)
  endforeach()
endif()
if(GMMX_HAVE_ROSCPP)
  add_executable(gmmx_node_probe support/node_probe.cpp)
  set_target_properties(gmmx_node_probe PROPERTIES CXX_STANDARD 17)
  target_include_directories(gmmx_node_probe SYSTEM PRIVATE ${GMMX_ROS_INCLUDE_DIRS})
  target_link_libraries(gmmx_node_probe PRIVATE ${GMMX_ROSCPP_LIBRARIES})
  gmmx_set_target_properties(gmmx_node_probe)
  target_link_libraries(test_gmmx_node PRIVATE gmmx_ros_bag gmmx_test_drive_bag)
  target_compile_definitions(test_gmmx_node PRIVATE GMMX_NODE="$<TARGET_FILE:gmmx_node>"
                             GMMX_NODE_PROBE="$<TARGET_FILE:gmmx_node_probe>")
  add_dependencies(test_gmmx_node gmmx_node gmmx_node_probe)
endif()

# Team tests over DDS (cmake/GmmxDds.cmake): without Cyclone DDS they report their tests as skipped.
if(GMMX_HAVE_DDS)
  target_compile_definitions(test_team PRIVATE GMMX_HAVE_DDS=1)
endif()
