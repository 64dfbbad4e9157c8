/* Windowed EM kernels (runtime/em_step.h has the contract, kernels/em_step.h the math and layouts).
 *
 * em_step: one work-group per (window, block of up to get_local_size(0) points). Each work-item
 * evaluates Eq. (1) for its point with a max-shifted log-sum-exp and leaves the responsibilities in
 * local memory; then one work-item per component adds up the block's 10 sums of Eqs. (2)-(4),
 * each over the block's points in order. The float partials of every block go to
 * global memory, reduced in double in block order (by the host, or by em_fit_mstep): deterministic.
 *
 * em_fit_mstep (devices with fp64) completes rt::em_fit's loop on the device: after em_step over
 * the windows still running, per window the reduction, the M-step of Eqs. (2)-(4) with reg_covar,
 * the constants of the next iteration and the convergence test. */
#include "kernels/common.h"
#include "kernels/em_step.h"

/* The E-step and block statistics of work-group g (see the file comment). */
void em_step_block(__global const float* px, __global const float* py, __global const float* pz,
                   __global const uint* windows, __global const float* centres, __global const float* constants,
                   __global const uint* groups, __global float* partials, __global float* ll_partials,
                   __local float* resp, __local float* local_xyz, __local float* local_ll) {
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

  /* One work-item per component: its ten sums over the block's points, each in point order. */
  for (uint m = lid; m < M; m += B) {
    const float ux = c[m * GMMX_EM_CONST_STRIDE + 0];
    const float uy = c[m * GMMX_EM_CONST_STRIDE + 1];
    const float uz = c[m * GMMX_EM_CONST_STRIDE + 2];
    float a[GMMX_EM_STAT_STRIDE];
    for (uint j = 0; j < GMMX_EM_STAT_STRIDE; ++j) a[j] = 0.0f;
    for (uint q = 0; q < count; ++q) {
      const float r = resp[m * B + q];
      const float dx = local_xyz[q] - ux;
      const float dy = local_xyz[B + q] - uy;
      const float dz = local_xyz[2 * B + q] - uz;
      const float xx = dx * dx, xy = dx * dy, xz = dx * dz, yy = dy * dy, yz = dy * dz, zz = dz * dz;
      a[0] += r;
      a[1] += r * dx;
      a[2] += r * dy;
      a[3] += r * dz;
      a[4] += r * xx;
      a[5] += r * xy;
      a[6] += r * xz;
      a[7] += r * yy;
      a[8] += r * yz;
      a[9] += r * zz;
    }
    for (uint j = 0; j < GMMX_EM_STAT_STRIDE; ++j) partials[out_offset + m * GMMX_EM_STAT_STRIDE + j] = a[j];
  }
  if (lid == 0) {
    float acc = 0.0f;
    for (uint q = 0; q < count; ++q) acc += local_ll[q];
    ll_partials[g] = acc;
  }
}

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
  em_step_block(px, py, pz, windows, centres, constants, groups, partials, ll_partials, resp, local_xyz, local_ll);
}

#if defined(GMMX_HAVE_FP64)
/* Cholesky factor of a symmetric 3x3 (lower triangle l00 l10 l11 l20 l21 l22 into L): 0 where a
 * pivot is not positive (or NaN). a: xx xy xz yy yz zz. */
int em_cholesky3(const double* a, double* L) {
  if (!(a[0] > 0.0)) return 0;
  const double l00 = sqrt(a[0]);
  const double l10 = a[1] / l00, l20 = a[2] / l00;
  const double d1 = a[3] - l10 * l10;
  if (!(d1 > 0.0)) return 0;
  const double l11 = sqrt(d1);
  const double l21 = (a[4] - l20 * l10) / l11;
  const double d2 = a[5] - (l20 * l20 + l21 * l21);
  if (!(d2 > 0.0)) return 0;
  L[0] = l00; L[1] = l10; L[2] = l11; L[3] = l20; L[4] = l21; L[5] = sqrt(d2);
  return 1;
}

/* Raises the eigenvalues of the symmetric 3x3 a (xx xy xz yy yz zz) to at least floor, by cyclic
 * Jacobi rotations: the device's make_spd (pipeline/mapping/em_fit.h), for the rare covariance the
 * M-step leaves indefinite or below the floor; a non-finite a becomes floor * I. */
