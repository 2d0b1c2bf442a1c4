// Injection: RSM texels -> VPL radiant-intensity SH grid and geometry volume (GV).
//
// Deterministic privatised scatter (../shared/reference/pocl-limits.md §3e): INJECT_GRIDS
// work-items (local size 1) each own a private light grid and GV grid and loop over a
// fixed contiguous texel range with plain +=; reduce kernels then sum the private grids
// in a fixed order. Float sums, bit-identical across runs and thread counts.

// Exact 2-band projection of the one-sided blocking function min(1, k <n,w>+) with
// k = A / s^2 (surfel area over cell face area), as coefficients along n.
inline float2 blocking_lobe(float k) {
  if (k <= 1.0f) return (float2)(k * LOBE_C0, k * LOBE_C1);
  return (float2)(SQRT_PI * (1.0f - 0.5f / k), SQRT_3PI * (0.5f - 1.0f / (6.0f * k * k)));
}

// Kahan-compensated accumulation (deterministic; FP_CONTRACT is off).
inline void kahan_add(float* sum, float* comp, float v) {
  float y = v - *comp;
  float t = *sum + y;
  *comp = (t - *sum) - y;
  *sum = t;
}

// The VPL spread of `inject` and `inject_atomic` for a VPL at cell coordinates fc (its
// p + voff·s·n, inside the grid) with normal nf: along the normal's dominant axis the cell
// containing fc (never behind the surface); along the other two (a < b), linear between the
// nearest cell centres, indices clamped to the grid, so a VPL moving across a cell boundary
// moves its light smoothly. Writes the 4 cells (light-grid cell indices) in the order
// (0,0), (1,0), (0,1), (1,1) of (a, b) and their weights (zero weights are skipped by the
// callers). Mirrored by `spread` in src/cpu/inject.rs.
inline void vpl_spread(float fcx, float fcy, float fcz, float4 nf, int nx, int ny, int nz, size_t* cells, float* wts) {
  float ax = fabs(nf.x), ay = fabs(nf.y), az = fabs(nf.z);
  int dom = (ax >= ay && ax >= az) ? 0 : (ay >= az ? 1 : 2);
  int ia = dom == 0 ? 1 : 0, ib = dom == 2 ? 1 : 2;
  float fc[3] = {fcx, fcy, fcz};
  int dims[3] = {nx, ny, nz};
  size_t stride[3] = {1, (size_t)nx, (size_t)nx * ny};
  float ua = fc[ia] - 0.5f, ub = fc[ib] - 0.5f;
  float fa = floor(ua), fb = floor(ub);
  float ta = ua - fa, tb = ub - fb;
  int ba = (int)fa, bb = (int)fb;
  size_t od = (size_t)(int)fc[dom] * stride[dom];
  size_t oa[2] = {(size_t)clamp(ba, 0, dims[ia] - 1) * stride[ia], (size_t)clamp(ba + 1, 0, dims[ia] - 1) * stride[ia]};
  size_t ob[2] = {(size_t)clamp(bb, 0, dims[ib] - 1) * stride[ib], (size_t)clamp(bb + 1, 0, dims[ib] - 1) * stride[ib]};
  float wa[2] = {1.0f - ta, ta}, wb[2] = {1.0f - tb, tb};
  for (int k = 0; k < 4; k++) {
    int da = k & 1, db = k >> 1;
    cells[k] = od + oa[da] + ob[db];
    wts[k] = wa[da] * wb[db];
  }
}

// One surfel's occluder contribution (OCC_FLOATS values) at cell coordinates fo (inside
// the grid), k = A/s²: the tensor k·n nᵀ (xx yy zz xy xz yz), then k·h·n with h the signed
// distance of fo from its cell centre along n (cells). Mirrored by `occluder` in
// src/cpu/inject.rs.
inline void occluder(float fox, float foy, float foz, float k, float4 nf, float* v) {
  float h = (fox - ((float)(int)fox + 0.5f)) * nf.x + (foy - ((float)(int)foy + 0.5f)) * nf.y +
            (foz - ((float)(int)foz + 0.5f)) * nf.z;
  float kh = k * h;
  v[0] = k * (nf.x * nf.x);
  v[1] = k * (nf.y * nf.y);
  v[2] = k * (nf.z * nf.z);
  v[3] = k * (nf.x * nf.y);
  v[4] = k * (nf.x * nf.z);
  v[5] = k * (nf.y * nf.z);
  v[6] = kh * nf.x;
  v[7] = kh * nf.y;
  v[8] = kh * nf.z;
}

