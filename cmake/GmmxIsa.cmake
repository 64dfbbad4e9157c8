# The instruction set gmmx is compiled for.
#
# GMMX_NATIVE=ON (developer builds): everything with -march=native. GMMX_NATIVE=OFF (tools/package):
# everything for x86-64-v2, so the program runs on any x86-64 CPU of the last 15 years. In both, the
# CPU fallback (fallback/*.cpp, the SIMD kernels) is compiled once per ISA level of GMMX_ISA_LEVELS
# into namespace gmmx::fallback::isa_<level>, and fallback/dispatch.cpp picks one variant at run time
# (the best this CPU supports, or GMMX_ISA): a portable package still runs its kernels with AVX2 or
# AVX-512 where the CPU has them.
#
#   baseline  -march=x86-64-v2 (SSE4.2, POPCNT)
#   avx2      -march=x86-64-v3 (AVX2, FMA, BMI2, F16C, MOVBE)
#   avx512    -march=x86-64-v4 (AVX-512 F/BW/CD/DQ/VL), where the compiler knows it
#   native    -march=native (native builds only: what the rest of such a build uses)
include(CheckCXXCompilerFlag)

set(GMMX_ISA_FLAGS_baseline -march=x86-64-v2)
set(GMMX_ISA_FLAGS_avx2 -march=x86-64-v3)
set(GMMX_ISA_FLAGS_avx512 -march=x86-64-v4)
set(GMMX_ISA_FLAGS_native -march=native)

if(GMMX_NATIVE)
  set(GMMX_ARCH_FLAGS ${GMMX_ISA_FLAGS_native})
else()
  set(GMMX_ARCH_FLAGS ${GMMX_ISA_FLAGS_baseline})
endif()

# The levels compiled (GMMX_ISA_LEVELS): GMMX_FALLBACK_ISAS when set, else the portable levels the
# compiler supports and, in a native build, native too (chosen by default there; the others are
# compiled so that their tests run in every build). -DGMMX_FALLBACK_ISAS=native makes a native build
# compile the fallback once.
set(GMMX_FALLBACK_ISAS "" CACHE STRING
    "ISA levels the CPU fallback is compiled for, chosen at run time (baseline;avx2;avx512;native; empty: all the compiler supports)")
check_cxx_compiler_flag(-march=x86-64-v4 GMMX_COMPILER_HAS_X86_64_V4)
if(GMMX_FALLBACK_ISAS)
  set(GMMX_ISA_LEVELS ${GMMX_FALLBACK_ISAS})
else()
  set(GMMX_ISA_LEVELS baseline avx2)
  if(GMMX_COMPILER_HAS_X86_64_V4)
    list(APPEND GMMX_ISA_LEVELS avx512)
  endif()
  if(GMMX_NATIVE)
    list(APPEND GMMX_ISA_LEVELS native)
  endif()
endif()
foreach(level IN LISTS GMMX_ISA_LEVELS)
  if(NOT DEFINED GMMX_ISA_FLAGS_${level})
    message(FATAL_ERROR "GMMX_FALLBACK_ISAS: unknown ISA level '${level}' (baseline, avx2, avx512, native)")
  endif()
  if(level STREQUAL native AND NOT GMMX_NATIVE)
    message(FATAL_ERROR "GMMX_FALLBACK_ISAS: 'native' needs GMMX_NATIVE=ON (a portable build must not depend on the build machine)")
  endif()
endforeach()
if(CMAKE_INTERPROCEDURAL_OPTIMIZATION)
  message(FATAL_ERROR "gmmx: the fallback's ISA variants are plain relocatable objects; LTO is not supported")
endif()

# Eigen's alignment is part of the ABI and follows the ISA (a fixed-size member is 32-byte aligned
# with AVX, heap blocks carry Eigen's alignment header): every ISA variant of the fallback and every
# user of the installed library (cmake/GmmxInstall.cmake) is compiled with the values of the main
# flags, so structs holding Eigen members have one layout across the variants and the rest.
try_run(GMMX_EIGEN_ALIGN_RUN GMMX_EIGEN_ALIGN_COMPILED ${CMAKE_CURRENT_BINARY_DIR}/eigen-alignment
        ${CMAKE_CURRENT_LIST_DIR}/templates/eigen_alignment.cpp
        COMPILE_DEFINITIONS ${GMMX_ARCH_FLAGS} LINK_LIBRARIES Eigen3::Eigen
        RUN_OUTPUT_VARIABLE GMMX_EIGEN_ALIGN)
