/* Ray-box intersection (slab method): per-segment math shared by kernels/ray_box.cl and
 * fallback/ray_box.cpp.
 *
 * A segment p(t) = o + t (e - o), t in [0, 1], meets the closed box [lo, hi] iff the intersection of
 * [0, 1] with every axis' slab interval is non-empty. Per axis with d = e - o:
 *   d == 0 exactly: the slab holds for every t if lo <= o <= hi, for none otherwise (no division, so
 *                   no 0 * inf = NaN for an origin on a face);
 *   else:           t in [min(t1, t2), max(t1, t2)], t1 = (lo - o) / d, t2 = (hi - o) / d.
 * Starting inside the box gives t_enter = 0; touching a face or an edge counts as a hit; a
 * zero-length segment hits iff its point lies in the box. */
#ifndef GMMX_KERNELS_RAY_BOX_H
#define GMMX_KERNELS_RAY_BOX_H

#include "kernels/common.h"

#define GMMX_RAY_BOX_MAX_BOXES 32

/* 1 and the entry/exit parameters if the segment o -> e meets the box b = (lo xyz, hi xyz). */
GMMX_FN int gmmx_segment_box(float ox, float oy, float oz, float ex, float ey, float ez, GMMX_GLOBAL const float* b,
                             GMMX_PRIVATE float* t_enter, GMMX_PRIVATE float* t_exit) {
  float t0 = 0.0f, t1 = 1.0f;
  const float o[3] = {ox, oy, oz};
  const float d[3] = {ex - ox, ey - oy, ez - oz};
  for (int a = 0; a < 3; ++a) {
    const float lo = b[a], hi = b[3 + a];
    if (d[a] == 0.0f) {
      if (o[a] < lo || o[a] > hi) return 0;
    } else {
      const float inv = 1.0f / d[a];
      float ta = (lo - o[a]) * inv;
      float tb = (hi - o[a]) * inv;
      if (ta > tb) {
        const float tmp = ta;
        ta = tb;
        tb = tmp;
      }
      t0 = ta > t0 ? ta : t0;
      t1 = tb < t1 ? tb : t1;
      if (t0 > t1) return 0;
    }
  }
  *t_enter = t0;
  *t_exit = t1;
  return 1;
}

/* Bit k set iff the segment meets box k of the B boxes (6 floats each). */
GMMX_FN gmmx_u32 gmmx_segment_box_mask(float ox, float oy, float oz, float ex, float ey, float ez,
                                       GMMX_GLOBAL const float* boxes, gmmx_u32 B) {
  gmmx_u32 mask = 0u;
  for (gmmx_u32 k = 0; k < B; ++k) {
    float t0, t1;
    if (gmmx_segment_box(ox, oy, oz, ex, ey, ez, boxes + 6 * k, &t0, &t1)) mask |= (1u << k);
  }
  return mask;
}

#endif /* GMMX_KERNELS_RAY_BOX_H */
