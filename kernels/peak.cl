// This machine's ceilings, measured in the same run as the benchmarks (`lpv bench`):
// a float16 STREAM triad and independent float16 FMA chains (pocl-limits.md §1–2: only
// explicit float16 reaches the AVX-512 peak on PoCL 3.1).

__kernel void peak_triad(__global const float16* a, __global const float16* b, __global float16* c, float s) {
  size_t i = get_global_id(0);
  c[i] = a[i] + s * b[i];
}

__kernel void peak_fma(__global float16* out, float a, float b, int iters) {
  float16 x0 = (float16)(get_global_id(0) * 1e-9f), x1 = x0 + 1.0f, x2 = x0 + 2.0f, x3 = x0 + 3.0f;
  float16 x4 = x0 + 4.0f, x5 = x0 + 5.0f, x6 = x0 + 6.0f, x7 = x0 + 7.0f;
  for (int k = 0; k < iters; k++) {
    x0 = fma(x0, a, b); x1 = fma(x1, a, b); x2 = fma(x2, a, b); x3 = fma(x3, a, b);
    x4 = fma(x4, a, b); x5 = fma(x5, a, b); x6 = fma(x6, a, b); x7 = fma(x7, a, b);
  }
  out[get_global_id(0)] = ((x0 + x1) + (x2 + x3)) + ((x4 + x5) + (x6 + x7));
}

// Gathered loads: 4 independent float16 gathers per iteration from an L1-resident table
// (mask + 1 floats, a power of 2), the ceiling of the gather march's per-field record
// loads (kernels/gather.cl gather16).
inline float16 gather16_peak(__global const float* p, uint16 i) {
  return (float16)(p[i.s0], p[i.s1], p[i.s2], p[i.s3], p[i.s4], p[i.s5], p[i.s6], p[i.s7], p[i.s8], p[i.s9], p[i.sa],
                   p[i.sb], p[i.sc], p[i.sd], p[i.se], p[i.sf]);
}
__kernel void peak_gather(__global const float* t, uint mask, __global float16* out, int iters) {
  const uint16 lane = (uint16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  uint16 base = lane * 97u + (uint)get_global_id(0) * 31u;
  float16 a0 = (float16)(0.0f), a1 = a0, a2 = a0, a3 = a0;
  for (int k = 0; k < iters; k++) {
    uint16 o = base + (uint)k * 1031u;
    a0 += gather16_peak(t, o & mask);
    a1 += gather16_peak(t, (o + 211u) & mask);
    a2 += gather16_peak(t, (o + 433u) & mask);
    a3 += gather16_peak(t, (o + 659u) & mask);
  }
  out[get_global_id(0)] = (a0 + a1) + (a2 + a3);
}

// Row loads: 4 independent float16 vload16s per iteration at unaligned offsets of an
// L1-resident table (mask + 1 floats, a power of 2, and 16 more), the ceiling of the probe
// rays' record loads from their rows (kernels/probe_ray.cl RAY_WORD).
__kernel void peak_rows(__global const float* t, uint mask, __global float16* out, int iters) {
  uint base = (uint)get_global_id(0) * 31u;
  float16 a0 = (float16)(0.0f), a1 = a0, a2 = a0, a3 = a0;
  for (int k = 0; k < iters; k++) {
    uint o = base + (uint)k * 1031u;
    a0 += vload16(0, t + (o & mask));
    a1 += vload16(0, t + ((o + 211u) & mask));
    a2 += vload16(0, t + ((o + 433u) & mask));
    a3 += vload16(0, t + ((o + 659u) & mask));
  }
  out[get_global_id(0)] = (a0 + a1) + (a2 + a3);
}
