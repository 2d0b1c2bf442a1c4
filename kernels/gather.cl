// Gather transport (Formulation::Gather): instead of propagating, every cell gathers the
// light arriving at its centre along a fixed set of directions (src/gather.rs).
//
// One work-item per cell. For direction u (the way the ray looks; light travels -u) the ray
// is marched cell by cell (Amanatides–Woo DDA in cell units) from the cell centre. Each
// visited cell j adds T·E_j(-u)/s² to the radiance arriving along u and then attenuates
// T by 1 − α_j(u):
//   E_j: the injected VPL intensity of cell j (cur, planes 0..11) read as the mixture of an
//        isotropic and a clamped-cosine lobe that has the cell's two bands (exact for the
//        VPLs of one surface; never negative), precomputed per cell by gather_prep;
//   α_j: two-sided opacity sqrt(uᵀ M_j u) clamped to 1, M_j = Σ (A/s²)·n nᵀ of the RSM
//        surfels in cell j (occ, 6 per cell: xx yy zz xy xz yz);
// the start cell adds its emission but does not occlude (its surfaces lie on either side of
// the centre). The march stops when T < GATHER_MIN_T (generated header, src/sh.rs) or the
// ray leaves the grid; far from the centre it continues on the coarser levels that
// gather_down builds (see gather); a finer cascade's records replace, downsampled, the
// next coarser one's over its footprint. The radiance is projected with the direction table's
// weights yw = Y(−u)·4π/D. Kernels: gather_prep (records) → gather_down (per level) →
// gather.
//
// Float operations are written out in the order src/cpu/gather.rs repeats them
// (FP_CONTRACT off), so the twin is bit-identical.

// One record per cell, RECORD_FLOATS = 16 floats: the cell's emission towards a travel
// direction om is e_ch = a_ch + b_ch·max(0, d·om) (already divided by s², so radiance
// units), then its opacity tensor m (xx yy zz xy xz yz), then one float of padding.
//   d: the unit band-1 direction of the channel sum (a clamped-cosine lobe around n has its
//      band 1 along (−c3, −c1, c2) ∝ n);
//   per channel, beta = min(|c1|/c0 · √3/2, 1) (1 for a single surface's lobe, whose
//      |c1|/c0 is 2/√3), a = c0·(1−beta)/(2√π), b = c0·beta·2/√π: the isotropic +
//      clamped-cosine mixture Φ·((1−β)/(4π) + β·cos⁺/π), Φ = 2√π·c0, that has the cell's
//      band 0 and, where the channels share a direction, its band 1.
__kernel void gather_prep(__global const float* cur, __global const float* occ, int occlusion, int nx, int ny, int nz,
                          int px, int py, uint pc, float cell, uint roff, __global float* rec) {
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= nx || y >= ny || z >= nz) return;
  size_t pidx = ((size_t)(z + 1) * py + (y + 1)) * px + (x + 1);
  size_t i = ((size_t)z * ny + y) * nx + x;
  float inv_s2 = 1.0f / (cell * cell);
  float c[12];
  for (int k = 0; k < 12; k++) c[k] = cur[k * pc + pidx];
  float dx = -(c[3] + c[7] + c[11]), dy = -(c[1] + c[5] + c[9]), dz = c[2] + c[6] + c[10];
  float dl = sqrt(dx * dx + dy * dy + dz * dz);
  if (dl > 0.0f) { dx = dx / dl; dy = dy / dl; dz = dz / dl; }
  __global float* r = rec + (roff + i) * 16;
  for (int ch = 0; ch < 3; ch++) {
    float c0 = c[4 * ch], c1 = c[4 * ch + 1], c2 = c[4 * ch + 2], c3 = c[4 * ch + 3];
    float a = 0.0f, b = 0.0f;
    if (c0 > 0.0f) {
      float len = sqrt(c1 * c1 + c2 * c2 + c3 * c3);
      float beta = dl > 0.0f ? fmin(len / c0 * IRRADIANCE_CONE, 1.0f) : 0.0f;
      a = c0 * (1.0f - beta) * SH_C0 * inv_s2;
      b = c0 * beta * TWO_OVER_SQRT_PI * inv_s2;
    }
    r[ch] = a;
    r[3 + ch] = b;
  }
  r[6] = dx;
  r[7] = dy;
  r[8] = dz;
  for (int j = 0; j < 6; j++) r[9 + j] = occlusion ? occ[i * 6 + j] : 0.0f;
  r[15] = 0.0f;
}

