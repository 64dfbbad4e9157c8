# Generates a source with the version and `git describe` of the tree being built. It runs on every
# build but rewrites its output only when the text changes, so a new commit recompiles one file.
function(gmmx_build_info)
  cmake_parse_arguments(ARG "" "OUTPUT" "" ${ARGN})
  add_custom_target(gmmx_build_info
    BYPRODUCTS ${ARG_OUTPUT}
    COMMAND ${CMAKE_COMMAND} -DOUTPUT=${ARG_OUTPUT} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
            -DVERSION=${PROJECT_VERSION} -P ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/GmmxBuildInfoScript.cmake
    COMMENT "Recording the gmmx version and git revision"
    VERBATIM)
endfunction()
