//! CPU twin of `kernels/gather_probes.cl` (the gather's probe hierarchy, decisions 0020,
//! 0026), bit-exact: the same packed records, geodesic direction tables
//! ([`crate::gather::probe_directions`]), lanes' frame, segment march, visibility-weighted
//! far-field merge and operation order, one rayon task per probe (the kernels' row copies
//! and lane layouts are layouts only: the twin reads the packed records).

use crate::config::{PROBE_LEVELS, PROBE_VISIBILITY_FLOOR};
use crate::gather::{Level, ProbeSchedule as Schedule, DIRECTION_FLOATS, MARCH_WORDS};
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

/// Mirrors the kernel's `probe_ray` (and `probe_path`, which it equals where `from` is 0)
/// of one lane: from probe centre `o` (level-0 cells) along unit `u` through the packed
/// records of level `rec` (cells `size` level-0 cells wide, corner 0), stepping in cells
/// relative to the record cell holding `o`, from the place of `o` in it (as the kernel's
/// lanes share their steps). Occluders count over the distances `from..hi` from the probe,
/// light over `lo..hi` (`from` ≤ `lo`). A cell the ray crosses only in part there counts by the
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
    // The probe's record cell k and its place f in it, then the cell d (relative to k)
    // holding the point at `from`: the march runs in d, the cell is k + d.
    let k: [i32; 3] = std::array::from_fn(|a| (o[a] / size).floor() as i32);
    let f: [f32; 3] = std::array::from_fn(|a| o[a] - k[a] as f32 * size);
    let mut d: [i32; 3] = std::array::from_fn(|a| ((f[a] + from * u[a]) / size).floor() as i32);
    let cell = |d: &[i32; 3]| -> [i32; 3] { std::array::from_fn(|a| k[a] + d[a]) };
    let inside = |c: &[i32; 3]| (0..3).all(|a| c[a] >= 0 && c[a] < dims[a]);
    let mut s = Segment { light: [0.0; 3], t: 0.0, visits: 0 };
    if !inside(&cell(&d)) {
        return s;
    }
    let mut tn: [f32; 3] = std::array::from_fn(|a| {
        let b = if step[a] > 0 { (d[a] + 1) as f32 * size } else { d[a] as f32 * size };
        (b - f[a]).abs() * inv[a]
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
        let c = cell(&d);
        let wo = (rec.off + ((c[2] * dims[1] + c[1]) * dims[0] + c[0]) as usize) * MARCH_WORDS;
        let wd = &words[wo..wo + MARCH_WORDS];
        let r = super::gather::unpack(wd);
        let cosv = (-(r[6] * ux + r[7] * uy + r[8] * uz)).max(0.0);
        let pc = (wd[10] >> 16) == crate::sh::MARCH_PLANE_FLAG;
        let hide = (wd[10] >> 16) == crate::sh::MARCH_HIDE_FLAG;
        // The probe's own cell, a volume whose lobe it cannot see, gives only its isotropic part.
        let iso = pc || (own && hide);
        for ch in 0..3 {
            s.light[ch] += t * (we * if iso { r[ch] } else { r[ch] + r[3 + ch] * cosv });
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
            let cc: [f32; 3] = std::array::from_fn(|a| (d[a] as f32 + 0.5) * size - f[a]);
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
        let a = super::gather::nearest_axis(tn);
        tin = te;
        d[a] += step[a];
        tn[a] += dt[a];
        if !inside(&cell(&d)) {
            return s;
        }
    }
}

/// The transmittances (into `seen`, 8) of the straight paths from `o` (level-0 cells) to the
/// coarser probes `probes` of dims `cd`, `cs` level-0 cells apart, whose trilinear weight
/// is non-zero (the others 0), through the grid's own records `level0` (no light): whether
/// a probe sees each coarser one. Returns the cells visited.
fn paths_to(
    words: &[u32],
    level0: &Level,
    o: [f32; 3],
    (probes, weights): (&[u32; 8], &[f32; 8]),
    (cd, cs): ([i32; 3], f32),
    seen: &mut [f32],
) -> u64 {
    let mut visits = 0;
    for k in 0..8 {
        seen[k] = 0.0;
        if weights[k] != 0.0 {
            let pi = probes[k] as i32;
            let q = [pi % cd[0], (pi / cd[0]) % cd[1], pi / (cd[0] * cd[1])];
            let dv: [f32; 3] = std::array::from_fn(|a| (q[a] as f32 + 0.5) * cs - o[a]);
            let len = (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]).sqrt();
            let sg = segment(words, level0, 1.0, o, dv.map(|x| x / len), 0.0, 0.0, len);
            visits += sg.visits;
            seen[k] = sg.t;
        }
    }
    visits
}

