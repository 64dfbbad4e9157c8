/* GMM sampling: per-sample math shared by kernels/gmm_sample.cl and fallback/gmm_sample.cpp.
 *
 * Component factors, GMMX_SAMPLE_FACTOR_STRIDE floats each, computed on the host in double:
 *   [0..2] mean mu (m)
 *   [3..8] L = lower-triangular Cholesky factor of the covariance, Sigma = L L^T, stored
 *          l00 l10 l11 l20 l21 l22 (m)
 * Sample j of a component with 64-bit stream key k, for the 64-bit seed s, is a pure function of
 * (s, k, j): one Philox4x32-10 block with key {s_lo, s_hi} and counter {j, k_lo, k_hi, 0} gives four
 * 32-bit words u0..u3; each becomes a uniform in (0, 1) exactly, ((u >> 8) + 0.5) * 2^-24; the
 * Box-Muller transform turns (u0, u1) into the normals z0, z1 and (u2, u3) into z2; and
 * x = mu + L z. The integer part is bit-identical on every backend; the float log/sqrt/cos/sin
 * differ by a few ulp between libm and an OpenCL device, so samples agree to ~1e-6 relative. */
#ifndef GMMX_KERNELS_GMM_SAMPLE_H
#define GMMX_KERNELS_GMM_SAMPLE_H

#include "kernels/common.h"

#include <Random123/philox.h>

#define GMMX_SAMPLE_FACTOR_STRIDE 9
#define GMMX_SAMPLE_TWO_PI 6.28318530717958647692f

/* Uniform in (0, 1) from 24 random bits, exact in float. */
GMMX_FN float gmmx_sample_uniform(gmmx_u32 u) { return ((float)(u >> 8) + 0.5f) * 5.9604644775390625e-8f; }

/* The three standard normals of sample j of stream (key_lo, key_hi) for seed (seed_lo, seed_hi). */
GMMX_FN void gmmx_sample_normals(gmmx_u32 seed_lo, gmmx_u32 seed_hi, gmmx_u32 key_lo, gmmx_u32 key_hi, gmmx_u32 j,
                                 GMMX_PRIVATE float* z) {
  philox4x32_ctr_t ctr = {{j, key_lo, key_hi, 0u}};
  philox4x32_key_t key = {{seed_lo, seed_hi}};
  philox4x32_ctr_t r = philox4x32(ctr, key);
  const float u0 = gmmx_sample_uniform(r.v[0]);
  const float u1 = gmmx_sample_uniform(r.v[1]);
  const float u2 = gmmx_sample_uniform(r.v[2]);
  const float u3 = gmmx_sample_uniform(r.v[3]);
  const float r01 = sqrt(-2.0f * log(u0));
  const float r23 = sqrt(-2.0f * log(u2));
  z[0] = r01 * cos(GMMX_SAMPLE_TWO_PI * u1);
  z[1] = r01 * sin(GMMX_SAMPLE_TWO_PI * u1);
  z[2] = r23 * cos(GMMX_SAMPLE_TWO_PI * u3);
}

/* x = mu + L z for the factors f (GMMX_SAMPLE_FACTOR_STRIDE floats). */
GMMX_FN void gmmx_sample_transform(GMMX_GLOBAL const float* f, GMMX_PRIVATE const float* z, GMMX_PRIVATE float* x) {
  x[0] = f[0] + f[3] * z[0];
  x[1] = f[1] + f[4] * z[0] + f[5] * z[1];
  x[2] = f[2] + f[6] * z[0] + f[7] * z[1] + f[8] * z[2];
}

#endif /* GMMX_KERNELS_GMM_SAMPLE_H */
