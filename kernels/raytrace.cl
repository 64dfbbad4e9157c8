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

/* One work-item per ray. origin_mode 0: group_begin has group_count + 1 ascending offsets and ray i
 * belongs to the group g with group_begin[g] <= i < group_begin[g + 1]; 1: one origin per ray. boxes:
 * box_count x 6 ints (lo xyz, hi xyz). */
__kernel void raytrace_mark(__global const float* origins, __global const float* endpoints,
                            __global const uchar* occupied, __global const uint* group_begin, uint group_count,
                            uint origin_mode, uint ray_count, __global const int* boxes, uint box_count,
                            float gx, float gy, float gz, float inv_res, float max_range, int nx, int ny,
                            __global uint* mask) {
  const uint i = (uint)get_global_id(0);
  if (i >= ray_count) return;
  uint g = i;
  if (origin_mode == 0u) {
    /* Largest g with group_begin[g] <= i. */
    uint lo = 0u, hi = group_count;
    while (hi - lo > 1u) {
      const uint mid = (lo + hi) >> 1;
      if (group_begin[mid] <= i) lo = mid; else hi = mid;
    }
    g = lo;
  }
  float s[3], e[3];
  int occ;
  gmmx_rt_prepare(origins[3 * g], origins[3 * g + 1], origins[3 * g + 2], endpoints[3 * i], endpoints[3 * i + 1],
                  endpoints[3 * i + 2], occupied[i] != 0, max_range, gx, gy, gz, inv_res, s, e, &occ);
  for (uint b = 0; b < box_count; ++b) {
    __global const int* bx = boxes + 6 * b;
    gmmx_rt_trace_box(s[0], s[1], s[2], e[0], e[1], e[2], occ, bx[0], bx[1], bx[2], bx[3], bx[4], bx[5], nx, ny,
                      mask);
  }
}
