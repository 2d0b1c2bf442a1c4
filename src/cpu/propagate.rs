//! CPU twin of `kernels/propagate.cl` and `kernels/sh.cl`: the same padded SoA layout,
//! tables and operation order, one cell at a time instead of 16 lanes.

use crate::grid::GridSpec;
use crate::propagate::Padded;
pub use crate::propagate::Propagated;
use crate::sh::{face_tables, FaceTables, AXES, FLUX_FROM_C0, IRRADIANCE_CONE};
use rayon::prelude::*;
use std::sync::OnceLock;

const POLICY_SIGNED: i32 = 0;
const POLICY_RESCALE: i32 = 2;

fn tables() -> &'static FaceTables {
    static T: OnceLock<FaceTables> = OnceLock::new();
    T.get_or_init(face_tables)
}

/// The transport's (evaluation, reprojection) tables: `FACE_EVAL`/`FACE_REPR`, or the
/// directional `FACE_EVAL_DIR`/`FACE_REPR_DIR`.
fn transport(directional: bool) -> (&'static [[f32; 4]], &'static [[f32; 4]]) {
    let t = tables();
    if directional {
        (&t.eval_dir, &t.repr_dir)
    } else {
        (&t.eval, &t.repr)
    }
}

/// Mirrors one lane of `rescale16`: the factor in [0, 1] that makes a cell's clamped face fluxes
/// (evaluated with the transport's table) sum to its 2-band flux `2√π·c0`.
pub fn rescale(c0: f32, c1: f32, c2: f32, c3: f32, directional: bool) -> f32 {
    let t = tables();
    let (eval, _) = transport(directional);
    let mut p = 0f32;
    for f in 0..30 {
        let e = eval[f];
        let i = c0 * e[0] + c1 * e[1] + c2 * e[2] + c3 * e[3];
        p += t.weight[f] * i.max(0.0);
    }
    let s = FLUX_FROM_C0 * c0;
    // min/max rather than clamp: NaN (p = 0) must become 1, as OpenCL's fmin/fmax do.
    #[allow(clippy::manual_clamp)]
    let r = (s / p).min(1.0).max(0.0);
    if p > 0.0 {
        r
    } else {
        0.0
    }
}

/// Mirrors `gv_faces`: face-averaged geometry volume, 12 planes.
pub fn gv_faces(gv: &[f32], pad: &Padded) -> Vec<f32> {
    let (nx, ny, nz) = (pad.nx, pad.ny, pad.nz);
    let (gnx, gny) = (nx + 1, ny + 1);
    let g = |x: usize, y: usize, z: usize, k: usize| gv[((z * gny + y) * gnx + x) * 4 + k];
    let mut out = vec![0f32; pad.pc * 12];
    for z in 0..=nz {
        for y in 0..=ny {
            for x in 0..=nx {
                let p = pad.index(x, y, z);
                for k in 0..4 {
                    if y < ny && z < nz {
                        out[k * pad.pc + p] =
                            (((g(x, y, z, k) + g(x, y + 1, z, k)) + g(x, y, z + 1, k)) + g(x, y + 1, z + 1, k)) * 0.25;
                    }
                    if x < nx && z < nz {
                        out[(4 + k) * pad.pc + p] =
                            (((g(x, y, z, k) + g(x + 1, y, z, k)) + g(x, y, z + 1, k)) + g(x + 1, y, z + 1, k)) * 0.25;
                    }
                    if x < nx && y < ny {
                        out[(8 + k) * pad.pc + p] =
                            (((g(x, y, z, k) + g(x + 1, y, z, k)) + g(x, y + 1, z, k)) + g(x + 1, y + 1, z, k)) * 0.25;
                    }
                }
            }
        }
    }
    out
}

/// The channel sum `(c_r + c_g) + c_b` of 12 coefficients, in the kernels' order.
fn channel_sum(a: &[f32; 12]) -> [f32; 4] {
    std::array::from_fn(|k| (a[k] + a[4 + k]) + a[8 + k])
}

/// Mirrors `rescale_init` (`rescale_init_dir` when `directional`): the rescale factors
/// of the injected grid, per channel in planes 12..14, or of the channel sum in plane 12.
pub fn rescale_init(grid: &mut [f32], pad: &Padded, directional: bool) {
    let pc = pad.pc;
    for z in 0..pad.nz {
        for y in 0..pad.ny {
            for x in 0..pad.nx {
                let c = pad.index(x, y, z);
                let a: [f32; 12] = std::array::from_fn(|k| grid[k * pc + c]);
                for (plane, v) in rescale_sources(&a, directional) {
                    grid[plane * pc + c] = rescale(v[0], v[1], v[2], v[3], directional);
                }
            }
        }
    }
}

