//! Stage 4 — the bounces after the first ([`crate::Config::bounces`], `kernels/bounce.cl`;
//! CPU twin `src/cpu/bounce.rs`; decision 0025).
//!
//! The RSM's VPLs are the light's first bounce, and they only cover what the lights see.
//! Every later bounce leaves every surface: bounce `j + 1` re-emits, from the scene's
//! surfels ([`surfels`]: every side of every triangle, merged per cell and normal class),
//! albedo × the irradiance that bounce `j`'s grid gives there, read exactly as the product
//! reads a surface ([`crate::ShGrid::irradiance`] at [`crate::Transport::default_offset_cells`]
//! along the normal, clamped, band 2 where the grid has it). The re-emitted light is
//! injected as VPLs `(Φ/π)·lobe(n)` at the transport's VPL offset
//! ([`crate::inject::vpl_offset`]; the same spread over up to 4 cells as
//! `kernels/inject.cl`'s `vpl_spread`) into a light grid the gather transports with the
//! first bounce's occluders (the directional propagation: through the frame's geometry
//! volume); the frame's grid is the sum of the bounces. The animated mode accumulates
//! them over the frames instead ([`Feedback`]), on a coarser grid ([`FeedbackGrid`],
//! decision 0035). [`crate::Bounces::All`] gathers
//! [`ALL_EXACT_BOUNCES`] bounces after the first and adds the rest of the series as the
//! geometric tail of the last one: it multiplies it by
//! `1/(1 − r)`, `r` per channel the ratio of the flux the next bounce would re-emit to the
//! flux the last one did (at most [`MAX_TAIL_RATIO`]).
//!
//! Deterministic: the surfel table and every cell's emission list are built on the host in
//! triangle order (the merge in f64, the read's weights as [`GridSpec::trilinear`] gives
//! them); each surfel's read and each cell's sum run in a fixed order (no atomics).

use crate::cl::{kernel_args, launch, Cl, Kernel, StageEvents};
use crate::error::Result;
use crate::grid::GridSpec;
use crate::propagate::Padded;
use crate::rsm::View;
use crate::scene::Triangle;
use ocl::Buffer;
use std::collections::BTreeMap;

/// Surfel sampling pitch (cells): each triangle is sampled at the centroids of its regular
/// subdivision with pieces at most this long (then merged per cell and normal class).
pub const SURFEL_PITCH_CELLS: f64 = 0.5;
/// Normal classes of the merge: a sample's normal rounded per component to multiples of
/// `1/SURFEL_NORMAL_STEPS` (flat walls merge into one surfel per cell).
pub const SURFEL_NORMAL_STEPS: f64 = 2.0;
/// Level-0 directions of the probe hierarchy's gathers of the bounces after the first
/// ([`gather_params`]): a quarter of the first bounce's cost, within 0.01 of its accuracy
/// (decision 0025).
pub const BOUNCE_DIRECTIONS: u32 = 8;
/// Floats per surfel in [`Surfels::table`] (`kernels/bounce.cl` has the layout).
pub const SURFEL_FLOATS: usize = 20;
/// Bounces after the first that [`crate::Bounces::All`] gathers before its geometric tail
/// (decision 0025).
pub const ALL_EXACT_BOUNCES: u32 = 2;
/// Largest per-channel ratio between consecutive bounces the geometric tail of
/// [`crate::Bounces::All`] assumes (a closed white room would otherwise sum to infinity).
pub const MAX_TAIL_RATIO: f64 = 0.95;

pub use crate::grid::BounceStats;

/// The gather parameters of the bounces after the first in a frame gathering with `g`:
/// at most [`BOUNCE_DIRECTIONS`] level-0 directions (the re-emitted light is smooth; the
/// probe hierarchy's coarser levels 4× and 16× that), `reemitted` (its coarsest level on
/// coarser records), the rest the frame's.
/// Every such gather is complete (`temporal` at most 1: the animated mode's first frame
/// gathers its bounces so, [`Feedback`]).
pub fn gather_params(g: &crate::gather::GatherParams) -> crate::gather::GatherParams {
    let directions = if g.probes { BOUNCE_DIRECTIONS.min(g.directions) } else { g.directions };
    crate::gather::GatherParams { directions, temporal: g.temporal.min(1), reemitted: true, ..*g }
}

/// SH bands of the animated mode's feedback gather ([`feedback_params`]): the re-emitted
/// light is smooth; 2 bands cost less than 3 and measured as close (decision 0025).
pub const FEEDBACK_BANDS: u32 = 2;

/// Level-0 directions of the animated mode's feedback gather on a coarsened grid
/// ([`feedback_spec`]): the bounces' 8 scored worse there on every measured scene
/// (decision 0035).
pub const FEEDBACK_COARSE_DIRECTIONS: u32 = 32;

/// How many times the frames of `g`'s rays the animated mode's feedback gather spreads its
/// rays over ([`feedback_params`]): its light changes only as fast as the bounces
/// accumulate, and half the rays a frame kept its accuracy and stability (decision 0036).
pub const FEEDBACK_TEMPORAL_FACTOR: u32 = 2;

/// The animated mode's feedback gather ([`Feedback`]) in a frame gathering with `g` on
/// grid `spec`: the bounces' parameters ([`gather_params`]) in [`FEEDBACK_BANDS`] bands,
/// with [`FEEDBACK_COARSE_DIRECTIONS`] (at most `g`'s) where [`feedback_spec`] coarsens the
/// grid, spread over [`FEEDBACK_TEMPORAL_FACTOR`]× `g`'s frames (at most one direction a
/// frame; never fewer frames than `g`'s).
pub fn feedback_params(g: &crate::gather::GatherParams, spec: &GridSpec) -> crate::gather::GatherParams {
    let b = gather_params(g);
    let coarse = FEEDBACK_COARSE_DIRECTIONS.min(g.directions);
    let directions = if g.probes && feedback_coarsening(spec) > 1 { coarse } else { b.directions };
    let spread = (g.temporal * FEEDBACK_TEMPORAL_FACTOR).min(directions);
    let temporal = if g.temporal > 1 { g.temporal.max(spread) } else { g.temporal };
    crate::gather::GatherParams { temporal, bands: FEEDBACK_BANDS, directions, ..b }
}

/// Whether frames of `g` accumulate their bounces through the previous frame's grid
/// ([`Feedback`]): the animated mode ([`crate::Config::temporal`] > 1) with more than one
/// bounce.
pub fn accumulates(g: &crate::gather::GatherParams) -> bool {
    g.temporal > 1 && g.bounces.more_than_one()
}

/// Bounces after the first that the animated mode's seed gathers before its geometric
/// tail ([`series`]): with [`seed_params`] the seed lies near the feedback's own fixed
/// point, so the sequence's first frames do not drift towards it (decision 0029).
pub const FEEDBACK_SEED_BOUNCES: u32 = 5;

/// The gather parameters of the animated mode's seed on grid `spec`: the feedback
/// gather's ([`feedback_params`]), complete (`temporal` 1).
pub fn seed_params(g: &crate::gather::GatherParams, spec: &GridSpec) -> crate::gather::GatherParams {
    crate::gather::GatherParams { temporal: 1, ..feedback_params(g, spec) }
}

