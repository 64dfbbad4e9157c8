/* Shared by OpenCL C and C++: the few macros that let kernels/<name>.h per-element math compile in
 * both languages, so the CPU fallback includes the very same formulas as the device code. Write
 * these headers in the common subset: scalar float/double/int/uint, no references, no templates,
 * no overloading, pointers qualified with GMMX_GLOBAL / GMMX_PRIVATE. */
#ifndef GMMX_KERNELS_COMMON_H
#define GMMX_KERNELS_COMMON_H

#ifdef __OPENCL_C_VERSION__
#define GMMX_FN inline
#define GMMX_GLOBAL __global
#define GMMX_CONSTANT __constant
#define GMMX_PRIVATE __private
#if defined(GMMX_HAVE_FP64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif
typedef uint gmmx_u32;
typedef int gmmx_i32;
typedef ulong gmmx_u64;
#else
#include <math.h>
#include <stdint.h>
#define GMMX_FN static inline
#define GMMX_GLOBAL
#define GMMX_CONSTANT
#define GMMX_PRIVATE
typedef uint32_t gmmx_u32;
typedef int32_t gmmx_i32;
typedef uint64_t gmmx_u64;
#endif

#endif /* GMMX_KERNELS_COMMON_H */