/// The (plane, SH) pairs whose rescale factors a cell stores: one (the channel sum, plane
/// 12; planes 13..14 unused) under the directional transport, one per channel otherwise.
fn rescale_sources(a: &[f32; 12], directional: bool) -> impl Iterator<Item = (usize, [f32; 4])> + '_ {
    let sum = directional.then(|| (12, channel_sum(a)));
    let per_channel = (0..3)
        .filter(move |_| !directional)
        .map(move |ch| (12 + ch, [a[4 * ch], a[4 * ch + 1], a[4 * ch + 2], a[4 * ch + 3]]));
    sum.into_iter().chain(per_channel)
}

/// Mirrors one lane of `propagate` (`propagate_dir` when `directional`): the new 12
/// coefficients of cell at plane offset `c`.
#[allow(clippy::too_many_arguments)]
fn propagate_cell(
    src: &[f32],
    gvf: &[f32],
    pad: &Padded,
    c: usize,
    occlude: bool,
    policy: i32,
    directional: bool,
) -> [f32; 12] {
    let t = tables();
    let (eval, repr) = transport(directional);
    let pc = pad.pc;
    let mut a = [0f32; 12];
    for (d, ax) in AXES.iter().enumerate() {
        let off = ax[0] as isize + ax[1] as isize * pad.px as isize + ax[2] as isize * (pad.px * pad.py) as isize;
        let q = (c as isize - off) as usize;
        let s: [f32; 12] = std::array::from_fn(|k| src[k * pc + q]);
        let nr = if directional { 1 } else { 3 };
        let r: [f32; 3] =
            std::array::from_fn(|ch| if policy == POLICY_RESCALE && ch < nr { src[(12 + ch) * pc + q] } else { 1.0 });
        // Directional: the channel sum and each channel's share of its flux (only computed
        // for that transport, as in the kernel).
        let (sy, frac) = if directional {
            let sy = channel_sum(&s);
            // A quotient per channel, not a reciprocal: 1/c0_sum overflows for tiny (decayed)
            // light, while c0_ch / c0_sum stays in [0, 1] whenever the channels are ≥ 0.
            let frac: [f32; 3] = std::array::from_fn(|ch| if sy[0] != 0.0 { s[4 * ch] / sy[0] } else { 0.0 });
            (sy, frac)
        } else {
            ([0.0; 4], [0.0; 3])
        };
        let mut g = [0f32; 4];
        if occlude {
            let axis = d >> 1;
            let step = [1, pad.px, pad.px * pad.py][axis];
            let f = c + if d & 1 == 1 { step } else { 0 };
            g = std::array::from_fn(|k| gvf[(4 * axis + k) * pc + f]);
        }
        for fi in 0..5 {
            let idx = d * 5 + fi;
            let (e, rp, w) = (eval[idx], repr[idx], t.weight[idx]);
            let mut trans = 1.0f32;
            if occlude {
                let eo = t.eval_occ[idx];
                let b = g[0] * eo[0] + g[1] * eo[1] + g[2] * eo[2] + g[3] * eo[3];
                trans = (1.0 - b).clamp(0.0, 1.0);
            }
            let clamped = |i: f32, r: f32| {
                let mut fl = if policy == POLICY_SIGNED { w * i } else { w * i.max(0.0) };
                if policy == POLICY_RESCALE {
                    fl *= r;
                }
                if occlude {
                    fl *= trans;
                }
                fl
            };
            let fy = if directional {
                clamped(sy[0] * e[0] + sy[1] * e[1] + sy[2] * e[2] + sy[3] * e[3], r[0])
            } else {
                0.0
            };
            for ch in 0..3 {
                let fl = if directional {
                    fy * frac[ch]
                } else {
                    clamped(
                        s[4 * ch] * e[0] + s[4 * ch + 1] * e[1] + s[4 * ch + 2] * e[2] + s[4 * ch + 3] * e[3],
                        r[ch],
                    )
                };
                for k in 0..4 {
                    a[4 * ch + k] += fl * rp[k];
                }
            }
        }
    }
    a
}

