// Gather transport (Formulation::Gather): instead of propagating, every cell gathers the
// light arriving at its centre along a fixed set of directions (src/gather.rs).
//
// One work-item per cell. For direction u (the way the ray looks; light travels -u) the ray
// is marched cell by cell (Amanatides–Woo DDA in cell units) from the cell centre. A cell j
// is either a volume or, where its occluders are planar, a plane (gather_prep):
//   volume: adds T·E_j(-u) to the radiance arriving along u, then attenuates T by
//        1 − α_j(u), α_j = min(1, sqrt(uᵀ M_j u)) (two-sided opacity, M_j = Σ (A/s²)·n nᵀ of
//        the cell's surfels), except the start cell, which only emits;
//   plane: adds T·a_j (the isotropic part of E_j) at every visit; where the ray crosses
//        the cell's plane inside the cell (the start cell too) it adds T·b_j if it sees the
//        plane's emitting side (the Lambertian radiance times the coverage, once, however
//        grazing the ray) and attenuates T by 1 − min(1, sqrt(uᵀ M_j u)/|u·N_j|) (the
//        surfels' coverage of the plane);
//   E_j: the injected VPL intensity of cell j (cur, planes 0..11, already divided by s²)
//        read as the mixture a + b·cos⁺ of an isotropic and a clamped-cosine lobe that has
//        the cell's two bands (exact for the VPLs of one surface; never negative);
//   M_j: from the RSM surfels (occ), or where the cell has none, from the scene's
//        triangles (sop, src/voxel.rs) times sow.
// The march stops when T < GATHER_MIN_T (generated header, src/sh.rs) or the ray leaves the
// grid; far from the centre it continues on the coarser levels that gather_down builds
// (volumes only; see gather); a finer cascade's records replace, downsampled, the next
// coarser one's over its footprint. The radiance is projected with the direction table's
// weights yw = Y(−u)·4π/D. Kernels: gather_prep (records) → gather_down (per level) →
// gather.
//
// Float operations are written out in the order src/cpu/gather.rs repeats them
// (FP_CONTRACT off), so the twin is bit-identical.

// One record per cell, RECORD_FLOATS floats: the cell's emission towards a travel
// direction om is e_ch = a_ch + b_ch·max(0, d·om) (already divided by s², so radiance
// units), then its opacity tensor m (xx yy zz xy xz yz), its plane (offset, normal; below),
// one float of padding.
//   d: the unit band-1 direction of the channel sum (a clamped-cosine lobe around n has its
//      band 1 along (−c3, −c1, c2) ∝ n);
//   per channel, beta = min(|c1|/c0 · √3/2, 1) (1 for a single surface's lobe, whose
//      |c1|/c0 is 2/√3), a = c0·(1−beta)/(2√π), b = c0·beta·2/√π: the isotropic +
//      clamped-cosine mixture Φ·((1−β)/(4π) + β·cos⁺/π), Φ = 2√π·c0, that has the cell's
//      band 0 and, where the channels share a direction, its band 1.
//
// Then the cell's surface plane (r[15] offset h, r[16..18] unit normal N; zero normal = none):
// where the occluder tensor M is planar, λ_max(M) ≥ planar·tr M (one wall, floor or slab
// through the cell; planar > 1 = never), N is M's principal eigenvector (power iteration
// from M's longest column, PLANE_ITERATIONS steps) and h = H·N / tr M the area-weighted
// mean offset of the surfels along N (H = Σ (A/s²)·h·n, occ floats 6..8): the march then
// lets the cell occlude only where a ray crosses that plane (see gather).
#define PLANE_ITERATIONS 4
// Distance (level-0 cells) by which a plane crossing may lie outside its cell and still count: a
// wall on a cell face (common where the scene's bounds meet the grid's padding) counts in both
// cells rather than, by rounding, in neither.
#define PLANE_SLACK 1e-3f
// The plane of a record r from its occluders o (OCC_FLOATS: tensor, offset moment), see
// gather_prep; leaves r[15..18] as they are (zero) where o is not planar.
inline void set_plane(__global float* r, const float* o, float planar) {
  float tr = o[0] + o[1] + o[2];
  if (!(tr > 0.0f) || planar > 1.0f) return;
  // M's columns (xx xy xz), (xy yy yz), (xz yz zz); start from the longest (first on ties).
  float m[3][3] = {{o[0], o[3], o[4]}, {o[3], o[1], o[5]}, {o[4], o[5], o[2]}};
  int best = 0;
  float bl = -1.0f;
  for (int c = 0; c < 3; c++) {
    float l = m[c][0] * m[c][0] + m[c][1] * m[c][1] + m[c][2] * m[c][2];
    if (l > bl) { bl = l; best = c; }
  }
  float e0 = m[best][0], e1 = m[best][1], e2 = m[best][2];
  for (int it = 0; it < PLANE_ITERATIONS; it++) {
    float w0 = m[0][0] * e0 + m[0][1] * e1 + m[0][2] * e2;
    float w1 = m[1][0] * e0 + m[1][1] * e1 + m[1][2] * e2;
    float w2 = m[2][0] * e0 + m[2][1] * e1 + m[2][2] * e2;
    float l = sqrt(w0 * w0 + w1 * w1 + w2 * w2);
    if (!(l > 0.0f)) return;
    e0 = w0 / l;
    e1 = w1 / l;
    e2 = w2 / l;
  }
  float lam = e0 * (m[0][0] * e0 + m[0][1] * e1 + m[0][2] * e2) + e1 * (m[1][0] * e0 + m[1][1] * e1 + m[1][2] * e2) +
              e2 * (m[2][0] * e0 + m[2][1] * e1 + m[2][2] * e2);
  if (!(lam >= planar * tr)) return;
  r[15] = (o[6] * e0 + o[7] * e1 + o[8] * e2) / tr;
  r[16] = e0;
  r[17] = e1;
  r[18] = e2;
}