__kernel void inject(__global const float4* pos_area, __global const float4* nrm_flag,
                     __global const float4* flux, uint ntex, uint per, float ox, float oy,
                     float oz, float cell, float voff, int nx, int ny, int nz, __global float* lgrids,
                     __global float* gvgrids, __global float* occgrids, __global uint* counters,
                     __global float* sums) {
  uint g = get_global_id(0);
  size_t ncell = (size_t)nx * ny * nz, ngv = (size_t)(nx + 1) * (ny + 1) * (nz + 1);
  __global float* lg = lgrids + g * ncell * 12;
  __global float* gv = gvgrids + g * ngv * 4;
  __global float* oc = occgrids + g * ncell * OCC_FLOATS;
  uint vpls = 0, outside = 0, gv_outside = 0;
  float s[6] = {0, 0, 0, 0, 0, 0}, c[6] = {0, 0, 0, 0, 0, 0};
  float inv_cell = 1.0f / cell, inv_s2 = 1.0f / (cell * cell), vo = voff * cell;
  uint end = min(ntex, (g + 1) * per);
  for (uint t = g * per; t < end; t++) {
    float4 nf = nrm_flag[t];
    if (nf.w < 0.0f) continue;
    float4 pa = pos_area[t];
    // Geometry volume: cell centres at the light grid's corners.
    // Cell tests in float before any conversion (far-away points are simply outside);
    // inside the range, truncation is floor.
    float fgx = (pa.x - ox) * inv_cell + 0.5f, fgy = (pa.y - oy) * inv_cell + 0.5f,
          fgz = (pa.z - oz) * inv_cell + 0.5f;
    if (fgx >= 0.0f && fgy >= 0.0f && fgz >= 0.0f && fgx < (float)(nx + 1) && fgy < (float)(ny + 1) && fgz < (float)(nz + 1)) {
      int gx = (int)fgx, gy = (int)fgy, gz = (int)fgz;
      float2 b = blocking_lobe(pa.w * inv_s2);
      __global float* o = gv + (((size_t)gz * (ny + 1) + gy) * (nx + 1) + gx) * 4;
      o[0] += b.x;
      o[1] += -b.y * nf.y;
      o[2] += b.y * nf.z;
      o[3] += -b.y * nf.x;
    } else {
      gv_outside++;
    }
    // Occluder of the light cell containing p (the gather's, OCC_FLOATS per cell): the
    // two-sided opacity tensor (A/s²)·n nᵀ, then (A/s²)·h·n, h = p's signed distance from
    // the cell centre along n (cells; h·n does not depend on the side n points to).
    float fox = (pa.x - ox) * inv_cell, foy = (pa.y - oy) * inv_cell, foz = (pa.z - oz) * inv_cell;
    if (fox >= 0.0f && foy >= 0.0f && foz >= 0.0f && fox < (float)nx && foy < (float)ny && foz < (float)nz) {
      float v[OCC_FLOATS];
      occluder(fox, foy, foz, pa.w * inv_s2, nf, v);
      __global float* o = oc + (((size_t)(int)foz * ny + (int)foy) * nx + (int)fox) * OCC_FLOATS;
      for (int j = 0; j < OCC_FLOATS; j++) o[j] += v[j];
    }
    if (nf.w <= 0.0f) continue;
    // VPL at p + voff·s·n (flux counted if that point is inside the grid).
    float4 f = flux[t];
    vpls++;
    kahan_add(&s[0], &c[0], f.x);
    kahan_add(&s[1], &c[1], f.y);
    kahan_add(&s[2], &c[2], f.z);
    float fcx = (pa.x + nf.x * vo - ox) * inv_cell, fcy = (pa.y + nf.y * vo - oy) * inv_cell,
          fcz = (pa.z + nf.z * vo - oz) * inv_cell;
    if (!(fcx >= 0.0f && fcy >= 0.0f && fcz >= 0.0f && fcx < (float)nx && fcy < (float)ny && fcz < (float)nz)) {
      outside++;
      continue;
    }
    kahan_add(&s[3], &c[3], f.x);
    kahan_add(&s[4], &c[4], f.y);
    kahan_add(&s[5], &c[5], f.z);
    float l0 = LOBE_C0, l1 = -LOBE_C1 * nf.y, l2 = LOBE_C1 * nf.z, l3 = -LOBE_C1 * nf.x;
    float phi[3] = {f.x, f.y, f.z};
    size_t cells[4];
    float wts[4];
    vpl_spread(fcx, fcy, fcz, nf, nx, ny, nz, cells, wts);
    float ip[3] = {phi[0] * INV_PI, phi[1] * INV_PI, phi[2] * INV_PI};
    for (int k = 0; k < 4; k++) {
      float w = wts[k];
      if (w == 0.0f) continue;
      __global float4* o = (__global float4*)(lg + cells[k] * 12);
      for (int ch = 0; ch < 3; ch++) {
        float a = ip[ch] * w;
        o[ch] += (float4)(a * l0, a * l1, a * l2, a * l3);
      }
    }
  }
  counters[g * 4 + 0] = vpls;
  counters[g * 4 + 1] = outside;
  counters[g * 4 + 2] = gv_outside;
  counters[g * 4 + 3] = 0;
  for (int k = 0; k < 6; k++) sums[g * 8 + k] = s[k];
  sums[g * 8 + 6] = 0.0f;
  sums[g * 8 + 7] = 0.0f;
}

