/* Cauchy-Schwarz quadratic mutual information of one beam (Charrow et al., ICRA 2015; Section V-B),
 * shared by kernels/csqmi.cl and fallback/csqmi.cpp. Common subset of C and OpenCL C, float only.
 *
 * A beam from the sensor at p along unit direction u is sampled at fixed steps of one cell length
 * delta: sample k (0-based) at range mu_k = (k + 1/2) delta, for k < n = floor(r_max / delta); the
 * cell containing each sample contributes its occupancy o_k (0.5 when unknown). The event e_j is "the
 * first occupied cell is j" with p(e_j) = o_j prod_{i<j} (1 - o_i); e_0 ("no hit") has
 * p(e_0) = prod_i (1 - o_i) and is placed at r_max. With the Gaussian range model z | e_j ~
 * N(mu_j, s^2):
 *   I = log( N(0, 2s^2) sum_l w_l ) + log( C sum_j sum_l p(e_j) p(e_l) N(mu_j - mu_l, 2s^2) )
 *       - 2 log( sum_j sum_l p(e_j) w_l N(mu_j - mu_l, 2s^2) ),
 *   C = prod_i q_i, q_i = o_i^2 + (1 - o_i)^2, w_l = p(e_l)^2 prod_{i>l} q_i.
 * Scaling: with W_l = w_l / C = prod_{i<l} r_i * o_l^2 / q_l (r_i = (1 - o_i)^2 / q_i <= 1) and
 * K(d) = exp(-d^2 / (4 s^2)) (the Gaussian without its normalisation) the constants C and
 * N(0, 2s^2) cancel:
 *   I = log sum_l W_l + log sum_jl P_j P_l K(mu_j - mu_l) - 2 log sum_jl W_l P_j K(mu_j - mu_l),
 * and every factor is a running product of numbers in [0, 1] whose leading terms are bounded below
 * (sum_j P_j = 1), so long beams neither underflow nor overflow in float. The double sums are
 * truncated to |j - l| <= band cells, where K is below float resolution (O(n band) per beam),
 * computed in one streaming pass with a ring of the last `band` cells. A cell outside the grid ends
 * the beam: it is exactly equivalent to o = 0 for the remaining cells (P = W = 0, r = 1). The beam
 * also ends once P and W of every later cell are below GMMX_CSQMI_NEGLIGIBLE (it is blocked). */
#ifndef GMMX_KERNELS_CSQMI_H
#define GMMX_KERNELS_CSQMI_H

#include "kernels/common.h"

#define GMMX_CSQMI_MAX_BAND 64 /* ring size (power of two); band <= GMMX_CSQMI_MAX_BAND - 1 */
#define GMMX_CSQMI_NEGLIGIBLE 1e-9f

#ifdef __OPENCL_C_VERSION__
typedef uchar gmmx_csqmi_u8;
#else
typedef uint8_t gmmx_csqmi_u8;
#endif

/* Streaming accumulator of one beam. */
typedef struct {
  float F;       /* prod_{i<k} (1 - o_i): probability that no cell so far is occupied */
  float R;       /* prod_{i<k} r_i */
  float sum_w;   /* sum_l W_l */
  float sum_ppk; /* sum_j sum_l P_j P_l K */
  float sum_wpk; /* sum_l W_l sum_j P_j K */
  int count;     /* cells added */
  float ring_p[GMMX_CSQMI_MAX_BAND];
  float ring_w[GMMX_CSQMI_MAX_BAND];
} gmmx_csqmi_acc;

GMMX_FN void gmmx_csqmi_init(GMMX_PRIVATE gmmx_csqmi_acc* a) {
  a->F = 1.0f;
  a->R = 1.0f;
  a->sum_w = 0.0f;
  a->sum_ppk = 0.0f;
  a->sum_wpk = 0.0f;
  a->count = 0;
}

/* Adds the next cell along the beam with occupancy o; kern[d] = K(d delta) for d = 0..band. */
GMMX_FN void gmmx_csqmi_add(GMMX_PRIVATE gmmx_csqmi_acc* a, float o, int band, const GMMX_PRIVATE float* kern) {
  if (o == 0.0f) { /* certainly free: P = W = 0, F and R unchanged; only the ring advances */
    const int s0 = a->count & (GMMX_CSQMI_MAX_BAND - 1);
    a->ring_p[s0] = 0.0f;
    a->ring_w[s0] = 0.0f;
    a->count += 1;
    return;
  }
  const float q = o * o + (1.0f - o) * (1.0f - o); /* >= 1/2 */
  const float P = o * a->F;                          /* p(e_k) */
  const float W = a->R * (o * o / q);                /* w_k / C */
  a->sum_w += W;
  float ppk = P * P * kern[0];
  float wpk = W * P * kern[0];
  const int back = a->count < band ? a->count : band;
  for (int d = 1; d <= back; ++d) {
    const int j = (a->count - d) & (GMMX_CSQMI_MAX_BAND - 1);
    const float Pj = a->ring_p[j];
    const float Wj = a->ring_w[j];
    ppk += 2.0f * P * Pj * kern[d];
    wpk += (W * Pj + Wj * P) * kern[d];
  }
  a->sum_ppk += ppk;
  a->sum_wpk += wpk;
  const int slot = a->count & (GMMX_CSQMI_MAX_BAND - 1);
  a->ring_p[slot] = P;
  a->ring_w[slot] = W;
  a->count += 1;
  a->F *= 1.0f - o;
  a->R *= (1.0f - o) * (1.0f - o) / q;
}

