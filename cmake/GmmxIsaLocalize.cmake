# One ISA variant of the fallback as one relocatable object (cmake/GmmxIsa.cmake):
#   ld -r OBJECTS                 the variant's objects in one (its COMDAT copies merged once)
#   objcopy -R .group             its COMDAT groups dissolved: the final link must not replace this
#                                 variant's copy of an inline function by another variant's, or the
#                                 other way round
#   objcopy --localize-symbols    every defined function, and every vtable, outside namespace
#                                 NAMESPACE made local: std::, Eigen and TBB code compiled for this
#                                 level stays private to it. Data (guards, statics, typeinfo) stays
#                                 global and shared.
# Usage: cmake -DOUTPUT=o -DOBJECTS=a.o;b.o -DNAMESPACE=isa_x -DLINKER=ld -DOBJCOPY=objcopy -DNM=nm -P GmmxIsaLocalize.cmake
foreach(var OUTPUT OBJECTS NAMESPACE LINKER OBJCOPY NM)
  if(NOT DEFINED ${var} OR "${${var}}" STREQUAL "")
    message(FATAL_ERROR "GmmxIsaLocalize.cmake: ${var} is not set")
  endif()
endforeach()

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "GmmxIsaLocalize.cmake: '${ARGN}' failed (${rc}): ${err}")
  endif()
  set(run_output "${out}" PARENT_SCOPE)
endfunction()

set(merged ${OUTPUT}.merged.o)
set(flat ${OUTPUT}.flat.o)
set(list_file ${OUTPUT}.localize.txt)
run(${LINKER} -r -o ${merged} ${OBJECTS})
run(${OBJCOPY} -R .group ${merged} ${flat})
run(${NM} --defined-only --format=posix ${flat})

# Mangled names spell a namespace as <length><name> at its first use.
string(LENGTH "${NAMESPACE}" ns_length)
set(ns_mangled "${ns_length}${NAMESPACE}")
string(REPLACE "\n" ";" lines "${run_output}")
set(localize "")
set(entries 0)
foreach(line IN LISTS lines)
  # posix format: "name type value size"
  if(NOT line MATCHES "^([^ ]+) ([A-Za-z]) ")
    continue()
  endif()
  set(name ${CMAKE_MATCH_1})
  set(type ${CMAKE_MATCH_2})
  string(FIND "${name}" "${ns_mangled}" in_namespace)
  if(NOT in_namespace EQUAL -1)
    if(type STREQUAL "T")
      math(EXPR entries "${entries} + 1")
    endif()
    continue()
  endif()
  if(type MATCHES "^[TWi]$" OR (name MATCHES "^_ZT[VTC]" AND type MATCHES "^[A-Z]$"))
    string(APPEND localize "${name}\n")
  endif()
endforeach()
if(entries EQUAL 0)
  message(FATAL_ERROR "GmmxIsaLocalize.cmake: ${OBJECTS} define no function in namespace ${NAMESPACE}: "
                      "each fallback/*.cpp defines its entry points in namespace gmmx::fallback::GMMX_FALLBACK_ISA")
endif()
file(WRITE ${list_file} "${localize}")
run(${OBJCOPY} --localize-symbols=${list_file} ${flat} ${OUTPUT})
file(REMOVE ${merged} ${flat})
