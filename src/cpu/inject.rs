//! CPU twin of `kernels/inject.cl`, bit-exact: the same private grids, texel ranges,
//! operation order and reduction order.

use crate::grid::GridSpec;
pub use crate::inject::Injected;
use crate::inject::{gv_cells, texels_per_grid, InjectCounts, INJECT_GRIDS, OCC_FLOATS};
use crate::propagate::Padded;
use crate::rsm::RsmTexels;
use crate::sh::{FLUX_FROM_C0, INV_PI, LOBE_C0, LOBE_C1, SQRT_3PI, SQRT_PI};
use rayon::prelude::*;

/// Mirrors `blocking_lobe`.
pub fn blocking_lobe(k: f32) -> (f32, f32) {
    if k <= 1.0 {
        (k * LOBE_C0, k * LOBE_C1)
    } else {
        (SQRT_PI * (1.0 - 0.5 / k), SQRT_3PI * (0.5 - 1.0 / (6.0 * k * k)))
    }
}

fn kahan_add(sum: &mut f32, comp: &mut f32, v: f32) {
    let y = v - *comp;
    let t = *sum + y;
    *comp = (t - *sum) - y;
    *sum = t;
}

/// One private grid's result.
struct Private {
    light: Vec<f32>,
    gv: Vec<f32>,
    occ: Vec<f32>,
    counters: [u32; 4],
    sums: [f32; 8],
}

/// Mirrors the `inject` kernel's work-item `g`.
/// Mirrors `inject`'s VPL spread: (light-grid offset, weight) of the cells a VPL at cell
/// coordinates `fc` (its `p + s/2·n`, inside the grid) with normal `n` adds to, in the
/// kernel's order. Along the normal's dominant axis the cell containing `fc`; along the
/// other two (`a < b`), linear between the nearest cell centres, indices clamped to the
/// grid; cells in the order (0,0), (1,0), (0,1), (1,1) of (a, b), zero weights skipped.
fn spread(fc: [f32; 3], n: [f32; 3], dims: [i32; 3]) -> impl Iterator<Item = (usize, f32)> {
    let an = n.map(f32::abs);
    let dom = if an[0] >= an[1] && an[0] >= an[2] {
        0
    } else if an[1] >= an[2] {
        1
    } else {
        2
    };
    let (ia, ib) = (if dom == 0 { 1 } else { 0 }, if dom == 2 { 1 } else { 2 });
    let stride = [1, dims[0] as usize, (dims[0] * dims[1]) as usize];
    let (ua, ub) = (fc[ia] - 0.5, fc[ib] - 0.5);
    let (fa, fb) = (ua.floor(), ub.floor());
    let (ta, tb) = (ua - fa, ub - fb);
    let (ba, bb) = (fa as i32, fb as i32);
    let od = fc[dom] as i32 as usize * stride[dom];
    let oa = [ba, ba + 1].map(|i| i.clamp(0, dims[ia] - 1) as usize * stride[ia]);
    let ob = [bb, bb + 1].map(|i| i.clamp(0, dims[ib] - 1) as usize * stride[ib]);
    let (wa, wb) = ([1.0 - ta, ta], [1.0 - tb, tb]);
    (0..4).map(move |k| ((od + oa[k & 1] + ob[k >> 1]) * 12, wa[k & 1] * wb[k >> 1])).filter(|&(_, w)| w != 0.0)
}

/// Mirrors `occluder`: one surfel's [`OCC_FLOATS`] occluder values at cell coordinates
/// `fo` (inside the grid) with `k = A/s²` and normal `nf`: `k·n nᵀ` (xx yy zz xy xz yz),
/// then `k·h·n`, `h` the signed distance of `fo` from its cell centre along `n` (cells).
fn occluder(fo: [f32; 3], k: f32, nf: [f32; 4]) -> [f32; OCC_FLOATS] {
    let c = fo.map(|f| f as i32 as f32 + 0.5);
    let h = (fo[0] - c[0]) * nf[0] + (fo[1] - c[1]) * nf[1] + (fo[2] - c[2]) * nf[2];
    let kh = k * h;
    [
        k * (nf[0] * nf[0]),
        k * (nf[1] * nf[1]),
        k * (nf[2] * nf[2]),
        k * (nf[0] * nf[1]),
        k * (nf[0] * nf[2]),
        k * (nf[1] * nf[2]),
        kh * nf[0],
        kh * nf[1],
        kh * nf[2],
    ]
}

