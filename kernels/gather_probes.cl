// The gather's probe hierarchy (src/gather.rs, decisions 0020, 0026), written once for
// both work-item layouts like kernels/gather_march.cl (after kernels/lanes.cl: LANES 1 →
// `gather_probes`, one probe per work-item; LANES 16 → `gather_probes16`, 16 consecutive
// probes (row-major) in float16 lanes). Twin: src/cpu/probes.rs, bit for bit.
//
// The probes are computed in the lanes' frame of axis ax (src/gather.rs row_axis: the
// grid's axes turned cyclically so that its longest comes first, and rows run along it;
// ldims: the record pyramid's dims in that frame; the direction tables and the records'
// row copy turned too), level 0 writing each probe to its cell of the grid (dims gdx, gdy,
// gdz). Probe level l holds one probe at the centre of every cell of pyramid level l
// (cells 2^l level-0 cells wide). Its rays, along the direction table of level l
// (probe_directions: 4× the directions of level l − 1, each cell of that table split in
// 4), march the row copy of record level rl (gather_rows; the march: kernels/probe_ray.cl)
// over the distances lo..hi from the probe (level-0 cells), visiting a cell as the full
// march does (emission T·(a + b·cos⁺), planes, attenuation). A cell crossed only in part
// there (the one holding the point at lo > 0, the one the ray leaves past hi) counts by
// the fraction w of its crossing inside: its volume emission and a plane's isotropic
// emission times w, its volume opacity α as α·w, and its plane only where the ray crosses
// it inside lo..hi. At lo = 0 the probe's own cell emits but does not attenuate as a
// volume. A ray that dies or leaves the grid (a box: it never comes back) has
// transmittance 0 at the end.
//
// Each ray's radiance is its own light plus its transmittance times the coarser level's
// far field along it (fin, below): the 8 coarser probes around this one, trilinear as
// gather_far, each weighted by how far it sees along this direction (its visibility v;
// the plain trilinear mean where all 8 see nothing). Then either
//   rout (levels > 0): per direction of the next finer level (pdirs: its table; each the
//        parent of 4 consecutive directions of this level) the mean of its 4 children
//        weighted by their band-0 weights (∝ solid angle), and this probe's visibility
//        along it, the transmittance of its own ray there over 0..lo, in planes of the
//        level's probes: [((d/4)·4 + (r, g, b, v))·probes + probe] (so that 16 probes of a
//        row read and write each as one vector; 16 floats of padding after them); or
//   out (level 0): projected onto 2-band SH with the table's weights (12 floats per cell),
//        and with out2 (a 3-band grid) band 2 into out2 (15 per cell, [ch·5 + k − 4]).
// Arguments: lvl (probe level), rl (record level), dirs and ndir (level lvl's table); the
// rays of this launch are those of every stride-th group of directions from phase (the
// animated mode, Config::temporal; 0 and 1 otherwise), and every pstride-th block of 16
// probes from pphase recomputes its paths to the coarser probes into paths (pstride 0:
// none, read them); rows from word rbase holds record level rl's row copy (word planes of
// rplane words, rows of rx cells: src/gather.rs RayRows), from word rbase0 level 0's
// (rplane0, rx0: the paths'); level 0 writes its share of the grid from float ooff of out
// (band 2 from float ooff2 of out2).

#ifndef FAR_PATTERN_1
// The offsets of 16 probes' coarser probes (the first of their 2 along x) from the first
// lane's, for 16 probes of a row: away from both of its ends, at its start, at its end, at
// both (at an end the coarser probes clamp). Where a work-item's are another, it loads per
// lane (FAR_LANES).
#define FAR_PATTERN_1 ((uint16)(0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8))
#define FAR_PATTERN_2 ((uint16)(0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7))
#define FAR_PATTERN_3 ((uint16)(0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 7))
#define FAR_PATTERN_4 ((uint16)(0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 6))
#endif
// The coarser probes around points (px, py, pz) (coarse cell-centre units, clamped to the
// centres of dims cd) as gather_far: their first corner jx, jy, jz and the fractions frx,
// fry, frz (twin: src/cpu/gather.rs corner_weights).
#define FAR_CORNERS(px, py, pz)                                                                   \
  INTV jx = max(min(CONVERT_INTV(floor(px)), (INTV)(cd.x - 2)), (INTV)(0));                     \
  INTV jy = max(min(CONVERT_INTV(floor(py)), (INTV)(cd.y - 2)), (INTV)(0));                     \
  INTV jz = max(min(CONVERT_INTV(floor(pz)), (INTV)(cd.z - 2)), (INTV)(0));                     \
  REALV frx = clamp(px - CONVERT_REALV(jx), 0.0f, 1.0f), fry = clamp(py - CONVERT_REALV(jy), 0.0f, 1.0f), \
        frz = clamp(pz - CONVERT_REALV(jz), 0.0f, 1.0f)
