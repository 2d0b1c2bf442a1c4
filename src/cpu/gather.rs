//! CPU twin of `kernels/gather.cl`, bit-exact: the same records, direction table, march
//! and operation order, one rayon task per cell.

use crate::gather::{Level, RecordLayout, DIRECTION_FLOATS, MARCH_WORDS, RECORD_FLOATS};
use crate::grid::GridSpec;
use crate::propagate::Padded;
use crate::sh::{GATHER_MIN_T, IRRADIANCE_CONE, OCC_FLOATS, SH_C0, TWO_OVER_SQRT_PI};
use rayon::prelude::*;

/// Mirrors `gather_prep`: the per-cell records ([`RECORD_FLOATS`] floats: emission `a`,
/// `b` per channel in radiance units, unit direction `d`, opacity tensor, plane offset and
/// normal ([`plane`]), 1 where that plane is the scene triangles' (static), else 0) from the
/// injected grid `cur` (padded planes 0..11) and the occluders `occ` ([`OCC_FLOATS`] per
/// cell), with the scene triangles' `scene_occ` weighted by `sow`
/// ([`crate::voxel::scene_occluder_weight`]).
pub fn prep(
    spec: &GridSpec,
    cur: &[f32],
    occ: &[f32],
    scene_occ: Option<&[f32]>,
    occlusion: bool,
    planar: f32,
    sow: f32,
) -> Vec<f32> {
    let sog = crate::voxel::SCENE_OCCLUDER_COVERAGE_GAIN;
    let pad = Padded::new(spec);
    let [nx, ny, _] = spec.dims.map(|d| d as usize);
    let inv_s2 = 1.0 / (spec.cell_size * spec.cell_size);
    let mut rec = vec![0f32; spec.cell_count() * RECORD_FLOATS];
    rec.par_chunks_mut(RECORD_FLOATS).enumerate().for_each(|(i, r)| {
        let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
        let pidx = pad.index(x, y, z);
        let c: [f32; 12] = std::array::from_fn(|k| cur[k * pad.pc + pidx]);
        let (mut dx, mut dy, mut dz) = (-(c[3] + c[7] + c[11]), -(c[1] + c[5] + c[9]), c[2] + c[6] + c[10]);
        let dl = (dx * dx + dy * dy + dz * dz).sqrt();
        if dl > 0.0 {
            dx /= dl;
            dy /= dl;
            dz /= dl;
        }
        for ch in 0..3 {
            let (c0, c1, c2, c3) = (c[4 * ch], c[4 * ch + 1], c[4 * ch + 2], c[4 * ch + 3]);
            let (mut a, mut b) = (0f32, 0f32);
            if c0 > 0.0 {
                let len = (c1 * c1 + c2 * c2 + c3 * c3).sqrt();
                let beta = if dl > 0.0 { (len / c0 * IRRADIANCE_CONE).min(1.0) } else { 0.0 };
                a = c0 * (1.0 - beta) * SH_C0 * inv_s2;
                b = c0 * beta * TWO_OVER_SQRT_PI * inv_s2;
            }
            r[ch] = a;
            r[3 + ch] = b;
        }
        r[6..9].copy_from_slice(&[dx, dy, dz]);
        let orsm = &occ[i * OCC_FLOATS..(i + 1) * OCC_FLOATS];
        let sc = scene_occ.map(|so| &so[i * OCC_FLOATS..(i + 1) * OCC_FLOATS]);
        let o: [f32; OCC_FLOATS] = match sc {
            Some(sc) => {
                let trs = sc[0] + sc[1] + sc[2];
                let ks =
                    if trs > 0.0 { sow * (1.0 - sog * ((orsm[0] + orsm[1] + orsm[2]) / trs)).max(0.0) } else { 0.0 };
                std::array::from_fn(|j| orsm[j] + ks * sc[j])
            }
            None => std::array::from_fn(|j| orsm[j]),
        };
        if occlusion {
            r[9..15].copy_from_slice(&o[..6]);
        } else {
            r[9..15].fill(0.0);
        }
        r[15..].fill(0.0);
        if occlusion {
            // The scene triangles' plane where they give one (static geometry: a moving
            // light's re-sampled surfels then move only the coverage), else the occluders'.
            let scene = sc.and_then(|sc| plane(sc, planar));
            // One fit of the occluders' principal plane: their plane where it is planar, and
            // the hide test below.
            let fit = crate::voxel::principal_plane(&o);
            let own = fit.filter(|p| planar <= 1.0 && p.2 >= planar * p.3).map(|p| (p.0, p.1));
            if let Some((h, n)) = scene.or(own) {
                r[15] = h;
                r[16..19].copy_from_slice(&n);
            }
            // Static (the scene triangles'): the pyramid fits planes from these alone.
            if scene.is_some() {
                r[19] = 1.0;
            }
            // A volume whose lobe emits away from its centre's side of its principal plane:
            // the probe at its centre cannot see the lobe (the march's hide flag).
            if r[16] == 0.0 && r[17] == 0.0 && r[18] == 0.0 {
                if let Some((h, n, _, _)) = fit.filter(|p| p.2 >= 0.0 * p.3) {
                    let dn = dx * n[0] + dy * n[1] + dz * n[2];
                    if (dn > 0.0 && h > 0.0) || (dn < 0.0 && h < 0.0) {
                        r[15] = 1.0;
                    }
                }
            }
        }
    });
    rec
}

/// One cascade's gather input: its injected grid `cur` (padded planes 0..11), its RSM
/// occluders ([`OCC_FLOATS`] per cell) and, where used, the scene triangles' occluders
/// ([`crate::voxel::occluders`]).
pub type Input<'a> = (&'a [f32], &'a [f32], Option<&'a [f32]>);

/// Mirrors `PLANE_SLACK`: how far (level-0 cells) a plane crossing may lie outside its cell
/// and still count (a wall on a cell face counts in both cells, not by rounding in neither).
const PLANE_SLACK: f32 = 1e-3;

pub use crate::voxel::plane;

