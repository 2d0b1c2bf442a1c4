// Propagation: ping-pong, every cell pulling from its 6 neighbours x 5 faces with exact solid angles,
// geometry-volume occlusion at the shared face, and the energy policy.
//
// Layout (src/propagate.rs Padded): padded SoA, plane k of (px*py*pz) floats, cell
// (x,y,z) at ((z+1)*py + (y+1))*px + (x+1), zero halo. One work-item computes 16
// consecutive x cells as float16 (pocl-limits.md §4: 8-12x faster than a cell per
// work-item on PoCL). Planes 0..11 = intensity SH (W/sr, channel-major), 12..14 = the
// source's rescale factor per channel (POLICY_RESCALE).

// Face-averaged geometry volume: for axis a, planes 4a..4a+3 at cell (x,y,z) hold the
// mean of the 4 GV cells at the corners of the cell's lower face normal to a.
__kernel void gv_faces(__global const float* gv, int nx, int ny, int nz, int px, int py,
                       uint pc, __global float* gvf) {
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  size_t pidx = ((size_t)(z + 1) * py + (y + 1)) * px + (x + 1);
  int gnx = nx + 1, gny = ny + 1;
#define GV(X, Y, Z, K) gv[(((size_t)(Z) * gny + (Y)) * gnx + (X)) * 4 + (K)]
  for (int k = 0; k < 4; k++) {
    if (y < ny && z < nz)
      gvf[(0 + k) * pc + pidx] =
          (((GV(x, y, z, k) + GV(x, y + 1, z, k)) + GV(x, y, z + 1, k)) + GV(x, y + 1, z + 1, k)) * 0.25f;
    if (x < nx && z < nz)
      gvf[(4 + k) * pc + pidx] =
          (((GV(x, y, z, k) + GV(x + 1, y, z, k)) + GV(x, y, z + 1, k)) + GV(x + 1, y, z + 1, k)) * 0.25f;
    if (x < nx && y < ny)
      gvf[(8 + k) * pc + pidx] =
          (((GV(x, y, z, k) + GV(x + 1, y, z, k)) + GV(x, y + 1, z, k)) + GV(x + 1, y + 1, z, k)) * 0.25f;
  }
#undef GV
}

// Rescale factors of the injected grid: per channel in planes 12..14 (the notes'
// transport), or of the channel sum in plane 12 (directional transport).
__kernel void rescale_init(__global float* g, int nx, int px, int py, uint pc) {
  int gx = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  size_t c = ((size_t)(z + 1) * py + (y + 1)) * px + (gx * 16 + 1);
  for (int ch = 0; ch < 3; ch++) {
    float16 rr = rescale16(vload16(0, g + (4 * ch) * pc + c), vload16(0, g + (4 * ch + 1) * pc + c),
                           vload16(0, g + (4 * ch + 2) * pc + c), vload16(0, g + (4 * ch + 3) * pc + c), FACE_EVAL);
    vstore16(rr, 0, g + (12 + ch) * pc + c);
  }
}
__kernel void rescale_init_dir(__global float* g, int nx, int px, int py, uint pc) {
  int gx = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  size_t c = ((size_t)(z + 1) * py + (y + 1)) * px + (gx * 16 + 1);
  float16 v[4];
  for (int k = 0; k < 4; k++)
    v[k] = (vload16(0, g + k * pc + c) + vload16(0, g + (4 + k) * pc + c)) + vload16(0, g + (8 + k) * pc + c);
  vstore16(rescale16(v[0], v[1], v[2], v[3], FACE_EVAL_DIR), 0, g + 12 * pc + c);
}

