/* Windowed EM kernel (runtime/em_step.h has the contract, kernels/em_step.h the math and layouts).
 *
 * One work-group per (window, block of up to get_local_size(0) points). Each work-item evaluates
 * Eq. (1) for its point with a max-shifted log-sum-exp and leaves the responsibilities in local
 * memory; then the work-items share the component_count * 10 sums of Eqs. (2)-(4) of the block,
 * each summed over the block's points in order. The float partials of every block go to global
 * memory and the host reduces them in double in block order: deterministic, no fp64 needed. */
#include "kernels/common.h"
#include "kernels/em_step.h"

__kernel void em_step(__global const float* px, __global const float* py, __global const float* pz,
                      __global const uint* windows,      /* 4 per window: point offset, count, component offset, count */
                      __global const float* centres,     /* 3 per window */
                      __global const float* constants,   /* GMMX_EM_CONST_STRIDE per component */
                      __global const uint* groups,       /* 4 per group: window, first point (window-relative), count, partial offset */
                      __global float* partials,          /* GMMX_EM_STAT_STRIDE per component of each group */
                      __global float* ll_partials,       /* one per group */
                      __local float* resp,               /* local_size * max components */
                      __local float* local_xyz,          /* 3 * local_size */
                      __local float* local_ll) {         /* local_size */
  const uint g = get_group_id(0);
  const uint lid = get_local_id(0);
  const uint B = get_local_size(0);
  const uint w = groups[4 * g + 0];
  const uint first = groups[4 * g + 1];
  const uint count = groups[4 * g + 2];
  const uint out_offset = groups[4 * g + 3];
  const uint point_offset = windows[4 * w + 0];
  const uint comp_offset = windows[4 * w + 2];
  const uint M = windows[4 * w + 3];
  __global const float* c = constants + comp_offset * GMMX_EM_CONST_STRIDE;

  if (lid < count) {
    const uint p = point_offset + first + lid;
    const float x = px[p] - centres[3 * w + 0];
    const float y = py[p] - centres[3 * w + 1];
    const float z = pz[p] - centres[3 * w + 2];
    local_xyz[lid] = x;
    local_xyz[B + lid] = y;
    local_xyz[2 * B + lid] = z;
    float mx = GMMX_EM_LOG_PROB_FLOOR;
    for (uint m = 0; m < M; ++m) {
      __global const float* k = c + m * GMMX_EM_CONST_STRIDE;
      const float lp = gmmx_em_log_prob(k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], k[9], x, y, z);
      resp[m * B + lid] = lp;
      mx = fmax(mx, lp);
    }
    float sum = 0.0f;
    for (uint m = 0; m < M; ++m) {
      const float e = exp(resp[m * B + lid] - mx);
      resp[m * B + lid] = e;
      sum += e;
    }
    const float inv = 1.0f / sum;
    for (uint m = 0; m < M; ++m) resp[m * B + lid] *= inv;
    local_ll[lid] = mx + log(sum);
  }
  barrier(CLK_LOCAL_MEM_FENCE);

  for (uint t = lid; t < M * GMMX_EM_STAT_STRIDE; t += B) {
    const uint m = t / GMMX_EM_STAT_STRIDE;
    const uint s = t % GMMX_EM_STAT_STRIDE;
    const float ux = c[m * GMMX_EM_CONST_STRIDE + 0];
    const float uy = c[m * GMMX_EM_CONST_STRIDE + 1];
    const float uz = c[m * GMMX_EM_CONST_STRIDE + 2];
    float acc = 0.0f;
    for (uint q = 0; q < count; ++q) {
      const float r = resp[m * B + q];
      const float dx = local_xyz[q] - ux;
      const float dy = local_xyz[B + q] - uy;
      const float dz = local_xyz[2 * B + q] - uz;
      float f;
      switch (s) {
        case 0: f = 1.0f; break;
        case 1: f = dx; break;
        case 2: f = dy; break;
        case 3: f = dz; break;
        case 4: f = dx * dx; break;
        case 5: f = dx * dy; break;
        case 6: f = dx * dz; break;
        case 7: f = dy * dy; break;
        case 8: f = dy * dz; break;
        default: f = dz * dz; break;
      }
      acc += r * f;
    }
    partials[out_offset + t] = acc;
  }
  if (lid == 0) {
    float acc = 0.0f;
    for (uint q = 0; q < count; ++q) acc += local_ll[q];
    ll_partials[g] = acc;
  }
}