__kernel void gather_prep(__global const float* cur, __global const float* occ, __global const float* sop, int use_sop,
                          float sow, float sog, int occlusion, float planar, int nx, int ny, int nz, int px, int py, uint pc,
                          float cell, uint roff, __global float* rec) {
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
  __global float* r = rec + (roff + i) * RECORD_FLOATS;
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
  // The RSM surfels' occluders plus (use_sop) the scene triangles' (src/voxel.rs) times
  // sow·max(0, 1 − sog·c), c the share of the triangles' area the surfels cover (area-
  // weighted traces): all the scene's where no surfel is, the surfels' alone where they
  // cover 1/sog of it, continuous in between (a moving light's surfels entering a cell must
  // not switch its occluders).
  __global const float* orsm = occ + i * OCC_FLOATS;
  __global const float* sc = sop + i * OCC_FLOATS;
  float ks = 0.0f;
  if (use_sop) {
    float trs = sc[0] + sc[1] + sc[2];
    if (trs > 0.0f) ks = sow * fmax(0.0f, 1.0f - sog * ((orsm[0] + orsm[1] + orsm[2]) / trs));
  }
  float o[OCC_FLOATS];
  for (int j = 0; j < OCC_FLOATS; j++) o[j] = use_sop ? orsm[j] + ks * sc[j] : orsm[j];
  for (int j = 0; j < 6; j++) r[9 + j] = occlusion ? o[j] : 0.0f;
  for (int j = 15; j < RECORD_FLOATS; j++) r[j] = 0.0f;
  // The plane: where the scene triangles give the cell one, theirs (static geometry, so a
  // moving light's re-sampled surfels move only the coverage, not the surface), else the
  // occluders' own.
  if (occlusion) {
    if (use_sop) {
      float so[OCC_FLOATS];
      for (int j = 0; j < OCC_FLOATS; j++) so[j] = sc[j];
      set_plane(r, so, planar);
      if (r[16] == 0.0f && r[17] == 0.0f && r[18] == 0.0f) set_plane(r, o, planar);
    } else {
      set_plane(r, o, planar);
    }
  }
}

// Coarse records from fine ones (both inside `rec`, at cell offsets foff and coff; dims fd
// and cd): emission summed over the (up to 8) children and divided by 4, the lobe direction
// the children's b-weighted mean whose length rho keeps rho·b as lobe and moves
// (1 − rho)·b/4 into the isotropic part, the opacity tensor summed / 4, no plane (coarse
// cells occlude and emit as volumes: planes there measured worse, docs/ACCURACY.md). Writes the region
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
    __global const float* c = rec + (foff + ((size_t)(fz * fdy + fy) * fdx + fx)) * RECORD_FLOATS;
    for (int j = 0; j < 6; j++) s[j] += c[j];
    for (int j = 9; j < 15; j++) s[j] += c[j];
    float b = c[3] + c[4] + c[5];
    wx += b * c[6];
    wy += b * c[7];
    wz += b * c[8];
  }
  __global float* r = rec + (coff + ((size_t)((z + coz) * cdy + y + coy) * cdx + x + cox)) * RECORD_FLOATS;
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
  for (int j = 15; j < RECORD_FLOATS; j++) r[j] = 0.0f;
}