// One step; `feval`/`frepr` are the transport's evaluation and reprojection tables and
// `dir` selects the directional transport, whose face fluxes follow the angular
// distribution of the channel sum: channel ch gets fl_sum * c0_ch / c0_sum (literal
// arguments at both call sites, so the unrolled loop folds them).
inline void propagate_body(__global const float* src, __global float* dst, __global float* acc,
                           __global const float* gvf, int nx, int px, int py, uint pc,
                           int occlude, int policy, __global float* stats, uint stat_off,
                           __constant float4* feval, __constant float4* frepr, const int dir) {
  int gx = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  int x = gx * 16;
  size_t c = ((size_t)(z + 1) * py + (y + 1)) * px + (x + 1);
  float16 a[12];
  for (int k = 0; k < 12; k++) a[k] = (float16)(0.0f);
#pragma unroll
  for (int d = 0; d < 6; d++) {
    int4 ax = AXES[d];
    // The source sits at dst - d.
    size_t q = c - (ptrdiff_t)(ax.x + ax.y * px + ax.z * px * py);
    float16 s[12];
    for (int k = 0; k < 12; k++) s[k] = vload16(0, src + k * pc + q);
    float16 r[3];
    for (int ch = 0; ch < (dir ? 1 : 3); ch++)
      r[ch] = policy == POLICY_RESCALE ? vload16(0, src + (12 + ch) * pc + q) : (float16)(1.0f);
    // Directional: the channel sum and each channel's share of its flux.
    float16 sy[4], frac[3];
    if (dir) {
      for (int k = 0; k < 4; k++) sy[k] = (s[k] + s[4 + k]) + s[8 + k];
      // A quotient per channel, not a reciprocal: 1/c0_sum overflows for tiny (decayed)
      // light, while c0_ch / c0_sum stays in [0, 1] whenever the channels are >= 0.
      for (int ch = 0; ch < 3; ch++) frac[ch] = select((float16)(0.0f), s[4 * ch] / sy[0], sy[0] != 0.0f);
    }
    float16 g[4];
    if (occlude) {
      // Shared face: the lower face of dst for +d, the lower face of dst+|d| for -d.
      int axis = d >> 1;
      int neg = d & 1;
      size_t f = c + (neg ? (size_t)(axis == 0 ? 1 : axis == 1 ? px : px * py) : 0);
      for (int k = 0; k < 4; k++) g[k] = vload16(0, gvf + (4 * axis + k) * pc + f);
    }
#pragma unroll
    for (int fi = 0; fi < 5; fi++) {
      int idx = d * 5 + fi;
      float4 e = feval[idx], rp = frepr[idx];
      float w = FACE_WEIGHT[idx];
      float16 trans = (float16)(1.0f);
      if (occlude) {
        float4 eo = FACE_EVAL_OCC[idx];
        float16 b = g[0] * eo.x + g[1] * eo.y + g[2] * eo.z + g[3] * eo.w;
        trans = clamp((float16)(1.0f) - b, 0.0f, 1.0f);
      }
      float16 fy;
      if (dir) {
        float16 i = sy[0] * e.x + sy[1] * e.y + sy[2] * e.z + sy[3] * e.w;
        fy = policy == POLICY_SIGNED ? w * i : w * fmax(i, 0.0f);
        if (policy == POLICY_RESCALE) fy = fy * r[0];
        if (occlude) fy = fy * trans;
      }
      for (int ch = 0; ch < 3; ch++) {
        float16 fl;
        if (dir) {
          fl = fy * frac[ch];
        } else {
          float16 i = s[4 * ch] * e.x + s[4 * ch + 1] * e.y + s[4 * ch + 2] * e.z + s[4 * ch + 3] * e.w;
          fl = policy == POLICY_SIGNED ? w * i : w * fmax(i, 0.0f);
          if (policy == POLICY_RESCALE) fl = fl * r[ch];
          if (occlude) fl = fl * trans;
        }
        a[4 * ch + 0] += fl * rp.x;
        a[4 * ch + 1] += fl * rp.y;
        a[4 * ch + 2] += fl * rp.z;
        a[4 * ch + 3] += fl * rp.w;
      }
    }
  }
  // Lanes past the grid's last cell stay zero (they are the +x halo of the next step).
  int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  int16 live = lane < (int16)(nx - x);
  float part[3];
  for (int ch = 0; ch < 3; ch++) {
    for (int k = 0; k < 4; k++) a[4 * ch + k] = select((float16)(0.0f), a[4 * ch + k], live);
    if (!dir) vstore16(rescale16(a[4 * ch], a[4 * ch + 1], a[4 * ch + 2], a[4 * ch + 3], feval), 0, dst + (12 + ch) * pc + c);
    float16 fx = FLUX_FROM_C0 * a[4 * ch];
    float sum = 0.0f;
    for (int l = 0; l < 16; l++) sum += ((float*)&fx)[l];
    part[ch] = sum;
  }
  if (dir) {
    float16 v[4];
    for (int k = 0; k < 4; k++) v[k] = (a[k] + a[4 + k]) + a[8 + k];
    vstore16(rescale16(v[0], v[1], v[2], v[3], feval), 0, dst + 12 * pc + c);
  }
  for (int k = 0; k < 12; k++) {
    vstore16(a[k], 0, dst + k * pc + c);
    vstore16(vload16(0, acc + k * pc + c) + a[k], 0, acc + k * pc + c);
  }
  size_t wi = ((size_t)z * get_global_size(1) + y) * get_global_size(0) + gx;
  for (int ch = 0; ch < 3; ch++) stats[stat_off + wi * 3 + ch] = part[ch];
}

