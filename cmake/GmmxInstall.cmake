# The installed package (`cmake --install`, tools/package): libgmmx.so built from the static
# pieces, the headers under include/gmmx/, the CLI, the plotting scripts in share/gmmx/scripts, a
# CMake package (find_package(gmmx) -> gmmx::gmmx) and gmmx.pc.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# One shared library holding pipeline/, runtime/ and fallback/ (their objects are position
# independent for this and the Python module). Its private dependencies (embree, OctoMap, OpenCL,
# zlib, bzip2, OpenMP) stay inside; users see only what the public headers include.
# The objects come in as sources; linking the static libraries too brings their dependencies (the
# archives themselves then add nothing: every symbol is already defined).
# gmmx_fallback's ISA variants are prebuilt objects (cmake/GmmxIsa.cmake), not in its TARGET_OBJECTS.
add_library(gmmx_shared SHARED $<TARGET_OBJECTS:gmmx_pipeline> $<TARGET_OBJECTS:gmmx_runtime>
                               $<TARGET_OBJECTS:gmmx_fallback> $<TARGET_PROPERTY:gmmx_fallback,GMMX_ISA_OBJECTS>)
target_link_libraries(gmmx_shared PRIVATE gmmx_pipeline gmmx_build_info_values)
target_link_libraries(gmmx_shared INTERFACE Eigen3::Eigen TBB::tbb nlohmann_json::nlohmann_json Threads::Threads)
target_link_options(gmmx_shared PRIVATE -Wl,--no-undefined)
target_include_directories(gmmx_shared INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/gmmx>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
if(GMMX_WITH_OPENCL)
  target_compile_definitions(gmmx_shared INTERFACE GMMX_HAVE_OPENCL=1)
endif()
# Eigen's alignment is part of the ABI and follows the ISA: with -march=native on an AVX machine a
# fixed-size Eigen member is 32-byte aligned and heap blocks carry Eigen's own alignment header, so
# a user compiled for plain x86-64 would lay out Pose and free Points differently. The installed
# interface fixes both alignments to the library's values (cmake/GmmxIsa.cmake; any ISA can use a
# larger alignment).
target_compile_definitions(gmmx_shared INTERFACE ${GMMX_EIGEN_DEFINITIONS})
set_target_properties(gmmx_shared PROPERTIES OUTPUT_NAME gmmx EXPORT_NAME gmmx
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
add_library(gmmx::gmmx ALIAS gmmx_shared)

install(TARGETS gmmx_shared EXPORT gmmxTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT library
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gmmx)
install(TARGETS gmmx RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT cli)
foreach(dir kernels runtime pipeline)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gmmx COMPONENT library
          FILES_MATCHING PATTERN "*.h")
endforeach()
# tools/gmmx/paths.cpp finds the scripts at <bin>/../share/gmmx/scripts.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/tools/scripts/ DESTINATION ${CMAKE_INSTALL_DATADIR}/gmmx/scripts
        COMPONENT cli FILES_MATCHING PATTERN "*.py")
# The build tree mirrors that layout beside the binary (a link, so script edits need no rebuild).
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/share/gmmx)
file(CREATE_LINK ${PROJECT_SOURCE_DIR}/tools/scripts ${CMAKE_BINARY_DIR}/share/gmmx/scripts SYMBOLIC)

set(GMMX_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/gmmx)
install(EXPORT gmmxTargets NAMESPACE gmmx:: DESTINATION ${GMMX_CMAKE_DIR} COMPONENT library)
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/templates/gmmxConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/gmmxConfig.cmake INSTALL_DESTINATION ${GMMX_CMAKE_DIR}
  PATH_VARS CMAKE_INSTALL_BINDIR CMAKE_INSTALL_DATADIR)
# 0.x: a minor version may break the API, so only the same MAJOR.MINOR is compatible.
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/gmmxConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gmmxConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/gmmxConfigVersion.cmake
        DESTINATION ${GMMX_CMAKE_DIR} COMPONENT library)

# gmmx.pc, relocatable: the prefix is found from the .pc file's own directory.
file(RELATIVE_PATH GMMX_PC_TO_PREFIX ${CMAKE_INSTALL_FULL_LIBDIR}/pkgconfig ${CMAKE_INSTALL_PREFIX})
string(REGEX REPLACE "/$" "" GMMX_PC_TO_PREFIX "${GMMX_PC_TO_PREFIX}")
set(GMMX_PC_CFLAGS "-DEIGEN_MAX_ALIGN_BYTES=${GMMX_EIGEN_MAX_ALIGN} -DEIGEN_MAX_STATIC_ALIGN_BYTES=${GMMX_EIGEN_STATIC_ALIGN}")
if(GMMX_WITH_OPENCL)
  string(APPEND GMMX_PC_CFLAGS " -DGMMX_HAVE_OPENCL=1")
endif()
configure_file(${CMAKE_CURRENT_LIST_DIR}/templates/gmmx.pc.in ${CMAKE_CURRENT_BINARY_DIR}/gmmx.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gmmx.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT library)
