find_package(benchmark REQUIRED)
find_package(Armadillo REQUIRED)

# One executable per bench/bench_*.cpp. Each pairs gmmx with its baseline on identical inputs.
file(GLOB GMMX_BENCH_SOURCES CONFIGURE_DEPENDS bench_*.cpp)
foreach(src IN LISTS GMMX_BENCH_SOURCES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE gmmx_pipeline benchmark::benchmark ${ARMADILLO_LIBRARIES}
                        ${OCTOMAP_LIBRARIES} embree)
  target_include_directories(${name} PRIVATE ${ARMADILLO_INCLUDE_DIRS} ${OCTOMAP_INCLUDE_DIRS}
                             ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(${name} PRIVATE GMMX_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  gmmx_set_target_properties(${name})
endforeach()

# bench_planner times the frontier memory's search against the dense reference of the tests
# (built with GMMX_BUILD_TESTS).
if(TARGET gmmx_reference)
  target_link_libraries(bench_planner PRIVATE gmmx_reference)
  target_compile_definitions(bench_planner PRIVATE GMMX_HAVE_REFERENCE=1)
else()
  message(STATUS "GMMX_BUILD_TESTS is off: bench_planner is built without its dense-reference case")
endif()

# bench_sparse compares the block hash with OpenVDB (Debian libopenvdb-dev) when it is installed.
find_path(GMMX_OPENVDB_INCLUDE_DIR openvdb/openvdb.h)
find_library(GMMX_OPENVDB_LIBRARY openvdb)
if(GMMX_OPENVDB_INCLUDE_DIR AND GMMX_OPENVDB_LIBRARY)
  target_link_libraries(bench_sparse PRIVATE ${GMMX_OPENVDB_LIBRARY})
  target_compile_definitions(bench_sparse PRIVATE GMMX_HAVE_OPENVDB=1)
else()
  message(STATUS "OpenVDB not found: bench_sparse is built without its OpenVDB cases (install libopenvdb-dev)")
endif()

# bench_link compares link format v2 with zstd (Debian libzstd-dev, trained dictionaries) when it is
# installed.
find_path(GMMX_ZSTD_INCLUDE_DIR zdict.h)
find_library(GMMX_ZSTD_LIBRARY zstd)
if(GMMX_ZSTD_INCLUDE_DIR AND GMMX_ZSTD_LIBRARY)
  target_link_libraries(bench_link PRIVATE ${GMMX_ZSTD_LIBRARY})
  target_compile_definitions(bench_link PRIVATE GMMX_HAVE_ZSTD=1)
else()
  message(STATUS "zstd not found: bench_link is built without its zstd cases (install libzstd-dev)")
endif()

# tools/bench on one tiny filter in --quick mode: what it stores and the page it writes (no timing).
if(GMMX_BUILD_TESTS)
  add_test(NAME tools_bench COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/scripts/test_tools_bench.py
                                    ${PROJECT_SOURCE_DIR}/tools/bench $<TARGET_FILE_DIR:bench_map>)
  set_tests_properties(tools_bench PROPERTIES TIMEOUT 120 ENVIRONMENT "GMMX_BACKEND=cpu")
endif()