/* True once every later cell's P and W are negligible (the beam is blocked). */
GMMX_FN int gmmx_csqmi_blocked(const GMMX_PRIVATE gmmx_csqmi_acc* a) {
  return a->F < GMMX_CSQMI_NEGLIGIBLE && a->R < GMMX_CSQMI_NEGLIGIBLE;
}

/* Adds e_0 (no hit, at range r_max) and returns I in nats. Sample k lies at (k + 1/2) delta;
 * inv_4s2 = 1 / (4 s^2). */
GMMX_FN float gmmx_csqmi_finish(GMMX_PRIVATE gmmx_csqmi_acc* a, int band, float delta, float r_max, float inv_4s2) {
  const float P0 = a->F;
  const float W0 = a->R;
  float sum_w = a->sum_w + W0;
  float ppk = P0 * P0;
  float wpk = W0 * P0;
  const int back = a->count < band ? a->count : band;
  for (int d = 1; d <= back; ++d) {
    const int k = a->count - d;
    const int j = k & (GMMX_CSQMI_MAX_BAND - 1);
    const float gap = r_max - ((float)k + 0.5f) * delta;
    const float K = exp(-gap * gap * inv_4s2);
    ppk += 2.0f * P0 * a->ring_p[j] * K;
    wpk += (W0 * a->ring_p[j] + a->ring_w[j] * P0) * K;
  }
  const float sum_ppk = a->sum_ppk + ppk;
  const float sum_wpk = a->sum_wpk + wpk;
  return log(sum_w) + log(sum_ppk) - 2.0f * log(sum_wpk);
}

/* Occupancy probability of a cell from its log-odds; the prior 0.5 when unobserved. Known cells at
 * or beyond the saturation limits (the map's clamps: such a cell cannot become more certain, so
 * observing it yields no realisable information) count as certainly free (0) or occupied (1). */
GMMX_FN float gmmx_csqmi_occupancy(float log_odds, gmmx_csqmi_u8 observed, float certain_free_lo, float certain_occ_lo) {
  if (!observed || log_odds != log_odds) return 0.5f; /* unknown, or a NaN log-odds: the prior */
  if (log_odds <= certain_free_lo) return 0.0f;
  if (log_odds >= certain_occ_lo) return 1.0f;
  return 1.0f / (1.0f + exp(-log_odds));
}

/* CSQMI of the beam from (px, py, pz) along unit (ux, uy, uz) through the grid (dims nx, ny, nz,
 * min corner (gx, gy, gz), cell size res; linear index x + nx (y + ny z)). n_steps samples at
 * (k + 1/2) delta. */
GMMX_FN float gmmx_csqmi_beam(const GMMX_GLOBAL float* log_odds, const GMMX_GLOBAL gmmx_csqmi_u8* observed, int nx,
                              int ny, int nz, float gx, float gy, float gz, float res, float px, float py, float pz,
                              float ux, float uy, float uz, int n_steps, float delta, float r_max, float inv_4s2,
                              int band, const GMMX_PRIVATE float* kern, float certain_free_lo, float certain_occ_lo) {
  gmmx_csqmi_acc acc;
  gmmx_csqmi_init(&acc);
  const float inv_res = 1.0f / res;
  for (int k = 0; k < n_steps; ++k) {
    const float mu = ((float)k + 0.5f) * delta;
    const int cx = (int)floor((px + mu * ux - gx) * inv_res);
    const int cy = (int)floor((py + mu * uy - gy) * inv_res);
    const int cz = (int)floor((pz + mu * uz - gz) * inv_res);
    if (cx < 0 || cy < 0 || cz < 0 || cx >= nx || cy >= ny || cz >= nz) break; /* left the grid */
    const int i = cx + nx * (cy + ny * cz);
    gmmx_csqmi_add(&acc, gmmx_csqmi_occupancy(log_odds[i], observed[i], certain_free_lo, certain_occ_lo), band, kern);
    if (gmmx_csqmi_blocked(&acc)) break;
  }
  return gmmx_csqmi_finish(&acc, band, delta, r_max, inv_4s2);
}

/* Work item (endpoint e, beam b): endpoints are (x, y, z, yaw) quadruples in the world frame, beams
 * unit (x, y, z) triples in the level sensor frame (x forward, z up), rotated by the endpoint's yaw. */
GMMX_FN float gmmx_csqmi_item(const GMMX_GLOBAL float* log_odds, const GMMX_GLOBAL gmmx_csqmi_u8* observed, int nx,
                              int ny, int nz, float gx, float gy, float gz, float res,
                              const GMMX_GLOBAL float* endpoints, const GMMX_GLOBAL float* beams, int e, int b,
                              int n_steps, float delta, float r_max, float inv_4s2, int band,
                              const GMMX_PRIVATE float* kern, float certain_free_lo, float certain_occ_lo) {
  const float px = endpoints[4 * e + 0], py = endpoints[4 * e + 1], pz = endpoints[4 * e + 2];
  const float yaw = endpoints[4 * e + 3];
  const float c = cos(yaw), s = sin(yaw);
  const float bx = beams[3 * b + 0], by = beams[3 * b + 1], bz = beams[3 * b + 2];
  return gmmx_csqmi_beam(log_odds, observed, nx, ny, nz, gx, gy, gz, res, px, py, pz, c * bx - s * by,
                         s * bx + c * by, bz, n_steps, delta, r_max, inv_4s2, band, kern, certain_free_lo,
                         certain_occ_lo);
}

#endif /* GMMX_KERNELS_CSQMI_H */