// The notes' transport: evaluation at the central direction, cosine-lobe reprojection
// towards the face normal (Transport::Corrected).
__kernel void propagate(__global const float* src, __global float* dst, __global float* acc,
                        __global const float* gvf, int nx, int px, int py, uint pc,
                        int occlude, int policy, __global float* stats, uint stat_off) {
  propagate_body(src, dst, acc, gvf, nx, px, py, pc, occlude, policy, stats, stat_off,
                 FACE_EVAL, FACE_REPR, 0);
}

// Directional transport (Transport::Directional): the channel sum's sharpened
// evaluation distributes every channel, reprojection along the central direction.
__kernel void propagate_dir(__global const float* src, __global float* dst, __global float* acc,
                            __global const float* gvf, int nx, int px, int py, uint pc,
                            int occlude, int policy, __global float* stats, uint stat_off) {
  propagate_body(src, dst, acc, gvf, nx, px, py, pc, occlude, policy, stats, stat_off,
                 FACE_EVAL_DIR, FACE_REPR_DIR, 1);
}

// Output: accumulated intensity / s^2 = radiance SH, cell-major (12 per cell); under
// POLICY_RESCALE each channel is limited to |c1| <= (sqrt(3)/2) c0 (non-negative
// irradiance for every normal; c0, the flux, unchanged).
__kernel void finalize(__global const float* acc, int nx, int ny, int px, int py, uint pc,
                       float cell, int limit, __global float* out) {
  int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
  size_t pidx = ((size_t)(z + 1) * py + (y + 1)) * px + (x + 1);
  size_t o = (((size_t)z * ny + y) * nx + x) * 12;
  float inv_s2 = 1.0f / (cell * cell);
  for (int ch = 0; ch < 3; ch++) {
    float v[4];
    for (int k = 0; k < 4; k++) v[k] = acc[(4 * ch + k) * pc + pidx] * inv_s2;
    if (limit) {
      float m = sqrt(v[1] * v[1] + v[2] * v[2] + v[3] * v[3]);
      float lim = IRRADIANCE_CONE * fmax(v[0], 0.0f);
      if (m > lim) {
        float sc = lim / m;
        v[1] = v[1] * sc;
        v[2] = v[2] * sc;
        v[3] = v[3] * sc;
      }
      v[0] = fmax(v[0], 0.0f);
    }
    for (int k = 0; k < 4; k++) out[o + 4 * ch + k] = v[k];
  }
}
