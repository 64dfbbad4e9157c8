# Turns kernels/*.cl and kernels/*.h into one generated C++ source that maps a file name to its text,
# so the binary carries its device code and the OpenCL runtime resolves #include "kernels/x.h" itself.
function(gmmx_embed_kernels target)
  cmake_parse_arguments(ARG "" "OUTPUT" "SOURCES" ${ARGN})
  add_custom_command(
    OUTPUT ${ARG_OUTPUT}
    COMMAND ${CMAKE_COMMAND} -DOUTPUT=${ARG_OUTPUT} "-DSOURCES=${ARG_SOURCES}"
            -P ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/GmmxEmbedScript.cmake
    DEPENDS ${ARG_SOURCES} ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/GmmxEmbedScript.cmake
    COMMENT "Embedding OpenCL kernel sources"
    VERBATIM)
  add_custom_target(${target} DEPENDS ${ARG_OUTPUT})
endfunction()
