/* Windowed EM: per-element math shared by kernels/em_step.cl and fallback/em_step.cpp.
 *
 * A batch holds the points of many windows (both GMMs of a scan, W windows each). Window w owns
 * points [point_offset, point_offset + point_count) and components [component_offset,
 * component_offset + component_count). Coordinates inside the kernel are window-local: the point
 * minus the window's centre (float32 keeps its precision near the origin, so scans far from the
 * world origin still give SPD covariances).
 *
 * Component constants, GMMX_EM_CONST_STRIDE floats each, computed on the host in double once per
 * iteration:
 *   [0..2] mean mu (window-local, m)
 *   [3..8] U = upper-triangular Cholesky factor of the precision, P = Sigma^-1 = U U^T, stored
 *          u00 u01 u02 u11 u12 u22 (1/m); the Mahalanobis term is || U^T (x - mu) ||^2
 *   [9]    log(pi) + log det U - 1.5 log(2 pi)   (log det U = -0.5 log det Sigma)
 * so log(pi N(x | mu, Sigma)) = c[9] - 0.5 || U^T (x - mu) ||^2, the numerator of Eq. (1).
 *
 * Sufficient statistics, GMMX_EM_STAT_STRIDE values per component, relative to the component's
 * current mean mu (the deviation d = x - mu is already at hand from the E-step, and accumulating
 * about mu instead of the window centre avoids the cancellation of E[x x^T] - mu mu^T):
 *   [0] sum_n r_nm                          (Eq. (4) numerator)
 *   [1..3] sum_n r_nm d                     (Eq. (2): mu_new = mu + s[1..3] / s[0])
 *   [4..9] sum_n r_nm d d^T, xx xy xz yy yz zz  (Eq. (3) about mu)
 */
#ifndef GMMX_KERNELS_EM_STEP_H
#define GMMX_KERNELS_EM_STEP_H

#include "kernels/common.h"

#define GMMX_EM_CONST_STRIDE 10
#define GMMX_EM_STAT_STRIDE 10
/* Parameters of a component after an M-step (double; the device EM loop's result, runtime/em_step.h):
 * [0] weight pi, [1..3] mean (window-local, m), [4..9] covariance xx xy xz yy yz zz (m^2). */
#define GMMX_EM_PARAM_STRIDE 10
/* Per-window state of the device EM loop: M-steps done, converged, still running. */
#define GMMX_EM_STATE_STRIDE 4
#define GMMX_EM_STATE_ITERATIONS 0
#define GMMX_EM_STATE_CONVERGED 1
#define GMMX_EM_STATE_RUNNING 2
/* scikit-learn adds 10 double epsilons (2^-52) to every responsibility sum nk, so a component that
 * lost all its points keeps a finite mean and a positive weight. */
#define GMMX_EM_NK_EPSILON (10.0 * 2.220446049250313080847263336181640625e-16)
/* Floor of a component's log-probability term: keeps max-shifted log-sum-exp finite (and the
 * responsibilities uniform) even if every Mahalanobis distance of a point overflows float. */
#define GMMX_EM_LOG_PROB_FLOOR (-1.0e30f)

/* log(pi_m N(x | mu_m, Sigma_m)) for a window-local point (x, y, z): Eq. (1) numerator in log form. */
GMMX_FN float gmmx_em_log_prob(float mx, float my, float mz, float u00, float u01, float u02, float u11,
                               float u12, float u22, float log_norm, float x, float y, float z) {
  const float dx = x - mx;
  const float dy = y - my;
  const float dz = z - mz;
  const float y0 = u00 * dx;
  const float y1 = u01 * dx + u11 * dy;
  const float y2 = u02 * dx + u12 * dy + u22 * dz;
  const float lp = log_norm - 0.5f * (y0 * y0 + y1 * y1 + y2 * y2);
  return lp > GMMX_EM_LOG_PROB_FLOOR ? lp : GMMX_EM_LOG_PROB_FLOOR;
}

#endif /* GMMX_KERNELS_EM_STEP_H */
