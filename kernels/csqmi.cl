/* CSQMI at primitive endpoints (Section V-B): one work item per (endpoint, beam), writing its float
 * CSQMI (nats) to out[e * n_beams + b]; the host sums each endpoint's beams in double in beam order.
 * Float only: works on devices without fp64. */
#include "kernels/csqmi.h"

__kernel void csqmi_beams(__global const float* log_odds, __global const uchar* observed, int nx, int ny, int nz,
                          float gx, float gy, float gz, float res, __global const float* endpoints,
                          int n_endpoints, __global const float* beams, int n_beams, int n_steps, float delta,
                          float r_max, float inv_4s2, int band, __global const float* kern_in,
                          float certain_free_lo, float certain_occ_lo, __global float* out) {
  const int gid = (int)get_global_id(0);
  if (gid >= n_endpoints * n_beams) return;
  float kern[GMMX_CSQMI_MAX_BAND];
  for (int d = 0; d <= band; ++d) kern[d] = kern_in[d];
  const int e = gid / n_beams;
  const int b = gid - e * n_beams;
  out[gid] = gmmx_csqmi_item(log_odds, observed, nx, ny, nz, gx, gy, gz, res, endpoints, beams, e, b, n_steps, delta,
                             r_max, inv_4s2, band, kern, certain_free_lo, certain_occ_lo);
}
