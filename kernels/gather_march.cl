// The gather's march, written once for both work-item layouts: src/gather.rs compiles this
// file twice after kernels/gather.cl, with LANES 1 (kernel `gather`: one cell per
// work-item, KernelLayout::Scalar, GPUs) and with LANES 16 (kernel `gather16`: the 16 cells
// x0..x0+15 of one row per work-item, marching their rays of one direction together in
// float16/int16 lanes, KernelLayout::Lanes16, CPU devices: PoCL vectorises only explicit
// vectors, pocl-limits.md §2). Every lane does the same float operations in the same order
// as the twin (src/cpu/gather.rs march_records), with selects instead of branches and a
// lane stopping where the twin's ray breaks, so both kernels give the twin's grid bit for
// bit; lanes past the row's end idle.
//
// For direction u (the way the ray looks; light travels −u) the ray is marched cell by
// cell (Amanatides–Woo DDA in cell units) from the cell centre through the packed records
// (gather_pack). A volume cell adds T·(a + b·max(0, d·(−u))) and then, except the start
// cell, attenuates T by 1 − min(1, sqrt(uᵀMu)); a planar cell adds T·a at every visit, and
// where the ray crosses its plane inside the cell (the start cell too) T·b if the ray sees
// the emitting side, then attenuates T by 1 − min(1, sqrt(uᵀMu)/|u·N|). The march stops
// when T < GATHER_MIN_T or at the grid's edge. Where the ray crosses a boundary of the next
// level's cells at a distance te >= reach (GATHER_SWITCH·2^l level-0 cells), or leaves
// level l where level l + 1 extends further (a coarser cascade around a finer one), it
// continues on level l + 1 (cells twice the size), so every region is counted once.
//
// Arguments: rec (the records, packed march words at float offset moff); lofs, ldims,
// lorg: per level its cell offset in rec, dims (int4) and minimum corner in level-0 cells
// (int4; src/gather.rs RecordLayout); dirs, ndir: the direction table; out: radiance SH,
// 12 floats per cell. Optional (null without them):
//   out2: band 2 (15 floats per cell, [ch·5 + k − 4]) of a 3-band grid;
//   fin: the coarser cascade's far field at this cascade's cells ([(cell·ndir + d)·3 + ch],
//        gather_far): from the first cell entered at te >= 2·MERGE_START the light met keeps
//        the weight clamp((2·GATHER_SWITCH − t)·MERGE_INV_LENGTH/2, 0, 1), the ray stops at
//        te >= 2·GATHER_SWITCH (or dead, or leaving the grid) and adds fin times its far
//        transmittance at 2·MERGE_START;
//   fout, soff, sidx, nslot: this cascade's own far part for the next finer cascade, summed
//        into that cascade's direction slots sidx[soff[d]..soff[d + 1]] of fout
//        ([(cell·nslot + slot)·3 + ch], zeroed here first; src/gather.rs scatter_groups);
//        a ray dead before the switch marches on to sum it;
//   rot: the direction table's rotation per row segment (src/gather.rs rotations).
// With fin or fout (the merged far field of cascades) the ray sums, from the first cell it
// enters at te >= MERGE_START, a far part f with its own transmittance (restarted at 1),
// light met at t weighted 1 − clamp((GATHER_SWITCH − t)·MERGE_INV_LENGTH, 0, 1), and adds
// t1·f at the end (ADD3V; twin: ramp_weights, add_light).

#if LANES == 16
#define MARCH_KERNEL gather16
#else
#define MARCH_KERNEL gather
#endif

// Level tables at each lane's level lvl (the same values either way: per lane with
// selects, or, one ray per work-item, indexed): LEVEL_ORIGIN the level's minimum corner
// (float, level-0 cells); NEXT_LEVEL the corners of the level and the next one, and the
// next one's dims and record offset, where a lane steps up (dims and offset kept where
// there is no next level).
#if LANES == 1
#define LEVEL_ORIGIN(ogx, ogy, ogz, lvl) \
  do {                                   \
    int4 o_ = lorg[lvl];                 \
    ogx = (float)o_.x;                   \
    ogy = (float)o_.y;                   \
    ogz = (float)o_.z;                   \
  } while (0)