/// How many times the frame's cell edge the animated mode's feedback grid's cells are
/// where it keeps [`FEEDBACK_MIN_CELLS`] ([`feedback_spec`]): its light has bounced at
/// least once and is smooth, and 8× fewer cells divide the feedback's records, rays and
/// sums by about 8 (decision 0035).
pub const FEEDBACK_COARSENING: u32 = 2;

/// Cells along its longest axis a coarsened feedback grid keeps at least: the fast preset's
/// 16-cell frames lost accuracy on an 8-cell one (decision 0035).
pub const FEEDBACK_MIN_CELLS: u32 = 16;

/// The weight of the scene triangles' occluders ([`crate::voxel::occluders`]) in the
/// animated mode's feedback grid, which has no RSM surfels' occluders: the bounces' light
/// meets lit and unlit surfaces alike (0.25, the unlit cells' weight of the bounces'
/// gathers, [`crate::voxel::SCENE_OCCLUDER_WEIGHT`], leaked; 1 over-occluded: decision
/// 0035).
pub const FEEDBACK_OCCLUDER_WEIGHT: f32 = 0.5;

/// The factor [`feedback_spec`] coarsens a frame grid `spec` by: [`FEEDBACK_COARSENING`]
/// where that leaves [`FEEDBACK_MIN_CELLS`] along its longest axis, else 1.
pub fn feedback_coarsening(spec: &GridSpec) -> u32 {
    let longest = spec.dims.into_iter().max().unwrap_or(0);
    if longest.div_ceil(FEEDBACK_COARSENING) >= FEEDBACK_MIN_CELLS {
        FEEDBACK_COARSENING
    } else {
        1
    }
}

/// The cells of grid `spec` along each axis whose samples [`surfels`] merges (with their
/// normal class) in a frame gathering with `g`: the animated mode's, whose surfels
/// re-emit into its feedback grid, merge per cell of it ([`feedback_coarsening`]: a
/// quarter of the surfels to read and emit, decision 0036); else 1.
pub fn surfel_merge(g: &crate::gather::GatherParams, spec: &GridSpec) -> u32 {
    if accumulates(g) {
        feedback_coarsening(spec)
    } else {
        1
    }
}

/// The animated mode's feedback grid for a frame on `spec` ([`FeedbackGrid`]): the same
/// corner, cells [`feedback_coarsening`]× as wide, as many as cover `spec`.
pub fn feedback_spec(spec: &GridSpec) -> GridSpec {
    let k = feedback_coarsening(spec);
    GridSpec { dims: spec.dims.map(|d| d.div_ceil(k)), origin: spec.origin, cell_size: spec.cell_size * k as f32 }
}

/// Where the animated mode's feedback and its seed gather (decision 0035): the surfels of
/// the frame's grid re-emit into this grid ([`feedback_spec`]), which is gathered with its
/// scene occluders as its own (`sop`) and, weighted by [`FEEDBACK_OCCLUDER_WEIGHT`], as its
/// surfels' (`occ`: the gather's RSM occluders, none here), and with its own two-sided
/// cells; each row of the frame's grid then reads it trilinearly (through its two-sided
/// cells' sites, as a surface reads a grid).
#[derive(Clone, Debug, PartialEq)]
pub struct FeedbackGrid {
    /// Its grid.
    pub spec: GridSpec,
    /// Its scene occluders ([`crate::voxel::occluders`]).
    pub sop: Vec<f32>,
    /// `sop` × [`FEEDBACK_OCCLUDER_WEIGHT`]: the gather's occluders.
    pub occ: Vec<f32>,
    /// Its two-sided cells ([`crate::gather::side_planes`] where the feedback gather is
    /// two-sided, as the frame's).
    pub sides: crate::Sides,
    /// The surfels' emission lists into this grid's cells.
    pub emission: Emission,
    /// Per row of the frame's grid (its cells, then its sites), the 8 rows of this grid's
    /// output it reads ([`crate::gather::side_rows`]).
    pub rows: Vec<u32>,
    /// Their trilinear weights (8 a row; [`GridSpec::trilinear`] at the row's place).
    pub weights: Vec<f32>,
    /// Surfels whose emission point lies outside this grid (not re-emitted into it: counted).
    pub outside: usize,
}

/// The [`FeedbackGrid`] of the surfels `surf` of `tris` on a frame grid `spec` with
/// two-sided cells `sides`, for the feedback gather `fg` ([`feedback_params`]); `voff` the
/// VPL offset in its cells, as the frame's ([`crate::inject::vpl_offset`]).
pub fn feedback_grid(
    tris: &[Triangle],
    surf: &Surfels,
    (spec, sides): (&GridSpec, &crate::Sides),
    fg: &crate::gather::GatherParams,
    voff: f32,
) -> FeedbackGrid {
    let cs = feedback_spec(spec);
    let occ = crate::voxel::occluders(tris, &cs);
    // As the frame's gather takes its sides (`TransportParams::sides` of one grid).
    let csides = if fg.two_sided() { crate::gather::side_planes(&cs, &occ) } else { crate::Sides::default() };
    let (s, o) = (cs.cell_size as f64, cs.origin.to_array().map(|v| v as f64));
    let mut lists: Vec<Vec<(u32, f32)>> = vec![Vec::new(); cs.cell_count()];
    let mut outside = 0;
    for (id, e) in surf.emitters.chunks_exact(6).enumerate() {
        let (p, n) = ([e[0], e[1], e[2]].map(|v| v as f64), [e[3], e[4], e[5]].map(|v| v as f64));
        let f: [f64; 3] = std::array::from_fn(|q| (p[q] + voff as f64 * s * n[q] - o[q]) / s);
        if (0..3).any(|q| !(f[q] >= 0.0 && f[q] < cs.dims[q] as f64)) {
            outside += 1;
            continue;
        }
        for (cell, w) in spread(f, n, cs.dims) {
            lists[cell].push((id as u32, (w / std::f64::consts::PI) as f32));
        }
    }
    let emission = flatten(lists);
    let [nx, ny, _] = spec.dims.map(|d| d as usize);
    let cells = (0..spec.cell_count())
        .map(|i| [(i % nx) as f32, ((i / nx) % ny) as f32, (i / (nx * ny)) as f32].map(|c| c + 0.5));
    let (mut rows, mut weights) = (Vec::new(), Vec::new());
    for q in cells.chain(crate::gather::side_positions(spec, sides)) {
        let w = spec.origin + spec.cell_size * glam::Vec3::from_array(q);
        for (c, wt) in cs.trilinear(w) {
            rows.push(csides.row(&cs, c, w) as u32);
            weights.push(wt);
        }
    }
    let weighted = occ.iter().map(|v| v * FEEDBACK_OCCLUDER_WEIGHT).collect();
    FeedbackGrid { spec: cs, sop: occ, occ: weighted, sides: csides, emission, rows, weights, outside }
}