/// Mirrors `gather_down`: the records of the coarser level `coarse` from those of `fine`
/// (its next finer level, or the next finer cascade, whose footprint starts at coarse cell
/// `corner`: [`RecordLayout::down_steps`]), in place in the record buffer `rec`, over
/// the `ceil(fine.dims / 2)` coarse cells from coarse cell `corner`. Emission sums the 8
/// children (fewer at the grid's far edges) and divides by 4 (radiance of a cell whose face
/// is 4 children's faces); the lobe direction is the children's b-weighted mean, its length
/// ρ ∈ [0, 1] keeps `ρ·b` as the lobe and moves `(1−ρ)·b/4` into the isotropic part (band 0
/// kept); the opacity tensor sums and divides by 4 (projected area over the coarse face).
/// The coarse cell has no plane, except
/// - with `fit > 0` (a pyramid level, [`crate::config::PYRAMID_PLANE_COS`]) where every
///   child with a static plane (record float 19: the scene triangles', set by [`prep`]) has
///   a normal `n` with `|n·N| ≥ fit` against the first one's `N` (at least one child): then
///   it gets `N` (static in turn) and the mean of those children's offsets, each moved
///   into the coarse cell (`(±h + (child centre − coarse centre)·N) / 2`, coarse cells),
///   and as its opacity tensor `c²·N Nᵀ`, `c` the share of its face the children cover
///   along `N` (each `min(1, √(NᵀMN))`, summed, / 4);
/// - with `keep > 0` (the finest cascade's footprint,
///   [`crate::config::CASCADE_FOOTPRINT_PLANE_COS`]) where its own record (the coarser
///   cascade's own, still in `rec`) has one and every child with a plane has a normal `n`
///   with `|n·N| ≥ keep` against it (at least one child): then it keeps its own plane.
pub fn down(fine: &Level, coarse: &Level, corner: [i32; 3], keep: f32, fit: f32, rec: &mut [f32]) {
    let (fd, cd) = (fine.dims, coarse.dims);
    let rd = fd.map(|d| (d + 1) / 2);
    let (fine_all, coarse_all) = rec.split_at_mut(coarse.off * RECORD_FLOATS);
    let fine = &fine_all[fine.off * RECORD_FLOATS..];
    let n = (cd[0] * cd[1] * cd[2]) as usize;
    // Every coarse cell of the level, those outside the region left as they are.
    coarse_all[..n * RECORD_FLOATS].par_chunks_mut(RECORD_FLOATS).enumerate().for_each(|(i, r)| {
        let (cx, cy, cz) = ((i as i32) % cd[0], (i as i32 / cd[0]) % cd[1], i as i32 / (cd[0] * cd[1]));
        let (x, y, z) = (cx - corner[0], cy - corner[1], cz - corner[2]);
        if x < 0 || y < 0 || z < 0 || x >= rd[0] || y >= rd[1] || z >= rd[2] {
            return;
        }
        // Child k's record (k = x + 2y + 4z), none past the grid's far edges.
        let child = |k: i32| -> Option<&[f32]> {
            let (fx, fy, fz) = (2 * x + (k & 1), 2 * y + ((k >> 1) & 1), 2 * z + (k >> 2));
            let inside = fx < fd[0] && fy < fd[1] && fz < fd[2];
            inside.then(|| &fine[(((fz * fd[1] + fy) * fd[0] + fx) as usize) * RECORD_FLOATS..])
        };
        let mut s = [0f32; 15];
        let (mut wx, mut wy, mut wz) = (0f32, 0f32, 0f32);
        // The coarser cell's own plane, and whether the children's planes agree with it.
        let own = [r[15], r[16], r[17], r[18]];
        let (mut any, mut agree) = (false, keep > 0.0 && (own[1] != 0.0 || own[2] != 0.0 || own[3] != 0.0));
        // With `fit`: the first static planar child's normal, whether the other static ones
        // agree with it, and the sum of their offsets in coarse cells.
        let (mut nfit, mut fits, mut fnrm, mut fh) = (0u32, fit > 0.0, [0f32; 3], 0f32);
        for (k, c) in (0..8).filter_map(|k| child(k).map(|c| (k, c))) {
            for j in 0..6 {
                s[j] += c[j];
            }
            for j in 9..15 {
                s[j] += c[j];
            }
            let b = c[3] + c[4] + c[5];
            wx += b * c[6];
            wy += b * c[7];
            wz += b * c[8];
            if c[16] != 0.0 || c[17] != 0.0 || c[18] != 0.0 {
                any = true;
                if (c[16] * own[1] + c[17] * own[2] + c[18] * own[3]).abs() < keep {
                    agree = false;
                }
            }
            if c[19] != 0.0 {
                if nfit == 0 {
                    fnrm = [c[16], c[17], c[18]];
                }
                let cn = c[16] * fnrm[0] + c[17] * fnrm[1] + c[18] * fnrm[2];
                if cn.abs() < fit {
                    fits = false;
                }
                let dn = ((k & 1) as f32 - 0.5) * fnrm[0]
                    + (((k >> 1) & 1) as f32 - 0.5) * fnrm[1]
                    + ((k >> 2) as f32 - 0.5) * fnrm[2];
                fh += 0.5 * ((if cn >= 0.0 { c[15] } else { -c[15] }) + dn);
                nfit += 1;
            }
        }
        let bsum = s[3] + s[4] + s[5];
        let wl = (wx * wx + wy * wy + wz * wz).sqrt();
        let mut rho = 0f32;
        if bsum > 0.0 && wl > 0.0 {
            rho = (wl / bsum).min(1.0);
            r[6] = wx / wl;
            r[7] = wy / wl;
            r[8] = wz / wl;
        } else {
            r[6] = 0.0;
            r[7] = 0.0;
            r[8] = 0.0;
        }
        for ch in 0..3 {
            r[ch] = (s[ch] + (1.0 - rho) * s[3 + ch] * 0.25) * 0.25;
            r[3 + ch] = rho * s[3 + ch] * 0.25;
        }
        for j in 9..15 {
            r[j] = s[j] * 0.25;
        }
        r[15..].fill(0.0);
        if nfit > 0 && fits {
            r[15] = fh / nfit as f32;
            r[16..19].copy_from_slice(&fnrm);
            r[19] = 1.0;
            // Its opacity: the share of its face the children cover along N, each child at
            // most all of its own face (a two-sided thin surface counts once), as c²·N Nᵀ.
            let [f0, f1, f2] = fnrm;
            let mut cov = 0f32;
            for c in (0..8).filter_map(child) {
                let q = f0 * f0 * c[9]
                    + f1 * f1 * c[10]
                    + f2 * f2 * c[11]
                    + 2.0 * (f0 * f1 * c[12] + f0 * f2 * c[13] + f1 * f2 * c[14]);
                cov += q.max(0.0).sqrt().min(1.0);
            }
            let c2 = (cov * 0.25) * (cov * 0.25);
            r[9..15].copy_from_slice(&[
                c2 * (f0 * f0),
                c2 * (f1 * f1),
                c2 * (f2 * f2),
                c2 * (f0 * f1),
                c2 * (f0 * f2),
                c2 * (f1 * f2),
            ]);
        }
        if any && agree {
            r[15..19].copy_from_slice(&own);
        }
    });
}

/// bf16 bits of a finite `x`, rounded to nearest even (`bf16_bits` in the kernel).
fn bf16_bits(x: f32) -> u32 {
    let u = x.to_bits();
    u.wrapping_add(0x7FFF + ((u >> 16) & 1)) >> 16
}

/// Mirrors `gather_pack`: the march's packed copy of records `rec` ([`prep`], [`down`]),
/// [`MARCH_WORDS`] per cell: the emission (floats 0..5) as f32 bits, the lobe direction and
/// the opacity tensor (floats 6..13) as bf16 pairs (the even float in the low half), float
/// 14 and the plane flag (bf16 1.0 in the high half where the normal is not zero), then the
/// plane offset and normal as f32 bits.
pub fn pack(rec: &[f32]) -> Vec<u32> {
    let mut m = vec![0u32; rec.len() / RECORD_FLOATS * MARCH_WORDS];
    m.par_chunks_mut(MARCH_WORDS).zip(rec.par_chunks(RECORD_FLOATS)).for_each(|(m, r)| {
        let planar = r[16] != 0.0 || r[17] != 0.0 || r[18] != 0.0;
        for k in 0..6 {
            m[k] = r[k].to_bits();
        }
        for k in 0..4 {
            m[6 + k] = bf16_bits(r[6 + 2 * k]) | (bf16_bits(r[7 + 2 * k]) << 16);
        }
        let flag = if planar {
            crate::sh::MARCH_PLANE_FLAG
        } else if r[15] != 0.0 {
            crate::sh::MARCH_HIDE_FLAG
        } else {
            0
        };
        m[10] = bf16_bits(r[14]) | (flag << 16);
        for k in 0..4 {
            m[11 + k] = r[15 + k].to_bits();
        }
    });
    m
}

/// Mirrors the `gather` kernel: radiance SH (12 per cell, W/m²/sr) of every cell of level
/// 0 of `levels` ([`crate::gather::RecordLayout::march`]) from the packed records `words`
/// ([`pack`] of [`prep`] and [`down`]) and the direction table `dirs`
/// ([`crate::gather::directions`]). A ray
/// marches level 0 cell by cell and moves to level `l + 1` where it crosses a boundary of
/// a level-`l+1` cell at a distance of at least `switch·2^l` cells, or leaves level `l`
/// where level `l + 1` extends further (a coarser cascade; up as many levels as it leaves
/// at once), so every region is counted
/// once, at one level. With `bands` 3 also band 2 (15 per cell, `[ch·5 + k − 4]`; empty
/// otherwise).
pub fn gather_records(levels: &[Level], words: &[u32], switch: f32, dirs: &[f32], bands: u32) -> (Vec<f32>, Vec<f32>) {
    let m = march_records(levels, words, switch, dirs, bands, FarField::default(), None);
    (m.out, m.out2)
}

