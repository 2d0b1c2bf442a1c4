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
// gather (one work-item per cell: GPUs) or gather16 (the same march, 16 cells of a row per
// work-item in float16 lanes: CPU devices; src/config.rs GatherMarch).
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
                          int cdy, int cdz, int cox, int coy, int coz, int rdx, int rdy, int rdz, float keep) {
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
    if (c[16] != 0.0f || c[17] != 0.0f || c[18] != 0.0f) {
      any = 1;
      if (fabs(c[16] * on0 + c[17] * on1 + c[18] * on2) < keep) agree = 0;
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
// instead of 19 floats, the plane's 4 only where a cell is planar (docs/PERFORMANCE.md:
// 8-14 % faster; the emission stays f32 because bf16 emission showed in the flicker).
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
  m[10] = bf16_bits(r[14]) | (planar ? 0x3F800000u : 0u);
  for (int k = 0; k < 4; k++) m[11 + k] = as_uint(r[15 + k]);
}

// Offset of the rotation of cell (cx_, cy_, cz_)'s row segment in a grid of dims dims_
// (src/gather.rs rotations: one per ROTATION_ROW_CELLS cells of a row, gather16's work-item).
#define ROTATION_INDEX(cx_, cy_, cz_, dims_) \
  ((((size_t)(cz_) * (dims_).y + (cy_)) * (((dims_).x + ROTATION_ROW_CELLS - 1) / ROTATION_ROW_CELLS) + (cx_) / ROTATION_ROW_CELLS) * \
   ROTATION_FLOATS)

// Direction table entry t into e, rotated by m where `rotate` (Config::gather_rotation):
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
// band 0..1 into acc (12), band 2 into acc2 (15) when bands == 3.
#define PROJECT_RAY(acc, acc2, l0, l1, l2, dd, bands) \
  do {                                                \
    for (int k = 0; k < 4; k++) {                     \
      float w = (dd)[4 + k];                          \
      (acc)[k] += (l0) * w;                           \
      (acc)[4 + k] += (l1) * w;                       \
      (acc)[8 + k] += (l2) * w;                       \
    }                                                 \
    if ((bands) == 3) {                               \
      for (int k = 0; k < 5; k++) {                   \
        float w = (dd)[8 + k];                        \
        (acc2)[k] += (l0) * w;                        \
        (acc2)[5 + k] += (l1) * w;                    \
        (acc2)[10 + k] += (l2) * w;                   \
      }                                               \
    }                                                 \
  } while (0)

// One visit's light met at distance tw into the near sum, or, once the far part has
// started (merged far field), split by the ramps' weights: the near part's share a1 in
// this cascade's own ramp and the share a2 the ray keeps from the coarser far field's ramp
// (instop); a1·a2·t1 to the near sum, (1 − a1)·a2 to the far sum (twin: src/cpu/gather.rs
// ramp_weights, add_light).
#define ADD3(tw, c0, c1, c2)                                                              \
  do {                                                                                    \
    if (farm) {                                                                           \
      float a1_ = clamp((sw - (tw)) * mr, 0.0f, 1.0f);                                    \
      float a2_ = instop ? clamp((2.0f * sw - (tw)) * (0.5f * mr), 0.0f, 1.0f) : 1.0f;    \
      float wn_ = a1_ * a2_ * t1, wf_ = (1.0f - a1_) * a2_;                               \
      l0 += wn_ * (c0);                                                                   \
      l1 += wn_ * (c1);                                                                   \
      l2 += wn_ * (c2);                                                                   \
      f0 += wf_ * (c0);                                                                   \
      f1 += wf_ * (c1);                                                                   \
      f2 += wf_ * (c2);                                                                   \
    } else {                                                                              \
      l0 += (c0);                                                                         \
      l1 += (c1);                                                                         \
      l2 += (c2);                                                                         \
    }                                                                                     \
  } while (0)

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
// merged (the merged far field of cascades, src/cpu/gather.rs FarField): from the first
// cell the ray enters at te >= ms it sums the far part f with its own transmittance
// (restarted at 1), light met at t weighted 1 − clamp((sw − t)·mr, 0, 1) there (ADD3), and
// adds t1·f at the end; has_fin: from the first cell entered at te >= 2·ms the light it
// meets keeps the weight clamp((2·sw − t)·mr/2, 0, 1), it stops at te >= 2·sw (or dead,
// or leaving the grid) and adds the coarser cascade's far field fin (gather_far,
// [(cell·ndir + d)·3 + ch]) times its far transmittance at 2·ms (ts); ms, mr: the ramp's
// start and 1 / its length (src/config.rs GatherParams::merge_ramp); need_far: adds f into
// the finer cascade's direction slots of
// this direction, sidx[soff[d]..soff[d + 1]] (src/gather.rs scatter_groups), of fout
// ([(cell·nslot + slot)·3 + ch], zeroed here first), and a ray dead before the switch
// marches on to sum it. All 0: the plain march.
__kernel void gather(__global const float* rec, uint moff, __constant uint* lofs, __constant int4* ldims,
                     __constant int4* lorg, uint levels, float sw, float ms, float mr, __global const float* dirs,
                     uint ndir, __global float* out, int bands, __global float* out2, int merged, __global const float* fin,
                     int has_fin, int need_far, __global float* fout, __global const uint* soff,
                     __global const uint* sidx, uint nslot, __global const float* rot, int rotate) {
  __global const uint* mw = (__global const uint*)(rec + moff);
  int4 d0 = ldims[0];
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= d0.x || y >= d0.y || z >= d0.z) return;
  float ox = (float)x + 0.5f, oy = (float)y + 0.5f, oz = (float)z + 0.5f;
  size_t cell = ((size_t)z * d0.y + y) * d0.x + x;
  if (need_far) {
    for (uint m = 0; m < nslot * 3; m++) fout[cell * nslot * 3 + m] = 0.0f;
  }
  float acc[12], acc2[15];
  for (int k = 0; k < 12; k++) acc[k] = 0.0f;
  for (int k = 0; k < 15; k++) acc2[k] = 0.0f;
  __global const float* rm = rotate ? rot + ROTATION_INDEX(x, y, z, d0) : rot;
  for (uint d = 0; d < ndir; d++) {
    float dd[DIRECTION_FLOATS];
    load_direction(dirs + d * DIRECTION_FLOATS, rm, rotate, dd);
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
    // Near part (l), far part (f, merged) and the near transmittance where f starts (t1).
    float l0 = 0.0f, l1 = 0.0f, l2 = 0.0f, f0 = 0.0f, f1 = 0.0f, f2 = 0.0f, t1 = 0.0f;
    int farm = 0;
    // In the coarser far field's ramp (has_fin), and the far transmittance where it starts.
    int instop = 0;
    float ts = 0.0f;
    int first = 1;
    float tin = 0.0f;
    for (;;) {
      __global const uint* w = mw + (lofs[lvl] + ((size_t)(cz * dims.y + cy) * dims.x + cx)) * MARCH_WORDS;
      float r[15];
      for (int k = 0; k < 6; k++) r[k] = as_float(w[k]);
      for (int k = 0; k < 4; k++) {
        uint v = w[6 + k];
        r[6 + 2 * k] = as_float(v << 16);
        r[7 + 2 * k] = as_float(v & 0xFFFF0000u);
      }
      uint w7 = w[10];  // float 14 and the plane flag
      r[14] = as_float(w7 << 16);
      // Light travels om = −u: cos = d·om = −(d·u).
      float cosv = fmax(-(r[6] * ux + r[7] * uy + r[8] * uz), 0.0f);
      int pc = (w7 >> 16) != 0u;
      float pnx = 0.0f, pny = 0.0f, pnz = 0.0f, ph = 0.0f;
      if (pc) {
        ph = as_float(w[11]);
        pnx = as_float(w[12]);
        pny = as_float(w[13]);
        pnz = as_float(w[14]);
      }
      if (pc) {
        ADD3(tin, t * r[0], t * r[1], t * r[2]);
      } else {
        ADD3(tin, t * (r[0] + r[3] * cosv), t * (r[1] + r[4] * cosv), t * (r[2] + r[5] * cosv));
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
          float tc = (ph * size + (ccx * pnx + ccy * pny + ccz * pnz)) / un;
          if (tc >= tin - PLANE_SLACK && tc < fmin(fmin(tx, ty), tz) + PLANE_SLACK) {
            if (cosv > 0.0f) ADD3(fmax(tc, tin), t * r[3], t * r[4], t * r[5]);
            float alpha = fmin(sqrt(fmax(q, 0.0f)) / fabs(un), 1.0f);
            t = t * (1.0f - alpha);
            if (t < GATHER_MIN_T && (farm || !need_far)) break;
          }
        }
      } else if (!first) {
        float alpha = fmin(sqrt(fmax(q, 0.0f)), 1.0f);
        t = t * (1.0f - alpha);
        if (t < GATHER_MIN_T && (farm || !need_far)) break;
      }
      first = 0;
      int a;
      float te;
      if (tx < ty) {
        if (tx < tz) { a = 0; te = tx; } else { a = 2; te = tz; }
      } else if (ty < tz) { a = 1; te = ty; } else { a = 2; te = tz; }
      tin = te;
      if (merged && !farm && te >= ms) {
        farm = 1;
        t1 = t < GATHER_MIN_T ? 0.0f : t;
        t = 1.0f;
      }
      if (has_fin) {
        if (!instop && te >= 2.0f * ms) {
          instop = 1;
          ts = t;
        }
        if (te >= 2.0f * sw) break;
      }
      int entered, sa, bound;
      if (a == 0) { cx += sx; entered = cx; sa = sx; bound = dims.x; tx += dtx; }
      else if (a == 1) { cy += sy; entered = cy; sa = sy; bound = dims.y; ty += dty; }
      else { cz += sz; entered = cz; sa = sz; bound = dims.z; tz += dtz; }
      int coarse_boundary = sa > 0 ? ((entered & 1) == 0) : (((entered + 1) & 1) == 0);
      int coarser = lvl + 1 < levels && coarse_boundary;
      int outside = entered < 0 || entered >= bound;
      if (outside && !coarser) break;
      if (coarser && (outside || te >= reach)) {
        // Up one level, or as many as the ray has left at once: nested cascades may share a
        // face inside a coarser one (a border of level l + 1 lies on level l + 2's cell
        // boundaries), where stopping would lose the light beyond.
        int gone = 0;
        for (;;) {
          int4 o0 = lorg[lvl], o1 = lorg[lvl + 1];
          // This level's cell in the next level's frame (the offset is even: nested cells).
          cx = (cx + ((o0.x - o1.x) >> lvl)) >> 1;
          cy = (cy + ((o0.y - o1.y) >> lvl)) >> 1;
          cz = (cz + ((o0.z - o1.z) >> lvl)) >> 1;
          lvl += 1;
          reach *= 2.0f;
          dims = ldims[lvl];
          if (cx >= 0 && cy >= 0 && cz >= 0 && cx < dims.x && cy < dims.y && cz < dims.z) break;
          int e = a == 0 ? cx : (a == 1 ? cy : cz);
          int on_next = sa > 0 ? ((e & 1) == 0) : (((e + 1) & 1) == 0);
          if (lvl + 1 >= levels || !on_next) { gone = 1; break; }
        }
        if (gone) break;
        int4 o1 = lorg[lvl];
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
    if (instop) {
      __global const float* fc = fin + (cell * ndir + d) * 3;
      f0 += ts * fc[0];
      f1 += ts * fc[1];
      f2 += ts * fc[2];
    }
    if (need_far) {
      for (uint k = soff[d]; k < soff[d + 1]; k++) {
        __global float* fo = fout + (cell * nslot + sidx[k]) * 3;
        fo[0] += f0;
        fo[1] += f1;
        fo[2] += f2;
      }
    }
    if (farm) {
      l0 += t1 * f0;
      l1 += t1 * f1;
      l2 += t1 * f2;
    }
    PROJECT_RAY(acc, acc2, l0, l1, l2, dd, bands);
  }
  for (int k = 0; k < 12; k++) out[cell * 12 + k] = acc[k];
  if (bands == 3) {
    for (int k = 0; k < 15; k++) out2[cell * 15 + k] = acc2[k];
  }
}

// ---------------------------------------------------------------------------------------
// gather16: the same march as `gather`, 16 rays at once — the cells x0..x0+15 of one row,
// one direction — in float16/int16 lanes (PoCL vectorises only explicit vectors,
// pocl-limits.md §2). Every lane does exactly the scalar march's float operations in the
// same order (selects instead of branches; a lane stops where the scalar ray breaks), so
// the result is the same bit for bit; only lanes past the row's end idle.
inline uint16 gw16(__global const uint* p, int16 i) {
  return (uint16)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7], p[i.s8], p[i.s9], p[i.sa],
                  p[i.sb], p[i.sc], p[i.sd], p[i.se], p[i.sf]);
}
// ADD3 in lanes: the lanes of mask m add their light met at tw to the near sums, or,
// where the far part has started, split by the ramps' weights as in ADD3.
#define ADD3_16(m, tw, c0, c1, c2)                                                                            \
  do {                                                                                                        \
    int16 mn_ = (m) & ~farm, mf_ = (m) & farm;                                                                \
    l0 = select(l0, l0 + (c0), mn_);                                                                          \
    l1 = select(l1, l1 + (c1), mn_);                                                                          \
    l2 = select(l2, l2 + (c2), mn_);                                                                          \
    if (any(mf_)) {                                                                                           \
      float16 a1_ = clamp((sw - (tw)) * mr, 0.0f, 1.0f);                                                      \
      float16 a2_ = select((float16)(1.0f), clamp((2.0f * sw - (tw)) * (0.5f * mr), 0.0f, 1.0f), instop);     \
      float16 wn_ = a1_ * a2_ * t1, wf_ = (1.0f - a1_) * a2_;                                                 \
      l0 = select(l0, l0 + wn_ * (c0), mf_);                                                                  \
      l1 = select(l1, l1 + wn_ * (c1), mf_);                                                                  \
      l2 = select(l2, l2 + wn_ * (c2), mf_);                                                                  \
      f0 = select(f0, f0 + wf_ * (c0), mf_);                                                                  \
      f1 = select(f1, f1 + wf_ * (c1), mf_);                                                                  \
      f2 = select(f2, f2 + wf_ * (c2), mf_);                                                                  \
    }                                                                                                         \
  } while (0)