/// How a one-grid gather frame `g` on grid `spec` gathers its bounces after the first:
/// the gather's parameters, how many bounces it gathers and whether the last takes the
/// geometric tail. A complete frame: [`gather_params`] and [`plan`] of `g.bounces`; with
/// `seed`, the animated mode's seed of its [`Feedback`] (on its [`FeedbackGrid`]):
/// [`seed_params`], [`FEEDBACK_SEED_BOUNCES`] and the tail.
pub fn series(
    g: &crate::gather::GatherParams,
    seed: bool,
    spec: &GridSpec,
) -> (crate::gather::GatherParams, u32, bool) {
    if seed {
        (seed_params(g, spec), FEEDBACK_SEED_BOUNCES, true)
    } else {
        let (gathers, tail) = plan(g.bounces);
        (gather_params(g), gathers, tail)
    }
}

/// What the animated mode's bounces keep from one frame to the next. After a frame's
/// gather of its VPLs, the surfels' read of the last frame's grid (all bounces so far),
/// capped by [`received_cap`], is re-emitted into the [`FeedbackGrid`] and gathered there
/// by the feedback gather ([`feedback_params`]: 2 bands, a part of its rays a frame like
/// the frame's own gather), read back and added; the surfels' read of that sum is kept for the
/// next frame. The two gathers stay apart because the gather is not linear in its light
/// (one record per cell of the summed light). The sequence's first frame, and one with
/// new surfels (other triangles or lights), has no feedback: it reads its first bounce
/// plus a seed of the bounces, the series of the feedback's own gather in complete frames
/// ([`series`] with `seed`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Feedback {
    /// The table of the surfels it belongs to ([`Surfels::table`]).
    pub table: Vec<f32>,
    /// Per surfel and channel, its re-emitted flux ρ·A·E read from the last frame's grid (W).
    pub phi: Vec<f32>,
    /// The flux that grid was gathered from (W per channel): the injected VPLs and the
    /// re-emission the feedback gather took.
    pub emitted: [f64; 3],
}

/// The statistics of an animated frame whose surfels `surf` re-emitted `fed` W from the
/// previous frame's grid ([`Feedback`]).
pub fn fed_stats(surf: &Surfels, fed: [f64; 3]) -> BounceStats {
    BounceStats { flux: vec![fed], gathered: 1, from_previous_frame: true, ..surf.stats() }
}

/// The flux a complete frame's grid was gathered from: `injected` VPLs and the bounces of
/// `st` (each gathered bounce's flux, the last one × the tail's factor).
pub fn emitted_by(injected: [f64; 3], st: &BounceStats) -> [f64; 3] {
    let mut e = injected;
    for (i, f) in st.flux.iter().take(st.gathered as usize).enumerate() {
        let last = i + 1 == st.gathered as usize;
        for ch in 0..3 {
            e[ch] += f[ch] * st.tail.filter(|_| last).map_or(1.0, |t| t[ch] as f64);
        }
    }
    e
}

/// How a frame with `bounces` runs: the bounces after the first that it gathers, and
/// whether the last of them takes the geometric tail.
pub fn plan(bounces: crate::Bounces) -> (u32, bool) {
    match bounces {
        crate::Bounces::N(n) => (n.saturating_sub(1), false),
        crate::Bounces::All => (ALL_EXACT_BOUNCES, true),
    }
}

/// Per-cell emission lists `(surfel, weight / π)` as the kernels take them, in cell order:
/// cell `c`'s entries are `offsets[c]..offsets[c + 1]` of `src` and `weight`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Emission {
    /// Per cell (and one past the last), where its list starts in `src` / `weight`.
    pub offsets: Vec<u32>,
    /// The surfel of each entry.
    pub src: Vec<u32>,
    /// Each entry's spread weight / π.
    pub weight: Vec<f32>,
}

/// The scene's surfels for one grid: what [`crate::Config::bounces`] re-emits from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Surfels {
    /// [`SURFEL_FLOATS`] per surfel (layout in `kernels/bounce.cl`).
    pub table: Vec<f32>,
    /// The read's 8 cells per surfel (cell-major [`GridSpec::index`]).
    pub cells: Vec<u32>,
    /// The surfels' emission lists into the grid's cells.
    pub emission: Emission,
    /// Each surfel's area (m²; host only: [`received_cap`]).
    pub area: Vec<f32>,
    /// Each surfel's position (world) and unit normal, 6 floats (host only:
    /// [`feedback_grid`]'s emission).
    pub emitters: Vec<f32>,
    /// Surfel sides whose emission point lies outside the grid (not re-emitted: counted).
    pub outside: usize,
    /// Surfel sides that face an enclosed region or the outside of the grid ([`air`]; not
    /// re-emitted: counted).
    pub enclosed: usize,
}

/// What a cell is to the bounces ([`air`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Air {
    /// Holds part of a scene triangle ([`crate::voxel::occluders`]' coverage > 0).
    Surface,
    /// Empty, and joined face to face through empty cells to the grid's border or to a
    /// light's cell: where light can be.
    Open,
    /// Empty and walled in by surface cells (inside a solid or a sealed cavity).
    Enclosed,
}

/// The cells of `spec` holding the spot and point lights of `views` (their perspective
/// views' origins, in order; may lie outside the grid): with the triangles and the grid,
/// what [`surfels`] depends on.
pub fn seed_cells(views: &[View], spec: &GridSpec) -> Vec<[i64; 3]> {
    views
        .iter()
        .filter(|v| !v.ortho)
        .map(|v| ((v.origin - spec.origin) / spec.cell_size).floor().to_array().map(|c| c as i64))
        .collect()
}

/// The cells of `spec` as [`Air`]: surface cells where the scene triangles' occluders `occ`
/// ([`crate::voxel::occluders`] of `spec`) have coverage, then a
/// flood fill through empty cells (6-connected) from the grid's border layer and from the
/// cells of the spot and point lights (the origins of the perspective RSM `views`) and
/// their 26 neighbours.
pub fn air(occ: &[f32], views: &[View], spec: &GridSpec) -> Vec<Air> {
    let mut cells: Vec<Air> = occ
        .chunks_exact(crate::sh::OCC_FLOATS)
        .map(|c| if c[0] + c[1] + c[2] > 0.0 { Air::Surface } else { Air::Enclosed })
        .collect();
    let d = spec.dims.map(|v| v as i64);
    let index = |c: [i64; 3]| ((c[2] * d[1] + c[1]) * d[0] + c[0]) as usize;
    let inside = |c: [i64; 3]| (0..3).all(|k| c[k] >= 0 && c[k] < d[k]);
    let mut todo: Vec<[i64; 3]> = Vec::new();
    for z in 0..d[2] {
        for y in 0..d[1] {
            for x in 0..d[0] {
                if x == 0 || y == 0 || z == 0 || x == d[0] - 1 || y == d[1] - 1 || z == d[2] - 1 {
                    todo.push([x, y, z]);
                }
            }
        }
    }
    for c in seed_cells(views, spec) {
        for k in 0..27i64 {
            todo.push([c[0] + k % 3 - 1, c[1] + (k / 3) % 3 - 1, c[2] + k / 9 - 1]);
        }
    }
    while let Some(c) = todo.pop() {
        if !inside(c) || cells[index(c)] != Air::Enclosed {
            continue;
        }
        cells[index(c)] = Air::Open;
        for k in 0..3 {
            for dk in [-1, 1] {
                let mut n = c;
                n[k] += dk;
                todo.push(n);
            }
        }
    }
    cells
}

