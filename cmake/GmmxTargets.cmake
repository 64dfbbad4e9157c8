# One place that sets gmmx's own compile options: warnings as errors, frame pointers for perf,
# the target CPU and the sanitizers. Third-party code never sees these flags.
# ARCH flags: the target CPU of this target instead of GMMX_ARCH_FLAGS (cmake/GmmxIsa.cmake), for
# the fallback's ISA variants.
function(gmmx_set_target_properties target)
  cmake_parse_arguments(ARG "" "" "ARCH" ${ARGN})
  if(NOT ARG_ARCH)
    set(ARG_ARCH ${GMMX_ARCH_FLAGS})
  endif()
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align -Wunused -Woverloaded-virtual
    -Wnull-dereference -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough -Werror
    -fno-omit-frame-pointer
    # Position-independent code (CMAKE_POSITION_INDEPENDENT_CODE) without symbol interposition:
    # calls within libgmmx.so bind locally and stay inlinable, as in a non-PIC build.
    -fno-semantic-interposition
    # The SIMD kernels pass GCC vector types between inline functions of their own translation
    # unit; on a CPU narrower than the vector (AVX2 for a 16-lane float vector) GCC notes that the
    # ABI of such a call differs from an AVX-512 build's. Nothing crosses a library boundary.
    -Wno-psabi)
  target_compile_options(${target} PRIVATE ${ARG_ARCH})
  if(GMMX_SANITIZE)
    # GCC 12 reports false -Wmaybe-uninitialized in Eigen's AVX-512 reductions once the sanitizers
    # change inlining; the release build keeps the warning as an error.
    target_compile_options(${target} PRIVATE -Wno-maybe-uninitialized)
    target_compile_options(${target} PUBLIC -fsanitize=address,undefined -fno-sanitize-recover=undefined)
    target_link_options(${target} PUBLIC -fsanitize=address,undefined)
  endif()
endfunction()
