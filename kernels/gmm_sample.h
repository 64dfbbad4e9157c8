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
 * x = mu + L z. The integer part is bit-identical on every backend, and log, sin and cos are the
 * polynomials below on both (not libm's or the device's builtins); only the contraction of
 * multiply-adds may differ, so samples agree to ~1e-6 relative. */
#ifndef GMMX_KERNELS_GMM_SAMPLE_H
#define GMMX_KERNELS_GMM_SAMPLE_H

#include "kernels/common.h"


#define GMMX_SAMPLE_FACTOR_STRIDE 9

/* Uniform in (0, 1) from 24 random bits, exact in float. */
GMMX_FN float gmmx_sample_uniform(gmmx_u32 u) { return ((float)(u >> 8) + 0.5f) * 5.9604644775390625e-8f; }

/* Box-Muller's log, sqrt, sin and cos written out (Cephes' single-precision polynomials, ~1 ulp), so
 * that both backends evaluate the same arithmetic and the CPU loop over samples vectorises (libm's
 * scalar logf/cosf/sinf calls kept it scalar). sqrt is the IEEE operation on both. */
#ifdef __OPENCL_C_VERSION__
#define GMMX_SAMPLE_AS_U32(x) as_uint(x)
#define GMMX_SAMPLE_AS_F32(x) as_float(x)
#define GMMX_SAMPLE_SQRT(x) sqrt(x)
#else
#define GMMX_SAMPLE_AS_U32(x) __builtin_bit_cast(gmmx_u32, (float)(x))
#define GMMX_SAMPLE_AS_F32(x) __builtin_bit_cast(float, (gmmx_u32)(x))
#define GMMX_SAMPLE_SQRT(x) __builtin_sqrtf(x)
#endif

/* Natural log of a normal float u > 0 (here u in [2^-25, 1)): u = 2^e m, m in [sqrt(1/2), sqrt(2)),
 * log u = e ln 2 + log(1 + f) with f = m - 1 (Cephes logf; ln 2 split so e ln 2 is exact to float). */
GMMX_FN float gmmx_sample_log(float u) {
  const gmmx_u32 bits = GMMX_SAMPLE_AS_U32(u);
  float e = (float)((int)(bits >> 23) - 126);
  float m = GMMX_SAMPLE_AS_F32((bits & 0x007fffffu) | 0x3f000000u); /* [0.5, 1) */
  /* m < sqrt(1/2): e - 1 and f = 2 m - 1, else f = m - 1; written as arithmetic on low in {0, 1}
   * (exact: e is an integer, m + m * low is 2 m or m) so C++ compilers vectorise it without
   * -fno-trapping-math (a conditional float subtraction is not speculated under trapping math). */
  const int low = m < 0.70710678118654752440f;
  const float lowf = (float)low;
  e = e - lowf;
  const float f = (m + m * lowf) - 1.0f;
  const float z = f * f;
  float y = 7.0376836292e-2f;
  y = y * f - 1.1514610310e-1f;
  y = y * f + 1.1676998740e-1f;
  y = y * f - 1.2420140846e-1f;
  y = y * f + 1.4249322787e-1f;
  y = y * f - 1.6668057665e-1f;
  y = y * f + 2.0000714765e-1f;
  y = y * f - 2.4999993993e-1f;
  y = y * f + 3.3333331174e-1f;
  y = y * f * z;
  y = y + e * -2.12194440e-4f;
  y = y - 0.5f * z;
  return (f + y) + e * 0.693359375f;
}

/* cos(2 pi u) and sin(2 pi u) for the uniform of 24-bit value k = bits >> 8 (u = (k + 0.5) 2^-24):
 * the nearest quarter turn n = round(4 u) comes exactly from k, the rest x = (4 u - n) pi / 2 lies
 * in [-pi/4, pi/4] (4 u - n is exact), where Cephes' sinf/cosf polynomials apply. */
GMMX_FN void gmmx_sample_cos_sin_turn(gmmx_u32 bits, GMMX_PRIVATE float* c, GMMX_PRIVATE float* s) {
  const gmmx_u32 k = bits >> 8;
  const gmmx_u32 n = (k + 0x200000u) >> 22; /* round(4 u), 0..4 */
  const float r = ((float)((int)k - (int)(n << 22)) + 0.5f) * 2.384185791015625e-7f; /* 4 u - n, 2^-22 */
  const float x = r * 1.57079632679489661923f;
  const float x2 = x * x;
  float sp = -1.9515295891e-4f;
  sp = sp * x2 + 8.3321608736e-3f;
  sp = sp * x2 - 1.6666654611e-1f;
  const float sx = x + x * x2 * sp;
  float cp = 2.443315711809948e-5f;
  cp = cp * x2 - 1.388731625493765e-3f;
  cp = cp * x2 + 4.166664568298827e-2f;
  const float cx = (1.0f - 0.5f * x2) + x2 * x2 * cp;
  /* Rotate by n quarter turns. */
  const gmmx_u32 q = n & 3u;
  const float cq = q == 0u ? cx : (q == 1u ? -sx : (q == 2u ? -cx : sx));
  const float sq = q == 0u ? sx : (q == 1u ? cx : (q == 2u ? -sx : -cx));
  *c = cq;
  *s = sq;
}