/// Where one contribution of a texel goes ([`texel`]).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Sink {
    /// Geometry volume, float index.
    Gv,
    /// Opacity tensors, float index.
    Occ,
    /// Light grid, float index.
    Light,
    /// Flux sums: 0..3 RSM flux, 3..6 injected flux.
    Sum,
}

/// Mirrors the per-texel body the two injection kernels share (`inject`, `inject_atomic`):
/// calls `add(sink, index, value)` for every contribution of texel `t` in the kernels'
/// order, and counts VPLs, VPLs outside and surfels outside the GV into `counters[0..3]`.
fn texel(
    rsm: &RsmTexels,
    spec: &GridSpec,
    voff: f32,
    t: usize,
    counters: &mut [u32; 4],
    mut add: impl FnMut(Sink, usize, f32),
) {
    let [nx, ny, nz] = spec.dims.map(|d| d as i32);
    let (ox, oy, oz) = (spec.origin.x, spec.origin.y, spec.origin.z);
    let cell = spec.cell_size;
    let inv_cell = 1.0 / cell;
    let inv_s2 = 1.0 / (cell * cell);
    let half = voff * cell;
    let nf = rsm.nrm_flag[t];
    if nf[3] < 0.0 {
        return;
    }
    let pa = rsm.pos_area[t];
    // Range tests in float before converting; inside the range truncation is floor.
    let fgx = (pa[0] - ox) * inv_cell + 0.5;
    let fgy = (pa[1] - oy) * inv_cell + 0.5;
    let fgz = (pa[2] - oz) * inv_cell + 0.5;
    let gv_in = fgx >= 0.0 && fgy >= 0.0 && fgz >= 0.0;
    if gv_in && fgx < (nx + 1) as f32 && fgy < (ny + 1) as f32 && fgz < (nz + 1) as f32 {
        let (gx, gy, gz) = (fgx as i32, fgy as i32, fgz as i32);
        let (b0, b1) = blocking_lobe(pa[3] * inv_s2);
        let o = (((gz * (ny + 1) + gy) * (nx + 1) + gx) * 4) as usize;
        for (j, v) in [b0, -b1 * nf[1], b1 * nf[2], -b1 * nf[0]].into_iter().enumerate() {
            add(Sink::Gv, o + j, v);
        }
    } else {
        counters[2] += 1;
    }
    let (fox, foy, foz) = ((pa[0] - ox) * inv_cell, (pa[1] - oy) * inv_cell, (pa[2] - oz) * inv_cell);
    if fox >= 0.0 && foy >= 0.0 && foz >= 0.0 && fox < nx as f32 && foy < ny as f32 && foz < nz as f32 {
        let o = ((foz as i32 * ny + foy as i32) * nx + fox as i32) as usize * OCC_FLOATS;
        for (j, v) in occluder([fox, foy, foz], pa[3] * inv_s2, nf).into_iter().enumerate() {
            add(Sink::Occ, o + j, v);
        }
    }
    if nf[3] <= 0.0 {
        return;
    }
    let f = rsm.flux[t];
    counters[0] += 1;
    for ch in 0..3 {
        add(Sink::Sum, ch, f[ch]);
    }
    let fcx = (pa[0] + nf[0] * half - ox) * inv_cell;
    let fcy = (pa[1] + nf[1] * half - oy) * inv_cell;
    let fcz = (pa[2] + nf[2] * half - oz) * inv_cell;
    let inside = fcx >= 0.0 && fcy >= 0.0 && fcz >= 0.0 && fcx < nx as f32 && fcy < ny as f32 && fcz < nz as f32;
    if !inside {
        counters[1] += 1;
        return;
    }
    for ch in 0..3 {
        add(Sink::Sum, 3 + ch, f[ch]);
    }
    let l = [LOBE_C0, -LOBE_C1 * nf[1], LOBE_C1 * nf[2], -LOBE_C1 * nf[0]];
    for (o, w) in spread([fcx, fcy, fcz], [nf[0], nf[1], nf[2]], [nx, ny, nz]) {
        for ch in 0..3 {
            let a = (f[ch] * INV_PI) * w;
            for k in 0..4 {
                add(Sink::Light, o + 4 * ch + k, a * l[k]);
            }
        }
    }
}

