// Gather transport (Transport::Gather): instead of propagating, every cell gathers the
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
//        triangles (sop, src/voxel.rs) times sow (src/voxel.rs scene_occluder_weight).
// The march stops when T < GATHER_MIN_T (generated header, src/sh.rs) or the ray leaves the
// grid; far from the centre it continues on the coarser levels that gather_down builds
// (volumes only; see gather); a finer cascade's records replace, downsampled, the next
// coarser one's over its footprint. The radiance is projected with the direction table's
// weights yw = Y(−u)·4π/D. Kernels: gather_prep (records) → gather_down (per level) →
// gather_pack → gather_far (merged cascades) → the march (or, by default, gather_rows →
// the probe hierarchy, kernels/gather_probes.cl), the march written once in
// kernels/gather_march.cl and compiled twice after this file (src/gather.rs): `gather`
// (LANES 1, one cell per work-item: GPUs) and `gather16` (LANES 16, 16 cells of a row per
// work-item in float16 lanes: CPU devices; src/config.rs KernelLayout).
//
// Float operations are written out in the order src/cpu/gather.rs repeats them
// (FP_CONTRACT off), so the twin is bit-identical. Constants of the gather alone
// (GATHER_SWITCH, MERGE_START, MERGE_INV_LENGTH, SCENE_OCC_GAIN) come
// from src/gather.rs cl_defines, the shared ones from src/sh.rs cl_header.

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
// The Amanatides–Woo step of the march (gather_march.cl) and the probe segments
// (probe_segment.cl), over lanes with cells cx…, steps sx…, boundaries tx… and their
// spacing dtx…: DDA_AXES declares a0, a1, a2, the axis of the nearest boundary (x before y
// before z on ties; the twin's nearest_axis); DDA_STEP(m) moves the lanes m along it.
#define DDA_AXES                                  \
  INTV xy = tx < ty, xz = tx < tz, yz = ty < tz; \
  INTV a0 = xy & xz, a1 = NOT(xy) & yz, a2 = NOT(a0) & NOT(a1)
#define DDA_STEP(m)                     \
  cx = select(cx, cx + sx, (m) & a0);   \
  cy = select(cy, cy + sy, (m) & a1);   \
  cz = select(cz, cz + sz, (m) & a2);   \
  tx = select(tx, tx + dtx, (m) & a0);  \
  ty = select(ty, ty + dty, (m) & a1);  \
  tz = select(tz, tz + dtz, (m) & a2)
// One visit of the probes' marches (kernels/probe_ray.cl, probe_segment.cl) to a cell's
// record, its words read through WORD(k): the emission a, b (r0..r5), the lobe direction
// (r6..r8) and opacity tensor (m0..m5) from their bf16 pairs, the plane flag pc; adds the
// cell's light T·we·(a + b·cos⁺) along (ux, uy, uz) (a alone in a plane cell, whose b is
// met at its plane) to l for the lanes act; sq: the opacity form's root √(uᵀMu). Needs
// hi_mask and the direction's products uxx … uyz.
#define RECORD_VISIT(WORD)                                                                \
  REALV r0 = AS_REALV(WORD(0)), r1 = AS_REALV(WORD(1)), r2 = AS_REALV(WORD(2));           \
  REALV r3 = AS_REALV(WORD(3)), r4 = AS_REALV(WORD(4)), r5 = AS_REALV(WORD(5));           \
  UINTV w3 = WORD(6), w4 = WORD(7), w5 = WORD(8), w6 = WORD(9), w7 = WORD(10);            \
  REALV r6 = AS_REALV(w3 << 16), r7 = AS_REALV(w3 & hi_mask), r8 = AS_REALV(w4 << 16);    \
  REALV m0 = AS_REALV(w4 & hi_mask), m1 = AS_REALV(w5 << 16), m2 = AS_REALV(w5 & hi_mask); \
  REALV m3 = AS_REALV(w6 << 16), m4 = AS_REALV(w6 & hi_mask), m5 = AS_REALV(w7 << 16);    \
  REALV cosv = fmax(-(r6 * ux + r7 * uy + r8 * uz), 0.0f);                                \
  INTV pc = AS_INTV(w7 >> 16) == (INTV)(MARCH_PLANE_FLAG);                                \
  INTV iso = pc | ((AS_INTV(w7 >> 16) == (INTV)(MARCH_HIDE_FLAG)) & (INTV)(own ? -1 : 0)); \
  l[0] = select(l[0], l[0] + t * (we * select(r0 + r3 * cosv, r0, iso)), act);            \
  l[1] = select(l[1], l[1] + t * (we * select(r1 + r4 * cosv, r1, iso)), act);            \
  l[2] = select(l[2], l[2] + t * (we * select(r2 + r5 * cosv, r2, iso)), act);            \
  REALV q = uxx * m0 + uyy * m1 + uzz * m2 + 2.0f * (uxy * m3 + uxz * m4 + uyz * m5);     \
  REALV sq = sqrt(fmax(q, 0.0f))