__kernel void gather16(__global const float* rec, uint moff, __constant uint* lofs, __constant int4* ldims,
                       __constant int4* lorg, uint levels, float sw, float ms, float mr, __global const float* dirs,
                       uint ndir, __global float* out, int bands, __global float* out2, int merged, __global const float* fin,
                       int has_fin, int need_far, __global float* fout, __global const uint* soff,
                       __global const uint* sidx, uint nslot, __global const float* rot, int rotate) {
  __global const uint* mw = (__global const uint*)(rec + moff);
  int4 d0 = ldims[0];
  int x0 = get_global_id(0) * 16, y = get_global_id(1), z = get_global_id(2);
  if (x0 >= d0.x || y >= d0.y || z >= d0.z) return;
  const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  int16 xs = (int16)(x0) + lane;
  int16 valid = xs < (int16)(d0.x);
  float16 ox = convert_float16(xs) + 0.5f;
  float oy = (float)y + 0.5f, oz = (float)z + 0.5f;
  size_t row = ((size_t)z * d0.y + y) * d0.x + x0;
  int n = min(16, d0.x - x0);
  // Cell indices of the lanes (int: the host keeps the far fields' indices within int).
  int16 cellv = (int16)((int)row) + lane;
  // A dead ray stops (all lanes), unless it marches on to its far part (need_far, lanes
  // before the switch).
  int16 dead_stops = (int16)(need_far ? 0 : -1);
  if (need_far) {
    for (size_t m = row * nslot * 3; m < (row + n) * nslot * 3; m++) fout[m] = 0.0f;
  }
  float16 acc[12], acc2[15];
  for (int k = 0; k < 12; k++) acc[k] = (float16)(0.0f);
  for (int k = 0; k < 15; k++) acc2[k] = (float16)(0.0f);
  __global const float* rm = rotate ? rot + ROTATION_INDEX(x0, y, z, d0) : rot;
  for (uint d = 0; d < ndir; d++) {
    float dd[DIRECTION_FLOATS];
    load_direction(dirs + d * DIRECTION_FLOATS, rm, rotate, dd);
    float ux = dd[0], uy = dd[1], uz = dd[2];
    int sx = ux > 0.0f ? 1 : -1, sy = uy > 0.0f ? 1 : -1, sz = uz > 0.0f ? 1 : -1;
    float ix = 1.0f / fmax(fabs(ux), 1e-12f), iy = 1.0f / fmax(fabs(uy), 1e-12f), iz = 1.0f / fmax(fabs(uz), 1e-12f);
    float uxx = ux * ux, uyy = uy * uy, uzz = uz * uz, uxy = ux * uy, uxz = ux * uz, uyz = uy * uz;
    int16 cx = xs, cy = (int16)(y), cz = (int16)(z);
    float16 tx = (float16)(0.5f * ix), ty = (float16)(0.5f * iy), tz = (float16)(0.5f * iz);
    float16 dtx = (float16)(ix), dty = (float16)(iy), dtz = (float16)(iz);
    int16 lvl = (int16)(0);
    int16 dx = (int16)(d0.x), dy = (int16)(d0.y), dz = (int16)(d0.z);
    int16 loff = (int16)((int)lofs[0]);
    float16 reach = (float16)(sw);
    float16 t = (float16)(1.0f);
    float16 l0 = (float16)(0.0f), l1 = (float16)(0.0f), l2 = (float16)(0.0f);
    float16 f0 = (float16)(0.0f), f1 = (float16)(0.0f), f2 = (float16)(0.0f), t1 = (float16)(0.0f);
    int16 farm = (int16)(0);
    int16 instop = (int16)(0);
    float16 ts = (float16)(0.0f);
    int16 first = (int16)(-1);
    float16 tin = (float16)(0.0f);
    int16 act = valid;
    while (any(act)) {
      int16 idx = select((int16)(0), (loff + (cz * dy + cy) * dx + cx) * MARCH_WORDS, act);
      float16 r0 = as_float16(gw16(mw, idx)), r1 = as_float16(gw16(mw, idx + 1)), r2 = as_float16(gw16(mw, idx + 2));
      float16 r3 = as_float16(gw16(mw, idx + 3)), r4 = as_float16(gw16(mw, idx + 4)), r5 = as_float16(gw16(mw, idx + 5));
      // w3..w7: words 6..10, the bf16 pairs of record floats 6..14 (w7 high: the plane flag).
      uint16 w3 = gw16(mw, idx + 6), w4 = gw16(mw, idx + 7), w5 = gw16(mw, idx + 8), w6 = gw16(mw, idx + 9);
      uint16 w7 = gw16(mw, idx + 10);
      const uint16 hi_mask = (uint16)(0xFFFF0000u);
      float16 r6 = as_float16(w3 << 16), r7 = as_float16(w3 & hi_mask), r8 = as_float16(w4 << 16);
      float16 m0 = as_float16(w4 & hi_mask), m1 = as_float16(w5 << 16), m2 = as_float16(w5 & hi_mask);
      float16 m3 = as_float16(w6 << 16), m4 = as_float16(w6 & hi_mask), m5 = as_float16(w7 << 16);
      float16 cosv = fmax(-(r6 * ux + r7 * uy + r8 * uz), 0.0f);
      int16 pc = as_int16(w7 >> 16) != (int16)(0);
      float16 c0 = t * select(r0 + r3 * cosv, r0, pc), c1 = t * select(r1 + r4 * cosv, r1, pc),
              c2 = t * select(r2 + r5 * cosv, r2, pc);
      ADD3_16(act, tin, c0, c1, c2);
      float16 q = uxx * m0 + uyy * m1 + uzz * m2 + 2.0f * (uxy * m3 + uxz * m4 + uyz * m5);
      float16 sq = sqrt(fmax(q, 0.0f));
      int16 att;
      if (any(pc & act)) {
        float16 pnx = as_float16(gw16(mw, idx + 12)), pny = as_float16(gw16(mw, idx + 13)), pnz = as_float16(gw16(mw, idx + 14));
        float16 un = ux * pnx + uy * pny + uz * pnz;
        float16 size = convert_float16((int16)(1) << lvl);
        float16 ogx = (float16)(0.0f), ogy = (float16)(0.0f), ogz = (float16)(0.0f);
        for (uint v = 0; v < levels; v++) {
          int4 o = lorg[v];
          int16 m = lvl == (int16)((int)v);
          ogx = select(ogx, (float16)((float)o.x), m);
          ogy = select(ogy, (float16)((float)o.y), m);
          ogz = select(ogz, (float16)((float)o.z), m);
        }
        float16 ccx = ogx + (convert_float16(cx) + 0.5f) * size - ox, ccy = ogy + (convert_float16(cy) + 0.5f) * size - oy,
                ccz = ogz + (convert_float16(cz) + 0.5f) * size - oz;
        float16 tc = (as_float16(gw16(mw, idx + 11)) * size + (ccx * pnx + ccy * pny + ccz * pnz)) / un;
        int16 hit = act & pc & (fabs(un) > 1e-6f) & (tc >= tin - PLANE_SLACK) & (tc < fmin(fmin(tx, ty), tz) + PLANE_SLACK);
        int16 em = hit & (cosv > 0.0f);
        float16 e0 = t * r3, e1 = t * r4, e2 = t * r5;
        ADD3_16(em, fmax(tc, tin), e0, e1, e2);
        float16 ap = fmin(sq / fabs(un), 1.0f);
        t = select(t, t * (1.0f - ap), hit);
        att = hit;
      } else {
        att = (int16)(0);
      }
      int16 av = act & ~pc & ~first;
      t = select(t, t * (1.0f - fmin(sq, 1.0f)), av);
      att |= av;
      act &= ~(att & (t < GATHER_MIN_T) & (farm | dead_stops));
      first = (int16)(0);
      // The DDA step, ties broken as in `gather`.
      int16 xy = tx < ty, xz = tx < tz, yz = ty < tz;
      int16 a0 = xy & xz, a1 = ~xy & yz, a2 = ~a0 & ~a1;
      float16 te = select(select(tz, ty, a1), tx, a0);
      tin = select(tin, te, act);
      if (merged) {
        // The far part starts (as in `gather`), the coarser far field's ramp starts, and
        // past 2·sw the ray stops.
        int16 fs = act & ~farm & (te >= ms);
        t1 = select(t1, select(t, (float16)(0.0f), t < GATHER_MIN_T), fs);
        t = select(t, (float16)(1.0f), fs);
        farm |= fs;
        if (has_fin) {
          int16 ns = act & ~instop & (te >= 2.0f * ms);
          ts = select(ts, t, ns);
          instop |= ns;
          act &= ~(te >= 2.0f * sw);
        }
      }
      cx = select(cx, cx + sx, act & a0);
      cy = select(cy, cy + sy, act & a1);
      cz = select(cz, cz + sz, act & a2);
      tx = select(tx, tx + dtx, act & a0);
      ty = select(ty, ty + dty, act & a1);
      tz = select(tz, tz + dtz, act & a2);
      int16 entered = select(select(cz, cy, a1), cx, a0);
      int16 sa = select(select((int16)(sz), (int16)(sy), a1), (int16)(sx), a0);
      int16 bound = select(select(dz, dy, a1), dx, a0);
      int16 coarse_boundary = select(((entered + 1) & 1) == 0, (entered & 1) == 0, sa > 0);
      int16 coarser = (lvl + 1 < (int16)((int)levels)) & coarse_boundary;
      int16 outside = (entered < 0) | (entered >= bound);
      act &= ~(outside & ~coarser);
      int16 sw_m = act & coarser & (outside | (te >= reach));
      // Up one level, or as many as a lane has left at once (as in `gather`).
      while (any(sw_m)) {
        // Per-lane level tables: the level each switching lane leaves (o0) and enters (o1).
        int16 o0x = (int16)(0), o0y = (int16)(0), o0z = (int16)(0), o1x = (int16)(0), o1y = (int16)(0), o1z = (int16)(0);
        int16 ndx = dx, ndy = dy, ndz = dz, noff = loff;
        for (uint v = 0; v + 1 < levels; v++) {
          int16 m = lvl == (int16)((int)v);
          int4 a = lorg[v], b = lorg[v + 1], e = ldims[v + 1];
          o0x = select(o0x, (int16)(a.x), m); o0y = select(o0y, (int16)(a.y), m); o0z = select(o0z, (int16)(a.z), m);
          o1x = select(o1x, (int16)(b.x), m); o1y = select(o1y, (int16)(b.y), m); o1z = select(o1z, (int16)(b.z), m);
          ndx = select(ndx, (int16)(e.x), m); ndy = select(ndy, (int16)(e.y), m); ndz = select(ndz, (int16)(e.z), m);
          noff = select(noff, (int16)((int)lofs[v + 1]), m);
        }
        int16 qx = cx + ((o0x - o1x) >> lvl), qy = cy + ((o0y - o1y) >> lvl), qz = cz + ((o0z - o1z) >> lvl);
        lvl = select(lvl, lvl + 1, sw_m);
        reach = select(reach, reach * 2.0f, sw_m);
        dx = select(dx, ndx, sw_m); dy = select(dy, ndy, sw_m); dz = select(dz, ndz, sw_m);
        loff = select(loff, noff, sw_m);
        cx = select(cx, qx >> 1, sw_m); cy = select(cy, qy >> 1, sw_m); cz = select(cz, qz >> 1, sw_m);
        int16 out_m = sw_m & ((cx < 0) | (cy < 0) | (cz < 0) | (cx >= dx) | (cy >= dy) | (cz >= dz));
        int16 e = select(select(cz, cy, a1), cx, a0);
        int16 on_next = select(((e + 1) & 1) == 0, (e & 1) == 0, sa > 0);
        int16 again = out_m & (lvl + 1 < (int16)((int)levels)) & on_next;
        act &= ~(out_m & ~again);
        sw_m &= act & ~out_m;
        float16 size = convert_float16((int16)(1) << lvl);
        float16 fx = convert_float16(o1x), fy = convert_float16(o1y), fz = convert_float16(o1z);
        float16 bx = fx + (sx > 0 ? convert_float16(cx + 1) * size : convert_float16(cx) * size);
        float16 by = fy + (sy > 0 ? convert_float16(cy + 1) * size : convert_float16(cy) * size);
        float16 bz = fz + (sz > 0 ? convert_float16(cz + 1) * size : convert_float16(cz) * size);
        tx = select(tx, fabs(bx - ox) * ix, sw_m);
        ty = select(ty, fabs(by - oy) * iy, sw_m);
        tz = select(tz, fabs(bz - oz) * iz, sw_m);
        dtx = select(dtx, size * ix, sw_m);
        dty = select(dty, size * iy, sw_m);
        dtz = select(dtz, size * iz, sw_m);
        sw_m = again;
      }
    }
    if (has_fin && any(instop)) {
      // The coarser far field, times the far transmittance where its ramp started.
      __global const uint* fw = (__global const uint*)fin;
      int16 fi = select((int16)(0), (cellv * (int)ndir + (int)d) * 3, instop);
      float16 g0 = as_float16(gw16(fw, fi)), g1 = as_float16(gw16(fw, fi + 1)), g2 = as_float16(gw16(fw, fi + 2));
      f0 = select(f0, f0 + ts * g0, instop);
      f1 = select(f1, f1 + ts * g1, instop);
      f2 = select(f2, f2 + ts * g2, instop);
    }
    if (need_far) {
      float ft[16];
      float16 fv[3] = {f0, f1, f2};
      for (int ch = 0; ch < 3; ch++) {
        vstore16(fv[ch], 0, ft);
        for (uint k = soff[d]; k < soff[d + 1]; k++) {
          for (int i = 0; i < n; i++) fout[((row + i) * nslot + sidx[k]) * 3 + ch] += ft[i];
        }
      }
    }
    l0 = select(l0, l0 + t1 * f0, farm);
    l1 = select(l1, l1 + t1 * f1, farm);
    l2 = select(l2, l2 + t1 * f2, farm);
    PROJECT_RAY(acc, acc2, l0, l1, l2, dd, bands);
  }
  float tmp[16];
  for (int k = 0; k < 12; k++) {
    vstore16(acc[k], 0, tmp);
    for (int i = 0; i < n; i++) out[(row + i) * 12 + k] = tmp[i];
  }
  if (bands == 3) {
    for (int k = 0; k < 15; k++) {
      vstore16(acc2[k], 0, tmp);
      for (int i = 0; i < n; i++) out2[(row + i) * 15 + k] = tmp[i];
    }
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