void em_clamp_spd(double* a, double floor) {
  double m[3][3] = {{a[0], a[1], a[2]}, {a[1], a[3], a[4]}, {a[2], a[4], a[5]}};
  double v[3][3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}};
  for (int sweep = 0; sweep < 50; ++sweep) {
    const double off = fabs(m[0][1]) + fabs(m[0][2]) + fabs(m[1][2]);
    if (!(off > 1e-300)) break;
    for (int p = 0; p < 2; ++p)
      for (int q = p + 1; q < 3; ++q) {
        if (m[p][q] == 0.0) continue;
        const double theta = (m[q][q] - m[p][p]) / (2.0 * m[p][q]);
        const double t = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
        const double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < 3; ++k) {  /* m = m J */
          const double mkp = m[k][p], mkq = m[k][q];
          m[k][p] = c * mkp - s * mkq;
          m[k][q] = s * mkp + c * mkq;
        }
        for (int k = 0; k < 3; ++k) {  /* m = J^T m */
          const double mpk = m[p][k], mqk = m[q][k];
          m[p][k] = c * mpk - s * mqk;
          m[q][k] = s * mpk + c * mqk;
        }
        for (int k = 0; k < 3; ++k) {  /* v = v J */
          const double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
  }
  double ev[3] = {m[0][0], m[1][1], m[2][2]};
  if (!isfinite(ev[0]) || !isfinite(ev[1]) || !isfinite(ev[2])) {
    a[0] = floor; a[1] = 0.0; a[2] = 0.0; a[3] = floor; a[4] = 0.0; a[5] = floor;
    return;
  }
  for (int k = 0; k < 3; ++k) ev[k] = fmax(ev[k], floor);
  const int r[6] = {0, 0, 0, 1, 1, 2}, s[6] = {0, 1, 2, 1, 2, 2};
  for (int e = 0; e < 6; ++e)
    a[e] = v[r[e]][0] * ev[0] * v[s[e]][0] + v[r[e]][1] * ev[1] * v[s[e]][1] + v[r[e]][2] * ev[2] * v[s[e]][2];
}

/* The covariance's Cholesky factor as the host M-step makes it: if the factorisation fails or a
 * diagonal entry is below floor, clamp the eigenvalues first (and once more if rounding still
 * defeats the factorisation). */
void em_spd_factor(double* a, double floor, double* L) {
  if (em_cholesky3(a, L) && fmin(a[0], fmin(a[3], a[5])) >= floor) return;
  em_clamp_spd(a, floor);
  if (em_cholesky3(a, L)) return;
  em_clamp_spd(a, floor);
  if (!em_cholesky3(a, L)) {
    a[0] = floor; a[1] = 0.0; a[2] = 0.0; a[3] = floor; a[4] = 0.0; a[5] = floor;
    L[0] = sqrt(floor); L[1] = 0.0; L[2] = sqrt(floor); L[3] = 0.0; L[4] = 0.0; L[5] = sqrt(floor);
  }
}

/* One work-item per window of the fit: the statistics of its groups reduced in double in group
 * order, the M-step of Eqs. (2)-(4) about the float means of the E-step, the constants of the next
 * E-step, and scikit-learn's test |change of the mean log-likelihood| < tol after iteration `it`. */