// Then, where the lanes hit the cell's plane (hit; em: and see its lit side, inside the
// light's range), its light T·b and its coverage of the plane; then the volume opacity of
// the cells that are not planes (not in the probe's own cell), and the rays that died.
#define PLANE_MEET(hit, em)                                         \
  l[0] = select(l[0], l[0] + t * r3, em);                           \
  l[1] = select(l[1], l[1] + t * r4, em);                           \
  l[2] = select(l[2], l[2] + t * r5, em);                           \
  t = select(t, t * (1.0f - fmin(sq / fabs(un), 1.0f)), hit);       \
  att = hit
#define VOLUME_OPACITY                                              \
  if (!own) {                                                       \
    INTV av = act & NOT(pc);                                        \
    t = select(t, t * (1.0f - fmin(sq, 1.0f) * w), av);             \
    att = att | av;                                                 \
  }                                                                 \
  act = act & NOT(att & (t < GATHER_MIN_T))
// Distance (level-0 cells) by which a plane crossing may lie outside its cell and still count: a
// wall on a cell face (common where the scene's bounds meet the grid's padding) counts in both
// cells rather than, by rounding, in neither.
#define PLANE_SLACK 1e-3f
// The principal plane (offset, normal) of occluders o into out[0..4], with lam = λ_max
// into out[4] and tr M into out[5] (see gather_prep); 0 where tr M or the iteration
// vanishes. planar_fit tests it at a planarity.
inline int fit_plane(const float* o, float* out) {
  float tr = o[0] + o[1] + o[2];
  if (!(tr > 0.0f)) return 0;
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
    if (!(l > 0.0f)) return 0;
    e0 = w0 / l;
    e1 = w1 / l;
    e2 = w2 / l;
  }
  float lam = e0 * (m[0][0] * e0 + m[0][1] * e1 + m[0][2] * e2) + e1 * (m[1][0] * e0 + m[1][1] * e1 + m[1][2] * e2) +
              e2 * (m[2][0] * e0 + m[2][1] * e1 + m[2][2] * e2);
  out[0] = (o[6] * e0 + o[7] * e1 + o[8] * e2) / tr;
  out[1] = e0;
  out[2] = e1;
  out[3] = e2;
  out[4] = lam;
  out[5] = tr;
  return 1;
}
// Whether a fit p (fit_plane, returned fit) is planar at planarity planar (> 1: never).
inline int planar_fit(int fit, const float* p, float planar) { return fit && planar <= 1.0f && p[4] >= planar * p[5]; }
// The plane of a record r from its occluders o (fit_plane); leaves r[15..18] as they are
// (zero) where o is not planar.
inline void set_plane(__global float* r, const float* o, float planar) {
  float p[6];
  if (!planar_fit(fit_plane(o, p), p, planar)) return;
  for (int k = 0; k < 4; k++) r[15 + k] = p[k];
}

