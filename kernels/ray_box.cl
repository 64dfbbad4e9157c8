/* Ray-box kernel (runtime/ray_box.h has the contract, kernels/ray_box.h the math). One work-item per
 * segment. */
#include "kernels/common.h"
#include "kernels/ray_box.h"

__kernel void ray_box(__global const float* origins,    /* 3 per origin */
                      __global const uint* origin_of,   /* per segment: its origin index */
                      __global const float* endpoints,  /* 3 per segment */
                      __global const float* boxes,      /* 6 per box */
                      const uint N, const uint B,
                      __global uint* masks) {           /* N */
  const uint i = get_global_id(0);
  if (i >= N) return;
  const uint g = origin_of[i];
  masks[i] = gmmx_segment_box_mask(origins[3 * g], origins[3 * g + 1], origins[3 * g + 2], endpoints[3 * i],
                                   endpoints[3 * i + 1], endpoints[3 * i + 2], boxes, B);
}