__kernel void em_fit_mstep(__global const uint* windows,
                           __global const uint* fit,         /* 4 per window of the fit: window, first group, groups, first partial */
                           __global const float* partials, __global const float* ll_partials,
                           __global float* constants,        /* read: the E-step's; written: the next E-step's */
                           __global double* params,          /* GMMX_EM_PARAM_STRIDE per component */
                           __global double* factors,         /* 6 per component: the covariance's Cholesky factor */
                           __global uint* state,             /* GMMX_EM_STATE_STRIDE per window */
                           __global double* log_likelihood,  /* per window: the last E-step's mean log-likelihood */
                           const uint n_fit, const uint it, const uint fixed_iterations, const double reg_covar,
                           const double floor, const double tol) {
  const uint i = get_global_id(0);
  if (i >= n_fit) return;
  const uint w = fit[4 * i + 0];
  __global uint* st = state + GMMX_EM_STATE_STRIDE * w;
  if (st[GMMX_EM_STATE_RUNNING] == 0) return;
  const uint group0 = fit[4 * i + 1], n_groups = fit[4 * i + 2], partial0 = fit[4 * i + 3];
  const uint n_points = windows[4 * w + 1], comp0 = windows[4 * w + 2], M = windows[4 * w + 3];
  const uint stride = M * GMMX_EM_STAT_STRIDE;
  double ll = 0.0;
  for (uint g = 0; g < n_groups; ++g) ll += (double)ll_partials[group0 + g];
  double nk_sum = 0.0;
  for (uint m = 0; m < M; ++m) {
    double s[GMMX_EM_STAT_STRIDE];
    for (uint j = 0; j < GMMX_EM_STAT_STRIDE; ++j) s[j] = 0.0;
    /* the window's groups are consecutive, stride partials each */
    for (uint g = 0; g < n_groups; ++g) {
      __global const float* src = partials + partial0 + (ulong)g * stride + m * GMMX_EM_STAT_STRIDE;
      for (uint j = 0; j < GMMX_EM_STAT_STRIDE; ++j) s[j] += (double)src[j];
    }
    __global float* c = constants + (comp0 + m) * GMMX_EM_CONST_STRIDE;
    __global double* p = params + (comp0 + m) * GMMX_EM_PARAM_STRIDE;
    const double s0 = fmax(0.0, s[0]);
    const double nk = s0 + GMMX_EM_NK_EPSILON;
    const double dx = s[1] / nk, dy = s[2] / nk, dz = s[3] / nk;
    const double keep = s0 / nk, shrink = 2.0 - s0 / nk;
    p[0] = nk;                                        /* Eq. (4), normalised below */
    p[1] = (double)c[0] * keep + dx;                  /* Eq. (2) */
    p[2] = (double)c[1] * keep + dy;
    p[3] = (double)c[2] * keep + dz;
    double a[6] = {s[4] / nk - shrink * (dx * dx) + reg_covar, s[5] / nk - shrink * (dx * dy),   /* Eq. (3) */
                   s[6] / nk - shrink * (dx * dz), s[7] / nk - shrink * (dy * dy) + reg_covar,
                   s[8] / nk - shrink * (dy * dz), s[9] / nk - shrink * (dz * dz) + reg_covar};
    double L[6];
    em_spd_factor(a, floor, L);
    for (uint j = 0; j < 6; ++j) {
      p[4 + j] = a[j];
      factors[6 * (comp0 + m) + j] = L[j];
    }
    nk_sum += nk;
  }
  const double log_2pi_15 = 1.5 * log(2.0 * M_PI);
  for (uint m = 0; m < M; ++m) {
    __global double* p = params + (comp0 + m) * GMMX_EM_PARAM_STRIDE;
    __global const double* L = factors + 6 * (comp0 + m);
    __global float* c = constants + (comp0 + m) * GMMX_EM_CONST_STRIDE;
    p[0] /= nk_sum;
    /* A = L^-1 (lower triangular, closed form); U = A^T: the host's constants_from_factor */
    const double a00 = 1.0 / L[0], a11 = 1.0 / L[2], a22 = 1.0 / L[5];
    const double a10 = -L[1] * a00 / L[2];
    const double a21 = -L[4] * a11 / L[5];
    const double a20 = -(L[3] * a00 + L[4] * a10) / L[5];
    const double log_det_u = -(log(L[0]) + log(L[2]) + log(L[5]));
    c[0] = (float)p[1];
    c[1] = (float)p[2];
    c[2] = (float)p[3];
    c[3] = (float)a00;
    c[4] = (float)a10;
    c[5] = (float)a20;
    c[6] = (float)a11;
    c[7] = (float)a21;
    c[8] = (float)a22;
    c[9] = (float)(log(p[0]) + log_det_u - log_2pi_15);
  }
  const double mean_ll = ll / (double)n_points;
  const double change = mean_ll - log_likelihood[w];
  log_likelihood[w] = mean_ll;
  st[GMMX_EM_STATE_ITERATIONS] = it;
  if (!fixed_iterations && fabs(change) < tol) {
    st[GMMX_EM_STATE_CONVERGED] = 1;
    st[GMMX_EM_STATE_RUNNING] = 0;
  }
}
#endif /* GMMX_HAVE_FP64 */