// sop: the scene triangles' occluders (src/voxel.rs), or null without them; sow their weight.
__kernel void gather_prep(__global const float* cur, __global const float* occ, __global const float* sop, int occlusion,
                          float planar, float sow, int nx, int ny, int nz, int px, int py, uint pc, float cell, uint roff,
                          __global float* rec) {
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
  // The RSM surfels' occluders plus (sop) the scene triangles' (src/voxel.rs) times
  // sow·max(0, 1 − SCENE_OCC_GAIN·c), c the share of the triangles' area the
  // surfels cover (area-weighted traces): all the scene's where no surfel is, the surfels'
  // alone where they cover 1/SCENE_OCC_GAIN of it, continuous in between (a moving light's
  // surfels entering a cell must not switch its occluders).
  int use_sop = sop != 0;
  __global const float* orsm = occ + i * OCC_FLOATS;
  __global const float* sc = use_sop ? sop + i * OCC_FLOATS : orsm;
  float ks = 0.0f;
  if (use_sop) {
    float trs = sc[0] + sc[1] + sc[2];
    if (trs > 0.0f) ks = sow * fmax(0.0f, 1.0f - SCENE_OCC_GAIN * ((orsm[0] + orsm[1] + orsm[2]) / trs));
  }
  float o[OCC_FLOATS];
  for (int j = 0; j < OCC_FLOATS; j++) o[j] = use_sop ? orsm[j] + ks * sc[j] : orsm[j];
  for (int j = 0; j < 6; j++) r[9 + j] = occlusion ? o[j] : 0.0f;
  for (int j = 15; j < RECORD_FLOATS; j++) r[j] = 0.0f;
  // The plane: where the scene triangles give the cell one, theirs (static geometry, so a
  // moving light's re-sampled surfels move only the coverage, not the surface; r[19] 1
  // marks it static), else the occluders' own.
  if (occlusion) {
    // One fit of the occluders' principal plane: their plane where it is planar, and the
    // hide test below.
    float p[6];
    int fit = fit_plane(o, p);
    if (use_sop) {
      float so[OCC_FLOATS];
      for (int j = 0; j < OCC_FLOATS; j++) so[j] = sc[j];
      set_plane(r, so, planar);
      if (r[16] != 0.0f || r[17] != 0.0f || r[18] != 0.0f) r[19] = 1.0f;
    }
    if (r[16] == 0.0f && r[17] == 0.0f && r[18] == 0.0f && planar_fit(fit, p, planar))
      for (int k = 0; k < 4; k++) r[15 + k] = p[k];
    // A volume whose lobe d emits away from its centre's side of its principal plane: the
    // probe at its centre cannot see the lobe (r[15] 1, the march's hide flag; decision 0038).
    if (r[16] == 0.0f && r[17] == 0.0f && r[18] == 0.0f && planar_fit(fit, p, 0.0f)) {
      float dn = dx * p[1] + dy * p[2] + dz * p[3];
      if ((dn > 0.0f && p[0] > 0.0f) || (dn < 0.0f && p[0] < 0.0f)) r[15] = 1.0f;
    }
  }
}

