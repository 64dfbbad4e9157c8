# One place that sets gmmx's own compile options: warnings as errors, frame pointers for perf,
# the target CPU and the sanitizers. Third-party code never sees these flags.
function(gmmx_set_target_properties target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align -Wunused -Woverloaded-virtual
    -Wnull-dereference -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough -Werror
    -fno-omit-frame-pointer)
  if(GMMX_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  endif()
  if(GMMX_SANITIZE)
    target_compile_options(${target} PUBLIC -fsanitize=address,undefined -fno-sanitize-recover=undefined)
    target_link_options(${target} PUBLIC -fsanitize=address,undefined)
  endif()
endfunction()