// Sums the private light grids (fixed order) into the padded SoA propagation layout:
// planes 0..11 of `cur` and of `acc`, zeros in planes 12..14 of `cur` (propagation's
// rescale_init fills them for its transport), and this work-item's flux partial
// (16 cells, lanes in order) into stats[0..].
__kernel void reduce_light(__global const float* lgrids, uint ngrids, int nx, int ny, int nz,
                           int px, int py, uint pc, __global float* cur, __global float* acc,
                           __global float* stats) {
  int gx = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  size_t ncell = (size_t)nx * ny * nz;
  float part[3] = {0.0f, 0.0f, 0.0f};
  for (int l = 0; l < 16; l++) {
    int x = gx * 16 + l;
    if (x >= nx) break;
    size_t cellidx = ((size_t)z * ny + y) * nx + x;
    size_t pidx = ((size_t)(z + 1) * py + (y + 1)) * px + (x + 1);
    float v[12];
    for (int k = 0; k < 12; k++) {
      float sum = 0.0f;
      for (uint g = 0; g < ngrids; g++) sum += lgrids[g * ncell * 12 + cellidx * 12 + k];
      v[k] = sum;
      cur[k * pc + pidx] = sum;
      acc[k * pc + pidx] = sum;
    }
    for (int ch = 0; ch < 3; ch++) {
      cur[(12 + ch) * pc + pidx] = 0.0f;
      part[ch] += FLUX_FROM_C0 * v[4 * ch];
    }
  }
  size_t wi = ((size_t)z * ny + y) * get_global_size(0) + gx;
  for (int ch = 0; ch < 3; ch++) stats[wi * 3 + ch] = part[ch];
}

// Sums ngrids private grids of n floats each, in grid order: dst[j] = Σ_g src[g·n + j].
// Reduces the GV grids (n = GV cells · 4) and the opacity tensors (n = cells · OCC_FLOATS).
__kernel void reduce_private(__global const float* src, uint ngrids, uint n, __global float* dst) {
  size_t j = get_global_id(0);
  if (j >= (size_t)n) return;
  float sum = 0.0f;
  for (uint g = 0; g < ngrids; g++) sum += src[g * (size_t)n + j];
  dst[j] = sum;
}

// ---- Atomic scatter injection (Injection::Atomic, src/inject.rs): one work-item per
// texel, every contribution of `inject` added with atom_add as int64 fixed point. Integer
// addition is associative, so the sums, and the grid, are the same bits for any schedule and
// any device (and the twin's). Fixed-point scales: inject_bounds / inject_scale, per frame,
// on the device (no host round trip): a power of two 2^e per quantity with
// ntex · bound · 2^e < 2^62, bound ≥ the magnitude of any one contribution, so no partial sum
// can overflow in any order; each contribution is rounded to the nearest multiple of 2^-e.
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable

