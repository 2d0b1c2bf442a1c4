// The probe hierarchy's paths between probes (kernels/gather_probes.cl: whether a probe
// sees each of the coarser probes around it), compiled after kernels/lanes.cl for each
// LANES (probe_path, probe_path16; src/gather.rs program_source): a direction per lane.
// One ray per lane from (ox, oy, oz) along (ux, uy, uz) through the row copy of a record
// level at rw (gather_rows: word planes of rplane words, rows of rx cells; dims rd, cells
// rsize level-0 cells wide): occluders over the distances from..hi, light over lo..hi
// (from <= lo), a cell crossed in part counting by the fraction of its crossing inside
// (volume opacity over from..hi, emission over lo..hi; a plane where the ray crosses it
// there), from from = 0 the probe's own cell emitting but not attenuating as a volume.
// Adds the light to l and returns the transmittance at hi (0 where the ray died or left
// the grid). The probes' own rays, one direction for all lanes, march as
// kernels/probe_ray.cl. Twin: src/cpu/probes.rs segment.
// Word k of the lanes' cells (idx), one load a lane.
#define SEG_WORD(k) LOADW(rw + (k)*rplane, idx)
#if LANES == 16
#define SEGMENT_FN probe_path16
#else
#define SEGMENT_FN probe_path
#endif
// a where the step s is positive, else b.
#define RAY_PICK(s, a, b) select((b), (a), (s) > (INTV)(0))
inline REALV SEGMENT_FN(__global const uint* rw, int rplane, int rx, int4 rd, float rsize, REALV ox, REALV oy, REALV oz, INTV valid,
                        REALV ux, REALV uy, REALV uz, float from, float lo, REALV hi, REALV* l) {
  const UINTV hi_mask = (UINTV)(0xFFFF0000u);
  INTV sx = select((INTV)(-1), (INTV)(1), ux > 0.0f), sy = select((INTV)(-1), (INTV)(1), uy > 0.0f), sz = select((INTV)(-1), (INTV)(1), uz > 0.0f);
  REALV ix = 1.0f / fmax(fabs(ux), 1e-12f), iy = 1.0f / fmax(fabs(uy), 1e-12f), iz = 1.0f / fmax(fabs(uz), 1e-12f);
  REALV uxx = ux * ux, uyy = uy * uy, uzz = uz * uz, uxy = ux * uy, uxz = ux * uz, uyz = uy * uz;
  // The cell holding the ray's point at from, and the distances to its next boundaries.
  REALV qx = ox + from * ux, qy = oy + from * uy, qz = oz + from * uz;
  INTV cx = CONVERT_INTV(floor(qx / rsize)), cy = CONVERT_INTV(floor(qy / rsize)), cz = CONVERT_INTV(floor(qz / rsize));
  INTV act = valid & (cx >= (INTV)(0)) & (cx < (INTV)(rd.x)) & (cy >= (INTV)(0)) & (cy < (INTV)(rd.y)) &
             (cz >= (INTV)(0)) & (cz < (INTV)(rd.z));
  REALV bx = RAY_PICK(sx, CONVERT_REALV(cx + 1) * rsize, CONVERT_REALV(cx) * rsize);
  REALV by = RAY_PICK(sy, CONVERT_REALV(cy + 1) * rsize, CONVERT_REALV(cy) * rsize);
  REALV bz = RAY_PICK(sz, CONVERT_REALV(cz + 1) * rsize, CONVERT_REALV(cz) * rsize);
  REALV tx = fabs(bx - ox) * ix, ty = fabs(by - oy) * iy, tz = fabs(bz - oz) * iz;
  REALV dtx = rsize * ix, dty = rsize * iy, dtz = rsize * iz;
  REALV t = (REALV)(1.0f), tout = (REALV)(0.0f);
  // Where the ray entered its cell: at from = 0 the probe's centre, else the last
  // boundary behind the point at from.
  REALV tin = from > 0.0f ? fmax(fmax(tx - dtx, ty - dty), tz - dtz) : (REALV)(0.0f);
  int first = 1, own = from <= 0.0f;
  while (ANY(act)) {
    REALV te = fmin(fmin(tx, ty), tz);
    int cut_from = first && from > 0.0f;
    INTV cut_hi = te >= hi, before = tin < lo;
    // The parts of a cell crossing inside from..hi (w) and lo..hi (we): 1 inside both.
    INTV cut_w = cut_hi | (INTV)(cut_from ? -1 : 0), cut_we = cut_hi | before;
    REALV w = (REALV)(1.0f), we = (REALV)(1.0f);
    if (ANY(act & (cut_w | cut_we))) {
      REALV len = te - tin;
      INTV pos = len > 0.0f;
      w = select(w, select((REALV)(0.0f), clamp((fmin(te, hi) - fmax(tin, from)) / len, 0.0f, 1.0f), pos), cut_w);
      we = select(we, select((REALV)(0.0f), clamp((fmin(te, hi) - fmax(tin, lo)) / len, 0.0f, 1.0f), pos), cut_we);
    }
    INTV idx = select((INTV)(0), (cz * rd.y + cy) * rx + ROW_PAD + cx, act);
    RECORD_VISIT(SEG_WORD);
    INTV att = (INTV)(0);
    if (ANY(pc & act)) {
      REALV pnx = AS_REALV(SEG_WORD(12)), pny = AS_REALV(SEG_WORD(13)), pnz = AS_REALV(SEG_WORD(14));
      REALV un = ux * pnx + uy * pny + uz * pnz;
      REALV ccx = (CONVERT_REALV(cx) + 0.5f) * rsize - ox, ccy = (CONVERT_REALV(cy) + 0.5f) * rsize - oy,
            ccz = (CONVERT_REALV(cz) + 0.5f) * rsize - oz;
      REALV tc = (AS_REALV(SEG_WORD(11)) * rsize + (ccx * pnx + ccy * pny + ccz * pnz)) / un;
      REALV lower = cut_from ? (REALV)(from) : tin - PLANE_SLACK;
      REALV upper = select(te + PLANE_SLACK, (REALV)(hi), cut_hi);
      INTV hit = act & pc & (fabs(un) > 1e-6f) & (tc >= lower) & (tc < upper);
      INTV em = hit & (cosv > 0.0f) & (NOT(before) | (tc >= lo));
      PLANE_MEET(hit, em);
    }
    VOLUME_OPACITY;
    // A ray leaving past hi ends here with its transmittance.
    tout = select(tout, t, act & cut_hi);
    act = act & NOT(cut_hi);
    first = 0;
    own = 0;
    // The DDA step: the axis of the nearest boundary, x before y before z on ties; a ray
    // leaving the grid ends with transmittance 0.
    DDA_AXES;
    tin = select(tin, te, act);
    DDA_STEP(act);
    act = act & (cx >= (INTV)(0)) & (cx < (INTV)(rd.x)) & (cy >= (INTV)(0)) & (cy < (INTV)(rd.y)) & (cz >= (INTV)(0)) &
          (cz < (INTV)(rd.z));
  }
  return tout;
}

#undef SEGMENT_FN
#undef RAY_PICK
#undef SEG_WORD