// Coarse records from fine ones (both inside `rec`, at cell offsets foff and coff; dims fd
// and cd): emission summed over the (up to 8) children and divided by 4, the lobe direction
// the children's b-weighted mean whose length rho keeps rho·b as lobe and moves
// (1 − rho)·b/4 into the isotropic part, the opacity tensor summed / 4. Writes the region
// of rd coarse cells from coarse cell co: a pyramid level (co 0, rd = cd) or the footprint
// of a finer cascade inside the next coarser one (co its corner in coarse cells).
__kernel void gather_down(__global float* rec, uint foff, int fdx, int fdy, int fdz, uint coff, int cdx,
                          int cdy, int cdz, int cox, int coy, int coz, int rdx, int rdy, int rdz) {
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= rdx || y >= rdy || z >= rdz) return;
  float s[15];
  for (int j = 0; j < 15; j++) s[j] = 0.0f;
  float wx = 0.0f, wy = 0.0f, wz = 0.0f;
  for (int k = 0; k < 8; k++) {
    int fx = 2 * x + (k & 1), fy = 2 * y + ((k >> 1) & 1), fz = 2 * z + (k >> 2);
    if (fx >= fdx || fy >= fdy || fz >= fdz) continue;
    __global const float* c = rec + (foff + ((size_t)(fz * fdy + fy) * fdx + fx)) * 16;
    for (int j = 0; j < 6; j++) s[j] += c[j];
    for (int j = 9; j < 15; j++) s[j] += c[j];
    float b = c[3] + c[4] + c[5];
    wx += b * c[6];
    wy += b * c[7];
    wz += b * c[8];
  }
  __global float* r = rec + (coff + ((size_t)((z + coz) * cdy + y + coy) * cdx + x + cox)) * 16;
  float bsum = s[3] + s[4] + s[5];
  float wl = sqrt(wx * wx + wy * wy + wz * wz);
  float rho = 0.0f;
  if (bsum > 0.0f && wl > 0.0f) {
    rho = fmin(wl / bsum, 1.0f);
    r[6] = wx / wl;
    r[7] = wy / wl;
    r[8] = wz / wl;
  } else {
    r[6] = 0.0f;
    r[7] = 0.0f;
    r[8] = 0.0f;
  }
  for (int ch = 0; ch < 3; ch++) {
    r[ch] = (s[ch] + (1.0f - rho) * s[3 + ch] * 0.25f) * 0.25f;
    r[3 + ch] = rho * s[3 + ch] * 0.25f;
  }
  for (int j = 9; j < 15; j++) r[j] = s[j] * 0.25f;
  r[15] = 0.0f;
}

