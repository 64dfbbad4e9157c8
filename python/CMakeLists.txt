# The Python module gmmx (pybind11 from Debian's python3-pybind11): _gmmx, the compiled part, is
# built into ${CMAKE_BINARY_DIR}/python/gmmx beside links to the pure-Python files, so
# PYTHONPATH=<build>/python imports the package from the build tree; setup.py installs it.
if(GMMX_SANITIZE)
  # An extension module built with ASan only loads with the ASan runtime preloaded into Python.
  message(STATUS "gmmx: Python module skipped in sanitizer builds")
  return()
endif()
set(GMMX_PYTHON /usr/bin/python3 CACHE FILEPATH "Python interpreter the module is built for and tested with")
set(PYBIND11_FINDPYTHON ON)
set(Python_EXECUTABLE ${GMMX_PYTHON})
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "gmmx: Python module skipped (pybind11 not found: Debian python3-pybind11, tools/setup installs it)")
  return()
endif()

set(GMMX_PYTHON_PACKAGE ${CMAKE_BINARY_DIR}/python/gmmx)
# NO_EXTRAS: no LTO (the static libraries it links are not LTO objects; it only slowed the link).
pybind11_add_module(_gmmx MODULE NO_EXTRAS src/module.cpp)
target_link_libraries(_gmmx PRIVATE gmmx_pipeline gmmx_build_info_values)
set_target_properties(_gmmx PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${GMMX_PYTHON_PACKAGE})
gmmx_set_target_properties(_gmmx)
file(MAKE_DIRECTORY ${GMMX_PYTHON_PACKAGE})
foreach(f __init__.py _gmmx.pyi py.typed)
  file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR}/gmmx/${f} ${GMMX_PYTHON_PACKAGE}/${f} SYMBOLIC)
endforeach()

if(GMMX_BUILD_TESTS)
  # pytest from Debian (python3-pytest); exit status 5 ("no tests collected") fails the test too.
  add_test(NAME python_gmmx
           COMMAND ${GMMX_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_gmmx PROPERTIES TIMEOUT 600
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;GMMX_CLI=$<TARGET_FILE:gmmx>;GMMX_SHARED_DATA=${PROJECT_SOURCE_DIR}/../shared/data;GMMX_BACKEND=cpu;GMMX_CACHE_DIR=${CMAKE_BINARY_DIR}/cache")
  # The example (it skips with a message when ../shared/data is absent).
  add_test(NAME python_example_fit_velodyne
           COMMAND ${GMMX_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/examples/fit_velodyne.py --out ${CMAKE_BINARY_DIR}/velodyne_gmm.png)
  set_tests_properties(python_example_fit_velodyne PROPERTIES TIMEOUT 300 ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python")
  add_test(NAME python_pip_install
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tests/pip_install_test ${GMMX_PYTHON} ${CMAKE_BINARY_DIR} ${CMAKE_BINARY_DIR}/pip-test)
  set_tests_properties(python_pip_install PROPERTIES TIMEOUT 300)
endif()

# Installed beside the library (the .deb puts it in Debian's dist-packages).
set(GMMX_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING "Install directory of the Python package, below the prefix")
install(TARGETS _gmmx LIBRARY DESTINATION ${GMMX_PYTHON_INSTALL_DIR}/gmmx COMPONENT python)
install(FILES gmmx/__init__.py gmmx/_gmmx.pyi gmmx/py.typed DESTINATION ${GMMX_PYTHON_INSTALL_DIR}/gmmx COMPONENT python)