/// The coarser level's far field along direction `d` (of `nd`) per channel:
/// Σ w·seen·(v·F) / max(Σ w·seen·v, floor) over the coarser probes (`fin`'s slots hold v·F
/// and v, each averaged over the slot's 4 directions).
fn far_field(fin: &[f32], nd: usize, d: usize, (probes, weights): (&[u32; 8], &[f32; 8]), seen: &[f32]) -> [f32; 3] {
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
    e.map(|x| x / norm)
}

/// Adds one level-0 ray's radiance `f` (per channel), projected with its direction's
/// weights `dd`, to a probe's SH `v` (12 floats, with `band2` 27: band 2's 15 after them).
fn project(v: &mut [f32], f: [f32; 3], dd: &[f32], band2: bool) {
    for k in 0..4 {
        let w = dd[4 + k];
        v[k] += f[0] * w;
        v[4 + k] += f[1] * w;
        v[8 + k] += f[2] * w;
    }
    if band2 {
        for k in 0..5 {
            let w = dd[8 + k];
            v[12 + k] += f[0] * w;
            v[17 + k] += f[1] * w;
            v[22 + k] += f[2] * w;
        }
    }
}

/// Mirrors one launch of `gather_probes`: the probes of level `l` ([`PROBE_LEVELS`]), the
/// rays `sched` names along `dirs`, merged with the coarser level's far field `fin` (none
/// at the top); above level 0 each ray's light weighted by the probe's own visibility
/// along it and reduced per group of 4 directions into `values`' slots (the others kept),
/// at level 0 projected onto SH (`values` rewritten: the rays' share of the grid). `paths`:
/// each probe's 8 path transmittances to the coarser probes, recomputed where `sched`
/// says, read elsewhere; `order`: the positions' groups ([`crate::gather::temporal_order`];
/// `None`: in index order); `grid_bands`: the grid's SH bands (its hand-over distances,
/// [`crate::config::probe_bounds`], and with 3 level 0's band 2 after its 12 floats per
/// cell) and whether the light is re-emitted (with the bands, the record levels,
/// [`crate::config::probe_record_levels`]). Returns the cells visited.
#[allow(clippy::too_many_arguments)]
fn probe_level(
    levels: &[Level],
    words: &[u32],
    l: usize,
    dirs: &[f32],
    fin: Option<&[f32]>,
    sched: Schedule,
    order: Option<&[u32]>,
    paths: &mut [f32],
    (grid_bands, reemitted): (u32, bool),
    values: &mut [f32],
) -> u64 {
    let pd = levels[l].dims;
    let rl = crate::config::probe_record_levels(grid_bands, reemitted)[l] as usize;
    let (psize, rsize) = ((1u32 << l) as f32, (1u32 << rl) as f32);
    // The hand-over distances follow the grid's bands (level 0's own projection is `bands`).
    let bounds = crate::config::probe_bounds(grid_bands);
    let lo = if l == 0 { 0.0 } else { bounds[l - 1] };
    let hi = bounds.get(l).copied().unwrap_or(f32::INFINITY);
    let nd = dirs.len() / DIRECTION_FLOATS;
    // Level 0: 12 floats per cell, or with 3 bands 27 (the 12, then band 2's 15).
    let band2 = l == 0 && grid_bands == 3;
    let (per, group) = if l == 0 { (if band2 { 27 } else { 12 }, 1) } else { (nd / 4 * 4, 4) };
    let n = (pd[0] * pd[1] * pd[2]) as usize;
    let path_chunks: Vec<&mut [f32]> =
        if fin.is_some() { paths.chunks_mut(8).collect() } else { (0..n).map(|_| <&mut [f32]>::default()).collect() };
    values
        .par_chunks_mut(per)
        .zip(path_chunks.into_par_iter())
        .enumerate()
        .map(|(i, (v, seen))| {
            let c = [(i as i32) % pd[0], (i as i32 / pd[0]) % pd[1], i as i32 / (pd[0] * pd[1])];
            let o = c.map(|x| (x as f32 + 0.5) * psize);
            let mut visits = 0;
            // The coarser probes around this one, their trilinear weights and whether this
            // probe sees each: the transmittance of the straight path between them through
            // the grid's own records (no light), so that a probe behind a wall gives nothing.
            let refresh = sched.pstride != 0 && (i as u32 / 16) % sched.pstride == sched.pphase;
            let near = fin.map(|_| {
                let (probes, weights) = super::gather::far_probes(c, levels[l + 1].dims, [0; 3]);
                if refresh {
                    let (cd, cs) = (levels[l + 1].dims, (2u32 << l) as f32);
                    visits += paths_to(words, &levels[0], o, (&probes, &weights), (cd, cs), seen);
                }
                (probes, weights)
            });
            if l == 0 {
                v.fill(0.0);
            }
            let (mut ra, mut rv, mut ws) = ([0f32; 3], 0f32, 0f32);
            let groups = (sched.phase as usize..nd / group).step_by(sched.stride.max(1) as usize);
            let groups = groups.map(|i| order.map_or(i, |o| o[i] as usize));
            for d in groups.flat_map(|g| g * group..(g + 1) * group) {
                let dd = &dirs[d * DIRECTION_FLOATS..][..DIRECTION_FLOATS];
                let u = [dd[0], dd[1], dd[2]];
                let s = segment(words, &levels[rl], rsize, o, u, lo, lo, hi);
                visits += s.visits;
                let mut f = s.light;
                if let (Some(fin), Some((probes, weights))) = (fin, &near) {
                    if s.t != 0.0 {
                        let e = far_field(fin, nd, d, (probes, weights), seen);
                        for ch in 0..3 {
                            f[ch] += s.t * e[ch];
                        }
                    }
                }
                if l == 0 {
                    project(v, f, dd, band2);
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
        .sum()
}

/// Mirrors one launch of `gather_sides`: level 0's probes at the two-sided cells' sites
/// (`sites`, 4 floats each, [`crate::gather::side_sites`]; level-0 cells in the lanes'
/// frame) as [`probe_level`] computes a level-0 probe, but each from its own place: rays
/// along the groups of `dirs` that `sched` names, the far field `fin` of level 1 at the 8
/// coarser probes around the site, each weighted by the path transmittance from the site:
/// `paths` (8 a site), recomputed where `sched` says for the group of 16 slots the site's
/// slot (`slots`, [`crate::gather::side_groups`]) lies in, read elsewhere. Rewrites
/// `values` (12 floats a site, with 3 `grid_bands` 27: the 12, then band 2's 15); returns
/// the cells visited.
#[allow(clippy::too_many_arguments)]
fn side_probes(
    levels: &[Level],
    words: &[u32],
    dirs: &[f32],
    fin: &[f32],
    sched: Schedule,
    order: Option<&[u32]>,
    (sites, slots): (&[f32], &[usize]),
    paths: &mut [f32],
    grid_bands: u32,
    values: &mut [f32],
) -> u64 {
    // Level 0 reads the grid's own records whatever the light.
    let rl = crate::config::probe_record_levels(grid_bands, false)[0] as usize;
    let rsize = (1u32 << rl) as f32;
    let hi = crate::config::probe_bounds(grid_bands)[0];
    let nd = dirs.len() / DIRECTION_FLOATS;
    let band2 = grid_bands == 3;
    let per = if band2 { 27 } else { 12 };
    let cd = levels[1].dims;
    values
        .par_chunks_mut(per)
        .zip(sites.par_chunks(4))
        .zip(paths.par_chunks_mut(8))
        .zip(slots.par_iter())
        .map(|(((v, site), seen), &slot)| {
            let o = [site[0], site[1], site[2]];
            let mut visits = 0;
            let (probes, weights) = super::gather::far_probes_at(o, cd);
            let refresh = sched.pstride != 0 && (slot as u32 / 16) % sched.pstride == sched.pphase;
            if refresh {
                visits += paths_to(words, &levels[0], o, (&probes, &weights), (cd, 2.0), seen);
            }
            v.fill(0.0);
            let groups = (sched.phase as usize..nd).step_by(sched.stride.max(1) as usize);
            for d in groups.map(|i| order.map_or(i, |o| o[i] as usize)) {
                let dd = &dirs[d * DIRECTION_FLOATS..][..DIRECTION_FLOATS];
                let s = segment(words, &levels[rl], rsize, o, [dd[0], dd[1], dd[2]], 0.0, 0.0, hi);
                visits += s.visits;
                let mut f = s.light;
                if s.t != 0.0 {
                    let e = far_field(fin, nd, d, (&probes, &weights), seen);
                    for ch in 0..3 {
                        f[ch] += s.t * e[ch];
                    }
                }
                project(v, f, dd, band2);
            }
            visits
        })
        .sum()
}

/// What the probe hierarchy keeps between the frames of one grid and settings (the
/// animated mode, [`crate::Config::temporal`]; the kernels keep the same in their buffers).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ProbeState {
    /// Frames computed so far; the first gathers every ray.
    pub frame: u64,
    /// Per level, the far field for the next finer level (empty at level 0).
    far: Vec<Vec<f32>>,
    /// Per level below the top, each probe's path transmittances to the coarser probes.
    paths: Vec<Vec<f32>>,
    /// The `k` partial grids (12 floats per row each, 27 with band 2: the cells, then the
    /// two-sided cells' sites), `k` = [`crate::Config::temporal`].
    parts: Vec<f32>,
    /// The sites these parts are of (new sites start the sequence again, as the kernels'
    /// `GatherBuffers::set_sites` does) and each site's 8 path transmittances.
    sites: Vec<f32>,
    side_paths: Vec<f32>,
}

/// The sum of `k` partial grids of `n` floats each, in order (mirrors `gather_probe_sum`).
fn sum_parts(parts: &[f32], k: usize, n: usize) -> Vec<f32> {
    (0..n)
        .into_par_iter()
        .map(|i| {
            let mut s = 0f32;
            for j in 0..k {
                s += parts[j * n + i];
            }
            s
        })
        .collect()
}

/// The probe hierarchy of a single grid (`levels`: its record pyramid, at least
/// [`PROBE_LEVELS`] levels; `words`: the packed records; `tables`: each level's
/// [`crate::gather::probe_directions`], finest first) for one frame of a sequence spread
/// over `temporal` frames (1: complete) from `state` (a fresh state: a complete frame),
/// coarsest level first as the kernels run (`ClGather::enqueue_probes`), with level 0's
/// probes at the two-sided cells' `sites` too ([`crate::gather::side_sites`], in the
/// lanes' frame): the radiance SH (12 per row: the cells, then the sites), with `bands` 3
/// its band 2 (15 per row; else empty), and the cells visited. `reemitted`: the gather's
/// [`crate::gather::GatherParams::reemitted`] (with the bands, its record levels).
///
/// The probes are computed in the lanes' frame ([`crate::gather::row_axis`]: the grid's
/// axes turned so that its longest comes first), as the kernels do: the records and tables
/// are turned into it ([`crate::gather::record_to_lanes`], [`crate::gather::table_to_lanes`])
/// and the grids turned back (bit-exact moves; the march's order of operations and ties
/// are the frame's).
#[allow(clippy::too_many_arguments)]
pub fn gather_probes(
    levels: &[Level],
    words: &[u32],
    tables: &[Vec<f32>],
    temporal: u32,
    (bands, reemitted): (u32, bool),
    sites: &[f32],
    state: &mut ProbeState,
) -> (Vec<f32>, Vec<f32>, u64) {
    use crate::gather::{from_lanes, record_to_lanes, row_axis, table_to_lanes, to_lanes};
    let a = row_axis(levels[0].dims);
    if a == 0 {
        return gather_probes_in_frame(levels, words, tables, temporal, (bands, reemitted), sites, state);
    }
    // Every level's records in the frame, one level after the other.
    let mut lwords = Vec::with_capacity(words.len());
    let mut llevels = Vec::with_capacity(levels.len());
    for l in levels {
        let ld = to_lanes(l.dims, a);
        llevels.push(Level { off: lwords.len() / MARCH_WORDS, dims: ld, org: to_lanes(l.org, a) });
        for z in 0..ld[2] {
            for y in 0..ld[1] {
                for x in 0..ld[0] {
                    let g = from_lanes([x, y, z], a);
                    let c = l.off + ((g[2] * l.dims[1] + g[1]) * l.dims[0] + g[0]) as usize;
                    lwords.extend(record_to_lanes(&words[c * MARCH_WORDS..][..MARCH_WORDS], a));
                }
            }
        }
    }
    let ltables: Vec<Vec<f32>> = tables.iter().map(|t| table_to_lanes(t, a)).collect();
    let (o, o2, visits) =
        gather_probes_in_frame(&llevels, &lwords, &ltables, temporal, (bands, reemitted), sites, state);
    // The grids back in the grid's cell order (the sites' rows after the cells as they are).
    let (gd, ld) = (levels[0].dims, llevels[0].dims);
    let cells = (gd[0] * gd[1] * gd[2]) as usize;
    let back = |v: Vec<f32>, per: usize| -> Vec<f32> {
        let mut out = v.clone();
        for (i, c) in v[..cells * per].chunks_exact(per).enumerate() {
            let i = i as i32;
            let q = [i % ld[0], (i / ld[0]) % ld[1], i / (ld[0] * ld[1])];
            let g = from_lanes(q, a);
            let j = ((g[2] * gd[1] + g[1]) * gd[0] + g[0]) as usize;
            out[j * per..][..per].copy_from_slice(c);
        }
        out
    };
    let o2 = if o2.is_empty() { o2 } else { back(o2, 15) };
    (back(o, 12), o2, visits)
}

/// [`gather_probes`] in its lanes' frame (`levels`, `words`, `tables` and `sites`
/// already turned): the grids in the frame's cell order, each site's row after them.
fn gather_probes_in_frame(
    levels: &[Level],
    words: &[u32],
    tables: &[Vec<f32>],
    temporal: u32,
    (bands, reemitted): (u32, bool),
    sites: &[f32],
    state: &mut ProbeState,
) -> (Vec<f32>, Vec<f32>, u64) {
    let k = temporal.max(1);
    let nl = PROBE_LEVELS as usize;
    let count = |l: usize| levels[l].dims.iter().map(|&d| d as usize).product::<usize>();
    let cells = count(0);
    // The output's rows: the cells, then the two-sided cells' sites.
    let rows = cells + sites.len() / 4;
    if state.sites != sites {
        state.sites = sites.to_vec();
        state.frame = 0;
    }
    if state.frame == 0 {
        state.side_paths = vec![0f32; sites.len() / 4 * 8];
        state.far = (0..nl)
            .map(|l| vec![0f32; if l == 0 { 0 } else { count(l) * tables[l - 1].len() / DIRECTION_FLOATS * 4 }])
            .collect();
        state.paths = (0..nl).map(|l| vec![0f32; if l + 1 < nl { count(l) * 8 } else { 0 }]).collect();
        state.parts = vec![0f32; if k > 1 { k as usize * rows * if bands == 3 { 27 } else { 12 } } else { 0 }];
    }
    let (full, phase) = (state.frame == 0 || k == 1, (state.frame % k as u64) as u32);
    // The order the groups are spread over the frames in (the animated mode only).
    let k0 = crate::gather::probe_table_level((tables[0].len() / DIRECTION_FLOATS) as u32);
    let orders: Vec<Vec<u32>> = if k > 1 {
        (0..nl as u32)
            .map(|l| crate::gather::temporal_order(&crate::gather::probe_directions(k0 + l.saturating_sub(1))))
            .collect()
    } else {
        Vec::new()
    };
    let order = |l: usize| orders.get(l).map(|o| &o[..]);
    let part_sched = if full { Schedule::ALL } else { Schedule { phase, stride: k, pphase: phase, pstride: k } };
    let mut visits = 0;
    for l in (1..nl).rev() {
        let (finer, coarser) = state.far.split_at_mut(l + 1);
        let fin = coarser.first().map(|f| &f[..]);
        let (paths, far) = (&mut state.paths[l], &mut finer[l]);
        visits += probe_level(levels, words, l, &tables[l], fin, part_sched, order(l), paths, (bands, reemitted), far);
    }
    let fin = Some(&state.far[1][..]);
    // Level 0's floats per cell: bands 0–1, and with 3 bands band 2 after them.
    let per = if bands == 3 { 27 } else { 12 };
    let fin0 = &state.far[1][..];
    // Each site's slot among the kernels' groups (their paths refresh by groups of 16).
    let mut slots = vec![0usize; sites.len() / 4];
    for (slot, &s) in crate::gather::side_groups(sites).iter().enumerate() {
        if s != crate::Sides::NONE {
            slots[s as usize] = slot;
        }
    }
    let both = if k == 1 {
        let mut out = vec![0f32; rows * per];
        let (grid, side) = out.split_at_mut(cells * per);
        visits += probe_level(
            levels,
            words,
            0,
            &tables[0],
            fin,
            Schedule::ALL,
            None,
            &mut state.paths[0],
            (bands, reemitted),
            grid,
        );
        let sp = &mut state.side_paths;
        visits += side_probes(levels, words, &tables[0], fin0, Schedule::ALL, None, (sites, &slots), sp, bands, side);
        out
    } else {
        // Level 0's share of each part: all k in a complete frame (the paths once), else
        // this frame's; the grid is the sum of the k parts.
        let todo: Vec<u32> = if full { (0..k).collect() } else { vec![phase] };
        for (n, &j) in todo.iter().enumerate() {
            let paths = if full {
                Schedule { phase: j, stride: k, pphase: 0, pstride: if n == 0 { 1 } else { 0 } }
            } else {
                Schedule { phase: j, stride: k, pphase: phase, pstride: k }
            };
            let part = &mut state.parts[j as usize * rows * per..][..rows * per];
            let (grid, side) = part.split_at_mut(cells * per);
            visits += probe_level(
                levels,
                words,
                0,
                &tables[0],
                fin,
                paths,
                order(0),
                &mut state.paths[0],
                (bands, reemitted),
                grid,
            );
            let sp = &mut state.side_paths;
            visits += side_probes(levels, words, &tables[0], fin0, paths, order(0), (sites, &slots), sp, bands, side);
        }
        // Per float the parts in order, as gather_probe_sum adds them (bands 0–1 and band 2
        // in two launches there: the same sums).
        sum_parts(&state.parts, k as usize, rows * per)
    };
    state.frame += 1;
    if bands == 3 {
        let band2 = both.chunks_exact(27).flat_map(|c| c[12..].iter().copied()).collect();
        (both.chunks_exact(27).flat_map(|c| c[..12].iter().copied()).collect(), band2, visits)
    } else {
        (both, Vec::new(), visits)
    }
}