impl Surfels {
    /// The number of surfels.
    pub fn len(&self) -> usize {
        self.table.len() / SURFEL_FLOATS
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.table.is_empty()
    }

    /// The statistics of a frame re-emitting from these surfels, before any bounce ran.
    pub fn stats(&self) -> BounceStats {
        BounceStats {
            surfels: self.len(),
            surfels_outside: self.outside,
            surfels_enclosed: self.enclosed,
            ..Default::default()
        }
    }
}

/// One merged surfel being summed: area, area-weighted position and normal, albedo × area.
#[derive(Default)]
struct Acc {
    area: f64,
    pos: [f64; 3],
    nrm: [f64; 3],
    rho_area: [f64; 3],
}

/// The surfels of `tris` for grid `spec` (their occluders `occ`, [`crate::voxel::occluders`],
/// tell [`air`]'s surface cells), read `offset_cells` along their normals (the
/// product's [`crate::Transport::default_offset_cells`]) and emitting `voff` cells along
/// them (the transport's VPL offset, [`crate::inject::vpl_offset`]): each triangle is sampled by
/// [`crate::voxel::pieces`] at [`SURFEL_PITCH_CELLS`], both sides (a side's normal
/// is `±` the triangle's); samples in one block of `merge`³ cells ([`surfel_merge`]; the
/// blocks start at the grid's corner) whose normals round to the same class
/// ([`SURFEL_NORMAL_STEPS`]) merge into one surfel of their total area, area-weighted mean
/// position, normal and albedo. Samples outside the grid and degenerate triangles add
/// nothing; a surfel whose read point lies outside the grid or in an [`Air::Enclosed`]
/// cell (inside a solid: light reaches it only by the grid's leaks, which its
/// re-emission would amplify bounce after bounce) is skipped and counted
/// ([`Surfels::enclosed`]). The read's 8 cells are rows of the grid: a two-sided cell of
/// `sides` gives the site of the read point's side ([`crate::Sides::row`]; no sides: the
/// cells).
pub fn surfels(
    tris: &[Triangle],
    occ: &[f32],
    views: &[View],
    spec: &GridSpec,
    (offset_cells, voff): (f32, f32),
    sides: &crate::Sides,
    merge: u32,
) -> Surfels {
    let s = spec.cell_size as f64;
    let (m, md) = (merge.max(1) as i64, spec.dims.map(|d| d.div_ceil(merge.max(1)) as i64));
    let o = spec.origin.to_array().map(|v| v as f64);
    let dims = spec.dims.map(|d| d as i64);
    let len = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let air = air(occ, views, spec);
    let mut merged: BTreeMap<(u32, [i8; 3]), Acc> = BTreeMap::new();
    for t in tris {
        let rho = t.albedo.to_array().map(|c| c as f64);
        crate::voxel::pieces(t, SURFEL_PITCH_CELLS * s, |x, n, a| {
            let c: [i64; 3] = std::array::from_fn(|q| ((x[q] - o[q]) / s).floor() as i64);
            if (0..3).any(|q| c[q] < 0 || c[q] >= dims[q]) {
                return;
            }
            let cell = (((c[2] / m) * md[1] + c[1] / m) * md[0] + c[0] / m) as u32;
            for side in [1.0, -1.0] {
                let ns = n.map(|c| side * c);
                let class = ns.map(|c| (c * SURFEL_NORMAL_STEPS).round() as i8);
                let acc = merged.entry((cell, class)).or_default();
                acc.area += a;
                for q in 0..3 {
                    acc.pos[q] += a * x[q];
                    acc.nrm[q] += a * ns[q];
                    acc.rho_area[q] += a * rho[q];
                }
            }
        });
    }
    let mut out = Surfels::default();
    let mut lists: Vec<Vec<(u32, f32)>> = vec![Vec::new(); spec.cell_count()];
    for acc in merged.values() {
        let nl = len(acc.nrm);
        if acc.area <= 0.0 || nl <= 1e-9 * acc.area {
            continue;
        }
        let n = acc.nrm.map(|c| c / nl);
        let p = acc.pos.map(|c| c / acc.area);
        // The emission point, in cells, and its spread (kernels/inject.cl vpl_spread).
        let f: [f64; 3] = std::array::from_fn(|q| (p[q] + voff as f64 * s * n[q] - o[q]) / s);
        if (0..3).any(|q| !(f[q] >= 0.0 && f[q] < dims[q] as f64)) {
            out.outside += 1;
            continue;
        }
        let q: [f64; 3] = std::array::from_fn(|k| p[k] + offset_cells as f64 * s * n[k]);
        let cq: [i64; 3] = std::array::from_fn(|k| ((q[k] - o[k]) / s).floor() as i64);
        let enclosed = (0..3).any(|k| cq[k] < 0 || cq[k] >= dims[k])
            || air[((cq[2] * dims[1] + cq[1]) * dims[0] + cq[0]) as usize] == Air::Enclosed;
        if enclosed {
            out.enclosed += 1;
            continue;
        }
        let id = out.len() as u32;
        for (cell, w) in spread(f, n, spec.dims) {
            lists[cell].push((id, (w / std::f64::consts::PI) as f32));
        }
        let corners = spec.trilinear(glam::Vec3::from_array(q.map(|c| c as f32)));
        let nv = glam::Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32);
        let y2 = crate::sh::basis_band2(n);
        let w2 = crate::sh::COSINE_A2 as f64 * crate::read::BAND2_READ_WEIGHT as f64;
        out.table.extend(corners.map(|c| c.1));
        out.table.extend(crate::sh::cosine_lobe(-nv));
        out.table.extend(y2.map(|y| (y * w2) as f32));
        out.table.extend(acc.rho_area.map(|r| r as f32));
        out.area.push(acc.area as f32);
        out.emitters.extend(p.iter().chain(&n).map(|&v| v as f32));
        // A two-sided cell gives the read its side of the read point ([`crate::Sides::row`]).
        let qv = glam::Vec3::from_array(q.map(|c| c as f32));
        out.cells.extend(corners.map(|c| sides.row(spec, c.0, qv) as u32));
    }
    out.emission = flatten(lists);
    out
}

/// Per-cell emission lists `(surfel, weight / π)`, in cell order, as one [`Emission`].
fn flatten(lists: Vec<Vec<(u32, f32)>>) -> Emission {
    let mut e = Emission { offsets: vec![0], ..Emission::default() };
    for l in lists {
        for (id, w) in l {
            e.src.push(id);
            e.weight.push(w);
        }
        e.offsets.push(e.src.len() as u32);
    }
    e
}