// The march: level 0 cell by cell from the cell centre; where the ray crosses a boundary of
// the next level's cells at a distance te >= reach (switch·2^l level-0 cells), or leaves
// level l where level l + 1 extends further (a coarser cascade around a finer one), it
// continues on level l + 1 (cells twice the size), so every region is counted once, at one
// level. lofs: cell offset of each level in rec; ldims: dims of each level (int4 xyz);
// lorg: each level's minimum corner in level-0 cells from level 0's (int4 xyz; 0 for the
// pyramid of one grid; for cascades a multiple of 2^(l+1), so level l's cells nest in level
// l + 1's: src/gather.rs RecordLayout).
// bands = 3 also projects onto band 2 (coefficients 4..8, direction table floats 8..12)
// into out2 (15 floats per cell: channel-major, [ch·5 + k − 4]).
__kernel void gather(__global const float* rec, __constant uint* lofs, __constant int4* ldims, __constant int4* lorg,
                     uint levels, float sw, __global const float* dirs, uint ndir, __global float* out, int bands,
                     __global float* out2) {
  int4 d0 = ldims[0];
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= d0.x || y >= d0.y || z >= d0.z) return;
  float ox = (float)x + 0.5f, oy = (float)y + 0.5f, oz = (float)z + 0.5f;
  float acc[12], acc2[15];
  for (int k = 0; k < 12; k++) acc[k] = 0.0f;
  for (int k = 0; k < 15; k++) acc2[k] = 0.0f;
  for (uint d = 0; d < ndir; d++) {
    __global const float* dd = dirs + d * DIRECTION_FLOATS;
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
    float tin = 0.0f;
    for (;;) {
      __global const float* r = rec + (lofs[lvl] + ((size_t)(cz * dims.y + cy) * dims.x + cx)) * RECORD_FLOATS;
      // Light travels om = −u: cos = d·om = −(d·u).
      float cosv = fmax(-(r[6] * ux + r[7] * uy + r[8] * uz), 0.0f);
      float pnx = r[16], pny = r[17], pnz = r[18];
      int pc = pnx != 0.0f || pny != 0.0f || pnz != 0.0f;
      if (pc) {
        l0 += t * r[0];
        l1 += t * r[1];
        l2 += t * r[2];
      } else {
        l0 += t * (r[0] + r[3] * cosv);
        l1 += t * (r[1] + r[4] * cosv);
        l2 += t * (r[2] + r[5] * cosv);
      }
      float q = ux * ux * r[9] + uy * uy * r[10] + uz * uz * r[11] +
                2.0f * (ux * uy * r[12] + ux * uz * r[13] + uy * uz * r[14]);
      if (pc) {
        // A planar cell (the start cell too) occludes where the ray crosses its plane
        // between entering it (tin) and leaving it, by the surfels' coverage of the plane.
        float un = ux * pnx + uy * pny + uz * pnz;
        if (fabs(un) > 1e-6f) {
          int4 og = lorg[lvl];
          float size = (float)(1u << lvl);
          float ccx = (float)og.x + ((float)cx + 0.5f) * size - ox, ccy = (float)og.y + ((float)cy + 0.5f) * size - oy,
                ccz = (float)og.z + ((float)cz + 0.5f) * size - oz;
          float tc = (r[15] * size + (ccx * pnx + ccy * pny + ccz * pnz)) / un;
          if (tc >= tin - PLANE_SLACK && tc < fmin(fmin(tx, ty), tz) + PLANE_SLACK) {
            if (cosv > 0.0f) {
              l0 += t * r[3];
              l1 += t * r[4];
              l2 += t * r[5];
            }
            float alpha = fmin(sqrt(fmax(q, 0.0f)) / fabs(un), 1.0f);
            t = t * (1.0f - alpha);
            if (t < GATHER_MIN_T) break;
          }
        }
      } else if (!first) {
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
      tin = te;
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
    if (bands == 3) {
      for (int k = 0; k < 5; k++) {
        float w = dd[8 + k];
        acc2[k] += l0 * w;
        acc2[5 + k] += l1 * w;
        acc2[10 + k] += l2 * w;
      }
    }
  }
  size_t cell = ((size_t)z * d0.y + y) * d0.x + x;
  for (int k = 0; k < 12; k++) out[cell * 12 + k] = acc[k];
  if (bands == 3) {
    for (int k = 0; k < 15; k++) out2[cell * 15 + k] = acc2[k];
  }
}