/* Philox4x32-10 (Salmon et al. 2011), exactly Random123's philox4x32(ctr, key), written on scalars
 * so that GCC vectorises the CPU loop over samples (Random123's array structs keep it scalar; the
 * sampling test checks the words against Random123). */
#ifdef __OPENCL_C_VERSION__
#define GMMX_SAMPLE_MULHI(a, b) mul_hi((gmmx_u32)(a), (gmmx_u32)(b))
#else
#define GMMX_SAMPLE_MULHI(a, b) ((gmmx_u32)(((gmmx_u64)(a) * (gmmx_u64)(b)) >> 32))
#endif
/* One round on the counter words c0..c3 (lvalues) with key words k0, k1. */
#define GMMX_SAMPLE_PHILOX_ROUND(c0, c1, c2, c3, k0, k1)                 \
  do {                                                                  \
    const gmmx_u32 gmmx_hi0_ = GMMX_SAMPLE_MULHI(0xD2511F53u, c0);      \
    const gmmx_u32 gmmx_lo0_ = 0xD2511F53u * (c0);                      \
    const gmmx_u32 gmmx_hi1_ = GMMX_SAMPLE_MULHI(0xCD9E8D57u, c2);      \
    const gmmx_u32 gmmx_lo1_ = 0xCD9E8D57u * (c2);                      \
    (c0) = gmmx_hi1_ ^ (c1) ^ (k0);                                     \
    (c1) = gmmx_lo1_;                                                   \
    (c2) = gmmx_hi0_ ^ (c3) ^ (k1);                                     \
    (c3) = gmmx_lo0_;                                                   \
  } while (0)

/* Philox4x32-10 in place: counter words c0..c3 (lvalues) become the output; k0, k1 (lvalues, the
 * key) are consumed. Ten rounds, the key bumped between them. */
#define GMMX_SAMPLE_PHILOX4X32_10(c0, c1, c2, c3, k0, k1)   \
  do {                                                     \
    GMMX_SAMPLE_PHILOX_ROUND(c0, c1, c2, c3, k0, k1);      \
    for (int gmmx_round_ = 1; gmmx_round_ < 10; ++gmmx_round_) { \
      (k0) += 0x9E3779B9u;                                 \
      (k1) += 0xBB67AE85u;                                 \
      GMMX_SAMPLE_PHILOX_ROUND(c0, c1, c2, c3, k0, k1);    \
    }                                                      \
  } while (0)

/* The three standard normals of sample j of stream (key_lo, key_hi) for seed (seed_lo, seed_hi). */
GMMX_FN void gmmx_sample_normals(gmmx_u32 seed_lo, gmmx_u32 seed_hi, gmmx_u32 key_lo, gmmx_u32 key_hi, gmmx_u32 j,
                                 GMMX_PRIVATE float* z) {
  /* Counter {j, key_lo, key_hi, 0}, key {seed_lo, seed_hi}. */
  gmmx_u32 r0 = j, r1 = key_lo, r2 = key_hi, r3 = 0u, k0 = seed_lo, k1 = seed_hi;
  GMMX_SAMPLE_PHILOX4X32_10(r0, r1, r2, r3, k0, k1);
  const float r01 = GMMX_SAMPLE_SQRT(-2.0f * gmmx_sample_log(gmmx_sample_uniform(r0)));
  const float r23 = GMMX_SAMPLE_SQRT(-2.0f * gmmx_sample_log(gmmx_sample_uniform(r2)));
  float c1, s1, c3, s3;
  gmmx_sample_cos_sin_turn(r1, &c1, &s1);
  gmmx_sample_cos_sin_turn(r3, &c3, &s3);
  z[0] = r01 * c1;
  z[1] = r01 * s1;
  z[2] = r23 * c3;
}

/* x = mu + L z for the factors f (GMMX_SAMPLE_FACTOR_STRIDE floats). */
GMMX_FN void gmmx_sample_transform(GMMX_GLOBAL const float* f, GMMX_PRIVATE const float* z, GMMX_PRIVATE float* x) {
  x[0] = f[0] + f[3] * z[0];
  x[1] = f[1] + f[4] * z[0] + f[5] * z[1];
  x[2] = f[2] + f[6] * z[0] + f[7] * z[1] + f[8] * z[2];
}

#endif /* GMMX_KERNELS_GMM_SAMPLE_H */