// Per work-item: the largest |flux channel| of the VPL texels and the largest A/s² of the
// surfel texels in the strided range t = g, g + n, ... (part[2g], part[2g + 1]).
__kernel void inject_bounds(__global const float4* pos_area, __global const float4* nrm_flag,
                            __global const float4* flux, uint ntex, float inv_s2, __global float* part) {
  uint g = get_global_id(0), n = get_global_size(0);
  float mf = 0.0f, mk = 0.0f;
  for (uint t = g; t < ntex; t += n) {
    float4 nf = nrm_flag[t];
    if (nf.w < 0.0f) continue;
    mk = fmax(mk, pos_area[t].w * inv_s2);
    if (nf.w > 0.0f) {
      float4 f = flux[t];
      mf = fmax(mf, fmax(fabs(f.x), fmax(fabs(f.y), fabs(f.z))));
    }
  }
  part[2 * g] = mf;
  part[2 * g + 1] = mk;
}

// 2^(62 − e) where count·bound < 2^e (x clamped to ≥ 2^-60, so the exponent stays in range).
inline float fixed_scale(float count, float bound) {
  float x = fmax(count * bound, 0x1p-60f);
  int e;
  frexp(x, &e);
  return ldexp(1.0f, 62 - e);
}

// One work-item: scales[0] light grid and flux sums (bound: the largest flux channel, which
// bounds Φ/π·w·|lobe|), scales[1] GV (bound 2 > √π), scales[2] opacity (bound: the largest
// A/s²), from the nparts partials of inject_bounds. A non-finite bound sets the overflow flag.
__kernel void inject_scale(__global const float* part, uint nparts, uint ntex, __global float* scales,
                           __global uint* counters) {
  float mf = 0.0f, mk = 0.0f;
  for (uint g = 0; g < nparts; g++) {
    mf = fmax(mf, part[2 * g]);
    mk = fmax(mk, part[2 * g + 1]);
  }
  float n = (float)ntex;
  if (!isfinite(n * mf) || !isfinite(n * mk)) counters[3] = 1u;
  scales[0] = fixed_scale(n, mf);
  scales[1] = fixed_scale(n, 2.0f);
  scales[2] = fixed_scale(n, mk);
}

// p += round(v·scale) as int64 (two's complement in a ulong); a wrap sets *ovf (never happens
// within the scale's bound; reported, not wrapped silently).
inline void fx_add(volatile __global ulong* p, float v, float scale, volatile __global uint* ovf) {
  long q = convert_long_rte(v * scale);
  ulong old = atom_add(p, (ulong)q);
  ulong s = old + (ulong)q;
  if ((((old ^ s) & ((ulong)q ^ s)) >> 63) != 0) atomic_or(ovf, 1u);
}

