# Generates a source with the version and `git describe` of the tree being built and compiles it as
# the object library `target`. It runs on every build but rewrites its output only when the text
# changes, so a new commit recompiles one file and relinks only the targets that link `target`.
function(gmmx_build_info target)
  cmake_parse_arguments(ARG "" "OUTPUT" "" ${ARGN})
  add_custom_target(${target}_generate
    BYPRODUCTS ${ARG_OUTPUT}
    COMMAND ${CMAKE_COMMAND} -DOUTPUT=${ARG_OUTPUT} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
            -DVERSION=${PROJECT_VERSION} -P ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/GmmxBuildInfoScript.cmake
    COMMENT "Recording the gmmx version and git revision"
    VERBATIM)
  add_library(${target} OBJECT ${ARG_OUTPUT})
  add_dependencies(${target} ${target}_generate)
  gmmx_set_target_properties(${target})
endfunction()