/// How one cascade's march takes part in the merged far field
/// ([`crate::gather::GatherParams::merge`]; all off: the plain march of [`gather_records`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct FarField<'a> {
    /// Split every ray where it enters a cell at `ramp.0` level-0 cells or more: the light
    /// from there on (the far part) is summed with its own transmittance, restarted at 1,
    /// and added times the near part's transmittance at the end; light met at distance
    /// `t` goes to the far part with the weight `1 − clamp((switch − t)·ramp.1, 0, 1)`, to
    /// the near part with the rest.
    pub merged: bool,
    /// The ramp `(start, 1 / length)` ([`crate::gather::GatherParams::merge_ramp`]).
    pub ramp: (f32, f32),
    /// The next coarser cascade's far field at this cascade's cells and directions
    /// ([`far_in`], 3 floats per cell and direction, `[(cell·nd + d)·3 + ch]`): from the
    /// first cell a ray enters at `2·ramp.0` or more, the light it meets at `t` is weighted
    /// by `clamp((2·switch − t)·ramp.1/2, 0, 1)`, the ray stops where it enters a cell at
    /// `2·switch` or more (or earlier, dead or leaving the grid) and adds the far field
    /// times its far transmittance at `2·ramp.0`: what the coarser rays weighted the other way.
    pub input: Option<&'a [f32]>,
    /// Return this cascade's far part (for the next finer cascade), summed per cell into
    /// that cascade's direction slots ([`crate::gather::scatter_groups`]); rays dead before
    /// `switch` march on to sum it.
    pub output: Option<Scatter<'a>>,
}

/// Where a cascade's directions add their far part among the next finer cascade's `slots`
/// directions: direction `d` into slots `idx[off[d]..off[d + 1]]`
/// ([`crate::gather::scatter_groups`]).
#[derive(Clone, Copy, Debug)]
pub struct Scatter<'a> {
    /// CSR offsets, one per direction of this cascade and one past the last.
    pub off: &'a [u32],
    /// The slots (directions of the finer cascade).
    pub idx: &'a [u32],
    /// The finer cascade's direction count.
    pub slots: usize,
}

/// What [`march_records`] returns.
pub struct March {
    /// Radiance SH, 12 per cell.
    pub out: Vec<f32>,
    /// Band 2, 15 per cell (empty with 2 bands).
    pub out2: Vec<f32>,
    /// With [`FarField::output`]: the far part of every cell's rays summed into the finer
    /// cascade's direction slots, `[(cell·slots + slot)·3 + ch]` (W/m²/sr, the sum over the
    /// slot's group); empty otherwise.
    pub far: Vec<f32>,
    /// Cells visited by all marches (every visit reads one record): the gather's work, for
    /// `lpv bench`'s load model.
    pub visits: u64,
}

/// [`gather_records`] with the merged far field `ff`, the visit count and, with `rot`
/// ([`crate::gather::rotations`] of level 0's dims), each row segment's rotation of `dirs`
/// ([`crate::gather::rotated_direction`]).
pub fn march_records(
    levels: &[Level],
    words: &[u32],
    switch: f32,
    dirs: &[f32],
    bands: u32,
    ff: FarField,
    rot: Option<&[f32]>,
) -> March {
    let nlev = levels.len();
    let d0 = levels[0].dims;
    let cells = (d0[0] * d0[1] * d0[2]) as usize;
    let nd = dirs.len() / DIRECTION_FLOATS;
    let mut out = vec![0f32; cells * 12];
    let mut out2 = vec![0f32; if bands == 3 { cells * 15 } else { 0 }];
    let nslot = ff.output.map_or(0, |o| o.slots);
    let mut far = vec![0f32; cells * nslot * 3];
    // Empty chunks where a part is not computed: every cell gets a slice.
    let chunks2: Vec<&mut [f32]> =
        if bands == 3 { out2.chunks_mut(15).collect() } else { (0..cells).map(|_| <&mut [f32]>::default()).collect() };
    let chunksf: Vec<&mut [f32]> = if nslot > 0 {
        far.chunks_mut(nslot * 3).collect()
    } else {
        (0..cells).map(|_| <&mut [f32]>::default()).collect()
    };
    let visits = out
        .par_chunks_mut(12)
        .zip(chunks2.into_par_iter())
        .zip(chunksf.into_par_iter())
        .enumerate()
        .map(|(i, ((o, o2), fo))| {
            let cell0 = [(i as i32) % d0[0], (i as i32 / d0[0]) % d0[1], i as i32 / (d0[0] * d0[1])];
            let origin = cell0.map(|c| c as f32 + 0.5);
            let mut acc = [0f32; 12];
            let mut acc2 = [0f32; 15];
            let mut visits = 0u64;
            let m = rot.map(|r| crate::gather::rotation_of(r, d0, cell0));
            for (di, dt) in dirs.chunks_exact(DIRECTION_FLOATS).enumerate() {
                let rotated = m.map(|m| crate::gather::rotated_direction(dt, m));
                let dd: &[f32] = rotated.as_ref().map_or(dt, |e| &e[..]);
                let (ux, uy, uz) = (dd[0], dd[1], dd[2]);
                // Per axis (x, y, z), as the kernel's scalars: step sign, 1/|u|, cell, distance
                // to the next boundary, distance between boundaries (level-0 cell units).
                let step = [ux, uy, uz].map(|v| if v > 0.0 { 1 } else { -1 });
                let inv = [ux, uy, uz].map(|v| 1.0 / v.abs().max(1e-12));
                let mut c = cell0;
                let mut tn = inv.map(|v| 0.5 * v);
                let mut dt = inv;
                let mut lvl = 0usize;
                let mut reach = switch;
                let mut t = 1f32;
                // Near part (l), far part (f, with ff.merged) and the near transmittance where
                // the far part starts (t1).
                let mut l = [0f32; 3];
                let mut f = [0f32; 3];
                let (mut farm, mut t1) = (false, 0f32);
                // In the coarser far field's ramp (ff.input), and the far transmittance there.
                let (mut instop, mut ts) = (false, 0f32);
                let mut first = true;
                let mut tin = 0f32;
                'ray: loop {
                    let dims = levels[lvl].dims;
                    let wo = (levels[lvl].off + ((c[2] * dims[1] + c[1]) * dims[0] + c[0]) as usize) * MARCH_WORDS;
                    let w = &words[wo..wo + MARCH_WORDS];
                    let r = unpack(w);
                    visits += 1;
                    let cosv = (-(r[6] * ux + r[7] * uy + r[8] * uz)).max(0.0);
                    let pc = (w[10] >> 16) == crate::sh::MARCH_PLANE_FLAG;
                    let (ph, pn) = if pc {
                        (f32::from_bits(w[11]), [f32::from_bits(w[12]), f32::from_bits(w[13]), f32::from_bits(w[14])])
                    } else {
                        (0.0, [0.0; 3])
                    };
                    let (farm_, instop_) = (farm, instop);
                    let weights = move |tw: f32| ramp_weights(farm_, instop_, switch, ff.ramp.1, tw);
                    let x: [f32; 3] = std::array::from_fn(|ch| t * if pc { r[ch] } else { r[ch] + r[3 + ch] * cosv });
                    add_light(&mut l, &mut f, x, farm, weights(tin), t1);
                    let q = ux * ux * r[9]
                        + uy * uy * r[10]
                        + uz * uz * r[11]
                        + 2.0 * (ux * uy * r[12] + ux * uz * r[13] + uy * uz * r[14]);
                    // A dead ray stops, unless it must march on to its far part.
                    let stop = |t: f32| t < GATHER_MIN_T && (farm || ff.output.is_none());
                    if pc {
                        // A planar cell (the start cell too) occludes where the ray crosses its
                        // plane between entering it (`tin`) and leaving it.
                        let un = ux * pn[0] + uy * pn[1] + uz * pn[2];
                        if un.abs() > 1e-6 {
                            let og = levels[lvl].org;
                            let size = (1u32 << lvl) as f32;
                            let cc: [f32; 3] =
                                std::array::from_fn(|ax| og[ax] as f32 + (c[ax] as f32 + 0.5) * size - origin[ax]);
                            let tc = (ph * size + (cc[0] * pn[0] + cc[1] * pn[1] + cc[2] * pn[2])) / un;
                            if tc >= tin - PLANE_SLACK && tc < tn[0].min(tn[1]).min(tn[2]) + PLANE_SLACK {
                                if cosv > 0.0 {
                                    let x: [f32; 3] = std::array::from_fn(|ch| t * r[3 + ch]);
                                    add_light(&mut l, &mut f, x, farm, weights(tc.max(tin)), t1);
                                }
                                let alpha = (q.max(0.0).sqrt() / un.abs()).min(1.0);
                                t *= 1.0 - alpha;
                                if stop(t) {
                                    break;
                                }
                            }
                        }
                    } else if !first {
                        let alpha = q.max(0.0).sqrt().min(1.0);
                        t *= 1.0 - alpha;
                        if stop(t) {
                            break;
                        }
                    }
                    first = false;
                    // Amanatides–Woo step, ties broken as the kernel breaks them; `te` = where
                    // the ray enters the next cell (level-0 cell units from the centre).
                    let a = nearest_axis(tn);
                    let te = tn[a];
                    tin = te;
                    if ff.merged && !farm && te >= ff.ramp.0 {
                        farm = true;
                        t1 = if t < GATHER_MIN_T { 0.0 } else { t };
                        t = 1.0;
                    }
                    if ff.input.is_some() {
                        if !instop && te >= 2.0 * ff.ramp.0 {
                            instop = true;
                            ts = t;
                        }
                        if te >= 2.0 * switch {
                            break;
                        }
                    }
                    c[a] += step[a];
                    tn[a] += dt[a];
                    // Crossed a boundary of the next level's cells: go coarser when far enough,
                    // or when leaving this level inside a coarser one.
                    let coarse_boundary = if step[a] > 0 { c[a] & 1 == 0 } else { (c[a] + 1) & 1 == 0 };
                    let coarser = lvl + 1 < nlev && coarse_boundary;
                    let outside = c[a] < 0 || c[a] >= dims[a];
                    if outside && !coarser {
                        break;
                    }
                    if coarser && (outside || te >= reach) {
                        // Up one level, or as many as the ray has left at once: nested cascades
                        // may share a face inside a coarser one (a border of level l + 1 lies on
                        // level l + 2's cell boundaries), where stopping would lose the light
                        // beyond.
                        loop {
                            let (o0, o1) = (levels[lvl].org, levels[lvl + 1].org);
                            c = std::array::from_fn(|ax| (c[ax] + ((o0[ax] - o1[ax]) >> lvl)) >> 1);
                            lvl += 1;
                            reach *= 2.0;
                            let dims = levels[lvl].dims;
                            if (0..3).all(|ax| c[ax] >= 0 && c[ax] < dims[ax]) {
                                break;
                            }
                            let on_next = if step[a] > 0 { c[a] & 1 == 0 } else { (c[a] + 1) & 1 == 0 };
                            if lvl + 1 >= nlev || !on_next {
                                break 'ray;
                            }
                        }
                        let o1 = levels[lvl].org;
                        let size = (1u32 << lvl) as f32;
                        for ax in 0..3 {
                            let b = o1[ax] as f32
                                + if step[ax] > 0 { (c[ax] + 1) as f32 * size } else { c[ax] as f32 * size };
                            tn[ax] = (b - origin[ax]).abs() * inv[ax];
                            dt[ax] = size * inv[ax];
                        }
                    }
                }
                if let (Some(fin), true) = (ff.input, instop) {
                    let fc = &fin[(i * nd + di) * 3..][..3];
                    for ch in 0..3 {
                        f[ch] += ts * fc[ch];
                    }
                }
                if let Some(sc) = ff.output {
                    for &slot in &sc.idx[sc.off[di] as usize..sc.off[di + 1] as usize] {
                        for ch in 0..3 {
                            fo[3 * slot as usize + ch] += f[ch];
                        }
                    }
                }
                if farm {
                    for ch in 0..3 {
                        l[ch] += t1 * f[ch];
                    }
                }
                let [l0, l1, l2] = l;
                for k in 0..4 {
                    let w = dd[4 + k];
                    acc[k] += l0 * w;
                    acc[4 + k] += l1 * w;
                    acc[8 + k] += l2 * w;
                }
                if bands == 3 {
                    for k in 0..5 {
                        let w = dd[8 + k];
                        acc2[k] += l0 * w;
                        acc2[5 + k] += l1 * w;
                        acc2[10 + k] += l2 * w;
                    }
                }
            }
            o.copy_from_slice(&acc);
            if bands == 3 {
                o2.copy_from_slice(&acc2);
            }
            visits
        })
        .sum();
    March { out, out2, far, visits }
}