// Corner k of them (FAR_CORNERS): its trilinear weight into fw[k] and its probe (qx, qy,
// qz, declared; kx, ky, kz its offsets) into fq[k], 0 for invalid lanes.
#define FAR_CORNER(k)                                                                                          \
  int kx = (k) & 1, ky = ((k) >> 1) & 1, kz = (k) >> 2;                                                       \
  REALV wx = kx == 1 ? frx : 1.0f - frx, wy = ky == 1 ? fry : 1.0f - fry, wz = kz == 1 ? frz : 1.0f - frz;    \
  fw[k] = wx * wy * wz;                                                                                        \
  INTV qx = min(jx + kx, (INTV)(cd.x - 1)), qy = min(jy + ky, (INTV)(cd.y - 1)), qz = min(jz + kz, (INTV)(cd.z - 1)); \
  fq[k] = select((INTV)(0), (qz * cd.y + qy) * cd.x + qx, valid)
// Float c of direction d's slot of corner k's coarser probes, one load a lane.
#define FAR_LANES(k, c) AS_REALV(LOADW(fwd + (size_t)(d * 4 + (c)) * fnp, fq[k]))
// The coarser level's far field along direction d: Σ w·seen·(v·F) and Σ w·seen·v over the
// 8 coarser probes around each lane (their slots hold v·F and v, each the mean over the 4
// directions of the slot), into e0..e2 and wsum, LOAD(k, c) reading the slots.
#define FAR_SUM(LOAD)                                                  \
  for (int k = 0; k < 8; k++) {                                        \
    INTV wm = fw[k] != 0.0f;                                           \
    REALV g0 = LOAD(k, 0), g1 = LOAD(k, 1), g2 = LOAD(k, 2);           \
    REALV wp = fw[k] * fs[k];                                          \
    wsum = select(wsum, wsum + wp * LOAD(k, 3), wm);                   \
    e0 = select(e0, e0 + wp * g0, wm);                                 \
    e1 = select(e1, e1 + wp * g1, wm);                                 \
    e2 = select(e2, e2 + wp * g2, wm);                                 \
  }

#if LANES == 16
#define PROBE_KERNEL gather_probes16
#define PROBE_RAY probe_ray16
#define PROBE_PATH probe_path16
// Float c of direction d's slot of corner k's coarser probes (fin: [slot·4 + c][probe])
// where the lanes' coarser probes are one row from frow[k] at the offsets of a far_pattern
// p: one vload16 and a constant shuffle (much cheaper on PoCL than a variable one).
#define FAR_ROW(p, k, c) shuffle(vload16(0, fin + (size_t)(d * 4 + (c)) * fnp + frow[k]), FAR_PATTERN_##p)
#define FAR_ROW1(k, c) FAR_ROW(1, k, c)
#define FAR_ROW2(k, c) FAR_ROW(2, k, c)
#define FAR_ROW3(k, c) FAR_ROW(3, k, c)
#define FAR_ROW4(k, c) FAR_ROW(4, k, c)
#else
#define PROBE_KERNEL gather_probes
#define PROBE_RAY probe_ray
#define PROBE_PATH probe_path
#endif

