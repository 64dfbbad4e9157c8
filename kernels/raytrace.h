/* Per-ray math of the batched ray-tracing kernel (runtime/raytrace.h), shared by kernels/raytrace.cl
 * and fallback/raytrace.cpp.
 *
 * Coordinates are in cell units of the grid: s = (o - grid_origin) / resolution, and likewise the end
 * point e, so cell c covers [c, c + 1) per axis. For one target box [lo, hi) (cell indices):
 *  1. clip the segment s + t (e - s), t in [0, 1], to the box by the slab method (an axis with zero
 *     extent must have s inside [lo, hi), the half-open cell convention);
 *  2. the first cell c0 = floor(entry point), the last cell c1 = floor(exit point) (floor(e) itself
 *     when e is inside), each clamped to the box, which fixes the face cases (entering exactly on a
 *     face, leaving through the upper face) and float rounding at the box boundary;
 *  3. Amanatides-Woo 3D DDA from c0 to c1 with a fixed step budget: exactly |c1 - c0|_1 unit steps,
 *     each along the axis of smallest next boundary crossing t among the axes that still have steps
 *     left. The walk therefore always ends in c1, never leaves the box spanned by c0 and c1, never
 *     loops, and handles axis-aligned rays (zero components never step), rays through voxel edges and
 *     corners (ties step the lower axis first, giving a 6-connected path) and zero-length rays (one
 *     cell) without special cases;
 *  4. every visited cell is marked free, except that the last cell is marked occupied when the ray
 *     is an occupied sample and floor(e) lies in the box (then c1 == floor(e));
 *  5. stopping rays (stop_mode 1 or 2, RaytraceOptions::free_stops_at_occupied): free marks end before
 *     the first cell the walk would mark free whose occupied bit is set in `barrier` (a mask in the
 *     marks' layout); an occupied sample still marks its end cell occupied. With stop_mode 2 only
 *     cells that `target` has a bit for are marked.
 *
 * The caller defines GMMX_RT_MARK(mask, word, bits) before including this header: an atomic OR on
 * the device, a plain OR into a per-thread mask on the CPU. Marks pack 16 cells per 32-bit word,
 * 2 bits each (1 = free, 2 = occupied). */
#ifndef GMMX_KERNELS_RAYTRACE_H
#define GMMX_KERNELS_RAYTRACE_H

#include "kernels/common.h"

#ifndef GMMX_RT_MARK
#error "define GMMX_RT_MARK(mask, word, bits) before including kernels/raytrace.h"
#endif

#define GMMX_RT_MARK_FREE 1u
#define GMMX_RT_MARK_OCCUPIED 2u
/* "Never" for an axis that does not move (and the cap of any crossing parameter); far beyond any t
 * in [0, 1]. GMMX_RT_T_DONE marks an axis with no steps left and exceeds every live value. */
#define GMMX_RT_T_NEVER 1.0e30f
#define GMMX_RT_T_DONE 2.0e38f