/// A packed record's 15 record floats as the march reads them ([`pack`]'s words 0..10):
/// the emission, then the lobe direction and opacity tensor widened from bf16.
pub(crate) fn unpack(w: &[u32]) -> [f32; 15] {
    let mut r = [0f32; 15];
    for k in 0..6 {
        r[k] = f32::from_bits(w[k]);
    }
    for k in 0..4 {
        r[6 + 2 * k] = f32::from_bits(w[6 + k] << 16);
        r[7 + 2 * k] = f32::from_bits(w[6 + k] & 0xFFFF_0000);
    }
    r[14] = f32::from_bits(w[10] << 16);
    r
}

/// The merged far field's weights of light met at distance `tw` (level-0 cells) of a ray
/// ([`FarField`]): `(a1, a2)`, the near part's share in this cascade's own ramp (1 before
/// the far part starts, `farm`) and the share the ray keeps from the coarser far field's
/// ramp (1 before it, `instop`); `ir` = 1 / the ramp's length. As in the kernels' ADD3 / ADD3_16.
#[inline]
fn ramp_weights(farm: bool, instop: bool, switch: f32, ir: f32, tw: f32) -> (f32, f32) {
    let a1 = if farm { ((switch - tw) * ir).clamp(0.0, 1.0) } else { 1.0 };
    let a2 = if instop { ((2.0 * switch - tw) * (0.5 * ir)).clamp(0.0, 1.0) } else { 1.0 };
    (a1, a2)
}

/// One visit's light `x` (times the running transmittance) into the near sum `l`, or,
/// past the start of the far part (`farm`), split by the ramp weights `w`
/// ([`ramp_weights`]): `a1·a2·t1·x` to the near sum (`t1`: the near transmittance where the
/// far part starts), `(1 − a1)·a2·x` to the far sum `f`. As the kernels' ADD3.
#[inline]
fn add_light(l: &mut [f32; 3], f: &mut [f32; 3], x: [f32; 3], farm: bool, w: (f32, f32), t1: f32) {
    if farm {
        let wn = w.0 * w.1 * t1;
        let wf = (1.0 - w.0) * w.1;
        for ch in 0..3 {
            l[ch] += wn * x[ch];
            f[ch] += wf * x[ch];
        }
    } else {
        for ch in 0..3 {
            l[ch] += x[ch];
        }
    }
}

/// Mirrors `gather_far`: the far field of the coarser cascade (`far`, [`March::far`] over
/// its `coarse` dims, summed into this cascade's `nf / 3` direction slots) at every cell
/// centre of this cascade (`fine` dims, its minimum corner at `corner` in the coarser one's
/// cells): trilinear over the 8 coarse cell centres around the point (clamped to the
/// coarse grid), divided by each slot's group size (`gn3`, one per float:
/// [`crate::gather::scatter_groups`]), so per direction the mean over the coarse directions
/// of its group. `[(cell·nd + d)·3 + ch]`, W/m²/sr.
pub fn far_in(fine: [i32; 3], coarse: [i32; 3], corner: [i32; 3], far: &[f32], gn3: &[f32]) -> Vec<f32> {
    let nf = gn3.len();
    let n = (fine[0] * fine[1] * fine[2]) as usize;
    let mut v = vec![0f32; n * nf];
    v.par_chunks_mut(nf).enumerate().for_each(|(i, o)| {
        let c = [(i as i32) % fine[0], (i as i32 / fine[0]) % fine[1], i as i32 / (fine[0] * fine[1])];
        let (probes, weights) = far_probes(c, coarse, corner);
        for (m, om) in o.iter_mut().enumerate() {
            let mut e = 0f32;
            for (p, &w) in probes.iter().zip(&weights) {
                if w != 0.0 {
                    e += w * far[*p as usize * nf + m];
                }
            }
            *om = e / gn3[m];
        }
    });
    v
}

/// The 8 coarse cells around fine cell `c`'s centre (indices into the coarse grid) and
/// their trilinear weights (product over x, y, z), as `gather_far` (and `gather_probes`,
/// for the coarser probe level: [`super::probes`]) computes them.
pub(crate) fn far_probes(c: [i32; 3], coarse: [i32; 3], corner: [i32; 3]) -> ([u32; 8], [f32; 8]) {
    // The fine centre in coarse cell-centre units.
    corner_weights(std::array::from_fn(|a| corner[a] as f32 + (c[a] as f32 + 0.5) * 0.5 - 0.5), coarse)
}

