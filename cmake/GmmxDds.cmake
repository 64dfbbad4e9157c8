# Optional team support over Eclipse Cyclone DDS (docs/team.md): gmmx robot, gmmx base and gmmx team,
# built when Debian's cyclonedds-dev (the CMake config and libddsc) and cyclonedds-tools (idlc) are
# present. The IDL (pipeline/team/team_msgs.idl) is compiled by idlc at build time into C types and
# topic descriptors; only pipeline/team/dds/ sees them.

set(GMMX_HAVE_DDS OFF)
option(GMMX_WITH_DDS "Build the team commands (gmmx robot, base, team) when Cyclone DDS is present" ON)
if(NOT GMMX_WITH_DDS)
  message(STATUS "gmmx: team over DDS skipped (GMMX_WITH_DDS=OFF): gmmx robot/base/team and their tests are not built")
  return()
endif()

find_package(CycloneDDS QUIET CONFIG)
find_program(GMMX_IDLC_EXECUTABLE idlc)
set(_gmmx_dds_missing "")
if(NOT CycloneDDS_FOUND)
  list(APPEND _gmmx_dds_missing "CycloneDDS CMake config (cyclonedds-dev)")
endif()
if(NOT GMMX_IDLC_EXECUTABLE)
  list(APPEND _gmmx_dds_missing "idlc (cyclonedds-tools)")
endif()
if(_gmmx_dds_missing)
  message(STATUS "gmmx: team over DDS skipped (missing: ${_gmmx_dds_missing}; tools/setup installs them): "
                 "gmmx robot/base/team and their tests are not built")
  return()
endif()
set(GMMX_HAVE_DDS ON)
message(STATUS "gmmx: team over DDS found (Cyclone DDS ${CycloneDDS_VERSION}, ${GMMX_IDLC_EXECUTABLE})")

# The generated C (team_msgs.c/.h) in a library of its own, compiled without gmmx's C++ warning set.
idlc_generate(TARGET gmmx_team_msgs FILES ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/team/team_msgs.idl
              DEFAULT_EXTENSIBILITY final)
add_library(gmmx_team_types STATIC)
target_link_libraries(gmmx_team_types PRIVATE gmmx_team_msgs PUBLIC CycloneDDS::ddsc)
target_include_directories(gmmx_team_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})

file(GLOB GMMX_TEAM_DDS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/team/dds/*.cpp)
add_library(gmmx_team STATIC ${GMMX_TEAM_DDS_SOURCES})
target_link_libraries(gmmx_team PUBLIC gmmx_pipeline PRIVATE gmmx_team_types)
target_compile_definitions(gmmx_team PUBLIC GMMX_HAVE_DDS=1)
gmmx_set_target_properties(gmmx_team)