GMMX_FN int gmmx_rt_clampi(int v, int lo, int hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* Slab clip of one axis: narrows [*t0, *t1]; returns 0 when the segment misses the slab. */
GMMX_FN int gmmx_rt_clip_axis(float s, float d, float lo, float hi, GMMX_PRIVATE float* t0, GMMX_PRIVATE float* t1) {
  if (d == 0.0f) return (s >= lo && s < hi) ? 1 : 0;
  const float inv = 1.0f / d;
  float a = (lo - s) * inv;
  float b = (hi - s) * inv;
  if (a > b) {
    const float tmp = a;
    a = b;
    b = tmp;
  }
  if (a > *t0) *t0 = a;
  if (b < *t1) *t1 = b;
  return *t0 <= *t1 ? 1 : 0;
}

/* First boundary crossing t of one axis from cell c, and the per-cell increment. */
GMMX_FN void gmmx_rt_axis_setup(float s, float d, int c, GMMX_PRIVATE float* t_next, GMMX_PRIVATE float* t_delta) {
  if (d > 0.0f) {
    *t_delta = 1.0f / d;
    *t_next = ((float)(c + 1) - s) * *t_delta;
  } else if (d < 0.0f) {
    *t_delta = -1.0f / d;
    *t_next = (s - (float)c) * *t_delta;
  } else {
    *t_delta = GMMX_RT_T_NEVER;
    *t_next = GMMX_RT_T_NEVER;
  }
  /* A denormal component gives inf (or NaN from 0 * inf): cap both, so comparisons stay ordered. */
  if (!(*t_delta < GMMX_RT_T_NEVER)) *t_delta = GMMX_RT_T_NEVER;
  if (!(*t_next < GMMX_RT_T_NEVER)) *t_next = GMMX_RT_T_NEVER;
}

GMMX_FN int gmmx_rt_floor_to_int(float v) {
  /* Clamp before converting so far-away points cannot overflow int. */
  const float f = floor(v);
  if (f < -1.0e9f) return -1000000000;
  if (f > 1.0e9f) return 1000000000;
  return (int)f;
}

/* Whether a stopping walk (step 5) ends before cell lin, and whether it marks it. */
GMMX_FN int gmmx_rt_is_barrier(GMMX_GLOBAL const gmmx_u32* barrier, int lin) {
  return (int)((barrier[(gmmx_u32)lin >> 4] >> (2u * ((gmmx_u32)lin & 15u))) & GMMX_RT_MARK_OCCUPIED);
}
GMMX_FN int gmmx_rt_is_target(int stop_mode, GMMX_GLOBAL const gmmx_u32* target, int lin) {
  return stop_mode != 2 || ((target[(gmmx_u32)lin >> 4] >> (2u * ((gmmx_u32)lin & 15u))) & 3u) != 0u;
}

/* Traces one segment (cell units) clipped to one box [lo, hi) of a grid with nx * ny cells per
 * z-slice. end_occupied: the ray is an occupied sample. stop_mode 0: the plain walk; 1, 2: step 5.
 * Returns the number of cells visited. */
GMMX_FN int gmmx_rt_trace_box(float sx, float sy, float sz, float ex, float ey, float ez, int end_occupied,
                              int lox, int loy, int loz, int hix, int hiy, int hiz, int nx, int ny,
                              GMMX_GLOBAL gmmx_u32* mask, int stop_mode, GMMX_GLOBAL const gmmx_u32* barrier,
                              GMMX_GLOBAL const gmmx_u32* target) {
  if (hix <= lox || hiy <= loy || hiz <= loz) return 0;
  const float dx = ex - sx, dy = ey - sy, dz = ez - sz;
  float t0 = 0.0f, t1 = 1.0f;
  if (!gmmx_rt_clip_axis(sx, dx, (float)lox, (float)hix, &t0, &t1)) return 0;
  if (!gmmx_rt_clip_axis(sy, dy, (float)loy, (float)hiy, &t0, &t1)) return 0;
  if (!gmmx_rt_clip_axis(sz, dz, (float)loz, (float)hiz, &t0, &t1)) return 0;

  /* Entry and exit cells, clamped to the box. */
  int cx, cy, cz;
  if (t0 <= 0.0f) {
    cx = gmmx_rt_floor_to_int(sx);
    cy = gmmx_rt_floor_to_int(sy);
    cz = gmmx_rt_floor_to_int(sz);
  } else {
    cx = gmmx_rt_floor_to_int(sx + t0 * dx);
    cy = gmmx_rt_floor_to_int(sy + t0 * dy);
    cz = gmmx_rt_floor_to_int(sz + t0 * dz);
  }
  cx = gmmx_rt_clampi(cx, lox, hix - 1);
  cy = gmmx_rt_clampi(cy, loy, hiy - 1);
  cz = gmmx_rt_clampi(cz, loz, hiz - 1);

  const int fex = gmmx_rt_floor_to_int(ex), fey = gmmx_rt_floor_to_int(ey), fez = gmmx_rt_floor_to_int(ez);
  const int end_inside = fex >= lox && fex < hix && fey >= loy && fey < hiy && fez >= loz && fez < hiz;
  int ux, uy, uz;
  if (end_inside) {
    ux = fex;
    uy = fey;
    uz = fez;
  } else {
    ux = gmmx_rt_clampi(gmmx_rt_floor_to_int(sx + t1 * dx), lox, hix - 1);
    uy = gmmx_rt_clampi(gmmx_rt_floor_to_int(sy + t1 * dy), loy, hiy - 1);
    uz = gmmx_rt_clampi(gmmx_rt_floor_to_int(sz + t1 * dz), loz, hiz - 1);
  }
  /* The walk is monotone: an exit cell behind the entry cell along an axis (float rounding on a
   * near-parallel ray) collapses to the entry cell's coordinate. */
  if ((dx >= 0.0f && ux < cx) || (dx <= 0.0f && ux > cx)) ux = cx;
  if ((dy >= 0.0f && uy < cy) || (dy <= 0.0f && uy > cy)) uy = cy;
  if ((dz >= 0.0f && uz < cz) || (dz <= 0.0f && uz > cz)) uz = cz;

  float tnx, tny, tnz, tdx, tdy, tdz;
  gmmx_rt_axis_setup(sx, dx, cx, &tnx, &tdx);
  gmmx_rt_axis_setup(sy, dy, cy, &tny, &tdy);
  gmmx_rt_axis_setup(sz, dz, cz, &tnz, &tdz);
  int rx = ux > cx ? ux - cx : cx - ux;
  int ry = uy > cy ? uy - cy : cy - uy;
  int rz = uz > cz ? uz - cz : cz - uz;
  const int stepx = ux > cx ? 1 : -1;
  const int stepy_lin = (uy > cy ? 1 : -1) * nx;
  const int stepz_lin = (uz > cz ? 1 : -1) * nx * ny;
  const int steps = rx + ry + rz;
  const int last_occupied = end_occupied && end_inside;
  /* An axis without steps left is never chosen: its next crossing is pushed beyond any live one
   * (live crossings stay below steps * GMMX_RT_T_NEVER << GMMX_RT_T_DONE; an exhausted value stays
   * below FLT_MAX because it is pushed once and never advanced again). */
  if (rx == 0) tnx = GMMX_RT_T_DONE;
  if (ry == 0) tny = GMMX_RT_T_DONE;
  if (rz == 0) tnz = GMMX_RT_T_DONE;

  int lin = cx + nx * (cy + ny * cz);
  /* Marks of consecutive cells in one mask word are gathered in a register and ORed once. */
  gmmx_u32 word = (gmmx_u32)lin >> 4;
  gmmx_u32 bits = 0u;
  for (int k = 0; k < steps; ++k) {
    if (stop_mode != 0) {
      if (gmmx_rt_is_barrier(barrier, lin)) {
        if (bits != 0u) GMMX_RT_MARK(mask, word, bits);
        if (last_occupied) {
          const int end = ux + nx * (uy + ny * uz);
          if (gmmx_rt_is_target(stop_mode, target, end))
            GMMX_RT_MARK(mask, (gmmx_u32)end >> 4, GMMX_RT_MARK_OCCUPIED << (2u * ((gmmx_u32)end & 15u)));
        }
        return k;
      }
      if (gmmx_rt_is_target(stop_mode, target, lin)) bits |= GMMX_RT_MARK_FREE << (2u * ((gmmx_u32)lin & 15u));
    } else {
      bits |= GMMX_RT_MARK_FREE << (2u * ((gmmx_u32)lin & 15u));
    }
    /* Smallest next crossing, ties to the lower axis. Branches, not an arithmetic select: a select
     * puts compare -> convert -> multiply -> add on the loop-carried chain; branches are speculated. */
    const int ax = (tnx <= tny && tnx <= tnz) ? 0 : (tny <= tnz ? 1 : 2);
    lin += ax == 0 ? stepx : (ax == 1 ? stepy_lin : stepz_lin);
    rx -= ax == 0 ? 1 : 0;
    ry -= ax == 1 ? 1 : 0;
    rz -= ax == 2 ? 1 : 0;
    /* Advance the chosen axis; an axis that just ran out of steps jumps past every live crossing. */
    tnx = ax == 0 ? (rx > 0 ? tnx + tdx : GMMX_RT_T_DONE) : tnx;
    tny = ax == 1 ? (ry > 0 ? tny + tdy : GMMX_RT_T_DONE) : tny;
    tnz = ax == 2 ? (rz > 0 ? tnz + tdz : GMMX_RT_T_DONE) : tnz;
    const gmmx_u32 w = (gmmx_u32)lin >> 4;
    if (w != word) {
      if (bits != 0u) GMMX_RT_MARK(mask, word, bits);
      word = w;
      bits = 0u;
    }
  }
  if (stop_mode != 0 && ((!last_occupied && gmmx_rt_is_barrier(barrier, lin)) || !gmmx_rt_is_target(stop_mode, target, lin))) {
    if (bits != 0u) GMMX_RT_MARK(mask, word, bits);
    return steps;
  }
  bits |= (last_occupied ? GMMX_RT_MARK_OCCUPIED : GMMX_RT_MARK_FREE) << (2u * ((gmmx_u32)lin & 15u));
  GMMX_RT_MARK(mask, word, bits);
  return steps + 1;
}

/* World-space preparation of one ray: applies the maximum range (a longer ray is cut at it and
 * becomes a free sample) and converts to cell units. max_range <= 0: unlimited. */
GMMX_FN void gmmx_rt_prepare(float ox, float oy, float oz, float px, float py, float pz, int occupied, float max_range,
                             float gx, float gy, float gz, float inv_res, GMMX_PRIVATE float* s, GMMX_PRIVATE float* e,
                             GMMX_PRIVATE int* end_occupied) {
  float dx = px - ox, dy = py - oy, dz = pz - oz;
  int occ = occupied;
  if (max_range > 0.0f) {
    const float len2 = dx * dx + dy * dy + dz * dz;
    if (len2 > max_range * max_range) {
      const float scale = max_range / sqrt(len2);
      dx *= scale;
      dy *= scale;
      dz *= scale;
      occ = 0;
    }
  }
  s[0] = (ox - gx) * inv_res;
  s[1] = (oy - gy) * inv_res;
  s[2] = (oz - gz) * inv_res;
  e[0] = (ox + dx - gx) * inv_res;
  e[1] = (oy + dy - gy) * inv_res;
  e[2] = (oz + dz - gz) * inv_res;
  *end_occupied = occ;
}

/* Pass 2 for one cell: applies the mark to its log-odds (occupied wins; unknown starts at the prior
 * 0; clamped). Returns the mark (0: untouched). */
GMMX_FN gmmx_u32 gmmx_rt_apply_cell(gmmx_u32 mark, GMMX_GLOBAL float* log_odds, GMMX_GLOBAL unsigned char* observed,
                                    float hit, float miss, float clamp_min, float clamp_max) {
  if (mark == 0u) return 0u;
  float l = *observed ? *log_odds : 0.0f;
  l += (mark & GMMX_RT_MARK_OCCUPIED) ? hit : miss;
  l = l < clamp_min ? clamp_min : (l > clamp_max ? clamp_max : l);
  *log_odds = l;
  *observed = 1;
  return (mark & GMMX_RT_MARK_OCCUPIED) ? GMMX_RT_MARK_OCCUPIED : GMMX_RT_MARK_FREE;
}

#endif /* GMMX_KERNELS_RAYTRACE_H */
