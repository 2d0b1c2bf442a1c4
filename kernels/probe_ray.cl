// The probe hierarchy's rays (kernels/gather_probes.cl): the march of
// kernels/probe_segment.cl for one direction (ux, uy, uz) shared by the lanes, compiled after
// kernels/lanes.cl for each LANES (probe_ray, probe_ray16; src/gather.rs program_source).
// Every probe of a level sits at the same place in its record cell (its centre, or a
// corner where the probes are twice the records' cells), so the lanes' rays cross their
// cells at the same distances: the DDA runs once on scalars, in cells (dx, dy, dz)
// relative to each lane's own record cell (kx, ky, kz), from the place (fx, fy, fz) in it
// (level-0 cells; the same for every lane). The lanes differ only in their records, the
// light and transmittance they carry, and where they leave the grid.
// Occluders over the distances from..hi, light over lo..hi (from <= lo), a cell crossed
// in part counting by the fraction of its crossing inside, from from = 0 the probe's own
// cell emitting but not attenuating as a volume, exactly as probe_path
// (kernels/probe_segment.cl): adds the light to l and returns the transmittance at hi (0
// where the ray died or left the grid). Twin: src/cpu/probes.rs segment.
#if LANES == 16
#define PROBE_RAY_FN probe_ray16
// Word k of the lanes' cells, by how the lanes lie in the rows (run, gather_probes.cl):
// 1: 16 consecutive cells of a row, one vload16; 2: two runs of 8 consecutive cells (lanes
// 0–7 from b0, 8–15 from b8); 3: two runs of 8 cells every other cell; 4: four runs of 4
// cells every other cell (from b0, b4, b8, b12); 0: one load a lane.
#define RAY_WORD(k)                                                                                        \
  (run == 1   ? vload16(0, rw + (k)*rplane + b0)                                                           \
   : run == 2 ? (uint16)(vload8(0, rw + (k)*rplane + b0), vload8(0, rw + (k)*rplane + b8))                 \
   : run == 3 ? (uint16)(vload16(0, rw + (k)*rplane + b0).even, vload16(0, rw + (k)*rplane + b8).even) \
   : run == 4 ? (uint16)(vload8(0, rw + (k)*rplane + b0).even, vload8(0, rw + (k)*rplane + b4).even,     \
                         vload8(0, rw + (k)*rplane + b8).even, vload8(0, rw + (k)*rplane + b12).even)    \
              : gw16(rw + (k)*rplane, idx))