__kernel void inject_atomic(__global const float4* pos_area, __global const float4* nrm_flag,
                            __global const float4* flux, uint ntex, float ox, float oy, float oz, float cell,
                            float voff, int nx, int ny, int nz, __global const float* scales, volatile __global ulong* lfix,
                            volatile __global ulong* gvfix, volatile __global ulong* occfix,
                            volatile __global ulong* sumfix, volatile __global uint* counters) {
  uint t = get_global_id(0);
  if (t >= ntex) return;
  float4 nf = nrm_flag[t];
  if (nf.w < 0.0f) return;
  float sl = scales[0], sg = scales[1], so = scales[2];
  volatile __global uint* ovf = counters + 3;
  float inv_cell = 1.0f / cell, inv_s2 = 1.0f / (cell * cell), vo = voff * cell;
  float4 pa = pos_area[t];
  float fgx = (pa.x - ox) * inv_cell + 0.5f, fgy = (pa.y - oy) * inv_cell + 0.5f, fgz = (pa.z - oz) * inv_cell + 0.5f;
  if (fgx >= 0.0f && fgy >= 0.0f && fgz >= 0.0f && fgx < (float)(nx + 1) && fgy < (float)(ny + 1) && fgz < (float)(nz + 1)) {
    int gx = (int)fgx, gy = (int)fgy, gz = (int)fgz;
    float2 b = blocking_lobe(pa.w * inv_s2);
    volatile __global ulong* o = gvfix + (((size_t)gz * (ny + 1) + gy) * (nx + 1) + gx) * 4;
    fx_add(o, b.x, sg, ovf);
    fx_add(o + 1, -b.y * nf.y, sg, ovf);
    fx_add(o + 2, b.y * nf.z, sg, ovf);
    fx_add(o + 3, -b.y * nf.x, sg, ovf);
  } else {
    atomic_inc(counters + 2);
  }
  float fox = (pa.x - ox) * inv_cell, foy = (pa.y - oy) * inv_cell, foz = (pa.z - oz) * inv_cell;
  if (fox >= 0.0f && foy >= 0.0f && foz >= 0.0f && fox < (float)nx && foy < (float)ny && foz < (float)nz) {
    float v[OCC_FLOATS];
    occluder(fox, foy, foz, pa.w * inv_s2, nf, v);
    volatile __global ulong* o = occfix + (((size_t)(int)foz * ny + (int)foy) * nx + (int)fox) * OCC_FLOATS;
    for (int j = 0; j < OCC_FLOATS; j++) fx_add(o + j, v[j], so, ovf);
  }
  if (nf.w <= 0.0f) return;
  float4 f = flux[t];
  atomic_inc(counters);
  fx_add(sumfix, f.x, sl, ovf);
  fx_add(sumfix + 1, f.y, sl, ovf);
  fx_add(sumfix + 2, f.z, sl, ovf);
  float fcx = (pa.x + nf.x * vo - ox) * inv_cell, fcy = (pa.y + nf.y * vo - oy) * inv_cell,
        fcz = (pa.z + nf.z * vo - oz) * inv_cell;
  if (!(fcx >= 0.0f && fcy >= 0.0f && fcz >= 0.0f && fcx < (float)nx && fcy < (float)ny && fcz < (float)nz)) {
    atomic_inc(counters + 1);
    return;
  }
  fx_add(sumfix + 3, f.x, sl, ovf);
  fx_add(sumfix + 4, f.y, sl, ovf);
  fx_add(sumfix + 5, f.z, sl, ovf);
  float l[4] = {LOBE_C0, -LOBE_C1 * nf.y, LOBE_C1 * nf.z, -LOBE_C1 * nf.x};
  float phi[3] = {f.x, f.y, f.z};
  size_t cells[4];
  float wts[4];
  vpl_spread(fcx, fcy, fcz, nf, nx, ny, nz, cells, wts);
  for (int q = 0; q < 4; q++) {
    float w = wts[q];
    if (w == 0.0f) continue;
    volatile __global ulong* o = lfix + cells[q] * 12;
    for (int ch = 0; ch < 3; ch++) {
      float a = (phi[ch] * INV_PI) * w;
      for (int j = 0; j < 4; j++) fx_add(o + 4 * ch + j, a * l[j], sl, ovf);
    }
  }
}

// The fixed-point light grid as floats into the padded SoA layout, exactly as reduce_light
// lays out the privatised one (planes 0..11 of cur and acc, zeros in 12..14, flux partials).
__kernel void resolve_light(__global const ulong* lfix, __global const float* scales, int nx, int ny, int nz,
                            int px, int py, uint pc, __global float* cur, __global float* acc, __global float* stats) {
  int gx = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  float inv = 1.0f / scales[0];
  float part[3] = {0.0f, 0.0f, 0.0f};
  for (int l = 0; l < 16; l++) {
    int x = gx * 16 + l;
    if (x >= nx) break;
    size_t cellidx = ((size_t)z * ny + y) * nx + x;
    size_t pidx = ((size_t)(z + 1) * py + (y + 1)) * px + (x + 1);
    float v[12];
    for (int k = 0; k < 12; k++) {
      v[k] = convert_float_rte((long)lfix[cellidx * 12 + k]) * inv;
      cur[k * pc + pidx] = v[k];
      acc[k * pc + pidx] = v[k];
    }
    for (int ch = 0; ch < 3; ch++) {
      cur[(12 + ch) * pc + pidx] = 0.0f;
      part[ch] += FLUX_FROM_C0 * v[4 * ch];
    }
  }
  size_t wi = ((size_t)z * ny + y) * get_global_size(0) + gx;
  for (int ch = 0; ch < 3; ch++) stats[wi * 3 + ch] = part[ch];
}

// dst[j] = src[j] as float (n values, scale scales[which]).
__kernel void resolve_fixed(__global const ulong* src, uint n, __global const float* scales, uint which,
                            __global float* dst) {
  size_t j = get_global_id(0);
  if (j >= (size_t)n) return;
  dst[j] = convert_float_rte((long)src[j]) * (1.0f / scales[which]);
}

// The flux sums as the privatised kernel's sums[0..7] of grid 0 (one work-item).
__kernel void resolve_sums(__global const ulong* sumfix, __global const float* scales, __global float* sums) {
  float inv = 1.0f / scales[0];
  for (int k = 0; k < 6; k++) sums[k] = convert_float_rte((long)sumfix[k]) * inv;
  sums[6] = 0.0f;
  sums[7] = 0.0f;
}
