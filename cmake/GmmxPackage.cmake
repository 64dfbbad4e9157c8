# The Debian package (tools/package: cpack -G DEB in a build configured for /usr): the CLI,
# libgmmx.so, headers, CMake and pkg-config files, scripts and the Python module, one package.
set(CPACK_PACKAGE_NAME gmmx)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "gmmx developers <gmmx@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION "gmmx: LiDAR scans to Gaussian mixture model maps, occupancy reconstruction and an
 information-theoretic exploration planner (Tabib et al., RSS 2019). Command line, C++ library
 (CMake package gmmx::gmmx, pkg-config gmmx), Python module (import gmmx).")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
# Runtime libraries from dpkg-shlibdeps; the headers' dependencies and the Python side by hand.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_GENERATE_SHLIBS ON)  # shlibs file and the ldconfig trigger for libgmmx.so
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libeigen3-dev, libtbb-dev, nlohmann-json3-dev, python3, python3-numpy")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "python3-matplotlib, pocl-opencl-icd")
set(CPACK_GENERATOR DEB)
include(CPack)