/// Mirrors one `propagate` launch: reads `src` (15 planes), writes `dst` (15 planes),
/// adds to `acc` (12 planes) and returns the flux partials (3 per work-item).
#[allow(clippy::too_many_arguments)]
pub fn propagate_step(
    src: &[f32],
    dst: &mut [f32],
    acc: &mut [f32],
    gvf: &[f32],
    pad: &Padded,
    occlude: bool,
    policy: i32,
    directional: bool,
) -> Vec<f32> {
    // Each row (y, z) of work-items is independent: compute rows in parallel, then scatter.
    let rows: Vec<(usize, usize, Vec<[f32; 12]>)> = (0..pad.ny * pad.nz)
        .into_par_iter()
        .map(|row| {
            let (y, z) = (row % pad.ny, row / pad.ny);
            let cells = (0..pad.nx)
                .map(|x| propagate_cell(src, gvf, pad, pad.index(x, y, z), occlude, policy, directional))
                .collect();
            (y, z, cells)
        })
        .collect();
    let pc = pad.pc;
    let mut stats = vec![0f32; pad.work_items() * 3];
    for (y, z, cells) in rows {
        for gx in 0..pad.nvx {
            let mut part = [0f32; 3];
            for l in 0..16 {
                let x = gx * 16 + l;
                let a = if x < pad.nx { cells[x] } else { [0.0; 12] };
                if x < pad.nx {
                    let c = pad.index(x, y, z);
                    for (plane, v) in rescale_sources(&a, directional) {
                        dst[plane * pc + c] = rescale(v[0], v[1], v[2], v[3], directional);
                    }
                    for k in 0..12 {
                        dst[k * pc + c] = a[k];
                        acc[k * pc + c] += a[k];
                    }
                }
                for ch in 0..3 {
                    part[ch] += FLUX_FROM_C0 * a[4 * ch];
                }
            }
            let wi = (z * pad.ny + y) * pad.nvx + gx;
            stats[wi * 3..wi * 3 + 3].copy_from_slice(&part);
        }
    }
    stats
}

/// Mirrors `finalize`: radiance SH (accumulated intensity / s²), 12 per cell, with the
/// band-1 limiter under the rescale policy.
pub fn finalize(acc: &[f32], spec: &GridSpec, pad: &Padded, limit: bool) -> Vec<f32> {
    let inv_s2 = 1.0 / (spec.cell_size * spec.cell_size);
    let mut out = vec![0f32; spec.cell_count() * 12];
    for z in 0..pad.nz {
        for y in 0..pad.ny {
            for x in 0..pad.nx {
                let p = pad.index(x, y, z);
                let o = spec.index(x, y, z) * 12;
                for ch in 0..3 {
                    let mut v: [f32; 4] = std::array::from_fn(|k| acc[(4 * ch + k) * pad.pc + p] * inv_s2);
                    if limit {
                        let m = (v[1] * v[1] + v[2] * v[2] + v[3] * v[3]).sqrt();
                        let lim = IRRADIANCE_CONE * v[0].max(0.0);
                        if m > lim {
                            let sc = lim / m;
                            v[1] *= sc;
                            v[2] *= sc;
                            v[3] *= sc;
                        }
                        v[0] = v[0].max(0.0);
                    }
                    out[o + 4 * ch..o + 4 * ch + 4].copy_from_slice(&v);
                }
            }
        }
    }
    out
}

/// The CPU twin of `ClPropagate::enqueue`: GV faces, `steps` steps, finalize.
pub fn run(spec: &GridSpec, inj: &super::inject::Injected, p: &crate::propagate::PropagateParams) -> Propagated {
    let pad = Padded::new(spec);
    let gvf = if p.occlusion { gv_faces(&inj.gv, &pad) } else { vec![0f32; pad.pc * 12] };
    let mut cur = inj.cur.clone();
    let dir = p.propagation == crate::propagate::Propagation::Directional;
    if p.policy == crate::propagate::EnergyPolicy::ClampRescale {
        rescale_init(&mut cur, &pad, dir);
    }
    let mut nxt = vec![0f32; pad.pc * 15];
    let mut acc = inj.acc.clone();
    let mut stats = inj.stats.clone();
    for step in 1..=p.steps {
        let occ = crate::propagate::occludes(step, p.occlusion, p.occlusion_first_step);
        stats.extend(propagate_step(&cur, &mut nxt, &mut acc, &gvf, &pad, occ, p.policy.id(), dir));
        std::mem::swap(&mut cur, &mut nxt);
    }
    let out = finalize(&acc, spec, &pad, p.output_limited());
    Propagated { last: cur, acc, out, stats }
}