/// Mirrors the `inject` kernel's work-item `g`: [`texel`] over its texel range, with plain
/// float `+=` into its private grids and Kahan sums of the flux.
fn inject_one(rsm: &RsmTexels, spec: &GridSpec, voff: f32, g: usize) -> Private {
    let mut p = Private {
        light: vec![0.0; spec.cell_count() * 12],
        gv: vec![0.0; gv_cells(spec) * 4],
        occ: vec![0.0; spec.cell_count() * OCC_FLOATS],
        counters: [0; 4],
        sums: [0.0; 8],
    };
    let (mut s, mut c) = ([0f32; 6], [0f32; 6]);
    let ntex = rsm.nrm_flag.len();
    let per = texels_per_grid(ntex);
    let end = ntex.min((g + 1) * per);
    let mut counters = [0u32; 4];
    for t in (g * per).min(end)..end {
        texel(rsm, spec, voff, t, &mut counters, |sink, i, v| match sink {
            Sink::Gv => p.gv[i] += v,
            Sink::Occ => p.occ[i] += v,
            Sink::Light => p.light[i] += v,
            Sink::Sum => kahan_add(&mut s[i], &mut c[i], v),
        });
    }
    p.counters = counters;
    p.sums[..6].copy_from_slice(&s);
    p
}

/// Mirrors the light-grid layout of `reduce_light` and `resolve_light`: coefficient
/// `value(cell, k)` of every cell into planes 0..11 of `cur` and `acc` (planes 12..14 of
/// `cur` zero: propagation's `rescale_init` fills them), and each 16-cell work-item's flux
/// partial `Σ FLUX_FROM_C0·c0` in lane order. Returns `(cur, acc, stats)`.
fn padded_light(spec: &GridSpec, pad: &Padded, value: impl Fn(usize, usize) -> f32) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut cur = vec![0f32; pad.pc * 15];
    let mut acc = vec![0f32; pad.pc * 12];
    let mut stats = vec![0f32; pad.work_items() * 3];
    for z in 0..pad.nz {
        for y in 0..pad.ny {
            for gx in 0..pad.nvx {
                let mut part = [0f32; 3];
                for lane in 0..16 {
                    let x = gx * 16 + lane;
                    if x >= pad.nx {
                        break;
                    }
                    let (cell, pidx) = (spec.index(x, y, z), pad.index(x, y, z));
                    let mut v = [0f32; 12];
                    for (k, vk) in v.iter_mut().enumerate() {
                        *vk = value(cell, k);
                        cur[k * pad.pc + pidx] = *vk;
                        acc[k * pad.pc + pidx] = *vk;
                    }
                    for ch in 0..3 {
                        part[ch] += FLUX_FROM_C0 * v[4 * ch];
                    }
                }
                let wi = (z * pad.ny + y) * pad.nvx + gx;
                stats[wi * 3..wi * 3 + 3].copy_from_slice(&part);
            }
        }
    }
    (cur, acc, stats)
}

/// Mirrors `reduce_private`: element `j` of the `n`-float grids `field` picks, summed over
/// the private grids in order.
fn reduce_private(grids: &[Private], n: usize, field: impl Fn(&Private) -> &[f32]) -> Vec<f32> {
    (0..n)
        .map(|j| {
            let mut sum = 0f32;
            for g in grids {
                sum += field(g)[j];
            }
            sum
        })
        .collect()
}