#define RAY_LANE8(v) ((v).s8)
#define RAY_LANE4(v) ((v).s4)
#define RAY_LANE12(v) ((v).sc)
#else
#define PROBE_RAY_FN probe_ray
#define RAY_WORD(k) (rw[(k)*rplane + idx])
#define RAY_LANE8(v) (v)
#define RAY_LANE4(v) (v)
#define RAY_LANE12(v) (v)
#endif
inline REALV PROBE_RAY_FN(__global const uint* rw, int rplane, int rx, int4 rd, float rsize, INTV kx, INTV ky, INTV kz,
                          int run, float fx, float fy, float fz, INTV valid, float ux, float uy, float uz, float from,
                          float lo, float hi, REALV* l) {
  const UINTV hi_mask = (UINTV)(0xFFFF0000u);
  int sx = ux > 0.0f ? 1 : -1, sy = uy > 0.0f ? 1 : -1, sz = uz > 0.0f ? 1 : -1;
  float ix = 1.0f / fmax(fabs(ux), 1e-12f), iy = 1.0f / fmax(fabs(uy), 1e-12f), iz = 1.0f / fmax(fabs(uz), 1e-12f);
  float uxx = ux * ux, uyy = uy * uy, uzz = uz * uz, uxy = ux * uy, uxz = ux * uz, uyz = uy * uz;
  // The cell holding the ray's point at from, and the distances to its next boundaries.
  float qx = fx + from * ux, qy = fy + from * uy, qz = fz + from * uz;
  int dx = (int)floor(qx / rsize), dy = (int)floor(qy / rsize), dz = (int)floor(qz / rsize);
  INTV cx = kx + dx, cy = ky + dy, cz = kz + dz;
  INTV act = valid & (cx >= (INTV)(0)) & (cx < (INTV)(rd.x)) & (cy >= (INTV)(0)) & (cy < (INTV)(rd.y)) &
             (cz >= (INTV)(0)) & (cz < (INTV)(rd.z));
  float bx = sx > 0 ? (float)(dx + 1) * rsize : (float)(dx)*rsize;
  float by = sy > 0 ? (float)(dy + 1) * rsize : (float)(dy)*rsize;
  float bz = sz > 0 ? (float)(dz + 1) * rsize : (float)(dz)*rsize;
  float tx = fabs(bx - fx) * ix, ty = fabs(by - fy) * iy, tz = fabs(bz - fz) * iz;
  float dtx = rsize * ix, dty = rsize * iy, dtz = rsize * iz;
  REALV t = (REALV)(1.0f), tout = (REALV)(0.0f);
  // Where the ray entered its cell: at from = 0 the probe's centre, else the last
  // boundary behind the point at from.
  float tin = from > 0.0f ? fmax(fmax(tx - dtx, ty - dty), tz - dtz) : 0.0f;
  int first = 1, own = from <= 0.0f;
  // Each lane's record cell in the rows (gather_rows); the step's cells add to it.
  INTV base = (kz * rd.y + ky) * rx + ROW_PAD + kx;
  int base0 = LANE0(base), base4 = RAY_LANE4(base), base8 = RAY_LANE8(base), base12 = RAY_LANE12(base);
  while (ANY(act)) {
    float te = fmin(fmin(tx, ty), tz);
    int cut_from = first && from > 0.0f, cut_hi = te >= hi, before = tin < lo;
    // The parts of the cell's crossing inside from..hi (w) and lo..hi (we): 1 inside both.
    float w = 1.0f, we = 1.0f, len = te - tin;
    if (cut_from || cut_hi) w = len > 0.0f ? clamp((fmin(te, hi) - fmax(tin, from)) / len, 0.0f, 1.0f) : 0.0f;
    if (cut_hi || before) we = len > 0.0f ? clamp((fmin(te, hi) - fmax(tin, lo)) / len, 0.0f, 1.0f) : 0.0f;
    int delta = (dz * rd.y + dy) * rx + dx;
    INTV idx = select((INTV)(0), base + delta, act);
    int b0 = base0 + delta, b4 = base4 + delta, b8 = base8 + delta, b12 = base12 + delta;
    RECORD_VISIT(RAY_WORD);
    INTV att = (INTV)(0);
    if (ANY(pc & act)) {
      REALV pnx = AS_REALV(RAY_WORD(12)), pny = AS_REALV(RAY_WORD(13)), pnz = AS_REALV(RAY_WORD(14));
      REALV un = ux * pnx + uy * pny + uz * pnz;
      // The cell's centre from the probe: the same for every lane.
      float ccx = ((float)(dx) + 0.5f) * rsize - fx, ccy = ((float)(dy) + 0.5f) * rsize - fy,
            ccz = ((float)(dz) + 0.5f) * rsize - fz;
      REALV tc = (AS_REALV(RAY_WORD(11)) * rsize + (ccx * pnx + ccy * pny + ccz * pnz)) / un;
      float lower = cut_from ? from : tin - PLANE_SLACK, upper = cut_hi ? hi : te + PLANE_SLACK;
      INTV hit = act & pc & (fabs(un) > 1e-6f) & (tc >= lower) & (tc < upper);
      INTV em = hit & (cosv > 0.0f);
      if (before) em = em & (tc >= lo);
      PLANE_MEET(hit, em);
    }
    VOLUME_OPACITY;
    // A ray leaving past hi ends here with its transmittance (every lane at once).
    if (cut_hi) {
      tout = select(tout, t, act);
      break;
    }
    first = 0;
    own = 0;
    // The DDA step: the axis of the nearest boundary, x before y before z on ties; a ray
    // leaving the grid ends with transmittance 0.
    tin = te;
    if (tx < ty && tx < tz) {
      dx += sx;
      tx += dtx;
      cx = kx + dx;
      act = act & (cx >= (INTV)(0)) & (cx < (INTV)(rd.x));
    } else if (!(tx < ty) && ty < tz) {
      dy += sy;
      ty += dty;
      cy = ky + dy;
      act = act & (cy >= (INTV)(0)) & (cy < (INTV)(rd.y));
    } else {
      dz += sz;
      tz += dtz;
      cz = kz + dz;
      act = act & (cz >= (INTV)(0)) & (cz < (INTV)(rd.z));
    }
  }
  return tout;
}
#undef PROBE_RAY_FN
#undef RAY_WORD
#undef RAY_LANE8
#undef RAY_LANE4
#undef RAY_LANE12
