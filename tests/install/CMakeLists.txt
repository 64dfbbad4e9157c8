# test_config compares rt::build_info() with `gmmx --version`: the revision object is linked only
# where it is used (CMakeLists.txt).
target_link_libraries(test_config PRIVATE gmmx_build_info_values)

# Install test: `cmake --install` into a temporary prefix (a copy, seconds), then a downstream
# project built against it with find_package(gmmx) and with pkg-config. Not in sanitizer builds:
# the consumer would need the ASan runtime first in its libraries.
if(GMMX_SANITIZE)
  return()
endif()
set(GMMX_INSTALL_WORK ${CMAKE_BINARY_DIR}/install-test)
set(GMMX_INSTALL_SCAN ${PROJECT_SOURCE_DIR}/../shared/data/velodyne-hdl32/251370668.pcd)
set(run ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer)
add_test(NAME gmmx_install_prefix COMMAND ${run} install ${CMAKE_BINARY_DIR} ${GMMX_INSTALL_WORK} ${GMMX_INSTALL_SCAN})
add_test(NAME gmmx_install_find_package COMMAND ${run} cmake ${CMAKE_BINARY_DIR} ${GMMX_INSTALL_WORK} ${GMMX_INSTALL_SCAN})
add_test(NAME gmmx_install_pkgconfig COMMAND ${run} pkgconfig ${CMAKE_BINARY_DIR} ${GMMX_INSTALL_WORK} ${GMMX_INSTALL_SCAN})
set_tests_properties(gmmx_install_prefix PROPERTIES FIXTURES_SETUP gmmx_installed TIMEOUT 120)
set_tests_properties(gmmx_install_find_package gmmx_install_pkgconfig PROPERTIES FIXTURES_REQUIRED gmmx_installed TIMEOUT 300)
