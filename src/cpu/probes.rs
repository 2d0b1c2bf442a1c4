//! CPU twin of `kernels/gather_probes.cl` (the gather's probe hierarchy, decision 0020),
//! bit-exact: the same packed records, geodesic direction tables
//! ([`crate::gather::probe_directions`]), segment march, visibility-weighted far-field
//! merge and operation order, one rayon task per probe.

use crate::config::{PROBE_BOUNDS, PROBE_LEVELS, PROBE_OCCLUSION_OVERLAP, PROBE_RECORD_LEVELS, PROBE_VISIBILITY_FLOOR};
use crate::gather::{Level, DIRECTION_FLOATS, MARCH_WORDS};
use crate::sh::GATHER_MIN_T;
use rayon::prelude::*;

/// Mirrors `PLANE_SLACK` ([`super::gather`]'s).
const PLANE_SLACK: f32 = 1e-3;

/// One ray's segment ([`segment`]): its radiance per channel, its transmittance at the
/// end (0 where it died or left the grid) and the cells it visited.
struct Segment {
    light: [f32; 3],
    t: f32,
    visits: u64,
}

/// The fraction of a cell crossing `tin..te` inside `a..b` (0 for a crossing of no length).
fn inside_fraction(tin: f32, te: f32, a: f32, b: f32) -> f32 {
    let len = te - tin;
    if len > 0.0 {
        ((te.min(b) - tin.max(a)) / len).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Mirrors the kernel's `probe_segment` of one lane: from probe centre `o` (level-0 cells)
/// along unit `u` through the packed records of level `rec` (cells `size` level-0 cells
/// wide, corner 0). Occluders count over the distances `from..hi` from the probe, light
/// over `lo..hi` (`from` ≤ `lo`). A cell the ray crosses only in part there counts by the
/// fraction of its crossing inside: its volume opacity `α` as `α·w` (`w`: the part in
/// `from..hi`), its volume emission and a plane's isotropic emission times `we` (the part
/// in `lo..hi`); its plane attenuates where the ray crosses it in `from..hi` and emits
/// where in `lo..hi`. From `from` = 0 the probe's own cell emits but does not attenuate as
/// a volume.
#[allow(clippy::too_many_arguments)]
fn segment(words: &[u32], rec: &Level, size: f32, o: [f32; 3], u: [f32; 3], from: f32, lo: f32, hi: f32) -> Segment {
    let dims = rec.dims;
    let step = u.map(|v| if v > 0.0 { 1 } else { -1 });
    let inv = u.map(|v| 1.0 / v.abs().max(1e-12));
    let mut c: [i32; 3] = std::array::from_fn(|a| ((o[a] + from * u[a]) / size).floor() as i32);
    let inside = |c: &[i32; 3]| (0..3).all(|a| c[a] >= 0 && c[a] < dims[a]);
    let mut s = Segment { light: [0.0; 3], t: 0.0, visits: 0 };
    if !inside(&c) {
        return s;
    }
    let mut tn: [f32; 3] = std::array::from_fn(|a| {
        let b = if step[a] > 0 { (c[a] + 1) as f32 * size } else { c[a] as f32 * size };
        (b - o[a]).abs() * inv[a]
    });
    let dt = inv.map(|v| size * v);
    let (ux, uy, uz) = (u[0], u[1], u[2]);
    let mut t = 1f32;
    // Where the ray entered its cell: from the probe's centre at `from` = 0, else at the
    // last boundary behind the point at `from`.
    let mut tin = if from > 0.0 { (tn[0] - dt[0]).max(tn[1] - dt[1]).max(tn[2] - dt[2]) } else { 0.0 };
    let (mut first, mut own) = (true, from <= 0.0);
    loop {
        let te = tn[0].min(tn[1]).min(tn[2]);
        let (cut_from, cut_hi, before) = (first && from > 0.0, te >= hi, tin < lo);
        let w = if cut_from || cut_hi { inside_fraction(tin, te, from, hi) } else { 1.0 };
        let we = if before || cut_hi { inside_fraction(tin, te, lo, hi) } else { 1.0 };
        s.visits += 1;
        let wo = (rec.off + ((c[2] * dims[1] + c[1]) * dims[0] + c[0]) as usize) * MARCH_WORDS;
        let wd = &words[wo..wo + MARCH_WORDS];
        let r = super::gather::unpack(wd);
        let cosv = (-(r[6] * ux + r[7] * uy + r[8] * uz)).max(0.0);
        let pc = (wd[10] >> 16) != 0;
        for ch in 0..3 {
            s.light[ch] += t * (we * if pc { r[ch] } else { r[ch] + r[3 + ch] * cosv });
        }
        let q = ux * ux * r[9]
            + uy * uy * r[10]
            + uz * uz * r[11]
            + 2.0 * (ux * uy * r[12] + ux * uz * r[13] + uy * uz * r[14]);
        let sq = q.max(0.0).sqrt();
        let mut att = false;
        if pc {
            let pn = [f32::from_bits(wd[12]), f32::from_bits(wd[13]), f32::from_bits(wd[14])];
            let un = ux * pn[0] + uy * pn[1] + uz * pn[2];
            let cc: [f32; 3] = std::array::from_fn(|a| (c[a] as f32 + 0.5) * size - o[a]);
            let tc = (f32::from_bits(wd[11]) * size + (cc[0] * pn[0] + cc[1] * pn[1] + cc[2] * pn[2])) / un;
            let lower = if cut_from { from } else { tin - PLANE_SLACK };
            let upper = if cut_hi { hi } else { te + PLANE_SLACK };
            if un.abs() > 1e-6 && tc >= lower && tc < upper {
                if cosv > 0.0 && (!before || tc >= lo) {
                    for ch in 0..3 {
                        s.light[ch] += t * r[3 + ch];
                    }
                }
                t *= 1.0 - (sq / un.abs()).min(1.0);
                att = true;
            }
        }
        if !own && !pc {
            t *= 1.0 - sq.min(1.0) * w;
            att = true;
        }
        if att && t < GATHER_MIN_T {
            return s;
        }
        if cut_hi {
            s.t = t;
            return s;
        }
        first = false;
        own = false;
        let a = if tn[0] < tn[1] {
            if tn[0] < tn[2] {
                0
            } else {
                2
            }
        } else if tn[1] < tn[2] {
            1
        } else {
            2
        };
        tin = te;
        c[a] += step[a];
        tn[a] += dt[a];
        if !inside(&c) {
            return s;
        }
    }
}

/// What one probe level returns ([`probe_level`]).
struct LevelOut {
    /// Level 0: radiance SH, 12 per cell; above: the far field for the next finer level,
    /// `[(probe·nd/4 + d/4)·4 + (r, g, b, v)]`.
    values: Vec<f32>,
    visits: u64,
}

/// Mirrors one launch of `gather_probes`: every probe of level `l` ([`PROBE_LEVELS`]),
/// its rays along `dirs`, merged with the coarser level's far field `fin` (none at the
/// top); above level 0 each ray's light weighted by the probe's own visibility along it
/// and reduced per group of 4 directions, at level 0 projected onto SH.
fn probe_level(levels: &[Level], words: &[u32], l: usize, dirs: &[f32], fin: Option<&[f32]>) -> LevelOut {
    let pd = levels[l].dims;
    let rl = PROBE_RECORD_LEVELS[l] as usize;
    let (psize, rsize) = ((1u32 << l) as f32, (1u32 << rl) as f32);
    let lo = if l == 0 { 0.0 } else { PROBE_BOUNDS[l - 1] };
    let hi = PROBE_BOUNDS.get(l).copied().unwrap_or(f32::INFINITY);
    let from = (lo - PROBE_OCCLUSION_OVERLAP * psize).max(0.0);
    let nd = dirs.len() / DIRECTION_FLOATS;
    let per = if l == 0 { 12 } else { nd / 4 * 4 };
    let n = (pd[0] * pd[1] * pd[2]) as usize;
    let mut values = vec![0f32; n * per];
    let visits = values
        .par_chunks_mut(per)
        .enumerate()
        .map(|(i, v)| {
            let c = [(i as i32) % pd[0], (i as i32 / pd[0]) % pd[1], i as i32 / (pd[0] * pd[1])];
            let o = c.map(|x| (x as f32 + 0.5) * psize);
            let mut visits = 0;
            // The coarser probes around this one, their trilinear weights and whether this
            // probe sees each: the transmittance of the straight path between them through
            // the grid's own records (no light), so that a probe behind a wall gives nothing.
            let near = fin.map(|_| {
                let (probes, weights) = super::gather::far_probes(c, levels[l + 1].dims, [0; 3]);
                let (cd, cs) = (levels[l + 1].dims, (2u32 << l) as f32);
                let mut seen = [0f32; 8];
                for k in 0..8 {
                    if weights[k] != 0.0 {
                        let pi = probes[k] as i32;
                        let q = [pi % cd[0], (pi / cd[0]) % cd[1], pi / (cd[0] * cd[1])];
                        let dv: [f32; 3] = std::array::from_fn(|a| (q[a] as f32 + 0.5) * cs - o[a]);
                        let len = (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]).sqrt();
                        let sg = segment(words, &levels[0], 1.0, o, dv.map(|x| x / len), 0.0, 0.0, len);
                        visits += sg.visits;
                        seen[k] = sg.t;
                    }
                }
                (probes, weights, seen)
            });
            let (mut ra, mut rv, mut ws) = ([0f32; 3], 0f32, 0f32);
            for (d, dd) in dirs.chunks_exact(DIRECTION_FLOATS).enumerate() {
                let u = [dd[0], dd[1], dd[2]];
                let s = segment(words, &levels[rl], rsize, o, u, from, lo, hi);
                visits += s.visits;
                let mut f = s.light;
                if let (Some(fin), Some((probes, weights, seen))) = (fin, &near) {
                    if s.t != 0.0 {
                        // Σ w·seen·(v·F) / max(Σ w·seen·v, floor) over the coarser probes (the
                        // slots hold v·F and v, each averaged over the slot's 4 directions).
                        let (mut e, mut wsum) = ([0f32; 3], 0f32);
                        for k in 0..8 {
                            if weights[k] != 0.0 {
                                let slot = &fin[(probes[k] as usize * nd + d) * 4..][..4];
                                let wp = weights[k] * seen[k];
                                wsum += wp * slot[3];
                                for ch in 0..3 {
                                    e[ch] += wp * slot[ch];
                                }
                            }
                        }
                        let norm = wsum.max(PROBE_VISIBILITY_FLOOR);
                        for ch in 0..3 {
                            f[ch] += s.t * (e[ch] / norm);
                        }
                    }
                }
                if l == 0 {
                    for k in 0..4 {
                        let w = dd[4 + k];
                        v[k] += f[0] * w;
                        v[4 + k] += f[1] * w;
                        v[8 + k] += f[2] * w;
                    }
                } else {
                    // This probe's visibility along the ray: its transmittance up to `lo`.
                    let vis = segment(words, &levels[rl], rsize, o, u, 0.0, 0.0, lo);
                    visits += vis.visits;
                    let w = dd[4];
                    for ch in 0..3 {
                        ra[ch] += (vis.t * f[ch]) * w;
                    }
                    rv += vis.t * w;
                    ws += w;
                    if d & 3 == 3 {
                        for ch in 0..3 {
                            v[d / 4 * 4 + ch] = ra[ch] / ws;
                        }
                        v[d / 4 * 4 + 3] = rv / ws;
                        (ra, rv, ws) = ([0.0; 3], 0.0, 0.0);
                    }
                }
            }
            visits
        })
        .sum();
    LevelOut { values, visits }
}

/// The probe hierarchy of a single grid (`levels`: its record pyramid, at least
/// [`PROBE_LEVELS`] levels; `words`: the packed records; `tables`: each level's
/// [`crate::gather::probe_directions`], finest first), coarsest level first as the
/// kernels run: the radiance SH grid (12 per cell) and the cells visited in all.
pub fn gather_probes(levels: &[Level], words: &[u32], tables: &[Vec<f32>]) -> (Vec<f32>, u64) {
    let mut far: Option<Vec<f32>> = None;
    let mut visits = 0;
    for l in (0..PROBE_LEVELS as usize).rev() {
        let out = probe_level(levels, words, l, &tables[l], far.as_deref());
        visits += out.visits;
        far = Some(out.values);
    }
    (far.unwrap_or_default(), visits)
}