#define NEXT_LEVEL(o0x, o0y, o0z, o1x, o1y, o1z, ndx, ndy, ndz, noff, lvl) \
  do {                                                                     \
    o0x = o0y = o0z = o1x = o1y = o1z = 0;                                 \
    if ((uint)(lvl) + 1 < levels) {                                        \
      int4 a_ = lorg[lvl], b_ = lorg[(lvl) + 1], e_ = ldims[(lvl) + 1];    \
      o0x = a_.x;                                                          \
      o0y = a_.y;                                                          \
      o0z = a_.z;                                                          \
      o1x = b_.x;                                                          \
      o1y = b_.y;                                                          \
      o1z = b_.z;                                                          \
      ndx = e_.x;                                                          \
      ndy = e_.y;                                                          \
      ndz = e_.z;                                                          \
      noff = (int)lofs[(lvl) + 1];                                         \
    }                                                                      \
  } while (0)
#else
#define LEVEL_ORIGIN(ogx, ogy, ogz, lvl)                 \
  do {                                                   \
    ogx = (REALV)(0.0f);                                 \
    ogy = (REALV)(0.0f);                                 \
    ogz = (REALV)(0.0f);                                 \
    for (uint v_ = 0; v_ < levels; v_++) {               \
      int4 o_ = lorg[v_];                                \
      INTV m_ = (lvl) == (INTV)((int)v_);                \
      ogx = select(ogx, (REALV)((float)o_.x), m_);       \
      ogy = select(ogy, (REALV)((float)o_.y), m_);       \
      ogz = select(ogz, (REALV)((float)o_.z), m_);       \
    }                                                    \
  } while (0)
#define NEXT_LEVEL(o0x, o0y, o0z, o1x, o1y, o1z, ndx, ndy, ndz, noff, lvl)  \
  do {                                                                      \
    o0x = o0y = o0z = o1x = o1y = o1z = (INTV)(0);                          \
    for (uint v_ = 0; v_ + 1 < levels; v_++) {                              \
      INTV m_ = (lvl) == (INTV)((int)v_);                                   \
      int4 a_ = lorg[v_], b_ = lorg[v_ + 1], e_ = ldims[v_ + 1];            \
      o0x = select(o0x, (INTV)(a_.x), m_);                                  \
      o0y = select(o0y, (INTV)(a_.y), m_);                                  \
      o0z = select(o0z, (INTV)(a_.z), m_);                                  \
      o1x = select(o1x, (INTV)(b_.x), m_);                                  \
      o1y = select(o1y, (INTV)(b_.y), m_);                                  \
      o1z = select(o1z, (INTV)(b_.z), m_);                                  \
      ndx = select(ndx, (INTV)(e_.x), m_);                                  \
      ndy = select(ndy, (INTV)(e_.y), m_);                                  \
      ndz = select(ndz, (INTV)(e_.z), m_);                                  \
      noff = select(noff, (INTV)((int)lofs[v_ + 1]), m_);                   \
    }                                                                       \
  } while (0)
#endif