// Coarse records from fine ones (both inside `rec`, at cell offsets foff and coff; dims fd
// and cd): emission summed over the (up to 8) children and divided by 4, the lobe direction
// the children's b-weighted mean whose length rho keeps rho·b as lobe and moves
// (1 − rho)·b/4 into the isotropic part, the opacity tensor summed / 4. Planes (src/cpu/
// gather.rs down): with fit > 0 (a pyramid level, decision 0027) the plane of the children
// with static planes (r[19], the scene triangles': a moving light must not switch a
// coarse cell between plane and volume) where their normals agree with the first's
// (|n.N| >= fit), N that normal, the offset the mean of theirs moved into the coarse cell,
// the opacity the share of the coarse face the children cover along N, static too; with
// keep > 0 (the finest cascade's footprint) the coarser cell's own where they agree with
// it; else none (a volume). Writes the region of rd coarse cells from coarse cell co: a
// pyramid level (co 0, rd = cd) or the footprint of a finer cascade inside the next coarser
// one (co its corner in coarse cells).
// gather_down's child k (k = x + 2y + 4z) of coarse cell (x, y, z) in the fine level (first
// cell foff, dims fdx, fdy, fdz); null past the grid's far edges.
inline __global const float* down_child(__global const float* rec, uint foff, int fdx, int fdy, int fdz, int x, int y,
                                        int z, int k) {
  int fx = 2 * x + (k & 1), fy = 2 * y + ((k >> 1) & 1), fz = 2 * z + (k >> 2);
  if (fx >= fdx || fy >= fdy || fz >= fdz) return 0;
  return rec + (foff + ((size_t)(fz * fdy + fy) * fdx + fx)) * RECORD_FLOATS;
}
__kernel void gather_down(__global float* rec, uint foff, int fdx, int fdy, int fdz, uint coff, int cdx,
                          int cdy, int cdz, int cox, int coy, int coz, int rdx, int rdy, int rdz, float keep,
                          float fit) {
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= rdx || y >= rdy || z >= rdz) return;
  float s[15];
  for (int j = 0; j < 15; j++) s[j] = 0.0f;
  float wx = 0.0f, wy = 0.0f, wz = 0.0f;
  __global float* r = rec + (coff + ((size_t)((z + coz) * cdy + y + coy) * cdx + x + cox)) * RECORD_FLOATS;
  // keep > 0 (the finest cascade's footprint): the coarser cell keeps its own plane where
  // every child with a plane agrees with it (|n.N| >= keep), at least one child.
  float oh = r[15], on0 = r[16], on1 = r[17], on2 = r[18];
  int any = 0, agree = keep > 0.0f && (on0 != 0.0f || on1 != 0.0f || on2 != 0.0f);
  // fit > 0: the first static planar child's normal (f0, f1, f2), whether the other static
  // ones agree, and the sum of their offsets in coarse cells.
  int nfit = 0, fits = fit > 0.0f;
  float f0 = 0.0f, f1 = 0.0f, f2 = 0.0f, fh = 0.0f;
  for (int k = 0; k < 8; k++) {
    __global const float* c = down_child(rec, foff, fdx, fdy, fdz, x, y, z, k);
    if (!c) continue;
    for (int j = 0; j < 6; j++) s[j] += c[j];
    for (int j = 9; j < 15; j++) s[j] += c[j];
    float b = c[3] + c[4] + c[5];
    wx += b * c[6];
    wy += b * c[7];
    wz += b * c[8];
    if (c[16] != 0.0f || c[17] != 0.0f || c[18] != 0.0f) {
      any = 1;
      if (fabs(c[16] * on0 + c[17] * on1 + c[18] * on2) < keep) agree = 0;
    }
    if (c[19] != 0.0f) {
      if (nfit == 0) {
        f0 = c[16];
        f1 = c[17];
        f2 = c[18];
      }
      float cn = c[16] * f0 + c[17] * f1 + c[18] * f2;
      if (fabs(cn) < fit) fits = 0;
      // The child's plane n·p = h (child cells, from its centre) as N·q = h' in coarse
      // cells from the coarse centre: h' = (±h + (child centre − coarse centre)·N) / 2.
      float dn = ((float)(k & 1) - 0.5f) * f0 + ((float)((k >> 1) & 1) - 0.5f) * f1 + ((float)(k >> 2) - 0.5f) * f2;
      fh += 0.5f * ((cn >= 0.0f ? c[15] : -c[15]) + dn);
      nfit++;
    }
  }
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
  if (nfit > 0 && fits) {
    r[15] = fh / (float)nfit;
    r[16] = f0;
    r[17] = f1;
    r[18] = f2;
    r[19] = 1.0f;
    // Its opacity: the share of its face the children cover along N, each child at most
    // all of its own face (a two-sided thin surface counts once), as the tensor c²·N Nᵀ.
    float cov = 0.0f;
    for (int k = 0; k < 8; k++) {
      __global const float* c = down_child(rec, foff, fdx, fdy, fdz, x, y, z, k);
      if (!c) continue;
      float q = f0 * f0 * c[9] + f1 * f1 * c[10] + f2 * f2 * c[11] + 2.0f * (f0 * f1 * c[12] + f0 * f2 * c[13] + f1 * f2 * c[14]);
      cov += fmin(sqrt(fmax(q, 0.0f)), 1.0f);
    }
    float c2 = (cov * 0.25f) * (cov * 0.25f);
    r[9] = c2 * (f0 * f0);
    r[10] = c2 * (f1 * f1);
    r[11] = c2 * (f2 * f2);
    r[12] = c2 * (f0 * f1);
    r[13] = c2 * (f0 * f2);
    r[14] = c2 * (f1 * f2);
  }
  if (any && agree) {
    r[15] = oh;
    r[16] = on0;
    r[17] = on1;
    r[18] = on2;
  }
}