__kernel void PROBE_KERNEL(__constant int4* ldims, uint ax, int gdx, int gdy, int gdz, uint lvl, uint rl, __global const float* dirs, uint ndir, float lo, float hi,
                           uint phase, uint stride, __global const uint* order, uint pphase, uint pstride,
                           __global float* paths, __global const float* rows, uint rbase, uint rplane, uint rx,
                           uint rbase0, uint rplane0, uint rx0,
                           __global const float* fin, __global float* rout, __global float* out, __global float* out2,
                           uint ooff, uint ooff2) {
  int4 pd = ldims[lvl], rd = ldims[rl];
  // LANES consecutive probes of the level in row-major order (rows shorter than LANES
  // share a work-item).
  int np = pd.x * pd.y * pd.z, p0 = get_global_id(0) * LANES;
  if (p0 >= np) return;
  INTV ps = (INTV)(p0) + LANE_IDS;
  INTV valid = ps < (INTV)(np);
  ps = select((INTV)(0), ps, valid);
  int n = min(LANES, np - p0);
  INTV xs = ps % pd.x, ys = (ps / pd.x) % pd.y, zs = ps / (pd.x * pd.y);
  float psize = (float)(1u << lvl), rsize = (float)(1u << rl);
  // The probes' centres (level-0 cells), their record cells and their place in them (the
  // same for every probe: psize is a multiple of rsize).
  REALV ox = (CONVERT_REALV(xs) + 0.5f) * psize, oy = (CONVERT_REALV(ys) + 0.5f) * psize,
        oz = (CONVERT_REALV(zs) + 0.5f) * psize;
  INTV kx = CONVERT_INTV(floor(ox / rsize)), ky = CONVERT_INTV(floor(oy / rsize)), kz = CONVERT_INTV(floor(oz / rsize));
  float fo = 0.5f * psize - floor(0.5f * psize / rsize) * rsize;
  // The rays' records (gather_rows) and how the lanes' cells lie in their rows (probe_ray's
  // RAY_WORD): 16 probes in one row or two runs of 8 at every record cell (probes and
  // records of one level), two runs of 8 or four of 4 at every other one (records one
  // level finer).
  __global const uint* rw = (__global const uint*)rows + rbase;
  int whole = LANES == 16 && n == LANES && p0 % pd.x + 16 <= pd.x;
  int halves = LANES == 16 && n == LANES && p0 % pd.x + 8 <= pd.x && (p0 + 8) % pd.x + 8 <= pd.x;
  int quarters = LANES == 16 && n == LANES && pd.x % 4 == 0;
  int run = lvl == rl ? (whole ? 1 : halves ? 2 : 0) : lvl == rl + 1 ? (halves ? 3 : quarters ? 4 : 0) : 0;
  // The paths march level 0's records (rows from word rbase0): the probes' cells there and
  // their place in them; level 0's probes of one row march them as probe rays (prun: two
  // directions a corner, below), the others per lane.
  __global const uint* rw0 = (__global const uint*)rows + rbase0;
  INTV px0 = CONVERT_INTV(floor(ox)), py0 = CONVERT_INTV(floor(oy)), pz0 = CONVERT_INTV(floor(oz));
  float po = 0.5f * psize - floor(0.5f * psize);
  int prun = whole && lvl == 0;
  // The 8 coarser probes around this one and their trilinear weights (gather_far's).
  int has_fin = fin != 0;
  int refresh = pstride != 0 && (uint)(p0 / 16) % pstride == pphase;
  INTV fq[8];
  REALV fw[8], fs[8];
  // frun: the lanes' coarser probes are one row from frow[k], at FAR_PATTERN_<frun>'s
  // offsets; 0: loaded per lane.
  int frow[8], fnp = 0, frun = 0;
  if (has_fin) {
    int4 cd = ldims[lvl + 1];
    fnp = cd.x * cd.y * cd.z;
    REALV px = clamp((CONVERT_REALV(xs) + 0.5f) * 0.5f - 0.5f, 0.0f, (float)(cd.x - 1));
    REALV py = clamp((CONVERT_REALV(ys) + 0.5f) * 0.5f - 0.5f, 0.0f, (float)(cd.y - 1));
    REALV pz = clamp((CONVERT_REALV(zs) + 0.5f) * 0.5f - 0.5f, 0.0f, (float)(cd.z - 1));
    FAR_CORNERS(px, py, pz);
#if LANES == 16
    if (whole) {
      UINTV fmask = AS_UINTV(jx - (INTV)(LANE0(jx)));
      frun = all(fmask == FAR_PATTERN_1)   ? 1
             : all(fmask == FAR_PATTERN_2) ? 2
             : all(fmask == FAR_PATTERN_3) ? 3
             : all(fmask == FAR_PATTERN_4) ? 4
                                           : 0;
    }
#endif
    for (int k = 0; k < 8; k++) {
      FAR_CORNER(k);
      // With the lanes in one row, their coarser probes are in one row too, from jx's first
      // (plus kx: qx = jx + kx, since jx <= cd.x − 2).
      frow[k] = (LANE0(qz) * cd.y + LANE0(qy)) * cd.x + LANE0(jx) + kx;
      // Whether this probe sees that one: the transmittance of the straight path between
      // them through the grid's own records (no light).
      float cs = (float)(2u << lvl);
      REALV dx = (CONVERT_REALV(qx) + 0.5f) * cs - ox, dy = (CONVERT_REALV(qy) + 0.5f) * cs - oy,
            dz = (CONVERT_REALV(qz) + 0.5f) * cs - oz;
      REALV dl = sqrt(dx * dx + dy * dy + dz * dz);
      if (refresh) {
        REALV lv[3] = {(REALV)(0.0f), (REALV)(0.0f), (REALV)(0.0f)};
        INTV pm = valid & (fw[k] != 0.0f);
#if LANES == 16
        if (prun) {
          // Along a row the paths to a corner take two directions, the odd probes' and the
          // even ones' (others at the row's ends, where the coarser probes clamp): each
          // direction is marched once for its lanes as a probe ray (the same steps, bit for
          // bit), any left per lane.
          float ax[LANES], ay[LANES], az[LANES], al[LANES];
          STOREV(dx, ax);
          STOREV(dy, ay);
          STOREV(dz, az);
          STOREV(dl, al);
          const int firsts[4] = {1, 2, 0, LANES - 1};
          INTV left = pm;
          REALV tk = (REALV)(0.0f);
          for (int c = 0; c < 4 && ANY(left); c++) {
            int i = firsts[c];
            INTV m = left & (dx == ax[i]) & (dy == ay[i]) & (dz == az[i]);
            if (!ANY(m)) continue;
            REALV ti = PROBE_RAY(rw0, (int)rplane0, (int)rx0, ldims[0], 1.0f, px0, py0, pz0, prun, po, po, po, m,
                                 ax[i] / al[i], ay[i] / al[i], az[i] / al[i], 0.0f, 0.0f, al[i], lv);
            tk = select(tk, ti, m);
            left = left & NOT(m);
          }
          if (ANY(left))
            tk = select(tk,
                        PROBE_PATH(rw0, (int)rplane0, (int)rx0, ldims[0], 1.0f, ox, oy, oz, left, dx / dl, dy / dl, dz / dl, 0.0f,
                                   0.0f, dl, lv),
                        left);
          fs[k] = tk;
        } else
#endif
          fs[k] = PROBE_PATH(rw0, (int)rplane0, (int)rx0, ldims[0], 1.0f, ox, oy, oz, pm, dx / dl, dy / dl, dz / dl, 0.0f, 0.0f,
                             dl, lv);
      }
    }
    // The paths' transmittances are kept per probe (paths: 8 floats per probe); the
    // animated mode refreshes those of every pstride-th block of 16 probes per frame.
    for (int k = 0; k < 8; k++) {
      float tk[LANES];
      if (refresh) {
        STOREV(fs[k], tk);
        for (int i = 0; i < n; i++) paths[(size_t)(p0 + i) * 8 + k] = tk[i];
      } else {
        for (int i = 0; i < LANES; i++) tk[i] = i < n ? paths[(size_t)(p0 + i) * 8 + k] : 0.0f;
        fs[k] = LOADV(tk);
      }
    }
  }
  int band2 = out2 != 0;
  REALV acc[12], acc2[15];
  for (int k = 0; k < 12; k++) acc[k] = (REALV)(0.0f);
  for (int k = 0; k < 15; k++) acc2[k] = (REALV)(0.0f);
  REALV ra0 = (REALV)(0.0f), ra1 = (REALV)(0.0f), ra2 = (REALV)(0.0f), rv = (REALV)(0.0f);
  float ws = 0.0f;
  __global const uint* fwd = (__global const uint*)fin;
  // The directions of this frame: every stride-th group from phase, in order (a group: 1
  // direction at level 0, the 4 children of one finer direction above; order: the groups
  // spread over the sphere, src/gather.rs temporal_order; null: in index order).
  uint per = out != 0 ? 1u : 4u;
  for (uint gi = phase; gi < ndir / per; gi += stride)
  for (uint c = 0; c < per; c++) {
    uint grp = order != 0 ? order[gi] : gi;
    uint d = grp * per + c;
    float dd[DIRECTION_FLOATS];
    for (int k = 0; k < DIRECTION_FLOATS; k++) dd[k] = dirs[d * DIRECTION_FLOATS + k];
    REALV l[3] = {(REALV)(0.0f), (REALV)(0.0f), (REALV)(0.0f)};
    float ux = dd[0], uy = dd[1], uz = dd[2];
    REALV t = PROBE_RAY(rw, (int)rplane, (int)rx, rd, rsize, kx, ky, kz, run, fo, fo, fo, valid, ux, uy, uz, lo, lo, hi, l);
    INTV tm = t != 0.0f;
    if (has_fin && ANY(tm)) {
      // The coarser level's far field along this direction: Σ w·seen·(v·F) / max(Σ
      // w·seen·v, PROBE_VISIBILITY_FLOOR) over the 8 coarser probes (their slots hold v·F
      // and v, each the mean over the 4 directions of the slot), times the transmittance.
      REALV e0 = (REALV)(0.0f), e1 = (REALV)(0.0f), e2 = (REALV)(0.0f), wsum = (REALV)(0.0f);
#if LANES == 16
      switch (frun) {
        case 1: FAR_SUM(FAR_ROW1) break;
        case 2: FAR_SUM(FAR_ROW2) break;
        case 3: FAR_SUM(FAR_ROW3) break;
        case 4: FAR_SUM(FAR_ROW4) break;
        default: FAR_SUM(FAR_LANES)
      }
#else
      FAR_SUM(FAR_LANES)
#endif
      REALV norm = fmax(wsum, PROBE_VISIBILITY_FLOOR);
      l[0] = select(l[0], l[0] + t * (e0 / norm), tm);
      l[1] = select(l[1], l[1] + t * (e1 / norm), tm);
      l[2] = select(l[2], l[2] + t * (e2 / norm), tm);
    }
    if (out != 0) {
      PROJECT_RAY(acc, acc2, l[0], l[1], l[2], dd, band2);
    } else {
      // This probe's visibility along the ray: its transmittance up to lo.
      REALV lv[3] = {(REALV)(0.0f), (REALV)(0.0f), (REALV)(0.0f)};
      REALV v = PROBE_RAY(rw, (int)rplane, (int)rx, rd, rsize, kx, ky, kz, run, fo, fo, fo, valid, ux, uy, uz, 0.0f, 0.0f, lo, lv);
      float w = dd[4];
      ra0 += (v * l[0]) * w;
      ra1 += (v * l[1]) * w;
      ra2 += (v * l[2]) * w;
      rv += v * w;
      ws += w;
      if ((d & 3u) == 3u) {
        // The slot of the parent direction d / 4: 4 planes of this level's probes.
        REALV o4[4] = {ra0 / ws, ra1 / ws, ra2 / ws, rv / ws};
        for (int c = 0; c < 4; c++) {
          __global float* dst = rout + (size_t)((d / 4) * 4 + c) * np + p0;
          if (n == LANES) {
            STOREV(o4[c], dst);
          } else {
            float tc[LANES];
            STOREV(o4[c], tc);
            for (int i = 0; i < n; i++) dst[i] = tc[i];
          }
        }
        ra0 = ra1 = ra2 = rv = (REALV)(0.0f);
        ws = 0.0f;
      }
    }
  }
  if (out != 0) {
    // The grid's cells of the probes (the lanes' frame turned back: gdx, gdy, gdz its dims).
    INTV g3[3], q3[3] = {xs, ys, zs};
    for (int a = 0; a < 3; a++) g3[(ax + a) % 3] = q3[a];
    int cell[LANES];
    STOREV((g3[2] * gdy + g3[1]) * gdx + g3[0], cell);
    float tmp[LANES];
    for (int k = 0; k < 12; k++) {
      STOREV(acc[k], tmp);
      for (int i = 0; i < n; i++) out[ooff + (size_t)cell[i] * 12 + k] = tmp[i];
    }
    for (int k = 0; band2 && k < 15; k++) {
      STOREV(acc2[k], tmp);
      for (int i = 0; i < n; i++) out2[ooff2 + (size_t)cell[i] * 15 + k] = tmp[i];
    }
  }
}