// The lanes of mask m add their light met at tw to the near sums, or, where the far part
// has started (farm), split by the ramps' weights: the near part's share a1 in this
// cascade's own ramp and the share a2 the ray keeps from the coarser far field's ramp
// (instop); a1·a2·t1 to the near sum, (1 − a1)·a2 to the far sum.
#define ADD3V(m, tw, c0, c1, c2)                                                                                   \
  do {                                                                                                             \
    INTV mn_ = (m) & NOT(farm), mf_ = (m) & farm;                                                                  \
    l0 = select(l0, l0 + (c0), mn_);                                                                               \
    l1 = select(l1, l1 + (c1), mn_);                                                                               \
    l2 = select(l2, l2 + (c2), mn_);                                                                               \
    if (ANY(mf_)) {                                                                                                \
      REALV a1_ = clamp((GATHER_SWITCH - (tw)) * MERGE_INV_LENGTH, 0.0f, 1.0f);                                  \
      REALV a2_ = select((REALV)(1.0f), clamp((2.0f * GATHER_SWITCH - (tw)) * (0.5f * MERGE_INV_LENGTH), 0.0f, 1.0f), \
                         instop);                                                                                  \
      REALV wn_ = a1_ * a2_ * t1, wf_ = (1.0f - a1_) * a2_;                                                        \
      l0 = select(l0, l0 + wn_ * (c0), mf_);                                                                       \
      l1 = select(l1, l1 + wn_ * (c1), mf_);                                                                       \
      l2 = select(l2, l2 + wn_ * (c2), mf_);                                                                       \
      f0 = select(f0, f0 + wf_ * (c0), mf_);                                                                       \
      f1 = select(f1, f1 + wf_ * (c1), mf_);                                                                       \
      f2 = select(f2, f2 + wf_ * (c2), mf_);                                                                       \
    }                                                                                                              \
  } while (0)