// The march reads packed copies of the records (MARCH_WORDS 32-bit words per cell,
// gather_pack): words 0..5 the emission a, b as f32; words 6..9 the lobe direction and
// opacity tensor (record floats 6..13) as bf16 pairs (lo = even float), word 10 float 14
// (lo) and the plane flag (hi: bf16 1.0 where the cell has a plane); words 11..14 the plane
// offset and normal as f32. bf16 = the float's top 16 bits rounded to nearest even
// (relative error <= 2^-8; same exponent range, so no overflow). A visit gathers 11 words
// instead of 19 floats, the plane's 4 only where a cell is planar (decision 0005; the
// emission stays f32: bf16 emission showed in the flicker).
inline uint bf16_bits(float x) {
  uint u = as_uint(x);
  return (u + 0x7FFFu + ((u >> 16) & 1u)) >> 16;
}
inline uint pack2(float lo, float hi) { return bf16_bits(lo) | (bf16_bits(hi) << 16); }
__kernel void gather_pack(__global float* rec, uint n, uint moff) {
  uint i = get_global_id(0);
  if (i >= n) return;
  __global const float* r = rec + (size_t)i * RECORD_FLOATS;
  __global uint* m = (__global uint*)(rec + moff) + (size_t)i * MARCH_WORDS;
  int planar = r[16] != 0.0f || r[17] != 0.0f || r[18] != 0.0f;
  for (int k = 0; k < 6; k++) m[k] = as_uint(r[k]);
  for (int k = 0; k < 4; k++) m[6 + k] = pack2(r[6 + 2 * k], r[7 + 2 * k]);
  uint flag = planar ? MARCH_PLANE_FLAG : (r[15] != 0.0f ? MARCH_HIDE_FLAG : 0u);
  m[10] = bf16_bits(r[14]) | (flag << 16);
  for (int k = 0; k < 4; k++) m[11 + k] = as_uint(r[15 + k]);
}

// Offset of the rotation of cell (cx_, cy_, cz_)'s row segment in a grid of dims dims_
// (src/gather.rs rotations: one per ROTATION_ROW_CELLS cells of a row, gather16's work-item).
#define ROTATION_INDEX(cx_, cy_, cz_, dims_) \
  ((((size_t)(cz_) * (dims_).y + (cy_)) * (((dims_).x + ROTATION_ROW_CELLS - 1) / ROTATION_ROW_CELLS) + (cx_) / ROTATION_ROW_CELLS) * \
   ROTATION_FLOATS)

// Direction table entry t into e, rotated by m where `rotate` (Tuning::rotate_directions):
// u' = m·u and band 1's weights from u' and t[3] = c1·4π/D; in the order of src/gather.rs
// rotated_direction (bit-identical).
inline void load_direction(__global const float* t, __global const float* m, int rotate, float* e) {
  for (int k = 0; k < DIRECTION_FLOATS; k++) e[k] = t[k];
  if (rotate) {
    for (int r = 0; r < 3; r++) e[r] = m[3 * r] * t[0] + m[3 * r + 1] * t[1] + m[3 * r + 2] * t[2];
    e[5] = t[3] * e[1];
    e[6] = -(t[3] * e[2]);
    e[7] = t[3] * e[0];
  }
}

