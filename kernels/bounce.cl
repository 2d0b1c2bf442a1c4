// Bounces after the first (src/bounce.rs; twin src/cpu/bounce.rs): the scene's surfels
// (sampled from every triangle side on the host, lit or not, merged per cell and normal
// class) read the previous bounce's grid as the product reads it and re-emit their albedo
// times that irradiance as VPLs (Φ/π)·lobe(n) into a light grid the gather takes as it
// takes the injected one. Per surfel, SURFEL_FLOATS floats (src/bounce.rs Surfels::table):
//   [0..8)   the read's trilinear weights of its 8 cells (cells[s·8 + i], cell-major);
//   [8..12)  lobe(−n), the read's cosine lobe (the emission's lobe(n) is it with band 1
//            negated: exact);
//   [12..17) band 2's read weights, (π/4)·BAND2_READ_WEIGHT·Y2(n);
//   [17..20) albedo × area per channel (m²).
// Float operations are written out in the order the twin repeats them (FP_CONTRACT off).

// The flux (W per channel) each surfel re-emits: ρA·max(0, E), E the clamped read of grid
// (12 floats per cell, cell-major) and, where band2 is not null, band 2 (15 per cell).
__kernel void bounce_read(__global const float* grid, __global const float* band2,
                          __global const uint* cells, __global const float* tab, uint n,
                          __global float* phi) {
  uint s = get_global_id(0);
  if (s >= n) return;
  __global const float* t = tab + (size_t)s * SURFEL_FLOATS;
  __global const uint* c = cells + (size_t)s * 8;
  for (int ch = 0; ch < 3; ch++) {
    float l[4] = {0.0f, 0.0f, 0.0f, 0.0f};
    float b[5] = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
    for (int i = 0; i < 8; i++) {
      float w = t[i];
      __global const float* g = grid + (size_t)c[i] * 12 + 4 * ch;
      for (int k = 0; k < 4; k++) l[k] += w * g[k];
      if (band2) {
        __global const float* g2 = band2 + (size_t)c[i] * 15 + 5 * ch;
        for (int k = 0; k < 5; k++) b[k] += w * g2[k];
      }
    }
    float e = l[0] * t[8] + l[1] * t[9] + l[2] * t[10] + l[3] * t[11];
    if (band2) e = e + (b[0] * t[12] + b[1] * t[13] + b[2] * t[14] + b[3] * t[15] + b[4] * t[16]);
    phi[(size_t)s * 3 + ch] = t[17 + ch] * (e > 0.0f ? e : 0.0f);
  }
}

// Per cell, the surfels' re-emitted intensity: the sum, in list order, of (phi·scale)·w·lobe(n)
// over the cell's emission list (off[c]..off[c+1] of src, w = spread weight / π), into
// planes 0..11 of the padded SoA light grid cur (halo untouched: zero).
__kernel void bounce_emit(__global const float* phi, __global const float* tab,
                          __global const uint* off, __global const uint* src,
                          __global const float* ew, int nx, int ny, int px, int py, uint pc,
                          float sr, float sg, float sb, __global float* cur) {
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  if (x >= nx) return;
  size_t c = ((size_t)z * ny + y) * nx + x;
  float sc[3] = {sr, sg, sb};
  float acc[12];
  for (int q = 0; q < 12; q++) acc[q] = 0.0f;
  for (uint e = off[c]; e < off[c + 1]; e++) {
    uint s = src[e];
    float w = ew[e];
    __global const float* t = tab + (size_t)s * SURFEL_FLOATS;
    float lobe[4] = {t[8], -t[9], -t[10], -t[11]};
    for (int ch = 0; ch < 3; ch++) {
      float a = (phi[(size_t)s * 3 + ch] * sc[ch]) * w;
      for (int k = 0; k < 4; k++) acc[4 * ch + k] += a * lobe[k];
    }
  }
  size_t p = ((size_t)(z + 1) * py + (y + 1)) * px + (x + 1);
  for (int q = 0; q < 12; q++) cur[q * (size_t)pc + p] = acc[q];
}

// total[i] += add[i]·scale of i's channel, per floats per cell per channel (4: 2 bands,
// 12 per cell; 5: band 2, 15 per cell). A work-item per 16 floats (float16: the scalar
// form ran at a tenth of the bandwidth), the same product and sum per float.
__kernel void bounce_add(__global float* total, __global const float* add, uint n, uint per,
                         float sr, float sg, float sb) {
  uint i = get_global_id(0) * 16;
  if (i >= n) return;
  if (i + 16 <= n) {
    // Each lane's place in its row, without a vector division: i's, then up to two wraps.
    int p3 = (int)(3 * per);
    int16 q = (int16)((int)(i % (3 * per))) + (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    q = select(q, q - p3, q >= p3);
    q = select(q, q - p3, q >= p3);
    float16 sc = select(select((float16)(sr), (float16)(sg), q >= (int)per), (float16)(sb), q >= (int)(2 * per));
    vstore16(vload16(0, total + i) + vload16(0, add + i) * sc, 0, total + i);
    return;
  }
  for (; i < n; i++) {
    uint ch = (i % (3 * per)) / per;
    float sc = ch == 0 ? sr : (ch == 1 ? sg : sb);
    total[i] = total[i] + add[i] * sc;
  }
}

// The animated mode's feedback grid read at every row of the frame's grid (src/bounce.rs
// FeedbackGrid): row r takes the sum over k = 0..8, in order, of w[8r + k] times row
// rows[8r + k] of coarse (12 floats a row), added into out where acc, else written.
__kernel void bounce_upsample(__global const float* coarse, __global const uint* rows, __global const float* w,
                              uint n, int acc, __global float* out) {
  uint r = get_global_id(0);
  if (r >= n) return;
  float4 s0 = (float4)(0.0f), s1 = (float4)(0.0f), s2 = (float4)(0.0f);
  for (int k = 0; k < 8; k++) {
    float wk = w[(size_t)r * 8 + k];
    __global const float* c = coarse + (size_t)rows[(size_t)r * 8 + k] * 12;
    s0 += wk * vload4(0, c);
    s1 += wk * vload4(1, c);
    s2 += wk * vload4(2, c);
  }
  __global float* o = out + (size_t)r * 12;
  if (acc) {
    s0 = vload4(0, o) + s0;
    s1 = vload4(1, o) + s1;
    s2 = vload4(2, o) + s2;
  }
  vstore4(s0, 0, o);
  vstore4(s1, 1, o);
  vstore4(s2, 2, o);
}
