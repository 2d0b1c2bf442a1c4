// Reflective shadow maps: watertight, deterministic software rasterization.
//
// rsm_bin_* + rsm_raster: triangles are clipped once against the view's near plane and a
//   guard band and snapped to 8-bit sub-pixel fixed point while they are binned into bands
//   of rows; one work-item per band scans the band's rows with integer edge functions
//   (strict tie rule: shared edges neither crack nor double-cover). The depth test keeps
//   the minimum of (depth bits << 32 | triangle id): the winner of a texel does not depend
//   on the order triangles arrive in, and a band's rows belong to one work-item, so no
//   atomics are needed (measured: atomics were half of the raster time).
// rsm_resolve: one work-item per texel; turns the winning triangle into a surfel:
//   position (ray/plane), normal facing the light, reflected flux, true area.
// View layout (VIEW_FLOATS floats, see src/rsm.rs View::to_floats):
//   [0..2] origin, [3] kind (0 perspective, 1 orthographic)
//   [4..6] right, [7] sx (tan of half-angle, or half-width)
//   [8..10] up, [11] sy, [12..14] forward, [15] near
//   [16..18] intensity W/sr (or irradiance W/m^2), [19] cos cutoff (-2: none)
//   [20] weight: the view's share of its light (scales flux and area)
//   [21..23] cone axis (unit; the forward axis for a light's own view)

// VIEW_FLOATS, TRI_FLOATS, SNAP_INTS, CLIP_INTS, BAND_ROWS, GUARD and SUBPIX come from the
// generated header (src/sh.rs, shared with the host and the twin).
#define NO_HIT 0xFFFFFFFFFFFFFFFFUL