// Adds a ray's radiance l0..l2 (per channel; float for `gather`, float16 lanes for
// `gather16`) times the direction entry dd's projection weights to the SH accumulators:
// band 0..1 into acc (12), band 2 into acc2 (15) with band2.
#define PROJECT_RAY(acc, acc2, l0, l1, l2, dd, band2) \
  do {                                                \
    for (int k = 0; k < 4; k++) {                     \
      float w = (dd)[4 + k];                          \
      (acc)[k] += (l0) * w;                           \
      (acc)[4 + k] += (l1) * w;                       \
      (acc)[8 + k] += (l2) * w;                       \
    }                                                 \
    if (band2) {                                      \
      for (int k = 0; k < 5; k++) {                   \
        float w = (dd)[8 + k];                        \
        (acc2)[k] += (l0) * w;                        \
        (acc2)[5 + k] += (l1) * w;                    \
        (acc2)[10 + k] += (l2) * w;                   \
      }                                               \
    }                                                 \
  } while (0)

// The 16 words p[i.s0] … p[i.sf] (gather16's per-lane record loads).
inline uint16 gw16(__global const uint* p, int16 i) {
  return (uint16)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7], p[i.s8], p[i.s9], p[i.sa],
                  p[i.sb], p[i.sc], p[i.sd], p[i.se], p[i.sf]);
}