/// `kernels/inject.cl`'s `vpl_spread` in f64: the cell along `n`'s dominant axis that
/// contains `f` (cells), linear between the nearest centres along the other two (clamped
/// to the grid); `(cell index, weight)` of the non-zero weights.
fn spread(f: [f64; 3], n: [f64; 3], dims: [u32; 3]) -> Vec<(usize, f64)> {
    let (ax, ay, az) = (n[0].abs(), n[1].abs(), n[2].abs());
    let dom = if ax >= ay && ax >= az {
        0
    } else if ay >= az {
        1
    } else {
        2
    };
    let (ia, ib) = (if dom == 0 { 1 } else { 0 }, if dom == 2 { 1 } else { 2 });
    let d = dims.map(|v| v as i64);
    let stride = [1, d[0], d[0] * d[1]];
    let (ua, ub) = (f[ia] - 0.5, f[ib] - 0.5);
    let (fa, fb) = (ua.floor(), ub.floor());
    let (ta, tb) = (ua - fa, ub - fb);
    let od = (f[dom] as i64) * stride[dom];
    let oa = [(fa as i64).clamp(0, d[ia] - 1), (fa as i64 + 1).clamp(0, d[ia] - 1)].map(|c| c * stride[ia]);
    let ob = [(fb as i64).clamp(0, d[ib] - 1), (fb as i64 + 1).clamp(0, d[ib] - 1)].map(|c| c * stride[ib]);
    let (wa, wb) = ([1.0 - ta, ta], [1.0 - tb, tb]);
    (0..4).map(|k| ((od + oa[k & 1] + ob[k >> 1]) as usize, wa[k & 1] * wb[k >> 1])).filter(|&(_, w)| w > 0.0).collect()
}

/// The per-channel factor `1/(1 − r)` of [`crate::Bounces::All`]'s geometric tail, `r` the
/// ratio `next / last` of re-emitted fluxes (W), at most [`MAX_TAIL_RATIO`]; 1 where the
/// last bounce re-emitted nothing.
pub fn tail_factor(last: [f64; 3], next: [f64; 3]) -> [f32; 3] {
    std::array::from_fn(|ch| {
        let r = if last[ch] > 0.0 { (next[ch] / last[ch]).clamp(0.0, MAX_TAIL_RATIO) } else { 0.0 };
        (1.0 / (1.0 - r)) as f32
    })
}

/// The `#define`s `kernels/bounce.cl` reads.
fn program_source() -> String {
    format!("#define SURFEL_FLOATS {SURFEL_FLOATS}\n{}", include_str!("../kernels/bounce.cl"))
}

kernel_args! {
    /// `bounce_read`: every surfel's re-emitted flux from a grid.
    pub(crate) struct ReadArgs<'a> {
        grid: &'a Buffer<f32>,
        band2: Option<&'a Buffer<f32>>,
        cells: &'a Buffer<u32>,
        tab: &'a Buffer<f32>,
        n: u32,
        phi: &'a Buffer<f32>,
    }
}

kernel_args! {
    /// `bounce_emit`: every cell's re-emitted intensity into a padded light grid.
    pub(crate) struct EmitArgs<'a> {
        phi: &'a Buffer<f32>,
        tab: &'a Buffer<f32>,
        off: &'a Buffer<u32>,
        src: &'a Buffer<u32>,
        ew: &'a Buffer<f32>,
        nx: i32,
        ny: i32,
        px: i32,
        py: i32,
        pc: u32,
        sr: f32,
        sg: f32,
        sb: f32,
        cur: &'a Buffer<f32>,
    }
}

kernel_args! {
    /// `bounce_add`: `total += add·scale` per channel.
    pub(crate) struct AddArgs<'a> {
        total: &'a Buffer<f32>,
        add: &'a Buffer<f32>,
        n: u32,
        per: u32,
        sr: f32,
        sg: f32,
        sb: f32,
    }
}

kernel_args! {
    /// `bounce_upsample`: the feedback grid read at every row of the frame's grid.
    pub(crate) struct UpsampleArgs<'a> {
        coarse: &'a Buffer<f32>,
        rows: &'a Buffer<u32>,
        w: &'a Buffer<f32>,
        n: u32,
        acc: i32,
        out: &'a Buffer<f32>,
    }
}

/// The bounce stage's kernels.
pub(crate) struct ClBounce {
    read: Kernel,
    emit: Kernel,
    add: Kernel,
    upsample: Kernel,
}

/// A [`FeedbackGrid`] on the device: its emission lists, light, occluders, gathered grid
/// and the frame rows' reads of it.
pub(crate) struct FeedbackBuffers {
    /// The host's copy.
    pub grid: FeedbackGrid,
    emission: EmissionBuffers,
    /// The re-emitted light, padded SoA planes 0..11 (the feedback gather's input).
    pub light: Buffer<f32>,
    /// Its scene occluders ([`FeedbackGrid::sop`]).
    pub sop: Buffer<f32>,
    /// Its occluders ([`FeedbackGrid::occ`]).
    pub occ: Buffer<f32>,
    /// The feedback gather's output (12 floats a row: its cells, then its sites).
    pub out: Buffer<f32>,
    rows: Buffer<u32>,
    weights: Buffer<f32>,
    /// Its two-sided cells' sites as the gather takes them ([`crate::gather::side_sites`]).
    pub sites: Vec<f32>,
}

/// An [`Emission`] on the device.
struct EmissionBuffers {
    off: Buffer<u32>,
    src: Buffer<u32>,
    weight: Buffer<f32>,
}

impl EmissionBuffers {
    fn upload(cl: &Cl, e: &Emission) -> Result<EmissionBuffers> {
        let (off, src, weight) = (cl.buffer(e.offsets.len())?, cl.buffer(e.src.len())?, cl.buffer(e.weight.len())?);
        cl.upload(&off, &e.offsets)?;
        cl.upload(&src, &e.src)?;
        cl.upload(&weight, &e.weight)?;
        Ok(EmissionBuffers { off, src, weight })
    }
}

/// What a grid's [`BounceBuffers`] are built for: the grid, its light cells ([`seed_cells`])
/// and whether the frame accumulates its bounces ([`accumulates`]: a [`FeedbackGrid`]).
pub(crate) type BounceKey = (GridSpec, Vec<[i64; 3]>, bool);

/// One grid's surfels on the device and the bounce stage's working buffers.
pub(crate) struct BounceBuffers {
    /// What the surfels were built for (rebuilt when it or the triangles change).
    pub key: BounceKey,
    table: Buffer<f32>,
    cells: Buffer<u32>,
    emission: EmissionBuffers,
    /// Each surfel's re-emitted flux (3 per surfel).
    pub phi: Buffer<f32>,
    /// The re-emitted light, padded SoA planes 0..11 (the gather's input).
    pub light: Buffer<f32>,
    /// One bounce's gathered grid (12 per cell) and band 2 (15 per cell, 3-band grids).
    pub out: (Buffer<f32>, Option<Buffer<f32>>),
    /// With propagation, which overwrites the frame's grid and step fluxes with each
    /// bounce's: the bounces' sum (12 per cell) and the first bounce's step fluxes. The
    /// animated mode's first frame keeps its first bounce there (and band 2 in `total2`).
    pub total: Buffer<f32>,
    /// See `total`.
    pub total2: Option<Buffer<f32>>,
    /// See `total`.
    pub stats: Buffer<f32>,
    /// The host's copy of the surfels ([`received_cap`]).
    pub surf: Surfels,
    /// The animated mode's feedback grid, where the frame accumulates its bounces.
    pub feedback: Option<FeedbackBuffers>,
}