/// The 8 coarse cells around point `x` (coarse cell-centre units) and their trilinear
/// weights, clamped to the outermost centres ([`far_probes`], [`far_probes_at`]).
fn corner_weights(x: [f32; 3], coarse: [i32; 3]) -> ([u32; 8], [f32; 8]) {
    let mut j0 = [0i32; 3];
    let mut fr = [0f32; 3];
    for a in 0..3 {
        let x = x[a].clamp(0.0, (coarse[a] - 1) as f32);
        j0[a] = (x.floor() as i32).min(coarse[a] - 2).max(0);
        fr[a] = (x - j0[a] as f32).clamp(0.0, 1.0);
    }
    let (mut p, mut w) = ([0u32; 8], [0f32; 8]);
    for k in 0..8 {
        let off = [k & 1, (k >> 1) & 1, k >> 2].map(|v| v as i32);
        let mut wk = 1f32;
        let mut q = [0i32; 3];
        for a in 0..3 {
            wk *= if off[a] == 1 { fr[a] } else { 1.0 - fr[a] };
            q[a] = (j0[a] + off[a]).min(coarse[a] - 1);
        }
        p[k] = ((q[2] * coarse[1] + q[1]) * coarse[0] + q[0]) as u32;
        w[k] = wk;
    }
    (p, w)
}

/// [`far_probes`] of a point `o` (level-0 cells from the grid's corner) rather than a
/// cell centre: the coarser probes around a two-sided cell's site (`gather_sides`).
pub(crate) fn far_probes_at(o: [f32; 3], coarse: [i32; 3]) -> ([u32; 8], [f32; 8]) {
    corner_weights(o.map(|v| v * 0.5 - 0.5), coarse)
}

/// The twin of the whole gather stage (`ClGather::enqueue`) for the cascades `specs`
/// (finest first; one grid is one cascade) with their inputs ([`Input`]): [`prep`] of
/// every cascade into one record
/// buffer ([`RecordLayout`]), [`down`] for the outermost cascade's pyramid levels past 0,
/// then every cascade's march ([`march_records`]; with the merged far field outermost
/// first, [`far_in`] between them). Per cascade the radiance SH grid (12 per cell) and,
/// with `g.bands` 3, its band 2 (15 per cell; empty otherwise); with the probe hierarchy
/// where [`crate::gather::GatherParams::two_sided`] and the scene occluders are given, a
/// row per site of the two-sided cells after the cells' ([`crate::gather::side_rows`]).
pub fn gather(
    specs: &[GridSpec],
    inputs: &[Input],
    g: &crate::gather::GatherParams,
) -> crate::error::Result<Vec<(Vec<f32>, Vec<f32>)>> {
    Ok(marches(specs, inputs, g, None)?.into_iter().map(|m| (m.out, m.out2)).collect())
}

/// The probe hierarchy's state between the frames of one grid `GridSpec` and settings
/// (the animated mode, [`crate::Config::temporal`]): a frame of another grid or other
/// settings starts a new sequence.
pub type ProbeFrames = (GridSpec, crate::gather::GatherParams, super::probes::ProbeState);

/// [`gather`] as one frame of a sequence: with the probe hierarchy, `state` carries the
/// animated mode's parts from frame to frame (`ClGather`'s buffers do the same); `None`
/// before the first frame.
pub fn gather_frame(
    specs: &[GridSpec],
    inputs: &[Input],
    g: &crate::gather::GatherParams,
    state: &mut Option<ProbeFrames>,
) -> crate::error::Result<Vec<(Vec<f32>, Vec<f32>)>> {
    Ok(marches(specs, inputs, g, Some(state))?.into_iter().map(|m| (m.out, m.out2)).collect())
}

/// The Amanatides–Woo step's axis: that of the nearest boundary `tn`, x before y before z
/// on ties (`kernels/gather.cl`'s `DDA_AXES`).
pub(crate) fn nearest_axis(tn: [f32; 3]) -> usize {
    if tn[0] < tn[1] {
        if tn[0] < tn[2] {
            0
        } else {
            2
        }
    } else if tn[1] < tn[2] {
        1
    } else {
        2
    }
}

/// The cells [`gather`] visits in all (every cascade, cell and direction; each visit reads
/// one packed record, [`MARCH_WORDS`] words of which the plane's 4 only where the cell is
/// planar): the work behind `lpv bench`'s byte and flop model of the gather.
pub fn visits(specs: &[GridSpec], inputs: &[Input], g: &crate::gather::GatherParams) -> crate::error::Result<u64> {
    Ok(marches(specs, inputs, g, None)?.iter().map(|m| m.visits).sum())
}

/// Every cascade's march ([`march_records`], finest first), each with
/// [`crate::gather::GatherParams::directions_of`] directions. With the merged far field
/// ([`crate::gather::GatherParams::merged`]) outermost first: each cascade but the
/// outermost reads the next coarser one's far part ([`far_in`]), each but the finest
/// returns its own.
fn marches(
    specs: &[GridSpec],
    inputs: &[Input],
    g: &crate::gather::GatherParams,
    state: Option<&mut Option<ProbeFrames>>,
) -> crate::error::Result<Vec<March>> {
    crate::gather::check_far_field(specs, g)?;
    let (layout, rec) = records(specs, inputs, g)?;
    let words = pack(&rec);
    let n = specs.len();
    let merged = g.merged(n);
    let dirs: Vec<Vec<f32>> = (0..n).map(|k| crate::gather::directions(g.directions_of(k, n))).collect();
    // Per pair of neighbouring cascades (k, k + 1): how k + 1's far part maps onto k's
    // directions (k + 1 scatters into it, k divides by its group sizes).
    let pairs: Vec<_> = if merged {
        dirs.windows(2).map(|w| crate::gather::scatter_groups(&w[0], &w[1])).collect()
    } else {
        Vec::new()
    };
    if g.probes {
        let [spec] = specs else {
            return Err(crate::Error::Config("gather: the probe hierarchy computes one grid".into()));
        };
        let fresh = &mut None;
        let state = state.unwrap_or(fresh);
        // A new grid or new settings start the animated mode's sequence again.
        if !matches!(state, Some((s, p, _)) if s == spec && p == g) {
            *state = Some((*spec, *g, super::probes::ProbeState::default()));
        }
        let st = &mut state.as_mut().expect("set above").2;
        let k0 = crate::gather::probe_table_level(g.directions);
        let tables: Vec<Vec<f32>> =
            (0..crate::config::PROBE_LEVELS).map(|l| crate::gather::probe_directions(k0 + l)).collect();
        // The two-sided cells' sites, as the kernels' frame sets them.
        let tp = crate::frame::TransportParams::Gather(*g);
        let sides = inputs[0].2.map_or_else(crate::Sides::default, |so| tp.sides(1, spec, so));
        let axis = crate::gather::row_axis(spec.dims.map(|d| d as i32));
        let sites = crate::gather::side_sites(spec, &sides, axis);
        let (out, out2, visits) = super::probes::gather_probes(
            &layout.march(specs, 0),
            &words,
            &tables,
            g.temporal,
            (g.bands, g.reemitted),
            &sites,
            st,
        );
        return Ok(vec![March { out, out2, far: Vec::new(), visits }]);
    }
    let mut res: Vec<Option<March>> = (0..n).map(|_| None).collect();
    for k in (0..n).rev() {
        let lv = layout.march(specs, k);
        let input = match res.get_mut(k + 1) {
            Some(Some(coarse)) if merged => {
                let (_, _, gn3) = &pairs[k];
                let corner = crate::gather::corner_in(&specs[k], &specs[k + 1]);
                let far = std::mem::take(&mut coarse.far);
                Some(far_in(lv[0].dims, lv[1].dims, corner, &far, gn3))
            }
            _ => None,
        };
        // Where this cascade's far part goes among the next finer one's directions.
        let output = (merged && k > 0).then(|| {
            let (off, idx, gn3) = &pairs[k - 1];
            Scatter { off, idx, slots: gn3.len() / 3 }
        });
        let ff = FarField { merged, ramp: g.merge_ramp(), input: input.as_deref(), output };
        let rot = g.rotation.then(|| crate::gather::rotations(specs[k].dims));
        res[k] = Some(march_records(
            &lv,
            &words,
            crate::config::GATHER_SWITCH_CELLS as f32,
            &dirs[k],
            g.bands,
            ff,
            rot.as_deref(),
        ));
    }
    Ok(res.into_iter().map(|m| m.expect("every cascade marched")).collect())
}