if(NOT GMMX_EIGEN_ALIGN_COMPILED OR NOT GMMX_EIGEN_ALIGN_RUN EQUAL 0)
  message(FATAL_ERROR "cannot determine Eigen's alignment (cmake/templates/eigen_alignment.cpp)")
endif()
list(GET GMMX_EIGEN_ALIGN 0 GMMX_EIGEN_MAX_ALIGN)
list(GET GMMX_EIGEN_ALIGN 1 GMMX_EIGEN_STATIC_ALIGN)
set(GMMX_EIGEN_DEFINITIONS EIGEN_MAX_ALIGN_BYTES=${GMMX_EIGEN_MAX_ALIGN} EIGEN_MAX_STATIC_ALIGN_BYTES=${GMMX_EIGEN_STATIC_ALIGN})
message(STATUS "gmmx: ${GMMX_ARCH_FLAGS}, fallback ISA levels ${GMMX_ISA_LEVELS}, Eigen alignment ${GMMX_EIGEN_MAX_ALIGN}/${GMMX_EIGEN_STATIC_ALIGN}")

# gmmx_add_isa_variants(target SOURCES src... DISPATCH src... LINK lib...)
# Makes the static library `target` from one variant of SOURCES per level of GMMX_ISA_LEVELS and
# the DISPATCH sources (compiled once, main flags). Each variant is an object library compiled with
# that level's -march and GMMX_FALLBACK_ISA=isa_<level> (the namespace its sources define their entry
# points in) and GMMX_FALLBACK_ISA_NAME="<level>", then linked into one relocatable object
# (cmake/GmmxIsaLocalize.cmake) in which every function outside that namespace is made local: the
# copies of inline and template functions (std::, Eigen, TBB) compiled for that level are then used by
# that variant only, never picked by the linker for code that runs on any CPU. Sets the target's
# GMMX_ISA_OBJECTS property to those objects (libgmmx.so takes them with the target's own objects).
function(gmmx_add_isa_variants target)
  cmake_parse_arguments(ARG "" "" "SOURCES;DISPATCH;LINK" ${ARGN})
  set(objects "")
  set(levels "")
  foreach(level IN LISTS GMMX_ISA_LEVELS)
    set(variant ${target}_${level})
    add_library(${variant} OBJECT ${ARG_SOURCES})
    target_link_libraries(${variant} PRIVATE ${ARG_LINK})
    target_compile_definitions(${variant} PRIVATE GMMX_FALLBACK_ISA=isa_${level} GMMX_FALLBACK_ISA_NAME="${level}"
                               ${GMMX_EIGEN_DEFINITIONS})
    gmmx_set_target_properties(${variant} ARCH ${GMMX_ISA_FLAGS_${level}})
    set(object ${CMAKE_CURRENT_BINARY_DIR}/isa/${variant}.o)
    add_custom_command(OUTPUT ${object}
      COMMAND ${CMAKE_COMMAND} -DOUTPUT=${object} "-DOBJECTS=$<TARGET_OBJECTS:${variant}>"
              -DNAMESPACE=isa_${level} -DLINKER=${CMAKE_LINKER} -DOBJCOPY=${CMAKE_OBJCOPY} -DNM=${CMAKE_NM}
              -P ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/GmmxIsaLocalize.cmake
      DEPENDS ${variant} $<TARGET_OBJECTS:${variant}> ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/GmmxIsaLocalize.cmake
      COMMENT "Fallback ISA variant ${level}: one object, its non-entry functions local"
      VERBATIM)
    set_source_files_properties(${object} PROPERTIES EXTERNAL_OBJECT TRUE GENERATED TRUE)
    list(APPEND objects ${object})
    list(APPEND levels ${level})
  endforeach()
  add_library(${target} STATIC ${ARG_DISPATCH} ${objects})
  target_link_libraries(${target} PUBLIC ${ARG_LINK})
  # The dispatcher's list of variants: X(level) for each level, in GMMX_ISA_LEVELS order.
  list(TRANSFORM levels PREPEND "X(")
  list(TRANSFORM levels APPEND ")")
  list(JOIN levels " " levels_x)
  set(header_dir ${CMAKE_CURRENT_BINARY_DIR}/generated/${target})
  file(CONFIGURE OUTPUT ${header_dir}/fallback/isa_levels.h
       CONTENT "// Generated by cmake/GmmxIsa.cmake: the ISA levels ${target} is compiled for.\n#define GMMX_FALLBACK_ISA_LEVELS(X) ${levels_x}\n")
  target_include_directories(${target} PRIVATE ${header_dir})
  gmmx_set_target_properties(${target})
  set_target_properties(${target} PROPERTIES GMMX_ISA_OBJECTS "${objects}")
endfunction()