// The probe rays' copy of one pyramid level's packed records (kernels/probe_ray.cl) in the
// lanes' frame of axis ax (src/gather.rs row_axis, record_to_lanes: the grid's axes turned
// cyclically so that ax comes first; the lobe direction, opacity tensor and plane normal
// turned with them, bit-exact): word k of the cell at (x, y, z) of that frame (dims ld, the
// level's dims dx, dy, dz turned; its first cell loff of the packed records at rec + moff)
// at rows[rbase + k·rplane + (z·ld.y + y)·rx + ROW_PAD + x]; the rows are rx = ld.x +
// 2·ROW_PAD cells long, ROW_PAD zero cells on either side (src/gather.rs RayRows), so that
// the 16 lanes of a row's work-item load a word with one vload16. 16 cells of the frame per
// work-item, each word plane stored with one vstore16 where they are one row.
__kernel void gather_rows(__global const float* rec, uint moff, uint loff, int dx, int dy, int dz, uint ax,
                          __global float* rows, uint rbase, uint rplane, uint rx) {
  int d3[3] = {dx, dy, dz};
  int p[3] = {(int)ax, (int)(ax + 1) % 3, (int)(ax + 2) % 3};
  int lx = d3[p[0]], ly = d3[p[1]], lz = d3[p[2]];
  int i0 = get_global_id(0) * 16, n = dx * dy * dz;
  if (i0 >= n) return;
  int16 li = (int16)(i0) + (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  int16 valid = li < (int16)(n);
  li = select((int16)(0), li, valid);
  // Each lane's cell in the lanes' frame, then in the grid's.
  int16 c[3] = {li % lx, (li / lx) % ly, li / (lx * ly)}, g[3];
  for (int a = 0; a < 3; a++) g[p[a]] = c[a];
  int16 idx = ((int16)(loff) + (g[2] * dy + g[1]) * dx + g[0]) * MARCH_WORDS;
  __global const uint* m = (__global const uint*)(rec + moff);
  uint16 w[MARCH_WORDS], h[10], t[10];
  for (int k = 0; k < MARCH_WORDS; k++) w[k] = gw16(m + k, idx);
  // The halves of words 6..10 (d, M's diagonal, xy xz yz, the plane flag), turned.
  for (int q = 0; q < 10; q++) h[q] = (w[6 + q / 2] >> (uint16)(16 * (q % 2))) & (uint16)(0xFFFFu);
  for (int a = 0; a < 3; a++) {
    t[a] = h[p[a]];
    t[3 + a] = h[3 + p[a]];
  }
  t[6] = h[5 + p[0] + p[1]];
  t[7] = h[5 + p[0] + p[2]];
  t[8] = h[5 + p[1] + p[2]];
  t[9] = h[9];
  uint16 o[MARCH_WORDS];
  for (int k = 0; k < 6; k++) o[k] = w[k];
  for (int k = 0; k < 5; k++) o[6 + k] = t[2 * k] | (t[2 * k + 1] << (uint16)(16));
  o[11] = w[11];
  for (int a = 0; a < 3; a++) o[12 + a] = w[12 + p[a]];
  __global uint* r = (__global uint*)rows + rbase;
  int16 at = (c[2] * ly + c[1]) * (int)rx + ROW_PAD + c[0];
  if (i0 + 16 <= n && i0 % lx + 16 <= lx) {
    for (int k = 0; k < MARCH_WORDS; k++) vstore16(o[k], 0, r + (size_t)k * rplane + at.s0);
    return;
  }
  int ats[16];
  vstore16(at, 0, ats);
  for (int k = 0; k < MARCH_WORDS; k++) {
    uint ok[16];
    vstore16(o[k], 0, ok);
    for (int l = 0; l < 16 && i0 + l < n; l++) r[(size_t)k * rplane + ats[l]] = ok[l];
  }
}

// The animated mode's grid (Config::temporal; src/gather.rs enqueue_probes): the sum of
// its k partial grids of n floats each, in order (twin: src/cpu/probes.rs sum_parts),
// 16 floats per work-item (vload16; the last work-item's tail one at a time).
__kernel void gather_probe_sum(__global const float* parts, uint k, uint n, __global float* out) {
  uint i = get_global_id(0) * 16;
  if (i >= n) return;
  if (i + 16 <= n) {
    float16 s = (float16)(0.0f);
    for (uint j = 0; j < k; j++) s += vload16(0, parts + (size_t)j * n + i);
    vstore16(s, 0, out + i);
    return;
  }
  for (; i < n; i++) {
    float s = 0.0f;
    for (uint j = 0; j < k; j++) s += parts[(size_t)j * n + i];
    out[i] = s;
  }
}

// ---------------------------------------------------------------------------------------
// gather_far (merged far field): the coarser cascade's far field at every cell centre of
// this one, for `gather`'s fin (twin: src/cpu/gather.rs far_in). far: the coarser
// cascade's fout, already summed into this cascade's direction slots (nf = 3·nd floats per
// coarser cell); (ox, oy, oz): this cascade's minimum corner in the coarser one's cells;
// trilinear over the 8 coarser cell centres around the point (clamped to that grid), then
// divided by each slot's group size (gn3, per float). fin: [(cell·nd + d)·3 + ch]. nf is a
// multiple of 24 (nd of 8s): float8 over the floats of a cell.
__kernel void gather_far(__global const float* far, int cdx, int cdy, int cdz, int ox, int oy, int oz, int fdx,
                         int fdy, int fdz, uint nf, __global const float* gn3, __global float* fin) {
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= fdx || y >= fdy || z >= fdz) return;
  int c[3] = {x, y, z}, cd[3] = {cdx, cdy, cdz}, co[3] = {ox, oy, oz};
  int j0[3];
  float fr[3];
  for (int a = 0; a < 3; a++) {
    // The cell centre in the coarser grid's cell-centre units.
    float p = clamp((float)co[a] + ((float)c[a] + 0.5f) * 0.5f - 0.5f, 0.0f, (float)(cd[a] - 1));
    j0[a] = max(min((int)floor(p), cd[a] - 2), 0);
    fr[a] = clamp(p - (float)j0[a], 0.0f, 1.0f);
  }
  size_t probe[8];
  float w[8];
  for (int k = 0; k < 8; k++) {
    int off[3] = {k & 1, (k >> 1) & 1, k >> 2};
    float wk = 1.0f;
    int q[3];
    for (int a = 0; a < 3; a++) {
      wk *= off[a] == 1 ? fr[a] : 1.0f - fr[a];
      q[a] = min(j0[a] + off[a], cd[a] - 1);
    }
    probe[k] = (size_t)((q[2] * cdy + q[1]) * cdx + q[0]) * nf;
    w[k] = wk;
  }
  size_t cell = ((size_t)z * fdy + y) * fdx + x;
  for (uint v = 0; v < nf / 8; v++) {
    float8 e = (float8)(0.0f);
    for (int k = 0; k < 8; k++) {
      if (w[k] != 0.0f) e += w[k] * vload8(v, far + probe[k]);
    }
    vstore8(e / vload8(v, gn3), v, fin + cell * nf);
  }
}