/// Every cascade's records and the outermost one's pyramid in one buffer ([`RecordLayout`]).
fn records(
    specs: &[GridSpec],
    inputs: &[Input],
    g: &crate::gather::GatherParams,
) -> crate::error::Result<(RecordLayout, Vec<f32>)> {
    let layout = RecordLayout::new(specs, g.levels)?;
    let mut rec = vec![0f32; layout.total * RECORD_FLOATS];
    for (k, (spec, (cur, occ, scene_occ))) in specs.iter().zip(inputs).enumerate() {
        let sow = crate::voxel::scene_occluder_weight(g.bands, g.reemitted);
        let r = prep(spec, cur, occ, *scene_occ, g.occlusion, g.planar, sow);
        let o = layout.cascade_off[k] * RECORD_FLOATS;
        rec[o..o + r.len()].copy_from_slice(&r);
    }
    let pyramid_fit = crate::config::pyramid_plane_cos(g.bands);
    for (fine, coarse, corner, keep, fit) in layout.down_steps(specs, g.footprint_planes, pyramid_fit) {
        down(&fine, &coarse, corner, keep, fit, &mut rec);
    }
    Ok((layout, rec))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_in_the_lanes_frame_reads_as_in_the_grids() {
        // Distinct, bf16-exact lobe direction, opacity tensor and plane normal: for every
        // axis, the turned record read along the turned direction gives what the record
        // gives along the direction (lobe cosine, opacity quadratic form, plane normal),
        // the emission, offset and plane flag untouched; from_lanes undoes to_lanes.
        let mut rec = [0f32; crate::gather::RECORD_FLOATS];
        rec[..6].copy_from_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        rec[6..9].copy_from_slice(&[0.5, -0.25, 0.75]);
        rec[9..15].copy_from_slice(&[0.5, 0.25, 0.125, 0.0625, -0.03125, 0.015625]);
        rec[15] = 0.375;
        rec[16..19].copy_from_slice(&[0.375, -0.5, 0.75]);
        let w = pack(&rec);
        let r = unpack(&w);
        let form = |r: &[f32], u: [f32; 3]| {
            let m = [[r[9], r[12], r[13]], [r[12], r[10], r[14]], [r[13], r[14], r[11]]];
            (0..3).map(|i| (0..3).map(|j| u[i] * m[i][j] * u[j]).sum::<f32>()).sum::<f32>()
        };
        let dot = |a: &[f32], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        for a in 0..3 {
            assert_eq!(crate::gather::from_lanes(crate::gather::to_lanes([1, 2, 3], a), a), [1, 2, 3]);
            let l = crate::gather::record_to_lanes(&w, a);
            let q = unpack(&l);
            assert_eq!((&l[..6], l[11], l[10] >> 16), (&w[..6], w[11], w[10] >> 16), "axis {a}");
            let (nw, nl) = ([w[12], w[13], w[14]].map(f32::from_bits), [l[12], l[13], l[14]].map(f32::from_bits));
            for u in [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.48, -0.6, 0.64]] {
                let lu = crate::gather::to_lanes(u, a);
                assert!((dot(&r[6..9], u) - dot(&q[6..9], lu)).abs() < 1e-6, "axis {a}: lobe along {u:?}");
                assert!((form(&r, u) - form(&q, lu)).abs() < 1e-6, "axis {a}: opacity along {u:?}");
                assert!((dot(&nw, u) - dot(&nl, lu)).abs() < 1e-6, "axis {a}: normal along {u:?}");
            }
        }
        // The longest axis, x on ties.
        assert_eq!([[8, 8, 8], [4, 9, 9], [4, 5, 9], [9, 5, 9]].map(crate::gather::row_axis), [0, 1, 2, 0]);
    }

    /// Occluders of area `k` (cells²) of planes with normals `ns` at offsets `hs` (cells).
    fn occ(ns: &[[f32; 3]], hs: &[f32], k: f32) -> [f32; OCC_FLOATS] {
        let mut o = [0f32; OCC_FLOATS];
        for (n, h) in ns.iter().zip(hs) {
            let m = [n[0] * n[0], n[1] * n[1], n[2] * n[2], n[0] * n[1], n[0] * n[2], n[1] * n[2]];
            for j in 0..6 {
                o[j] += k * m[j];
            }
            for j in 0..3 {
                o[6 + j] += k * h * n[j];
            }
        }
        o
    }

    #[test]
    fn one_plane_is_found_with_its_offset_and_a_corner_is_not_a_plane() {
        let n = [0.6f32, 0.0, 0.8];
        for sign in [1.0f32, -1.0] {
            let ns = [n.map(|v| v * sign)];
            let (h, e) = plane(&occ(&ns, &[0.3 * sign], 0.7), GATHER_PLANAR_FOR_TESTS).expect("a plane");
            let dot = e[0] * n[0] + e[1] * n[1] + e[2] * n[2];
            assert!((dot.abs() - 1.0).abs() < 1e-6, "normal {e:?}");
            assert!((h * dot - 0.3).abs() < 1e-6, "offset {h} along {e:?}");
        }
        // Two perpendicular walls of equal area: λ_max / tr = 1/2 < 0.6.
        assert!(plane(&occ(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[0.1, -0.2], 0.5), GATHER_PLANAR_FOR_TESTS).is_none());
        assert!(plane(&occ(&[n], &[0.0], 1.0), 2.0).is_none(), "planar > 1 turns planes off");
        assert!(plane(&[0.0; OCC_FLOATS], GATHER_PLANAR_FOR_TESTS).is_none(), "no occluder, no plane");
    }

    #[test]
    fn the_finest_footprint_keeps_a_coarser_plane_only_where_the_finer_planes_agree() {
        // Fine level 2×2×2 (records 0..8), coarse level 1×1×1 (record 8) holding its own
        // plane (normal +y, offset 0.25): down over it with or without `keep`.
        let (fine, coarse) =
            (Level { off: 0, dims: [2, 2, 2], org: [0; 3] }, Level { off: 8, dims: [1, 1, 1], org: [0; 3] });
        let run = |normals: &[Option<[f32; 3]>], keep: f32| {
            let mut rec = vec![0f32; 9 * RECORD_FLOATS];
            for (i, n) in normals.iter().enumerate() {
                let r = &mut rec[i * RECORD_FLOATS..(i + 1) * RECORD_FLOATS];
                r[0] = 1.0; // emission a of channel 0
                r[9] = 0.5; // opacity tensor: geometry there
                if let Some(n) = n {
                    r[15] = 0.1;
                    r[16..19].copy_from_slice(n);
                }
            }
            let own = &mut rec[8 * RECORD_FLOATS..];
            own[15] = 0.25;
            own[16..19].copy_from_slice(&[0.0, 1.0, 0.0]);
            down(&fine, &coarse, [0; 3], keep, 0.0, &mut rec);
            let r = &rec[8 * RECORD_FLOATS..];
            assert_eq!(r[0], 8.0 * 0.25, "the emission is the children's, downsampled");
            [r[15], r[16], r[17], r[18]]
        };
        let up = Some([0.0, 1.0, 0.0]);
        let tilted = Some([0.0, 0.995f32.sqrt(), 0.005f32.sqrt()]); // cos 0.9975 to +y
        let side = Some([1.0, 0.0, 0.0]);
        let own = [0.25, 0.0, 1.0, 0.0];
        let k = crate::config::CASCADE_FOOTPRINT_PLANE_COS;
        let mut ns = vec![None; 8];
        assert_eq!(run(&ns, k), [0.0; 4], "no child has a plane: a volume");
        ns[3] = up;
        ns[5] = Some([0.0, -1.0, 0.0]); // the other orientation of the same plane
        ns[6] = tilted;
        assert_eq!(run(&ns, k), own, "every planar child agrees: the coarser cell's own plane");
        assert_eq!(run(&ns, 0.0), [0.0; 4], "keep 0 (every other step): no plane");
        ns[7] = side;
        assert_eq!(run(&ns, k), [0.0; 4], "one child's wall across it: a volume");
    }

    #[test]
    fn a_pyramid_cell_takes_its_childrens_plane_where_their_normals_agree() {
        // Fine level 2×2×2 (records 0..8), coarse 1×1×1 (record 8): a wall at height y = 0.3
        // of the fine cells' frame (the coarse cell spans 0..2, its centre at 1) held by the
        // 4 children of the lower layer (centres at y = 0.5: offset −0.2 along +y), one of
        // them with the opposite normal. The coarse plane must lie at the same place:
        // (0.3 − 1) / 2 = −0.35 coarse cells along +y.
        let (fine, coarse) =
            (Level { off: 0, dims: [2, 2, 2], org: [0; 3] }, Level { off: 8, dims: [1, 1, 1], org: [0; 3] });
        // Each child covers its face along y fully (tensor yy = 1), child 0 twice (a
        // two-sided thin surface: yy = 4).
        let tensor = |r: &[f32]| [r[9], r[10], r[11], r[12], r[13], r[14]];
        let full = |r: &mut [f32], i: usize| r[10] = if i == 0 { 4.0 } else { 1.0 };
        let down_tensor = |normals: &[(usize, [f32; 3], f32)], fit: f32| {
            let mut rec = vec![0f32; 9 * RECORD_FLOATS];
            for &(i, n, h) in normals {
                let r = &mut rec[i * RECORD_FLOATS..(i + 1) * RECORD_FLOATS];
                r[3] = 1.0; // lobe emission b of channel 0
                full(r, i);
                r[15] = h;
                r[16..19].copy_from_slice(&n);
                r[19] = 1.0; // the scene triangles' plane (static)
            }
            down(&fine, &coarse, [0; 3], 0.0, fit, &mut rec);
            let r = &rec[8 * RECORD_FLOATS..];
            ([r[15], r[16], r[17], r[18]], tensor(r))
        };
        let run = |normals: &[(usize, [f32; 3], f32)], fit: f32| down_tensor(normals, fit).0;
        let fit = crate::config::PYRAMID_PLANE_COS;
        let (up, down_n) = ([0.0, 1.0, 0.0], [0.0, -1.0, 0.0]);
        // Children k = x + 2y + 4z; the lower layer is y = 0: k = 0, 1, 4, 5.
        let wall = [(0, up, -0.2), (1, up, -0.2), (4, down_n, 0.2), (5, up, -0.2)];
        let p = run(&wall, fit);
        assert!((p[0] + 0.35).abs() < 1e-6 && p[1..] == up, "the wall's plane, moved into the coarse cell: {p:?}");
        // Its opacity: the whole coarse face covered (child 0 once), along y only.
        assert_eq!(down_tensor(&wall, fit).1, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(down_tensor(&wall[..2], fit).1, [0.0, 0.25, 0.0, 0.0, 0.0, 0.0], "half the face: coverage 0.5");
        // A volume's tensor is the children's sum / 4 (the two-sided child's 4 in full).
        assert_eq!(down_tensor(&wall, 0.0).1, [0.0, 7.0 / 4.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(run(&wall, 0.0), [0.0; 4], "fit 0 (a 2-band grid, a footprint): a volume");
        let corner = [(0, up, -0.2), (1, [1.0, 0.0, 0.0], 0.0)];
        assert_eq!(run(&corner, fit), [0.0; 4], "a floor and a wall: a volume");
        assert_eq!(run(&[], fit), [0.0; 4], "no child has a plane: a volume");
        // A child whose plane is the surfels' (it comes and goes with the light) takes no
        // part: the others' plane stays, and alone it makes none.
        let mut rec = vec![0f32; 9 * RECORD_FLOATS];
        for &(i, n, h) in &wall {
            let r = &mut rec[i * RECORD_FLOATS..(i + 1) * RECORD_FLOATS];
            full(r, i);
            r[15] = h;
            r[16..19].copy_from_slice(&n);
            r[19] = if i == 5 { 0.0 } else { 1.0 };
        }
        rec[3 * RECORD_FLOATS + 16..3 * RECORD_FLOATS + 20].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        down(&fine, &coarse, [0; 3], 0.0, fit, &mut rec);
        let r = &rec[8 * RECORD_FLOATS..];
        assert!((r[15] + 0.35).abs() < 1e-6 && r[16..20] == [0.0, 1.0, 0.0, 1.0], "{:?}", &r[15..20]);
        let mut one = vec![0f32; 9 * RECORD_FLOATS];
        one[16..19].copy_from_slice(&up);
        down(&fine, &coarse, [0; 3], 0.0, fit, &mut one);
        assert_eq!(one[8 * RECORD_FLOATS + 15..8 * RECORD_FLOATS + 20], [0.0; 5], "a surfels' plane alone: a volume");
    }

    #[test]
    fn visits_of_an_empty_grid_are_its_cells_crossed_until_the_edge() {
        let spec = GridSpec::new([3, 4, 2], glam::Vec3::ZERO, 1.0).unwrap();
        let pad = Padded::new(&spec);
        let (cur, occ) = (vec![0f32; 15 * pad.pc], vec![0f32; spec.cell_count() * OCC_FLOATS]);
        let g = crate::gather::GatherParams {
            directions: 64,
            levels: 1,
            occlusion: true,
            planar: GATHER_PLANAR_FOR_TESTS,
            bands: 2,
            ..Default::default()
        };
        let n = visits(&[spec], &[(&cur, &occ, None)], &g).unwrap();
        // Independently: a ray from a cell centre visits its cell and one more per cell
        // boundary it crosses before it reaches the grid's edge (nothing stops it).
        let dirs = crate::gather::directions(64);
        let mut expect = 0u64;
        for z in 0..2 {
            for y in 0..4 {
                for x in 0..3 {
                    let c = [x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5];
                    for d in dirs.chunks_exact(DIRECTION_FLOATS) {
                        let u = [d[0] as f64, d[1] as f64, d[2] as f64];
                        let edge =
                            |a: usize| if u[a] > 0.0 { (spec.dims[a] as f64 - c[a]) / u[a] } else { c[a] / -u[a] };
                        let exit = edge(0).min(edge(1)).min(edge(2));
                        let crossed = |a: usize| {
                            (0..).take_while(|&k| (0.5 + k as f64) / u[a].abs() < exit - 1e-9).count() as u64
                        };
                        expect += 1 + crossed(0) + crossed(1) + crossed(2);
                    }
                }
            }
        }
        assert_eq!(n, expect, "visits of the empty 3×4×2 grid");
        // One cell: every ray visits only its own.
        let one = GridSpec::new([1, 1, 1], glam::Vec3::ZERO, 1.0).unwrap();
        let p1 = Padded::new(&one);
        let (c1, o1) = (vec![0f32; 15 * p1.pc], vec![0f32; OCC_FLOATS]);
        assert_eq!(visits(&[one], &[(&c1, &o1, None)], &g).unwrap(), 64);
    }

    #[test]
    fn packed_records_keep_emission_and_plane_exact_and_round_the_rest_to_nearest_even_bf16() {
        let bf = |w: u32, hi: bool| f32::from_bits(if hi { w & 0xFFFF_0000 } else { w << 16 });
        let mut r = [0f32; RECORD_FLOATS];
        for (k, v) in r.iter_mut().enumerate().take(6) {
            *v = 0.1 + k as f32 * 1e-7; // emission: exact
        }
        // Ties go to the even mantissa: 1 + 2^-8 -> 1, 1 + 3·2^-8 -> 1 + 2^-6.
        r[6] = 1.0 + 2f32.powi(-8);
        r[7] = 1.0 + 3.0 * 2f32.powi(-8);
        r[8] = -0.3;
        r[9] = 1e-30;
        r[12] = 123456.7;
        r[14] = 2.5;
        (r[15], r[16], r[17], r[18]) = (0.123_456_79, 0.6, 0.0, -0.8);
        let m = pack(&r);
        assert_eq!(m.len(), MARCH_WORDS);
        for k in 0..6 {
            assert_eq!(f32::from_bits(m[k]), r[k], "emission float {k}");
        }
        assert_eq!(bf(m[6], false), 1.0);
        assert_eq!(bf(m[6], true), 1.0 + 2f32.powi(-6));
        for k in [8usize, 9, 12] {
            let got = bf(m[6 + (k - 6) / 2], k % 2 == 1);
            assert!(((got - r[k]) / r[k]).abs() <= 2f32.powi(-8), "float {k}: {} packed as {got}", r[k]);
        }
        assert_eq!(bf(m[10], false), 2.5);
        assert_eq!(bf(m[10], true), 1.0, "the plane flag");
        assert_eq!(
            m[11..15].iter().map(|&w| f32::from_bits(w)).collect::<Vec<_>>(),
            vec![0.123_456_79, 0.6, 0.0, -0.8],
            "the plane, exact"
        );
        // No plane: a volume, flag 0, or with prep's hide mark (r[15] ≠ 0) bf16 2.0.
        r[16..19].fill(0.0);
        assert_eq!(bf(pack(&r)[10], true), 2.0, "the hide flag");
        r[15] = 0.0;
        assert_eq!(pack(&r)[10] >> 16, 0);
    }

    #[test]
    fn a_volume_hides_its_lobe_from_its_centre_where_the_lobe_leaves_the_centres_side() {
        // One cell: two walls (x: area 0.5, y: 0.4; both 0.3 cells below the centre along
        // their normals), a volume at the product's planarity. Its principal plane is the x
        // wall with the centre on its +x side: a lobe towards −x, −y leaves that side (hidden:
        // r[15] 1, packed as the hide flag), one towards +x, +y does not.
        let spec = GridSpec::new([1, 1, 1], glam::Vec3::ZERO, 1.0).unwrap();
        let pad = Padded::new(&spec);
        let mut o = occ(&[[1.0, 0.0, 0.0]], &[-0.3], 0.5);
        let y = occ(&[[0.0, 1.0, 0.0]], &[-0.3], 0.4);
        o.iter_mut().zip(&y).for_each(|(a, b)| *a += b);
        let rec = |sign: f32| {
            let mut cur = vec![0f32; 15 * pad.pc];
            let p = pad.index(0, 0, 0);
            // Channel 0: band 0 and a band-1 lobe along sign·(1, 1, 0) (d = (−c3, −c1, c2)).
            cur[p] = 2.0;
            cur[pad.pc + p] = -sign;
            cur[3 * pad.pc + p] = -sign;
            prep(&spec, &cur, &o, None, true, GATHER_PLANAR_FOR_TESTS, crate::voxel::SCENE_OCCLUDER_WEIGHT)
        };
        let (away, towards) = (rec(-1.0), rec(1.0));
        assert!(away[16..19].iter().chain(&towards[16..19]).all(|&v| v == 0.0), "a volume");
        assert_eq!((away[15], towards[15]), (1.0, 0.0));
        assert_eq!(pack(&away)[10] >> 16, 0x4000, "the hide flag");
        assert_eq!(pack(&towards)[10] >> 16, 0);
    }

    #[test]
    fn the_far_field_is_read_at_the_fine_cell_centres_trilinearly_and_averaged_over_its_group() {
        // A coarse 5×4×6 far field, linear in the coarse cell centre (j + 0.5 per axis) and
        // different per coarse direction and channel; a fine 6×4×8 cascade at corner
        // (1, 1, 1) whose direction 0 reads coarse directions 0 and 2, direction 1 coarse 3:
        // the coarse march leaves their sums in the fine slots.
        let (coarse, fine, corner) = ([5, 4, 6], [6, 4, 8], [1, 1, 1]);
        let nd = 2usize;
        let field = |p: [f32; 3], j: usize, ch: usize| {
            1.0 + 0.5 * p[0] - 0.25 * p[1] + 0.125 * p[2] + j as f32 + 10.0 * ch as f32
        };
        let groups: [&[usize]; 2] = [&[0, 2], &[3]];
        let gn3 = [2.0f32, 2.0, 2.0, 1.0, 1.0, 1.0];
        let cells = (coarse[0] * coarse[1] * coarse[2]) as usize;
        let mut far = vec![0f32; cells * nd * 3];
        for i in 0..cells {
            let p = [i as i32 % coarse[0], (i as i32 / coarse[0]) % coarse[1], i as i32 / (coarse[0] * coarse[1])]
                .map(|v| v as f32 + 0.5);
            for (d, g) in groups.iter().enumerate() {
                for ch in 0..3 {
                    far[(i * nd + d) * 3 + ch] = g.iter().map(|&j| field(p, j, ch)).sum();
                }
            }
        }
        let v = far_in(fine, coarse, corner, &far, &gn3);
        assert_eq!(v.len(), (fine[0] * fine[1] * fine[2]) as usize * nd * 3);
        let mut checked = 0;
        for z in 0..fine[2] {
            for y in 0..fine[1] {
                for x in 0..fine[0] {
                    let c = [x, y, z];
                    // The fine centre in coarse units; inside the coarse centres' hull the
                    // trilinear read of a linear field is the field itself.
                    let p: [f32; 3] = std::array::from_fn(|a| corner[a] as f32 + (c[a] as f32 + 0.5) * 0.5);
                    if (0..3).any(|a| p[a] < 0.5 || p[a] > coarse[a] as f32 - 0.5) {
                        continue;
                    }
                    checked += 1;
                    let i = ((z * fine[1] + y) * fine[0] + x) as usize;
                    for ch in 0..3 {
                        let want = [0.5 * (field(p, 0, ch) + field(p, 2, ch)), field(p, 3, ch)];
                        for d in 0..nd {
                            let got = v[(i * nd + d) * 3 + ch];
                            assert!(
                                (got - want[d]).abs() < 1e-5 * want[d].abs(),
                                "cell {c:?} direction {d} channel {ch}: {got} vs {}",
                                want[d]
                            );
                        }
                    }
                }
            }
        }
        assert!(checked >= 100, "{checked} interior cells");
        // A constant field (each slot holding its group's sum) is read as itself
        // everywhere, the clamped border cells too.
        let constant: Vec<f32> = (0..cells * nd * 3).map(|m| 0.75 * gn3[m % (nd * 3)]).collect();
        let v = far_in(fine, coarse, corner, &constant, &gn3);
        assert!(
            v.iter().all(|&x| (x - 0.75).abs() < 1e-6),
            "constant far field read as {:?}",
            v.iter().find(|&&x| (x - 0.75).abs() >= 1e-6)
        );
    }

    #[test]
    fn the_merge_ramps_of_neighbouring_cascades_sum_to_one_at_every_distance() {
        // A coarser cascade's far part takes light met at t (its cells) with 1 − a1(t); the
        // finer cascade's rays keep a2 of the same light at 2t (their cells): together 1, so
        // where a coarser cell centre is the finer ray's origin the merge is the plain march.
        for switch in [1u32, 2, 6, 12] {
            let (start, ir) = crate::gather::merge_ramp(switch as f32);
            let sw = switch as f32;
            assert!(start >= 0.5 * sw && start < sw, "switch {switch}: ramp start {start}");
            assert_eq!(start, sw - crate::config::CASCADE_MERGE_RAMP.min(0.5 * sw));
            for i in 0..=40 {
                let t = start - 1.0 + (sw - start + 2.0) * i as f32 / 40.0;
                let (a1, _) = ramp_weights(true, false, sw, ir, t);
                let (_, a2) = ramp_weights(true, true, sw, ir, 2.0 * t);
                assert!(((1.0 - a1) + a2 - 1.0).abs() < 1e-6, "switch {switch}, t {t}: far {} + near {a2}", 1.0 - a1);
                assert!((0.0..=1.0).contains(&a1) && (0.0..=1.0).contains(&a2));
            }
            // Before the ramp all light stays near, past it all goes far.
            assert_eq!(ramp_weights(true, true, sw, ir, start).0, 1.0);
            assert_eq!(ramp_weights(true, true, sw, ir, sw).0, 0.0);
        }
    }

    #[test]
    fn scatter_groups_invert_the_direction_groups() {
        let (fine, coarse) = (crate::gather::directions(64), crate::gather::directions(256));
        let (goff, gidx) = crate::gather::direction_groups(&fine, &coarse);
        let (off, idx, gn3) = crate::gather::scatter_groups(&fine, &coarse);
        assert_eq!((off.len(), gn3.len()), (257, 192));
        for d in 0..64 {
            let g = &gidx[goff[d] as usize..goff[d + 1] as usize];
            assert!(gn3[3 * d..3 * d + 3].iter().all(|&n| n == g.len() as f32));
            for j in 0..256u32 {
                let slots = &idx[off[j as usize] as usize..off[j as usize + 1] as usize];
                assert_eq!(g.contains(&j), slots.contains(&(d as u32)), "fine {d}, coarse {j}");
            }
        }
    }

    const GATHER_PLANAR_FOR_TESTS: f32 = crate::sh::GATHER_PLANAR;
}
