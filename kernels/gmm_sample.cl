/* GMM sampling kernel (runtime/gmm_sample.h has the contract, kernels/gmm_sample.h the math).
 * One work-item per sample: its component by binary search over the count offsets. */
#include "kernels/common.h"
#include "kernels/gmm_sample.h"

__kernel void gmm_sample(__global const float* factors,  /* GMMX_SAMPLE_FACTOR_STRIDE per component */
                         __global const uint* keys,      /* 2 per component: stream key lo, hi */
                         __global const uint* offsets,   /* M + 1 ascending sample offsets */
                         const uint M, const uint N, const uint seed_lo, const uint seed_hi,
                         __global float* out) {          /* 3 * N */
  const uint i = get_global_id(0);
  if (i >= N) return;
  /* Largest m with offsets[m] <= i (components with zero samples are skipped by the search). */
  uint lo = 0, hi = M;
  while (hi - lo > 1) {
    const uint mid = lo + (hi - lo) / 2;
    if (offsets[mid] <= i) lo = mid;
    else hi = mid;
  }
  const uint m = lo;
  float z[3];
  float x[3];
  gmmx_sample_normals(seed_lo, seed_hi, keys[2 * m], keys[2 * m + 1], i - offsets[m], z);
  gmmx_sample_transform(factors + GMMX_SAMPLE_FACTOR_STRIDE * m, z, x);
  out[3 * i + 0] = x[0];
  out[3 * i + 1] = x[1];
  out[3 * i + 2] = x[2];
}