/// The work-group size of the stage's 1-D kernels (their global sizes padded to it; the
/// kernels skip the padding): PoCL's own choice ran the surfels' read at about half the
/// speed (decision 0036).
const LOCAL: usize = 64;

impl ClBounce {
    /// Builds `kernels/bounce.cl`.
    pub fn new(cl: &Cl) -> Result<ClBounce> {
        let p = cl.program("bounce", &program_source())?;
        Ok(ClBounce {
            read: cl.kernel::<ReadArgs>(&p, "bounce_read")?,
            emit: cl.kernel::<EmitArgs>(&p, "bounce_emit")?,
            add: cl.kernel::<AddArgs>(&p, "bounce_add")?,
            upsample: cl.kernel::<UpsampleArgs>(&p, "bounce_upsample")?,
        })
    }

    /// Uploads `surf` (of grid `spec`, `bands` 2 or 3) with the stage's working buffers
    /// (`stats` floats of the frame's step fluxes; grids of `rows` rows, the cells and the
    /// two-sided cells' sites: [`crate::gather::side_rows`]) and the animated mode's
    /// `feedback` grid.
    pub fn buffers(
        cl: &Cl,
        key: BounceKey,
        surf: &Surfels,
        (bands, stats, rows): (u32, usize, usize),
        feedback: Option<FeedbackGrid>,
    ) -> Result<BounceBuffers> {
        let spec = &key.0.clone();
        let up = |d: &[f32]| -> Result<Buffer<f32>> {
            let b = cl.buffer(d.len())?;
            cl.upload(&b, d)?;
            Ok(b)
        };
        let upu = |d: &[u32]| -> Result<Buffer<u32>> {
            let b = cl.buffer(d.len())?;
            cl.upload(&b, d)?;
            Ok(b)
        };
        let nc = rows.max(spec.cell_count());
        let feedback = match feedback {
            Some(grid) => Some(FeedbackBuffers {
                emission: EmissionBuffers::upload(cl, &grid.emission)?,
                light: cl.buffer(12 * Padded::new(&grid.spec).pc)?,
                sop: up(&grid.sop)?,
                occ: up(&grid.occ)?,
                out: cl.buffer(12 * crate::gather::side_rows(&grid.spec, &grid.sides))?,
                rows: upu(&grid.rows)?,
                weights: up(&grid.weights)?,
                sites: {
                    let axis = crate::gather::row_axis(grid.spec.dims.map(|d| d as i32));
                    crate::gather::side_sites(&grid.spec, &grid.sides, axis)
                },
                grid,
            }),
            None => None,
        };
        Ok(BounceBuffers {
            key,
            table: up(&surf.table)?,
            cells: upu(&surf.cells)?,
            emission: EmissionBuffers::upload(cl, &surf.emission)?,
            phi: cl.buffer(surf.len() * 3)?,
            light: cl.buffer(12 * Padded::new(spec).pc)?,
            out: (cl.buffer(nc * 12)?, if bands == 3 { Some(cl.buffer(nc * 15)?) } else { None }),
            total: cl.buffer(nc * 12)?,
            total2: if bands == 3 { Some(cl.buffer(nc * 15)?) } else { None },
            stats: cl.buffer(stats.max(1))?,
            surf: surf.clone(),
            feedback,
        })
    }

    /// Enqueues every surfel's re-emitted flux from `grid` (and band 2) into `b.phi`.
    pub fn enqueue_read(
        &self,
        cl: &Cl,
        b: &BounceBuffers,
        (grid, band2): (&Buffer<f32>, Option<&Buffer<f32>>),
        ev: &mut StageEvents,
    ) -> Result<()> {
        let count = b.surf.len();
        if count == 0 {
            return Ok(());
        }
        let args = ReadArgs { grid, band2, cells: &b.cells, tab: &b.table, n: count as u32, phi: &b.phi };
        launch(cl, &self.read, &[count.div_ceil(LOCAL) * LOCAL], Some(&[LOCAL]), &args, "bounce", ev)
    }

    /// Enqueues the re-emission of `b.phi` × `scale` (per channel) into `b.light`, or with
    /// `feedback` into the feedback grid's.
    pub fn enqueue_emit(
        &self,
        cl: &Cl,
        b: &BounceBuffers,
        scale: [f32; 3],
        feedback: bool,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let (spec, e, cur) = match (&b.feedback, feedback) {
            (Some(f), true) => (&f.grid.spec, &f.emission, &f.light),
            (None, true) => return Err(crate::Error::Config("bounces: no feedback grid".into())),
            _ => (&b.key.0, &b.emission, &b.light),
        };
        let pad = Padded::new(spec);
        let [nx, ny, nz] = spec.dims.map(|d| d as usize);
        let args = EmitArgs {
            phi: &b.phi,
            tab: &b.table,
            off: &e.off,
            src: &e.src,
            ew: &e.weight,
            nx: nx as i32,
            ny: ny as i32,
            px: pad.px as i32,
            py: pad.py as i32,
            pc: pad.pc as u32,
            sr: scale[0],
            sg: scale[1],
            sb: scale[2],
            cur,
        };
        let local = [crate::cl::local_size(nx, 16), 1, 1];
        launch(cl, &self.emit, &[nx, ny, nz], Some(&local), &args, "bounce", ev)
    }

    /// Enqueues the feedback grid's gathered light read at each of the frame grid's `n`
    /// rows into `out` (12 floats a row): added with `acc`, else written.
    pub fn enqueue_upsample(
        &self,
        cl: &Cl,
        f: &FeedbackBuffers,
        out: &Buffer<f32>,
        acc: bool,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let n = f.grid.rows.len() / 8;
        let args = UpsampleArgs { coarse: &f.out, rows: &f.rows, w: &f.weights, n: n as u32, acc: acc as i32, out };
        launch(cl, &self.upsample, &[n.div_ceil(LOCAL) * LOCAL], Some(&[LOCAL]), &args, "bounce", ev)
    }

    /// Enqueues `total += add·scale` (per channel) over `n` floats of `per` per channel (a
    /// work-item per 16 floats).
    #[allow(clippy::too_many_arguments)]
    pub fn enqueue_add(
        &self,
        cl: &Cl,
        total: &Buffer<f32>,
        add: &Buffer<f32>,
        n: usize,
        per: u32,
        scale: [f32; 3],
        ev: &mut StageEvents,
    ) -> Result<()> {
        let args = AddArgs { total, add, n: n as u32, per, sr: scale[0], sg: scale[1], sb: scale[2] };
        launch(cl, &self.add, &[n.div_ceil(16 * LOCAL) * LOCAL], Some(&[LOCAL]), &args, "bounce", ev)
    }

    /// [`received_cap`] of `b.phi` against `emitted` (waits for the queue).
    pub fn cap(&self, cl: &Cl, b: &BounceBuffers, emitted: [f64; 3]) -> Result<([f32; 3], [f64; 3])> {
        Ok(received_cap(&cl.download(&b.phi, b.surf.len() * 3)?, &b.surf, emitted))
    }
}