/// Runs the inject + reduce kernels' twins, VPLs `voff` cells along their normals
/// ([`crate::inject::vpl_offset`]).
pub fn inject(rsm: &RsmTexels, spec: &GridSpec, pad: &Padded, voff: f32) -> Injected {
    let grids: Vec<Private> = (0..INJECT_GRIDS).into_par_iter().map(|g| inject_one(rsm, spec, voff, g)).collect();
    // reduce_light: the private grids summed in grid order.
    let (cur, acc, stats) = padded_light(spec, pad, |cell, k| {
        let mut sum = 0f32;
        for g in &grids {
            sum += g.light[cell * 12 + k];
        }
        sum
    });
    let gv = reduce_private(&grids, gv_cells(spec) * 4, |g| &g.gv);
    let occ = reduce_private(&grids, spec.cell_count() * OCC_FLOATS, |g| &g.occ);
    let mut counts = InjectCounts::default();
    for g in &grids {
        counts.counters.extend_from_slice(&g.counters);
        counts.sums.extend_from_slice(&g.sums);
    }
    Injected { cur, acc, gv, occ, stats, counts }
}

/// Mirrors `v·scale` rounded to the nearest integer, ties to even (`convert_long_rte`).
fn fixed(v: f32, scale: f32) -> i64 {
    (v * scale).round_ties_even() as i64
}

/// Mirrors the atomic injection (`inject_bounds`, `inject_scale`, `inject_atomic`, then
/// `resolve_light`, `resolve_fixed`, `resolve_sums`): the same contributions, as int64
/// fixed point at the same per-frame scales, summed in texel order — integer sums, so the
/// order is irrelevant and the result the kernels' bit for bit.
pub fn inject_atomic(rsm: &RsmTexels, spec: &GridSpec, pad: &Padded, voff: f32) -> Injected {
    use crate::inject::fixed_scale;
    let inv_s2 = 1.0 / (spec.cell_size * spec.cell_size);
    let ntex = rsm.nrm_flag.len();
    // inject_bounds + inject_scale: one scan instead of BOUND_PARTS strided ones (a max is
    // order-independent).
    let (mut mf, mut mk) = (0f32, 0f32);
    for t in 0..ntex {
        let nf = rsm.nrm_flag[t];
        if nf[3] < 0.0 {
            continue;
        }
        mk = mk.max(rsm.pos_area[t][3] * inv_s2);
        if nf[3] > 0.0 {
            let f = rsm.flux[t];
            mf = mf.max(f[0].abs().max(f[1].abs().max(f[2].abs())));
        }
    }
    let n = ntex as f32;
    let mut counters = [0u32; 4];
    if !(n * mf).is_finite() || !(n * mk).is_finite() {
        counters[3] = 1;
    }
    let (sl, sg, so) = (fixed_scale(n, mf), fixed_scale(n, 2.0), fixed_scale(n, mk));
    let mut light = vec![0i64; spec.cell_count() * 12];
    let mut gv = vec![0i64; gv_cells(spec) * 4];
    let mut occ = vec![0i64; spec.cell_count() * OCC_FLOATS];
    let mut sums = [0i64; 6];
    let add = |acc: &mut i64, v: f32, scale: f32, ovf: &mut u32| {
        let (s, o) = acc.overflowing_add(fixed(v, scale));
        *acc = s;
        if o {
            *ovf = 1;
        }
    };
    let mut ovf = 0u32;
    for t in 0..ntex {
        texel(rsm, spec, voff, t, &mut counters, |sink, i, v| match sink {
            Sink::Gv => add(&mut gv[i], v, sg, &mut ovf),
            Sink::Occ => add(&mut occ[i], v, so, &mut ovf),
            Sink::Light => add(&mut light[i], v, sl, &mut ovf),
            Sink::Sum => add(&mut sums[i], v, sl, &mut ovf),
        });
    }
    counters[3] |= ovf;
    // resolve_light / resolve_fixed / resolve_sums.
    let as_f = |q: i64, scale: f32| (q as f32) * (1.0 / scale);
    let (cur, acc, stats) = padded_light(spec, pad, |cell, k| as_f(light[cell * 12 + k], sl));
    let mut counts = InjectCounts { counters: vec![0; INJECT_GRIDS * 4], sums: vec![0.0; INJECT_GRIDS * 8] };
    counts.counters[..4].copy_from_slice(&counters);
    for k in 0..6 {
        counts.sums[k] = as_f(sums[k], sl);
    }
    Injected {
        cur,
        acc,
        gv: gv.iter().map(|&q| as_f(q, sg)).collect(),
        occ: occ.iter().map(|&q| as_f(q, so)).collect(),
        stats,
        counts,
    }
}