inline float dot3(float3 a, float3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline float3 cross3(float3 a, float3 b) {
  return (float3)(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
inline float3 load3(__global const float* p) { return (float3)(p[0], p[1], p[2]); }

// Signed distance of view-space point v to clip plane k (>= 0 inside).
inline float clip_dist(int k, float3 v, float sx, float sy, float near, int ortho) {
  float gx = ortho ? GUARD * sx : GUARD * sx * v.z;
  float gy = ortho ? GUARD * sy : GUARD * sy * v.z;
  switch (k) {
    case 0: return v.z - near;
    case 1: return gx - v.x;
    case 2: return gx + v.x;
    case 3: return gy - v.y;
    default: return gy + v.y;
  }
}

inline int owner(long dx, long dy) { return dy > 0 || (dy == 0 && dx < 0); }

// floor(a / b) for b > 0.
inline long floor_div(long a, long b) {
  long q = a / b;
  return (a % b != 0 && a < 0) ? q - 1 : q;
}

// Rasterizes one (fan) triangle in fixed point into rows [jlo, jhi], which the calling
// work-item owns: a plain compare-and-store keeps the minimum key.
void raster_tri(long x0, long y0, float d0, long x1, long y1, float d1, long x2, long y2,
                float d2, int ortho, uint tri, int res, int jlo, int jhi, __global ulong* depth) {
  long area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0);
  if (area == 0) return;
  if (area < 0) {
    long tx = x1, ty = y1; float td = d1;
    x1 = x2; y1 = y2; d1 = d2;
    x2 = tx; y2 = ty; d2 = td;
    area = -area;
  }
  // Edge k is opposite vertex k: e0 = v1->v2, e1 = v2->v0, e2 = v0->v1.
  long ax[3] = {x1, x2, x0}, ay[3] = {y1, y2, y0};
  long dx[3] = {x2 - x1, x0 - x2, x1 - x0}, dy[3] = {y2 - y1, y0 - y2, y1 - y0};
  long bias[3];
  for (int k = 0; k < 3; k++) bias[k] = owner(dx[k], dy[k]) ? 0 : -1;
  long minx = min(x0, min(x1, x2)), maxx = max(x0, max(x1, x2));
  long miny = min(y0, min(y1, y2)), maxy = max(y0, max(y1, y2));
  int i0 = (int)max((long)0, (minx - 128) >> 8), i1 = (int)min((long)(res - 1), (maxx - 128) >> 8);
  int j0 = (int)max((long)jlo, (miny - 128) >> 8), j1 = (int)min((long)jhi, (maxy - 128) >> 8);
  if (i0 > i1 || j0 > j1) return;
  float inv_area = 1.0f / (float)area;
  float db = -256.0f * (((float)dy[0] * d0 + (float)dy[1] * d1) + (float)dy[2] * d2) * inv_area;
  // Per edge, e_k(i, j) = e_k(i0, j) - 256*dy_k*(i - i0) and e_k(i0, j+1) = e_k(i0, j) +
  // 256*dx_k. The covered span of a row needs q_k = floor(e_k(i0, j) / (256*|dy_k|)):
  // carried from row to row as quotient and remainder (exact integer DDA), so there is
  // no division per row.
  long e[3], q[3], r[3], qd[3], rd[3], ss[3];
  {
    long py = (long)j0 * 256 + 128, px = (long)i0 * 256 + 128;
    for (int k = 0; k < 3; k++) {
      e[k] = dx[k] * (py - ay[k]) - dy[k] * (px - ax[k]) + bias[k];
      ss[k] = (dy[k] < 0 ? -dy[k] : dy[k]) * 256;
      q[k] = r[k] = qd[k] = rd[k] = 0;
      if (ss[k] > 0) {
        q[k] = floor_div(e[k], ss[k]);
        r[k] = e[k] - q[k] * ss[k];
        qd[k] = floor_div(dx[k] * 256, ss[k]);
        rd[k] = dx[k] * 256 - qd[k] * ss[k];
      }
    }
  }
  for (int j = j0; j <= j1; j++) {
    long lo = i0, hi = i1;
    for (int k = 0; k < 3; k++) {
      if (dy[k] == 0) {
        if (e[k] < 0) hi = i0 - 1;
      } else if (dy[k] > 0) {
        if (q[k] < 0) hi = i0 - 1;
        else hi = min(hi, (long)i0 + q[k]);
      } else if (q[k] < 0) {
        lo = max(lo, (long)i0 - q[k]);
      }
    }
    lo = min(lo, (long)i1 + 1);
    // Depth is affine along the row: d(i) = da + db * (i - i0).
    float da = ((float)(e[0] - bias[0]) * d0 + (float)(e[1] - bias[1]) * d1 + (float)(e[2] - bias[2]) * d2) * inv_area;
    __global ulong* row = depth + (size_t)j * res;
    for (int i = (int)lo; i <= (int)hi; i++) {
      float d = da + db * (float)(i - i0);
      uint hi32 = ortho ? as_uint(fmax(d, 0.0f)) : 0xFFFFFFFFu - as_uint(fmax(d, 0.0f));
      ulong key = ((ulong)hi32 << 32) | (ulong)tri;
      if (key < row[i]) row[i] = key;
    }
    for (int k = 0; k < 3; k++) {
      e[k] += dx[k] * 256;
      q[k] += qd[k];
      r[k] += rd[k];
      if (ss[k] > 0 && r[k] >= ss[k]) {
        r[k] -= ss[k];
        q[k] += 1;
      }
    }
  }
}

// Clips triangle `tri` against the view's near plane and guard band and snaps the polygon
// to fixed point; returns its vertex count (< 3: nothing to draw).
int setup_tri(__global const float* tris, uint tri, __global const float* vw, int res,
              long* fx, long* fy, float* fd) {
  float3 org = load3(vw), right = load3(vw + 4), up = load3(vw + 8), fwd = load3(vw + 12);
  int ortho = vw[3] > 0.5f;
  float sx = vw[7], sy = vw[11], near = vw[15];
  __global const float* t = tris + (size_t)tri * TRI_FLOATS;
  float3 poly[9], tmp[9];
  for (int k = 0; k < 3; k++) {
    float3 d = load3(t + 3 * k) - org;
    poly[k] = (float3)(dot3(d, right), dot3(d, up), dot3(d, fwd));
  }
  // Outcodes (the five clip_dist values, straight-line): trivially reject a triangle
  // outside one plane, skip clipping when it is inside all.
  int out_all = 31, out_any = 0;
  for (int k = 0; k < 3; k++) {
    float3 v = poly[k];
    float gx = ortho ? GUARD * sx : GUARD * sx * v.z, gy = ortho ? GUARD * sy : GUARD * sy * v.z;
    int code = (v.z - near < 0.0f) | ((gx - v.x < 0.0f) << 1) | ((gx + v.x < 0.0f) << 2) |
               ((gy - v.y < 0.0f) << 3) | ((gy + v.y < 0.0f) << 4);
    out_all &= code;
    out_any |= code;
  }
  if (out_all) return 0;
  int n = 3;
  for (int pl = 0; pl < 5 && out_any; pl++) {
    if (!((out_any >> pl) & 1)) continue;
    int m = 0;
    for (int i = 0; i < n; i++) {
      float3 p = poly[i], q = poly[i + 1 == n ? 0 : i + 1];
      float dp = clip_dist(pl, p, sx, sy, near, ortho), dq = clip_dist(pl, q, sx, sy, near, ortho);
      if (dp >= 0.0f) tmp[m++] = p;
      if ((dp >= 0.0f) != (dq >= 0.0f)) {
        float3 vi = dp >= 0.0f ? p : q, vo = dp >= 0.0f ? q : p;
        float di = dp >= 0.0f ? dp : dq, dout = dp >= 0.0f ? dq : dp;
        float s = di / (di - dout);
        tmp[m++] = (float3)(vi.x + (vo.x - vi.x) * s, vi.y + (vo.y - vi.y) * s, vi.z + (vo.z - vi.z) * s);
      }
    }
    n = m;
    if (n < 3) return 0;
    for (int i = 0; i < n; i++) poly[i] = tmp[i];
  }
  float hres = 0.5f * (float)res, inv_sx = 1.0f / sx, inv_sy = 1.0f / sy;
  for (int i = 0; i < n; i++) {
    float3 v = poly[i];
    float iz = 1.0f / v.z;
    float u = ortho ? v.x * inv_sx : (v.x * iz) * inv_sx;
    float w = ortho ? v.y * inv_sy : (v.y * iz) * inv_sy;
    fx[i] = (long)floor((u + 1.0f) * hres * SUBPIX + 0.5f);
    fy[i] = (long)floor((w + 1.0f) * hres * SUBPIX + 0.5f);
    fd[i] = ortho ? v.z : iz;
  }
  return n;
}

// Binning. Bands of BAND_ROWS rows; a triangle goes to every band its clipped bounding box
// touches. Pass 1 counts per band and records each triangle's band range.
// A triangle that stays a triangle after clipping (nearly all) also leaves its snapped
// vertices in `snapped` (SNAP_INTS per triangle: x0 y0 x1 y1 x2 y2, depth bits d0 d1 d2,
// and 1), so the raster pass does not repeat the setup; the guard band keeps the fixed-point
// coordinates within +-1.6e6, well inside int.
// A triangle that clipping turned into a polygon (4..9 vertices) is clipped once, here: its
// snapped polygon goes to a slot of `clipped` (CLIP_INTS ints: n, then x y depth-bits per
// vertex; slots taken with atomic_inc on nclip, so their order varies but not what they
// hold) and sn[9] = -1 - slot. Past clip_cap slots sn[9] stays 0 and the raster clips the
// triangle again in each band (same result, slower).
// Setup of one triangle for binning: its band range, its snapped vertices, its counts.
void bin_one(__global const float* tris, uint tri, __global const float* views, uint view, int res,
             __global uint2* ranges, __global int* snapped, __global int* clipped, __global uint* nclip,
             uint clip_cap, __local uint* hist) {
  long fx[9], fy[9];
  float fd[9];
  int n = setup_tri(tris, tri, views + view * VIEW_FLOATS, res, fx, fy, fd);
  __global int* sn = snapped + (size_t)tri * SNAP_INTS;
  sn[9] = n == 3;
  if (n == 3) {
    for (int k = 0; k < 3; k++) {
      sn[2 * k] = (int)fx[k];
      sn[2 * k + 1] = (int)fy[k];
      sn[6 + k] = as_int(fd[k]);
    }
  } else if (n > 3) {
    uint slot = atomic_inc(nclip);
    if (slot < clip_cap) {
      __global int* c = clipped + (size_t)slot * CLIP_INTS;
      c[0] = n;
      for (int i = 0; i < n; i++) {
        c[1 + 3 * i] = (int)fx[i];
        c[2 + 3 * i] = (int)fy[i];
        c[3 + 3 * i] = as_int(fd[i]);
      }
      sn[9] = -1 - (int)slot;
    }
  }
  long minx = LONG_MAX, maxx = LONG_MIN, miny = LONG_MAX, maxy = LONG_MIN;
  for (int i = 0; i < n; i++) {
    minx = min(minx, fx[i]); maxx = max(maxx, fx[i]);
    miny = min(miny, fy[i]); maxy = max(maxy, fy[i]);
  }
  long j0 = max((long)0, (miny - 128) >> 8), j1 = min((long)(res - 1), (maxy - 128) >> 8);
  long i0 = max((long)0, (minx - 128) >> 8), i1 = min((long)(res - 1), (maxx - 128) >> 8);
  if (n < 3 || j0 > j1 || i0 > i1) {
    ranges[tri] = (uint2)(1, 0);
    return;
  }
  uint b0 = (uint)(j0 / BAND_ROWS), b1 = (uint)(j1 / BAND_ROWS);
  ranges[tri] = (uint2)(b0, b1);
  for (uint b = b0; b <= b1; b++) atomic_inc(hist + b);
}


__kernel void rsm_bin_count(__global const float* tris, uint ntri, __global const float* views,
                            uint view, int res, __global uint2* ranges, __global uint* counts,
                            __global int* snapped, __global int* clipped, __global uint* nclip, uint clip_cap,
                            uint nbands, __local uint* hist) {
  // Counts go to a per-work-group histogram first: many small triangles fall into the same
  // band (the conference room has 135k in one patch), and one global counter hit by every
  // triangle from both cores was the most expensive part of this pass.
  uint tri = get_global_id(0), lid = get_local_id(0), lsz = get_local_size(0);
  for (uint b = lid; b < nbands; b += lsz) hist[b] = 0;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (tri < ntri) bin_one(tris, tri, views, view, res, ranges, snapped, clipped, nclip, clip_cap, hist);
  barrier(CLK_LOCAL_MEM_FENCE);
  for (uint b = lid; b < nbands; b += lsz)
    if (hist[b]) atomic_add(counts + b, hist[b]);
}

// Pass 2 (one work-item): exclusive prefix sum of the counts into offsets and cursors;
// overflow[0] keeps the largest total seen, so the host can grow the list if it exceeds
// the capacity.
__kernel void rsm_bin_scan(__global const uint* counts, uint nbands, uint capacity,
                           __global uint* offsets, __global uint* cursors, __global uint* overflow) {
  uint sum = 0;
  for (uint b = 0; b < nbands; b++) {
    offsets[b] = sum;
    cursors[b] = sum;
    sum += counts[b];
  }
  if (sum > capacity && sum > overflow[0]) overflow[0] = sum;
}

// Pass 3: each triangle appends its index to the lists of its bands (in any order: the
// depth test keeps the minimum, whatever the order). A work-group first counts its
// triangles per band in local memory, reserves each band's share of the list with one
// global atomic_add, then hands out the slots with local atomics: the global cursors, hit by
// both cores, see one atomic per band and work-group instead of one per (triangle, band).
__kernel void rsm_bin_fill(__global const uint2* ranges, uint ntri, uint capacity,
                           __global uint* cursors, __global uint* list, uint nbands,
                           __local uint* lcount, __local uint* lbase) {
  uint tri = get_global_id(0), lid = get_local_id(0), lsz = get_local_size(0);
  for (uint b = lid; b < nbands; b += lsz) lcount[b] = 0;
  barrier(CLK_LOCAL_MEM_FENCE);
  uint2 r = tri < ntri ? ranges[tri] : (uint2)(1, 0);
  for (uint b = r.x; b <= r.y; b++) atomic_inc(lcount + b);
  barrier(CLK_LOCAL_MEM_FENCE);
  for (uint b = lid; b < nbands; b += lsz) {
    lbase[b] = lcount[b] ? atomic_add(cursors + b, lcount[b]) : 0;
    lcount[b] = 0;
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  for (uint b = r.x; b <= r.y; b++) {
    uint k = lbase[b] + atomic_inc(lcount + b);
    if (k < capacity) list[k] = tri;
  }
}

// Pass 4: one work-item per band rasterizes its triangles into the band's rows, which it
// alone owns: a plain compare-and-store depth test, no atomics.
__kernel void rsm_raster(__global const float* tris, __global const float* views, uint view,
                         int res, __global const uint* offsets, __global const uint* counts,
                         uint capacity, __global const uint* list, __global const int* snapped,
                         __global const int* clipped, __global ulong* depth) {
  int band = get_global_id(0);
  int jlo = band * BAND_ROWS, jhi = min(res - 1, jlo + BAND_ROWS - 1);
  if (jlo >= res) return;
  __global const float* vw = views + view * VIEW_FLOATS;
  int ortho = vw[3] > 0.5f;
  uint end = min(capacity, offsets[band] + counts[band]);
  long fx[9], fy[9];
  float fd[9];
  for (uint k = offsets[band]; k < end; k++) {
    uint tri = list[k];
    __global const int* sn = snapped + (size_t)tri * SNAP_INTS;
    if (sn[9] > 0) {
      raster_tri(sn[0], sn[1], as_float(sn[6]), sn[2], sn[3], as_float(sn[7]), sn[4], sn[5], as_float(sn[8]),
                 ortho, tri, res, jlo, jhi, depth);
      continue;
    }
    if (sn[9] < 0) {
      // Clipped once by the binning: the polygon's fan from its slot.
      __global const int* c = clipped + (size_t)(-1 - sn[9]) * CLIP_INTS;
      int n = c[0];
      for (int f = 1; f + 1 < n; f++)
        raster_tri(c[1], c[2], as_float(c[3]), c[1 + 3 * f], c[2 + 3 * f], as_float(c[3 + 3 * f]), c[4 + 3 * f],
                   c[5 + 3 * f], as_float(c[6 + 3 * f]), ortho, tri, res, jlo, jhi, depth);
      continue;
    }
    int n = setup_tri(tris, tri, vw, res, fx, fy, fd);
    for (int f = 1; f + 1 < n; f++)
      raster_tri(fx[0], fy[0], fd[0], fx[f], fy[f], fd[f], fx[f + 1], fy[f + 1], fd[f + 1], ortho,
                 tri, res, jlo, jhi, depth);
  }
}

// Solid angle of the spherical triangle (a, b, c) whose edge vectors b-a, c-a span
// du*dv on the image plane z = 1 (Van Oosterom & Strackee; no cancellation).
// atan for the tiny arguments of texel solid angles: z(1 - z^2(1/3 - z^2/5)) is exact to
// f32 for z < 0.01 (truncation z^6/7 < 2e-13 relative), far cheaper than PoCL's atan, and
// the same bits on every device; larger z (coarse maps, wide spots) use atan.
inline float texel_atan(float z) {
  float z2 = z * z;
  return z < 0.01f ? z * (1.0f - z2 * (0.33333334f - z2 * 0.2f)) : atan(z);
}

// Exact solid angle of texel (i, j) of a perspective map with half-angle tangents sx, sy:
// two spherical triangles (Van Oosterom & Strackee) whose edge vectors span du*dv on the
// image plane z = 1, so there is no cancellation.
inline float texel_solid_angle(int i, int j, int res, float sx, float sy) {
  float fres = (float)res;
  float u0 = ((float)(2 * i) / fres - 1.0f) * sx, u1 = ((float)(2 * i + 2) / fres - 1.0f) * sx;
  float w0 = ((float)(2 * j) / fres - 1.0f) * sy, w1 = ((float)(2 * j + 2) / fres - 1.0f) * sy;
  float num = (u1 - u0) * (w1 - w0);
  float3 a = (float3)(u0, w0, 1.0f), b = (float3)(u1, w0, 1.0f), c = (float3)(u1, w1, 1.0f),
         e = (float3)(u0, w1, 1.0f);
  float la = sqrt(dot3(a, a)), lb = sqrt(dot3(b, b)), lc = sqrt(dot3(c, c)), le = sqrt(dot3(e, e));
  float den1 = la * lb * lc + dot3(a, b) * lc + dot3(a, c) * lb + dot3(b, c) * la;
  float den2 = la * lc * le + dot3(a, c) * le + dot3(a, e) * lc + dot3(c, e) * la;
  return 2.0f * texel_atan(num / den1) + 2.0f * texel_atan(num / den2);
}

// The per-texel solid angles of one (res, sx, sy): they do not depend on the scene or on
// where the light is, so the host computes each table once and keeps it.
__kernel void rsm_omega(int res, float sx, float sy, __global float* omega) {
  int i = get_global_id(0), j = get_global_id(1);
  omega[(size_t)j * res + i] = texel_solid_angle(i, j, res, sx, sy);
}

__kernel void rsm_resolve(__global const float* tris, __global const float* views, uint view,
                          int res, __global const ulong* depth, __global const float* omega_table,
                          __global float4* pos_area, __global float4* nrm_flag, __global float4* flux) {
  int i = get_global_id(0), j = get_global_id(1);
  size_t o = (size_t)view * res * res + (size_t)j * res + i;
  ulong key = depth[(size_t)j * res + i];
  if (key == NO_HIT) {
    pos_area[o] = (float4)(0.0f);
    nrm_flag[o] = (float4)(0.0f, 0.0f, 0.0f, -1.0f);
    flux[o] = (float4)(0.0f);
    return;
  }
  __global const float* vw = views + view * VIEW_FLOATS;
  float3 org = load3(vw), right = load3(vw + 4), up = load3(vw + 8), fwd = load3(vw + 12);
  int ortho = vw[3] > 0.5f;
  float sx = vw[7], sy = vw[11];
  float3 rad = load3(vw + 16);
  float cos_cut = vw[19];
  float fres = (float)res;
  float u = (float)(2 * i + 1) / fres - 1.0f, v = (float)(2 * j + 1) / fres - 1.0f;
  float3 ro, dir;
  if (ortho) {
    ro = org + right * (u * sx) + up * (v * sy);
    dir = fwd;
  } else {
    float3 d = fwd + right * (u * sx) + up * (v * sy);
    ro = org;
    dir = d / sqrt(dot3(d, d));
  }
  uint tri = (uint)(key & 0xFFFFFFFFUL);
  __global const float* t = tris + (size_t)tri * TRI_FLOATS;
  float3 v0 = load3(t), v1 = load3(t + 3), v2 = load3(t + 6), albedo = load3(t + 9);
  float3 nrm = cross3(v1 - v0, v2 - v0);
  nrm = nrm / sqrt(dot3(nrm, nrm));
  float denom = dot3(nrm, dir);
  float dist = dot3(nrm, v0 - ro) / denom;
  if (!isfinite(dist) || fabs(denom) < 1e-8f) {
    // Edge-on: fall back to the rasterized depth.
    float d = as_float(ortho ? (uint)(key >> 32) : 0xFFFFFFFFu - (uint)(key >> 32));
    dist = ortho ? d : (1.0f / d) / dot3(dir, fwd);
  }
  float3 p = ro + dir * dist;
  if (denom > 0.0f) nrm = -nrm;
  float cosi = fmax(-dot3(nrm, dir), 1e-6f);
  float inside = 1.0f;
  float3 phi;
  float area;
  if (ortho) {
    float aperp = (2.0f * sx / fres) * (2.0f * sy / fres);
    phi = albedo * rad * aperp;
    area = aperp / cosi;
  } else {
    float omega = omega_table[(size_t)j * res + i];
    if (cos_cut > -1.5f && dot3(dir, load3(vw + 21)) < cos_cut) inside = 0.0f;
    phi = albedo * rad * (omega * inside);
    area = dist * dist * omega / cosi;
  }
  float wt = vw[20];
  pos_area[o] = (float4)(p, area * wt);
  nrm_flag[o] = (float4)(nrm, inside);
  flux[o] = (float4)(phi * wt, 0.0f);
}

// rsm_bin_count16: rsm_bin_count for 16 triangles per work-item, the setup in float16 /
// int16 lanes (PoCL vectorises only explicit vectors). Triangles inside every clip plane
// (nearly all) are transformed, snapped and binned in the lanes with the float operations
// of setup_tri in the same order (the same snapped vertices bit for bit); the few that
// need clipping, or lie outside a plane, take bin_one, once per frame and view.
inline float16 tri16(__global const float* p, int16 i) {
  return (float16)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7], p[i.s8], p[i.s9], p[i.sa],
                   p[i.sb], p[i.sc], p[i.sd], p[i.se], p[i.sf]);
}
__kernel void rsm_bin_count16(__global const float* tris, uint ntri, __global const float* views,
                              uint view, int res, __global uint2* ranges, __global uint* counts,
                              __global int* snapped, __global int* clipped, __global uint* nclip,
                              uint clip_cap, uint nbands, __local uint* hist) {
  uint lid = get_local_id(0), lsz = get_local_size(0);
  for (uint b = lid; b < nbands; b += lsz) hist[b] = 0;
  barrier(CLK_LOCAL_MEM_FENCE);
  uint t0 = get_global_id(0) * 16;
  if (t0 < ntri) {
    __global const float* vw = views + view * VIEW_FLOATS;
    float ox = vw[0], oy = vw[1], oz = vw[2], rx = vw[4], ry = vw[5], rz = vw[6], ux = vw[8], uy = vw[9], uz = vw[10];
    float fx = vw[12], fy = vw[13], fz = vw[14];
    int ortho = vw[3] > 0.5f;
    float sx = vw[7], sy = vw[11], near = vw[15];
    const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    int16 tri = (int16)((int)t0) + lane;
    int16 valid = tri < (int16)((int)ntri);
    int16 base = select((int16)(0), tri * TRI_FLOATS, valid);
    float16 vx[3], vy[3], vz[3];
    int16 out_all = (int16)(31), out_any = (int16)(0);
    for (int k = 0; k < 3; k++) {
      float16 dx = tri16(tris, base + 3 * k) - ox, dy = tri16(tris, base + 3 * k + 1) - oy,
              dz = tri16(tris, base + 3 * k + 2) - oz;
      vx[k] = dx * rx + dy * ry + dz * rz;
      vy[k] = dx * ux + dy * uy + dz * uz;
      vz[k] = dx * fx + dy * fy + dz * fz;
      float16 gx = ortho ? (float16)(GUARD * sx) : GUARD * sx * vz[k];
      float16 gy = ortho ? (float16)(GUARD * sy) : GUARD * sy * vz[k];
      int16 code = (vz[k] - near < 0.0f ? (int16)(1) : (int16)(0)) | (gx - vx[k] < 0.0f ? (int16)(2) : (int16)(0)) |
                   (gx + vx[k] < 0.0f ? (int16)(4) : (int16)(0)) | (gy - vy[k] < 0.0f ? (int16)(8) : (int16)(0)) |
                   (gy + vy[k] < 0.0f ? (int16)(16) : (int16)(0));
      out_all &= code;
      out_any |= code;
    }
    int16 fast = valid & (out_any == (int16)(0));
    float hres = 0.5f * (float)res, inv_sx = 1.0f / sx, inv_sy = 1.0f / sy;
    int16 px[3], py[3];
    float16 pd[3];
    for (int k = 0; k < 3; k++) {
      float16 iz = 1.0f / vz[k];
      float16 u = ortho ? vx[k] * inv_sx : (vx[k] * iz) * inv_sx;
      float16 w = ortho ? vy[k] * inv_sy : (vy[k] * iz) * inv_sy;
      // Inside the guard band |u|, |w| <= 2, so the snapped coordinates fit an int.
      px[k] = select((int16)(0), convert_int16(floor((u + 1.0f) * hres * SUBPIX + 0.5f)), fast);
      py[k] = select((int16)(0), convert_int16(floor((w + 1.0f) * hres * SUBPIX + 0.5f)), fast);
      pd[k] = ortho ? vz[k] : iz;
    }
    int16 minx = min(px[0], min(px[1], px[2])), maxx = max(px[0], max(px[1], px[2]));
    int16 miny = min(py[0], min(py[1], py[2])), maxy = max(py[0], max(py[1], py[2]));
    int16 j0 = max((int16)(0), (miny - 128) >> 8), j1 = min((int16)(res - 1), (maxy - 128) >> 8);
    int16 i0 = max((int16)(0), (minx - 128) >> 8), i1 = min((int16)(res - 1), (maxx - 128) >> 8);
    int vfast[16], vvalid[16], a0[16], a1[16], b0[16], b1[16], xs[3][16], ys[3][16], ds[3][16];
    vstore16(fast, 0, vfast);
    vstore16(valid, 0, vvalid);
    vstore16(i0, 0, a0);
    vstore16(i1, 0, a1);
    vstore16(j0, 0, b0);
    vstore16(j1, 0, b1);
    for (int k = 0; k < 3; k++) {
      vstore16(px[k], 0, xs[k]);
      vstore16(py[k], 0, ys[k]);
      vstore16(as_int16(pd[k]), 0, ds[k]);
    }
    for (int l = 0; l < 16; l++) {
      if (!vvalid[l]) continue;
      uint t = t0 + (uint)l;
      if (!vfast[l]) {
        bin_one(tris, t, views, view, res, ranges, snapped, clipped, nclip, clip_cap, hist);
        continue;
      }
      __global int* sn = snapped + (size_t)t * SNAP_INTS;
      for (int k = 0; k < 3; k++) {
        sn[2 * k] = xs[k][l];
        sn[2 * k + 1] = ys[k][l];
        sn[6 + k] = ds[k][l];
      }
      sn[9] = 1;
      if (b0[l] > b1[l] || a0[l] > a1[l]) {
        ranges[t] = (uint2)(1, 0);
        continue;
      }
      uint c0 = (uint)(b0[l] / BAND_ROWS), c1 = (uint)(b1[l] / BAND_ROWS);
      ranges[t] = (uint2)(c0, c1);
      for (uint b = c0; b <= c1; b++) atomic_inc(hist + b);
    }
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  for (uint b = lid; b < nbands; b += lsz)
    if (hist[b]) atomic_add(counts + b, hist[b]);
}
