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

__kernel void inject(__global const float4* pos_area, __global const float4* nrm_flag,
                     __global const float4* flux, uint ntex, uint per, float ox, float oy,
                     float oz, float cell, int nx, int ny, int nz, __global float* lgrids,
                     __global float* gvgrids, __global float* occgrids, __global uint* counters,
                     __global float* sums) {
  uint g = get_global_id(0);
  size_t ncell = (size_t)nx * ny * nz, ngv = (size_t)(nx + 1) * (ny + 1) * (nz + 1);
  __global float* lg = lgrids + g * ncell * 12;
  __global float* gv = gvgrids + g * ngv * 4;
  __global float* oc = occgrids + g * ncell * 6;
  uint vpls = 0, outside = 0, gv_outside = 0;
  float s[6] = {0, 0, 0, 0, 0, 0}, c[6] = {0, 0, 0, 0, 0, 0};
  float inv_cell = 1.0f / cell, inv_s2 = 1.0f / (cell * cell), halfcell = 0.5f * cell;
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
    // Two-sided opacity tensor (A/s²)·n nᵀ of the light cell containing p (the gather's).
    float fox = (pa.x - ox) * inv_cell, foy = (pa.y - oy) * inv_cell, foz = (pa.z - oz) * inv_cell;
    if (fox >= 0.0f && foy >= 0.0f && foz >= 0.0f && fox < (float)nx && foy < (float)ny && foz < (float)nz) {
      float k = pa.w * inv_s2;
      __global float* o = oc + (((size_t)(int)foz * ny + (int)foy) * nx + (int)fox) * 6;
      o[0] += k * (nf.x * nf.x);
      o[1] += k * (nf.y * nf.y);
      o[2] += k * (nf.z * nf.z);
      o[3] += k * (nf.x * nf.y);
      o[4] += k * (nf.x * nf.z);
      o[5] += k * (nf.y * nf.z);
    }
    if (nf.w <= 0.0f) continue;
    // VPL at p + s/2 n (flux counted if that point is inside the grid).
    float4 f = flux[t];
    vpls++;
    kahan_add(&s[0], &c[0], f.x);
    kahan_add(&s[1], &c[1], f.y);
    kahan_add(&s[2], &c[2], f.z);
    float fcx = (pa.x + nf.x * halfcell - ox) * inv_cell, fcy = (pa.y + nf.y * halfcell - oy) * inv_cell,
          fcz = (pa.z + nf.z * halfcell - oz) * inv_cell;
    if (!(fcx >= 0.0f && fcy >= 0.0f && fcz >= 0.0f && fcx < (float)nx && fcy < (float)ny && fcz < (float)nz)) {
      outside++;
      continue;
    }
    kahan_add(&s[3], &c[3], f.x);
    kahan_add(&s[4], &c[4], f.y);
    kahan_add(&s[5], &c[5], f.z);
    float l0 = LOBE_C0, l1 = -LOBE_C1 * nf.y, l2 = LOBE_C1 * nf.z, l3 = -LOBE_C1 * nf.x;
    float phi[3] = {f.x, f.y, f.z};
    // Along the normal's dominant axis: the cell containing p + s/2 n (never behind the
    // surface). Along the other two (a < b): linear between the nearest cell centres,
    // indices clamped to the grid, so a VPL moving across a cell boundary moves its light
    // smoothly. Cells in the order (0,0), (1,0), (0,1), (1,1) of (a, b).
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
    float ip[3] = {phi[0] * INV_PI, phi[1] * INV_PI, phi[2] * INV_PI};
    for (int k = 0; k < 4; k++) {
      int da = k & 1, db = k >> 1;
      float w = wa[da] * wb[db];
      if (w == 0.0f) continue;
      __global float4* o = (__global float4*)(lg + (od + oa[da] + ob[db]) * 12);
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
// Reduces the GV grids (n = GV cells · 4) and the opacity tensors (n = cells · 6).
__kernel void reduce_private(__global const float* src, uint ngrids, uint n, __global float* dst) {
  size_t j = get_global_id(0);
  if (j >= (size_t)n) return;
  float sum = 0.0f;
  for (uint g = 0; g < ngrids; g++) sum += src[g * (size_t)n + j];
  dst[j] = sum;
}