__kernel void MARCH_KERNEL(__global const float* rec, uint moff, __constant uint* lofs, __constant int4* ldims,
                           __constant int4* lorg, uint levels, __global const float* dirs, uint ndir, __global float* out,
                           __global float* out2, __global const float* fin, __global float* fout,
                           __global const uint* soff, __global const uint* sidx, uint nslot, __global const float* rot) {
  __global const uint* mw = (__global const uint*)(rec + moff);
  int has_fin = fin != 0, need_far = fout != 0, merged = has_fin || need_far, band2 = out2 != 0;
  int4 d0 = ldims[0];
  int x0 = get_global_id(0) * LANES, y = get_global_id(1), z = get_global_id(2);
  if (x0 >= d0.x || y >= d0.y || z >= d0.z) return;
  INTV xs = (INTV)(x0) + LANE_IDS;
  INTV valid = xs < (INTV)(d0.x);
  REALV ox = CONVERT_REALV(xs) + 0.5f;
  float oy = (float)y + 0.5f, oz = (float)z + 0.5f;
  size_t row = ((size_t)z * d0.y + y) * d0.x + x0;
  int n = min(LANES, d0.x - x0);
  // Cell indices of the lanes (int: the host keeps the far fields' indices within int).
  INTV cellv = (INTV)((int)row) + LANE_IDS;
  // A dead ray stops, unless it marches on to its far part (need_far, before the switch).
  INTV dead_stops = need_far ? (INTV)(0) : MTRUE;
  if (need_far) {
    for (size_t m = row * nslot * 3; m < (row + n) * nslot * 3; m++) fout[m] = 0.0f;
  }
  REALV acc[12], acc2[15];
  for (int k = 0; k < 12; k++) acc[k] = (REALV)(0.0f);
  for (int k = 0; k < 15; k++) acc2[k] = (REALV)(0.0f);
  __global const float* rm = rot != 0 ? rot + ROTATION_INDEX(x0, y, z, d0) : rot;
  for (uint d = 0; d < ndir; d++) {
    float dd[DIRECTION_FLOATS];
    load_direction(dirs + d * DIRECTION_FLOATS, rm, rot != 0, dd);
    float ux = dd[0], uy = dd[1], uz = dd[2];
    int sx = ux > 0.0f ? 1 : -1, sy = uy > 0.0f ? 1 : -1, sz = uz > 0.0f ? 1 : -1;
    float ix = 1.0f / fmax(fabs(ux), 1e-12f), iy = 1.0f / fmax(fabs(uy), 1e-12f), iz = 1.0f / fmax(fabs(uz), 1e-12f);
    float uxx = ux * ux, uyy = uy * uy, uzz = uz * uz, uxy = ux * uy, uxz = ux * uz, uyz = uy * uz;
    INTV cx = xs, cy = (INTV)(y), cz = (INTV)(z);
    REALV tx = (REALV)(0.5f * ix), ty = (REALV)(0.5f * iy), tz = (REALV)(0.5f * iz);
    REALV dtx = (REALV)(ix), dty = (REALV)(iy), dtz = (REALV)(iz);
    INTV lvl = (INTV)(0);
    INTV dx = (INTV)(d0.x), dy = (INTV)(d0.y), dz = (INTV)(d0.z);
    INTV loff = (INTV)((int)lofs[0]);
    REALV reach = (REALV)(GATHER_SWITCH);
    REALV t = (REALV)(1.0f);
    // Near part (l), far part (f, merged) and the near transmittance where f starts (t1).
    REALV l0 = (REALV)(0.0f), l1 = (REALV)(0.0f), l2 = (REALV)(0.0f);
    REALV f0 = (REALV)(0.0f), f1 = (REALV)(0.0f), f2 = (REALV)(0.0f), t1 = (REALV)(0.0f);
    INTV farm = (INTV)(0);
    // In the coarser far field's ramp (has_fin), and the far transmittance where it starts.
    INTV instop = (INTV)(0);
    REALV ts = (REALV)(0.0f);
    INTV first = MTRUE;
    REALV tin = (REALV)(0.0f);
    INTV act = valid;
    while (ANY(act)) {
      INTV idx = select((INTV)(0), (loff + (cz * dy + cy) * dx + cx) * MARCH_WORDS, act);
      REALV r0 = AS_REALV(LOADW(mw, idx)), r1 = AS_REALV(LOADW(mw, idx + 1)), r2 = AS_REALV(LOADW(mw, idx + 2));
      REALV r3 = AS_REALV(LOADW(mw, idx + 3)), r4 = AS_REALV(LOADW(mw, idx + 4)), r5 = AS_REALV(LOADW(mw, idx + 5));
      // w3..w7: words 6..10, the bf16 pairs of record floats 6..14 (w7 high: the plane flag).
      UINTV w3 = LOADW(mw, idx + 6), w4 = LOADW(mw, idx + 7), w5 = LOADW(mw, idx + 8), w6 = LOADW(mw, idx + 9);
      UINTV w7 = LOADW(mw, idx + 10);
      const UINTV hi_mask = (UINTV)(0xFFFF0000u);
      REALV r6 = AS_REALV(w3 << 16), r7 = AS_REALV(w3 & hi_mask), r8 = AS_REALV(w4 << 16);
      REALV m0 = AS_REALV(w4 & hi_mask), m1 = AS_REALV(w5 << 16), m2 = AS_REALV(w5 & hi_mask);
      REALV m3 = AS_REALV(w6 << 16), m4 = AS_REALV(w6 & hi_mask), m5 = AS_REALV(w7 << 16);
      // Light travels om = −u: cos = d·om = −(d·u).
      REALV cosv = fmax(-(r6 * ux + r7 * uy + r8 * uz), 0.0f);
      INTV pc = AS_INTV(w7 >> 16) == (INTV)(MARCH_PLANE_FLAG);
      REALV c0 = t * select(r0 + r3 * cosv, r0, pc), c1 = t * select(r1 + r4 * cosv, r1, pc),
            c2 = t * select(r2 + r5 * cosv, r2, pc);
      ADD3V(act, tin, c0, c1, c2);
      REALV q = uxx * m0 + uyy * m1 + uzz * m2 + 2.0f * (uxy * m3 + uxz * m4 + uyz * m5);
      REALV sq = sqrt(fmax(q, 0.0f));
      INTV att;
      if (ANY(pc & act)) {
        // A planar cell (the start cell too) occludes where the ray crosses its plane
        // between entering it (tin) and leaving it, by the surfels' coverage of the plane.
        REALV pnx = AS_REALV(LOADW(mw, idx + 12)), pny = AS_REALV(LOADW(mw, idx + 13)), pnz = AS_REALV(LOADW(mw, idx + 14));
        REALV un = ux * pnx + uy * pny + uz * pnz;
        REALV size = CONVERT_REALV((INTV)(1) << lvl);
        REALV ogx, ogy, ogz;
        LEVEL_ORIGIN(ogx, ogy, ogz, lvl);
        REALV ccx = ogx + (CONVERT_REALV(cx) + 0.5f) * size - ox, ccy = ogy + (CONVERT_REALV(cy) + 0.5f) * size - oy,
              ccz = ogz + (CONVERT_REALV(cz) + 0.5f) * size - oz;
        REALV tc = (AS_REALV(LOADW(mw, idx + 11)) * size + (ccx * pnx + ccy * pny + ccz * pnz)) / un;
        INTV hit = act & pc & (fabs(un) > 1e-6f) & (tc >= tin - PLANE_SLACK) & (tc < fmin(fmin(tx, ty), tz) + PLANE_SLACK);
        INTV em = hit & (cosv > 0.0f);
        REALV e0 = t * r3, e1 = t * r4, e2 = t * r5;
        ADD3V(em, fmax(tc, tin), e0, e1, e2);
        REALV ap = fmin(sq / fabs(un), 1.0f);
        t = select(t, t * (1.0f - ap), hit);
        att = hit;
      } else {
        att = (INTV)(0);
      }
      INTV av = act & NOT(pc) & NOT(first);
      t = select(t, t * (1.0f - fmin(sq, 1.0f)), av);
      att = att | av;
      act = act & NOT(att & (t < GATHER_MIN_T) & (farm | dead_stops));
      first = (INTV)(0);
      // The DDA step: the axis of the nearest boundary, x before y before z on ties.
      DDA_AXES;
      REALV te = select(select(tz, ty, a1), tx, a0);
      tin = select(tin, te, act);
      if (merged) {
        // The far part starts, the coarser far field's ramp starts, and past
        // 2·GATHER_SWITCH the ray stops.
        INTV fs = act & NOT(farm) & (te >= MERGE_START);
        t1 = select(t1, select(t, (REALV)(0.0f), t < GATHER_MIN_T), fs);
        t = select(t, (REALV)(1.0f), fs);
        farm = farm | fs;
        if (has_fin) {
          INTV ns = act & NOT(instop) & (te >= 2.0f * MERGE_START);
          ts = select(ts, t, ns);
          instop = instop | ns;
          act = act & NOT(te >= 2.0f * GATHER_SWITCH);
        }
      }
      DDA_STEP(act);
      INTV entered = select(select(cz, cy, a1), cx, a0);
      INTV sa = select(select((INTV)(sz), (INTV)(sy), a1), (INTV)(sx), a0);
      INTV bound = select(select(dz, dy, a1), dx, a0);
      INTV coarse_boundary = select(((entered + 1) & 1) == 0, (entered & 1) == 0, sa > 0);
      INTV coarser = (lvl + 1 < (INTV)((int)levels)) & coarse_boundary;
      INTV outside = (entered < 0) | (entered >= bound);
      act = act & NOT(outside & NOT(coarser));
      INTV sw_m = act & coarser & (outside | (te >= reach));
      // Up one level, or as many as a lane has left at once: nested cascades may share a
      // face inside a coarser one (a border of level l + 1 lies on level l + 2's cell
      // boundaries), where stopping would lose the light beyond.
      while (ANY(sw_m)) {
        // Per-lane level tables: the level each switching lane leaves (o0) and enters (o1).
        INTV o0x, o0y, o0z, o1x, o1y, o1z, ndx = dx, ndy = dy, ndz = dz, noff = loff;
        NEXT_LEVEL(o0x, o0y, o0z, o1x, o1y, o1z, ndx, ndy, ndz, noff, lvl);
        // This level's cell in the next level's frame (the offset is even: nested cells).
        INTV qx = cx + ((o0x - o1x) >> lvl), qy = cy + ((o0y - o1y) >> lvl), qz = cz + ((o0z - o1z) >> lvl);
        lvl = select(lvl, lvl + 1, sw_m);
        reach = select(reach, reach * 2.0f, sw_m);
        dx = select(dx, ndx, sw_m);
        dy = select(dy, ndy, sw_m);
        dz = select(dz, ndz, sw_m);
        loff = select(loff, noff, sw_m);
        cx = select(cx, qx >> 1, sw_m);
        cy = select(cy, qy >> 1, sw_m);
        cz = select(cz, qz >> 1, sw_m);
        INTV out_m = sw_m & ((cx < 0) | (cy < 0) | (cz < 0) | (cx >= dx) | (cy >= dy) | (cz >= dz));
        INTV e = select(select(cz, cy, a1), cx, a0);
        INTV on_next = select(((e + 1) & 1) == 0, (e & 1) == 0, sa > 0);
        INTV again = out_m & (lvl + 1 < (INTV)((int)levels)) & on_next;
        act = act & NOT(out_m & NOT(again));
        sw_m = sw_m & act & NOT(out_m);
        REALV size = CONVERT_REALV((INTV)(1) << lvl);
        REALV fx = CONVERT_REALV(o1x), fy = CONVERT_REALV(o1y), fz = CONVERT_REALV(o1z);
        REALV bx = fx + (sx > 0 ? CONVERT_REALV(cx + 1) * size : CONVERT_REALV(cx) * size);
        REALV by = fy + (sy > 0 ? CONVERT_REALV(cy + 1) * size : CONVERT_REALV(cy) * size);
        REALV bz = fz + (sz > 0 ? CONVERT_REALV(cz + 1) * size : CONVERT_REALV(cz) * size);
        tx = select(tx, fabs(bx - ox) * ix, sw_m);
        ty = select(ty, fabs(by - oy) * iy, sw_m);
        tz = select(tz, fabs(bz - oz) * iz, sw_m);
        dtx = select(dtx, size * ix, sw_m);
        dty = select(dty, size * iy, sw_m);
        dtz = select(dtz, size * iz, sw_m);
        sw_m = again;
      }
    }
    if (has_fin && ANY(instop)) {
      // The coarser far field, times the far transmittance where its ramp started.
      __global const uint* fw = (__global const uint*)fin;
      INTV fi = select((INTV)(0), (cellv * (int)ndir + (int)d) * 3, instop);
      REALV g0 = AS_REALV(LOADW(fw, fi)), g1 = AS_REALV(LOADW(fw, fi + 1)), g2 = AS_REALV(LOADW(fw, fi + 2));
      f0 = select(f0, f0 + ts * g0, instop);
      f1 = select(f1, f1 + ts * g1, instop);
      f2 = select(f2, f2 + ts * g2, instop);
    }
    if (need_far) {
      float ft[LANES];
      REALV fv[3] = {f0, f1, f2};
      for (int ch = 0; ch < 3; ch++) {
        STOREV(fv[ch], ft);
        for (uint k = soff[d]; k < soff[d + 1]; k++) {
          for (int i = 0; i < n; i++) fout[((row + i) * nslot + sidx[k]) * 3 + ch] += ft[i];
        }
      }
    }
    l0 = select(l0, l0 + t1 * f0, farm);
    l1 = select(l1, l1 + t1 * f1, farm);
    l2 = select(l2, l2 + t1 * f2, farm);
    PROJECT_RAY(acc, acc2, l0, l1, l2, dd, band2);
  }
  float tmp[LANES];
  for (int k = 0; k < 12; k++) {
    STOREV(acc[k], tmp);
    for (int i = 0; i < n; i++) out[(row + i) * 12 + k] = tmp[i];
  }
  if (band2) {
    for (int k = 0; k < 15; k++) {
      STOREV(acc2[k], tmp);
      for (int i = 0; i < n; i++) out2[(row + i) * 15 + k] = tmp[i];
    }
  }
}

#undef MARCH_KERNEL
#undef ADD3V
#undef LEVEL_ORIGIN
#undef NEXT_LEVEL
