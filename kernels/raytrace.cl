/* Batched ray tracing (runtime/raytrace.h), pass 1 on the device: each work-item traces one ray and
 * ORs 2-bit marks into the mask with atomic_or (skipped when the bits are already set, which most
 * cells near the sensor are). The grid itself is host-resident, so pass 2 (gmmx_rt_apply_cell of
 * kernels/raytrace.h) runs where the grid lives: reading back the mask moves 2 bits per cell, against
 * 40 bits per cell each way for shipping the log-odds and flags to the device and back. */
/* Bitwise parity with the CPU fallback (compiled with fp-contract=off): no contraction into FMAs;
 * the host builds this program with -cl-fp32-correctly-rounded-divide-sqrt. */
#pragma OPENCL FP_CONTRACT OFF
#define GMMX_RT_MARK(mask, word, bits)                 \
  do {                                                 \
    const uint gmmx_rt_bits_ = (bits);                 \
    __global uint* gmmx_rt_w_ = (mask) + (word);       \
    if ((*gmmx_rt_w_ & gmmx_rt_bits_) != gmmx_rt_bits_) \
      atomic_or(gmmx_rt_w_, gmmx_rt_bits_);            \
  } while (0)
#include "kernels/raytrace.h"

/* The origin group of ray i. origin_mode 0: group_begin has group_count + 1 ascending offsets and
 * ray i belongs to the group g with group_begin[g] <= i < group_begin[g + 1]; 1: one origin per ray. */
uint gmmx_rt_group_of(uint i, __global const uint* group_begin, uint group_count, uint origin_mode) {
  if (origin_mode != 0u) return i;
  uint lo = 0u, hi = group_count;
  while (hi - lo > 1u) {
    const uint mid = (lo + hi) >> 1;
    if (group_begin[mid] <= i) lo = mid; else hi = mid;
  }
  return lo;
}

/* One work-item per ray. boxes: box_count x 6 ints (lo xyz, hi xyz). stop_mode, barrier, target:
 * step 5 of kernels/raytrace.h (0: unused, any one-word buffers). */
__kernel void raytrace_mark(__global const float* origins, __global const float* endpoints,
                            __global const uchar* occupied, __global const uint* group_begin, uint group_count,
                            uint origin_mode, uint ray_count, __global const int* boxes, uint box_count,
                            float gx, float gy, float gz, float inv_res, float max_range, int nx, int ny,
                            __global uint* mask, int stop_mode, __global const uint* barrier,
                            __global const uint* target) {
  const uint i = (uint)get_global_id(0);
  if (i >= ray_count) return;
  const uint g = gmmx_rt_group_of(i, group_begin, group_count, origin_mode);
  float s[3], e[3];
  int occ;
  gmmx_rt_prepare(origins[3 * g], origins[3 * g + 1], origins[3 * g + 2], endpoints[3 * i], endpoints[3 * i + 1],
                  endpoints[3 * i + 2], occupied[i] != 0, max_range, gx, gy, gz, inv_res, s, e, &occ);
  for (uint b = 0; b < box_count; ++b) {
    __global const int* bx = boxes + 6 * b;
    gmmx_rt_trace_box(s[0], s[1], s[2], e[0], e[1], e[2], occ, bx[0], bx[1], bx[2], bx[3], bx[4], bx[5], nx, ny,
                      mask, stop_mode, barrier, target);
  }
}

/* The occupied bit of the cell each occupied ray ends in (within max_range, inside the nx x ny x nz
 * grid), ORed into barrier: the stopping walk's surfaces (step 5 of kernels/raytrace.h). */
__kernel void raytrace_mark_ends(__global const float* origins, __global const float* endpoints,
                                 __global const uchar* occupied, __global const uint* group_begin, uint group_count,
                                 uint origin_mode, uint ray_count, float gx, float gy, float gz, float inv_res,
                                 float max_range, int nx, int ny, int nz, __global uint* barrier) {
  const uint i = (uint)get_global_id(0);
  if (i >= ray_count || occupied[i] == 0) return;
  const uint g = gmmx_rt_group_of(i, group_begin, group_count, origin_mode);
  float s[3], e[3];
  int occ;
  gmmx_rt_prepare(origins[3 * g], origins[3 * g + 1], origins[3 * g + 2], endpoints[3 * i], endpoints[3 * i + 1],
                  endpoints[3 * i + 2], 1, max_range, gx, gy, gz, inv_res, s, e, &occ);
  const int cx = gmmx_rt_floor_to_int(e[0]), cy = gmmx_rt_floor_to_int(e[1]), cz = gmmx_rt_floor_to_int(e[2]);
  if (!occ || cx < 0 || cy < 0 || cz < 0 || cx >= nx || cy >= ny || cz >= nz) return;
  const uint lin = (uint)(cx + nx * (cy + ny * cz));
  GMMX_RT_MARK(barrier, lin >> 4, GMMX_RT_MARK_OCCUPIED << (2u * (lin & 15u)));
}