/// A bounce's received flux may not exceed the flux the last bounce emitted (`emitted`, W
/// per channel: every surface receives what others emit, once at most; the grid's read
/// can give more, most in cluttered cells whose own re-emission it reads back). The
/// per-channel factor on `phi` (3 per surfel, `kernels/bounce.cl`'s `bounce_read`) that keeps
/// `Σ A·E = Σ phi·A/(ρA)` ≤ `emitted`, and the flux `phi` re-emits after it (f64, surfel
/// order).
pub fn received_cap(phi: &[f32], surf: &Surfels, emitted: [f64; 3]) -> ([f32; 3], [f64; 3]) {
    let (mut received, mut out) = ([0f64; 3], [0f64; 3]);
    for (s, p) in phi.chunks_exact(3).enumerate() {
        for ch in 0..3 {
            let ra = surf.table[s * SURFEL_FLOATS + 17 + ch] as f64;
            if ra > 0.0 {
                received[ch] += p[ch] as f64 * surf.area[s] as f64 / ra;
            }
            out[ch] += p[ch] as f64;
        }
    }
    let scale: [f32; 3] = std::array::from_fn(|ch| {
        if received[ch] > emitted[ch] && received[ch] > 0.0 {
            (emitted[ch] / received[ch]) as f32
        } else {
            1.0
        }
    });
    (scale, std::array::from_fn(|ch| out[ch] * scale[ch] as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn room() -> (Vec<Triangle>, GridSpec) {
        // A closed room [0, 4]³ with a solid cube [1.3, 2.7]³ in it, on a 10-cell grid.
        let mut tris = crate::scene::shapes::closed_box(Vec3::ZERO, Vec3::splat(4.0), Vec3::splat(0.5));
        tris.extend(crate::scene::shapes::closed_box(Vec3::splat(1.3), Vec3::splat(2.7), Vec3::splat(0.8)));
        (tris, GridSpec::new([10, 10, 10], Vec3::splat(-0.7), 0.5).unwrap())
    }

    #[test]
    fn a_solids_inside_is_enclosed_and_its_inner_faces_do_not_re_emit() {
        let (tris, spec) = room();
        let light = crate::rsm::views_for_lights(
            &[crate::Light::Point { position: Vec3::new(0.7, 3.1, 0.9), intensity: Vec3::ONE }],
            (Vec3::ZERO, Vec3::splat(4.0)),
        );
        let occ = crate::voxel::occluders(&tris, &spec);
        let air = air(&occ, &light, &spec);
        let at = |p: Vec3| {
            let c = ((p - spec.origin) / spec.cell_size).floor();
            air[spec.index(c.x as usize, c.y as usize, c.z as usize)]
        };
        assert_eq!(at(Vec3::splat(2.0)), Air::Enclosed, "the cube's centre");
        assert_eq!(at(Vec3::new(0.7, 3.1, 0.9)), Air::Open, "the room");
        assert_eq!(at(Vec3::new(-0.5, 2.0, 2.0)), Air::Open, "the border layer outside the room");
        // Without the light's seed the sealed room is enclosed too.
        assert_eq!(super::air(&occ, &[], &spec)[spec.index(2, 7, 2)], Air::Enclosed);
        let s =
            surfels(&tris, &occ, &light, &spec, (1.0, crate::inject::VPL_OFFSET_GATHER), &crate::Sides::default(), 1);
        assert!(s.enclosed > 0, "the cube's inner faces and the room's outer ones");
        // What re-emits: all of the room's inner faces (albedo 0.5, 6·16 m²) and the cube's
        // outer ones (0.8, 6·1.96 m²), those of the room's outer faces that read the grid's
        // border layer (x, y, z = 0), not those reading beyond the grid (x, y, z = 4), nor
        // the middle of the cube's inner faces (their read point is its enclosed centre;
        // near their edges they read surface cells and stay).
        let rho_area: f64 = s.table.chunks_exact(SURFEL_FLOATS).map(|t| t[17] as f64).sum();
        let (open, far) = (0.5 * 96.0 + 0.8 * 11.76, 3.0 * 0.5 * 16.0);
        assert!(rho_area >= open - 1e-3 && rho_area < open + far + 0.8 * 11.76 - 0.1, "ρA {rho_area}");
        // Every surfel spreads its whole flux (weights / π summing to 1/π).
        let mut per = vec![0f64; s.len()];
        for (&src, &w) in s.emission.src.iter().zip(&s.emission.weight) {
            per[src as usize] += w as f64;
        }
        for (i, w) in per.iter().enumerate() {
            assert!((w * std::f64::consts::PI - 1.0).abs() < 1e-6, "surfel {i}: spread {w}");
        }
        assert_eq!(*s.emission.offsets.last().unwrap() as usize, s.emission.src.len());
    }

    #[test]
    fn only_the_bounces_after_the_first_gather_re_emitted_light() {
        let c = crate::Config { bands: 3, bounces: crate::Bounces::All, temporal: 8, ..Default::default() };
        let spec = GridSpec::new([32, 32, 32], Vec3::ZERO, 0.1).unwrap();
        let g = crate::gather::GatherParams::from_config(&c, &crate::Tuning::default(), &spec).unwrap();
        assert!(!g.reemitted, "the first bounce");
        // The bounces gather with BOUNCE_DIRECTIONS, the animated feedback with its own
        // where its grid is coarsened (decision 0035).
        assert_eq!((g.directions, gather_params(&g).directions), (32, BOUNCE_DIRECTIONS));
        assert_eq!(feedback_params(&g, &spec).directions, FEEDBACK_COARSE_DIRECTIONS);
        let small = GridSpec::new([16, 16, 16], Vec3::ZERO, 0.2).unwrap();
        assert_eq!(feedback_params(&g, &small).directions, BOUNCE_DIRECTIONS);
        // Its rays spread over FEEDBACK_TEMPORAL_FACTOR× the frame's frames, at most one
        // direction a frame, never over fewer frames than the frame's (decision 0036).
        assert_eq!(feedback_params(&g, &spec).temporal, 8 * FEEDBACK_TEMPORAL_FACTOR);
        assert_eq!(feedback_params(&g, &small).temporal, 8);
        let g16 = crate::gather::GatherParams { temporal: 16, ..g };
        assert_eq!(feedback_params(&g16, &small).temporal, 16);
        let g1 = crate::gather::GatherParams { temporal: 1, ..g };
        assert_eq!(feedback_params(&g1, &spec).temporal, 1);
        let (fp, sp) = (feedback_params(&g, &spec), seed_params(&g, &spec));
        for (name, b) in [("bounces", gather_params(&g)), ("feedback", fp), ("seed", sp)] {
            assert!(b.reemitted, "{name}");
        }
        // With 3 bands the first bounce's coarsest probes read the 2×-coarser records, the
        // re-emitted light's the 4×-coarser ones (decision 0033); 2 bands read the former.
        let levels = crate::config::probe_record_levels;
        assert_eq!((levels(3, false), levels(3, true)), ([0, 1, 1], [0, 1, 2]));
        assert_eq!(levels(2, true), [0, 1, 1]);
    }

    #[test]
    fn the_feedback_grid_halves_the_frames_and_reads_back_what_it_holds() {
        let (tris, spec) = room();
        // 10 cells: the feedback keeps the frame's (5 would be under FEEDBACK_MIN_CELLS).
        assert_eq!(feedback_spec(&spec), spec);
        let big = GridSpec::new([32, 20, 9], Vec3::splat(-0.7), 0.2).unwrap();
        let half = feedback_spec(&big);
        assert_eq!((half.dims, half.origin, half.cell_size), ([16, 10, 5], big.origin, 0.4));
        assert_eq!(feedback_spec(&GridSpec::new([30, 8, 8], Vec3::ZERO, 0.2).unwrap()).dims, [30, 8, 8]);
        assert_eq!(feedback_spec(&GridSpec::new([31, 8, 8], Vec3::ZERO, 0.2).unwrap()).dims, [16, 4, 4]);
        let spec = GridSpec::new([32, 32, 32], Vec3::splat(-0.7), 0.17).unwrap();
        let occ = crate::voxel::occluders(&tris, &spec);
        let c = crate::Config { bounces: crate::Bounces::All, temporal: 4, ..Default::default() };
        let g = crate::gather::GatherParams::from_config(&c, &crate::Tuning::default(), &spec).unwrap();
        let fp = feedback_params(&g, &spec);
        let spread = 4 * FEEDBACK_TEMPORAL_FACTOR;
        assert_eq!((fp.directions, fp.bands, fp.temporal), (FEEDBACK_COARSE_DIRECTIONS, FEEDBACK_BANDS, spread));
        let sides = crate::gather::side_planes(&spec, &occ);
        let offsets = (crate::Transport::Gather.default_offset_cells(), crate::inject::vpl_offset(true));
        let surf = surfels(&tris, &occ, &[], &spec, offsets, &sides, 1);
        let f = feedback_grid(&tris, &surf, (&spec, &sides), &fp, offsets.1);
        assert_eq!(f.spec.dims, [16, 16, 16]);
        // Every surfel inside it spreads its whole flux there, as into the frame's grid.
        let mut per = vec![0f64; surf.len()];
        for (&src, &w) in f.emission.src.iter().zip(&f.emission.weight) {
            per[src as usize] += w as f64;
        }
        let spread = per.iter().filter(|w| (*w * std::f64::consts::PI - 1.0).abs() < 1e-6).count();
        assert_eq!(spread + f.outside, surf.len(), "each spreads 1/π or lies outside");
        // Every row of the frame's grid (cells and sites) reads 8 of its rows (cells and
        // sites too), weights summing to 1.
        let rows = crate::gather::side_rows(&spec, &sides);
        assert!(sides.site_count() > 0 && f.sides.site_count() > 0);
        assert!(f.rows.len() == 8 * rows && f.weights.len() == 8 * rows);
        assert!(f.rows.iter().all(|&r| (r as usize) < crate::gather::side_rows(&f.spec, &f.sides)));
        for (r, w) in f.weights.chunks_exact(8).enumerate() {
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5, "row {r}: weights {w:?}");
        }
        assert!(f.rows.iter().any(|&r| r as usize >= f.spec.cell_count()), "some rows read its sites");
        // Its occluders: the scene's, and those weighted as its surfels'.
        assert_eq!(f.sop, crate::voxel::occluders(&tris, &f.spec));
        assert!(f.occ.iter().zip(&f.sop).all(|(o, s)| *o == s * FEEDBACK_OCCLUDER_WEIGHT));
    }

    #[test]
    fn the_animated_modes_surfels_merge_per_feedback_cell() {
        let (tris, _) = room();
        let spec = GridSpec::new([32, 32, 32], Vec3::splat(-0.7), 0.17).unwrap();
        let occ = crate::voxel::occluders(&tris, &spec);
        let c = crate::Config { bounces: crate::Bounces::All, temporal: 8, ..Default::default() };
        let g = crate::gather::GatherParams::from_config(&c, &crate::Tuning::default(), &spec).unwrap();
        let complete = crate::gather::GatherParams { temporal: 1, ..g };
        assert_eq!((surfel_merge(&g, &spec), surfel_merge(&complete, &spec)), (feedback_coarsening(&spec), 1));
        let small = GridSpec::new([16, 16, 16], Vec3::splat(-0.7), 0.34).unwrap();
        assert_eq!(surfel_merge(&g, &small), 1, "a feedback grid that is not coarsened");
        let offsets = (crate::Transport::Gather.default_offset_cells(), crate::inject::vpl_offset(true));
        let sides = crate::Sides::default();
        let light = crate::rsm::views_for_lights(
            &[crate::Light::Point { position: Vec3::new(0.7, 3.1, 0.9), intensity: Vec3::ONE }],
            (Vec3::ZERO, Vec3::splat(4.0)),
        );
        let (one, two) = (
            surfels(&tris, &occ, &light, &spec, offsets, &sides, 1),
            surfels(&tris, &occ, &light, &spec, offsets, &sides, 2),
        );
        assert!(4 * two.len() < 2 * one.len(), "{} surfels merged from {}", two.len(), one.len());
        // One surfel per block of 2³ cells and normal class: its area-weighted mean position
        // lies in the block (a convex box), its mean normal in the class of its samples (the
        // room's faces are axis-aligned: each is the class).
        let (s, o) = (spec.cell_size, spec.origin);
        let mut keys = std::collections::BTreeSet::new();
        for e in two.emitters.chunks_exact(6) {
            let b = ((Vec3::new(e[0], e[1], e[2]) - o) / (2.0 * s)).floor().to_array().map(|v| v as i32);
            let class = [e[3], e[4], e[5]].map(|v| (v * SURFEL_NORMAL_STEPS as f32).round() as i32);
            assert!(keys.insert((b, class)), "two surfels of block {b:?}, class {class:?}");
        }
        // What they re-emit from, merged or not: all of the room's faces, inner and outer
        // (this grid holds the border layers they read: 0.5 · 12 · 16 m²), and the cube's
        // outer faces (0.8 · 6 · 1.96 m²); of the cube's inner faces those whose read
        // point is not enclosed (near their edges: which, differs with the merge).
        let rho_area = |s: &Surfels| s.table.chunks_exact(SURFEL_FLOATS).map(|t| t[17] as f64).sum::<f64>();
        let (open, inner) = (0.5 * 192.0 + 0.8 * 11.76, 0.8 * 11.76);
        for (m, s) in [(1, &one), (2, &two)] {
            let r = rho_area(s);
            assert!(r >= open - 1e-3 && r < open + inner - 0.1, "merge {m}: ρA {r}");
        }
    }

    #[test]
    fn the_tail_sums_the_geometric_series_and_caps_its_ratio() {
        let t = tail_factor([2.0, 1.0, 0.0], [1.0, 1.0, 3.0]);
        assert_eq!(t[0], 2.0);
        assert!((t[1] as f64 - 1.0 / (1.0 - MAX_TAIL_RATIO)).abs() < 1e-4, "capped: {}", t[1]);
        assert_eq!(t[2], 1.0, "nothing re-emitted: no tail");
    }
}