// The march: level 0 cell by cell from the cell centre; where the ray crosses a boundary of
// the next level's cells at a distance te >= reach (switch·2^l level-0 cells), or leaves
// level l where level l + 1 extends further (a coarser cascade around a finer one), it
// continues on level l + 1 (cells twice the size), so every region is counted once, at one
// level. lofs: cell offset of each level in rec; ldims: dims of each level (int4 xyz);
// lorg: each level's minimum corner in level-0 cells from level 0's (int4 xyz; 0 for the
// pyramid of one grid; for cascades a multiple of 2^(l+1), so level l's cells nest in level
// l + 1's: src/gather.rs RecordLayout).
__kernel void gather(__global const float* rec, __constant uint* lofs, __constant int4* ldims, __constant int4* lorg,
                     uint levels, float sw, __global const float* dirs, uint ndir, __global float* out) {
  int4 d0 = ldims[0];
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= d0.x || y >= d0.y || z >= d0.z) return;
  float ox = (float)x + 0.5f, oy = (float)y + 0.5f, oz = (float)z + 0.5f;
  float acc[12];
  for (int k = 0; k < 12; k++) acc[k] = 0.0f;
  for (uint d = 0; d < ndir; d++) {
    __global const float* dd = dirs + d * 8;
    float ux = dd[0], uy = dd[1], uz = dd[2];
    int sx = ux > 0.0f ? 1 : -1, sy = uy > 0.0f ? 1 : -1, sz = uz > 0.0f ? 1 : -1;
    float ix = 1.0f / fmax(fabs(ux), 1e-12f), iy = 1.0f / fmax(fabs(uy), 1e-12f), iz = 1.0f / fmax(fabs(uz), 1e-12f);
    int cx = x, cy = y, cz = z;
    float tx = 0.5f * ix, ty = 0.5f * iy, tz = 0.5f * iz;
    float dtx = ix, dty = iy, dtz = iz;
    uint lvl = 0;
    int4 dims = d0;
    float reach = sw;
    float t = 1.0f;
    float l0 = 0.0f, l1 = 0.0f, l2 = 0.0f;
    int first = 1;
    for (;;) {
      __global const float* r = rec + (lofs[lvl] + ((size_t)(cz * dims.y + cy) * dims.x + cx)) * 16;
      // Light travels om = −u: cos = d·om = −(d·u).
      float cosv = fmax(-(r[6] * ux + r[7] * uy + r[8] * uz), 0.0f);
      l0 += t * (r[0] + r[3] * cosv);
      l1 += t * (r[1] + r[4] * cosv);
      l2 += t * (r[2] + r[5] * cosv);
      if (!first) {
        float q = ux * ux * r[9] + uy * uy * r[10] + uz * uz * r[11] +
                  2.0f * (ux * uy * r[12] + ux * uz * r[13] + uy * uz * r[14]);
        float alpha = fmin(sqrt(fmax(q, 0.0f)), 1.0f);
        t = t * (1.0f - alpha);
        if (t < GATHER_MIN_T) break;
      }
      first = 0;
      int a;
      float te;
      if (tx < ty) {
        if (tx < tz) { a = 0; te = tx; } else { a = 2; te = tz; }
      } else if (ty < tz) { a = 1; te = ty; } else { a = 2; te = tz; }
      int entered, sa, bound;
      if (a == 0) { cx += sx; entered = cx; sa = sx; bound = dims.x; tx += dtx; }
      else if (a == 1) { cy += sy; entered = cy; sa = sy; bound = dims.y; ty += dty; }
      else { cz += sz; entered = cz; sa = sz; bound = dims.z; tz += dtz; }
      int coarse_boundary = sa > 0 ? ((entered & 1) == 0) : (((entered + 1) & 1) == 0);
      int coarser = lvl + 1 < levels && coarse_boundary;
      int outside = entered < 0 || entered >= bound;
      if (outside && !coarser) break;
      if (coarser && (outside || te >= reach)) {
        int4 o0 = lorg[lvl], o1 = lorg[lvl + 1];
        // This level's cell in the next level's frame (the offset is even: nested cells).
        int qx = cx + ((o0.x - o1.x) >> lvl), qy = cy + ((o0.y - o1.y) >> lvl), qz = cz + ((o0.z - o1.z) >> lvl);
        if (qx < 0 || qy < 0 || qz < 0) break;
        lvl += 1;
        reach *= 2.0f;
        dims = ldims[lvl];
        cx = qx >> 1;
        cy = qy >> 1;
        cz = qz >> 1;
        if (cx >= dims.x || cy >= dims.y || cz >= dims.z) break;
        float size = (float)(1u << lvl);
        float bx = (float)o1.x + (sx > 0 ? (float)(cx + 1) * size : (float)cx * size);
        float by = (float)o1.y + (sy > 0 ? (float)(cy + 1) * size : (float)cy * size);
        float bz = (float)o1.z + (sz > 0 ? (float)(cz + 1) * size : (float)cz * size);
        tx = fabs(bx - ox) * ix;
        ty = fabs(by - oy) * iy;
        tz = fabs(bz - oz) * iz;
        dtx = size * ix;
        dty = size * iy;
        dtz = size * iz;
      }
    }
    for (int k = 0; k < 4; k++) {
      float w = dd[4 + k];
      acc[k] += l0 * w;
      acc[4 + k] += l1 * w;
      acc[8 + k] += l2 * w;
    }
  }
  size_t o = (((size_t)z * d0.y + y) * d0.x + x) * 12;
  for (int k = 0; k < 12; k++) out[o + k] = acc[k];
}