#if LANES == 16
#define SIDES_KERNEL gather_sides16
#else
#define SIDES_KERNEL gather_sides
#endif
// Level 0's probes at the two-sided cells' sites (src/gather.rs side_sites; twin
// src/cpu/probes.rs side_probes): a work-item takes LANES slots of groups (site numbers,
// 0xFFFFFFFF padding; src/gather.rs side_groups: a group's sites lie at the same place in
// their level-0 cells, so its lanes' rays share one traversal, probe_ray, and where they
// are 16 consecutive cells of a row one load per word), each site (sites: 4 floats, level-0
// cells in the lanes' frame) computed as a level-0 probe of gather_probes is but from its
// own place: its rays along every stride-th group of dirs from phase (order as there)
// march level 0's row copy (rows from word rbase0) over 0..hi, plus their transmittance
// times level 1's far field fin at the 8 coarser probes around the site (trilinear at its
// place), each weighted by the path transmittance from the site to it (kept in paths,
// recomputed by every pstride-th group of slots from pphase as gather_probes does),
// projected onto SH into out from float ooff, 12 floats a site (band 2 into out2 from
// ooff2, 15 a site).
__kernel void SIDES_KERNEL(__constant int4* ldims, __global const float* sites, __global const uint* groups, uint nslots,
                           __global const float* dirs, uint ndir, float hi, uint phase, uint stride,
                           __global const uint* order, uint pphase, uint pstride, __global float* paths,
                           __global const float* rows, uint rbase0, uint rplane0, uint rx0, __global const float* fin,
                           __global float* out, __global float* out2, uint ooff, uint ooff2) {
  int p0 = get_global_id(0) * LANES;
  if (p0 >= (int)nslots) return;
  uint ids[LANES];
  float sx[LANES], sy[LANES], sz[LANES];
  int vl[LANES];
  for (int i = 0; i < LANES; i++) {
    ids[i] = groups[p0 + i];
    vl[i] = ids[i] != 0xFFFFFFFFu;
    uint q = vl[i] ? ids[i] : groups[p0];
    sx[i] = sites[(size_t)q * 4];
    sy[i] = sites[(size_t)q * 4 + 1];
    sz[i] = sites[(size_t)q * 4 + 2];
  }
  if (!vl[0]) return;
  INTV valid = LOADV(vl) != 0;
  REALV ox = LOADV(sx), oy = LOADV(sy), oz = LOADV(sz);
  // The sites' level-0 cells and their place in them: one traversal where every lane's
  // place is the first's (side_groups makes it so).
  INTV kx = CONVERT_INTV(floor(ox)), ky = CONVERT_INTV(floor(oy)), kz = CONVERT_INTV(floor(oz));
  REALV fxv = ox - CONVERT_REALV(kx), fyv = oy - CONVERT_REALV(ky), fzv = oz - CONVERT_REALV(kz);
  float fx = LANE0(fxv), fy = LANE0(fyv), fz = LANE0(fzv);
  int shared = !ANY(valid & ((fxv != fx) | (fyv != fy) | (fzv != fz)));
  int run = 0;
#if LANES == 16
  run = all(valid) && all(kx == (INTV)(LANE0(kx)) + LANE_IDS) && all(ky == (INTV)(LANE0(ky))) &&
        all(kz == (INTV)(LANE0(kz)));
#endif
  __global const uint* rw0 = (__global const uint*)rows + rbase0;
  int4 cd = ldims[1];
  int fnp = cd.x * cd.y * cd.z;
  // The 8 coarser probes around each site, their trilinear weights and the path
  // transmittances to them.
  REALV px = clamp(ox * 0.5f - 0.5f, 0.0f, (float)(cd.x - 1));
  REALV py = clamp(oy * 0.5f - 0.5f, 0.0f, (float)(cd.y - 1));
  REALV pz = clamp(oz * 0.5f - 0.5f, 0.0f, (float)(cd.z - 1));
  FAR_CORNERS(px, py, pz);
  INTV fq[8];
  REALV fw[8], fs[8];
  // The paths' transmittances are kept per site (paths: 8 floats a site); every pstride-th
  // group of 16 slots from pphase recomputes them (pstride 0: none).
  int refresh = pstride != 0 && (uint)(p0 / 16) % pstride == pphase;
  for (int k = 0; k < 8; k++) {
    FAR_CORNER(k);
    REALV dx = (CONVERT_REALV(qx) + 0.5f) * 2.0f - ox, dy = (CONVERT_REALV(qy) + 0.5f) * 2.0f - oy,
          dz = (CONVERT_REALV(qz) + 0.5f) * 2.0f - oz;
    REALV dl = sqrt(dx * dx + dy * dy + dz * dz);
    REALV lv[3] = {(REALV)(0.0f), (REALV)(0.0f), (REALV)(0.0f)};
    INTV pm = valid & (fw[k] != 0.0f);
    float tk[LANES];
    if (refresh) {
      fs[k] = PROBE_PATH(rw0, (int)rplane0, (int)rx0, ldims[0], 1.0f, ox, oy, oz, pm, dx / dl, dy / dl, dz / dl, 0.0f, 0.0f,
                         dl, lv);
      STOREV(fs[k], tk);
      for (int i = 0; i < LANES; i++)
        if (vl[i]) paths[(size_t)ids[i] * 8 + k] = tk[i];
    } else {
      for (int i = 0; i < LANES; i++) tk[i] = vl[i] ? paths[(size_t)ids[i] * 8 + k] : 0.0f;
      fs[k] = LOADV(tk);
    }
  }
  int band2 = out2 != 0;
  REALV acc[12], acc2[15];
  for (int k = 0; k < 12; k++) acc[k] = (REALV)(0.0f);
  for (int k = 0; k < 15; k++) acc2[k] = (REALV)(0.0f);
  __global const uint* fwd = (__global const uint*)fin;
  for (uint gi = phase; gi < ndir; gi += stride) {
    uint d = order != 0 ? order[gi] : gi;
    float dd[DIRECTION_FLOATS];
    for (int k = 0; k < DIRECTION_FLOATS; k++) dd[k] = dirs[d * DIRECTION_FLOATS + k];
    REALV l[3] = {(REALV)(0.0f), (REALV)(0.0f), (REALV)(0.0f)};
    REALV t = shared ? PROBE_RAY(rw0, (int)rplane0, (int)rx0, ldims[0], 1.0f, kx, ky, kz, run, fx, fy, fz, valid, dd[0],
                                 dd[1], dd[2], 0.0f, 0.0f, hi, l)
                     : PROBE_PATH(rw0, (int)rplane0, (int)rx0, ldims[0], 1.0f, ox, oy, oz, valid, (REALV)(dd[0]),
                                  (REALV)(dd[1]), (REALV)(dd[2]), 0.0f, 0.0f, (REALV)(hi), l);
    INTV tm = t != 0.0f;
    if (ANY(tm)) {
      REALV e0 = (REALV)(0.0f), e1 = (REALV)(0.0f), e2 = (REALV)(0.0f), wsum = (REALV)(0.0f);
      FAR_SUM(FAR_LANES)
      REALV norm = fmax(wsum, PROBE_VISIBILITY_FLOOR);
      l[0] = select(l[0], l[0] + t * (e0 / norm), tm);
      l[1] = select(l[1], l[1] + t * (e1 / norm), tm);
      l[2] = select(l[2], l[2] + t * (e2 / norm), tm);
    }
    PROJECT_RAY(acc, acc2, l[0], l[1], l[2], dd, band2);
  }
  float tmp[LANES];
  for (int k = 0; k < 12; k++) {
    STOREV(acc[k], tmp);
    for (int i = 0; i < LANES; i++)
      if (vl[i]) out[ooff + (size_t)ids[i] * 12 + k] = tmp[i];
  }
  for (int k = 0; band2 && k < 15; k++) {
    STOREV(acc2[k], tmp);
    for (int i = 0; i < LANES; i++)
      if (vl[i]) out2[ooff2 + (size_t)ids[i] * 15 + k] = tmp[i];
  }
}
#undef SIDES_KERNEL
#undef PROBE_KERNEL
#undef PROBE_RAY
#undef PROBE_PATH
#undef FAR_ROW
#undef FAR_ROW1
#undef FAR_ROW2
#undef FAR_ROW3
#undef FAR_ROW4
#undef FAR_LANES
#undef FAR_SUM
#undef FAR_CORNERS
#undef FAR_CORNER
