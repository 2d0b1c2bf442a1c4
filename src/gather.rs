//! Stage 3 of [`crate::Transport::Gather`] — the gather transport (`kernels/gather.cl`;
//! CPU twin `src/cpu/gather.rs`), in place of propagation.
//!
//! Every cell gathers the radiance arriving at its centre from [`directions`]: a ray per
//! direction is marched cell by cell through the injected VPL intensity grid (emission)
//! and the two-sided opacity grid [`crate::inject::Injected::occ`] (absorption), and the
//! radiance it brings is projected onto 2-band SH. The result is the grid directly
//! (radiance SH, W/m²/sr, [`crate::ShGrid::data`] layout): the first-collision field of
//! the VPLs, which is what the oracle (`lpv oracle`) computes exactly from the geometry.
//! Why it replaces propagation as the default: decision 0001.

use crate::cl::{kernel_args, launch, local_size, Cl, Kernel, StageEvents};
use crate::config::{
    CASCADE_MERGE_RAMP, CASCADE_OUTER_DIRECTIONS, GATHER_SWITCH_CELLS, MAX_GATHER_DIRECTIONS, PROBE_LEVELS,
};
use crate::error::Result;
use crate::grid::GridSpec;
use crate::propagate::Padded;
use crate::sh::OCC_FLOATS;
use ocl::Buffer;

/// What the gather needs besides the grids.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GatherParams {
    /// Directions per cell of one grid, or of every cascade but the outermost of several
    /// ([`crate::Config::directions_for`] the outermost grid; [`GatherParams::directions_of`]).
    pub directions: u32,
    /// Levels of the record pyramid, 1 = the grid alone ([`crate::Tuning::gather_levels`]).
    pub levels: u32,
    /// The occluders stop light ([`crate::Tuning::occlusion`]); without it every ray sees
    /// through all geometry.
    pub occlusion: bool,
    /// Planarity from which a cell's occluders act as one plane: [`crate::sh::GATHER_PLANAR`]
    /// in every frame (decision 0003); above 1, never (every cell a volume).
    pub planar: f32,
    /// SH bands of the output: 2, or 3 to project band 2 too ([`crate::Config::bands`]).
    pub bands: u32,
    /// Rotate the direction table per row segment ([`crate::Tuning::rotate_directions`]).
    pub rotation: bool,
    /// Several cascades exchange a merged far field ([`GatherParams::merged`]): true in
    /// every frame (decision 0013). False marches every cascade to the scene's edge itself:
    /// the reference the merged far field is tested against.
    pub merge: bool,
    /// The finest cascade's footprint in the next one keeps its planes
    /// ([`crate::config::CASCADE_FOOTPRINT_PLANE_COS`], [`RecordLayout::down_steps`]): true
    /// in every frame (decision 0013); false downsamples it into volumes, as the rest of the
    /// pyramid (what the merged far field's ramp is tested on).
    pub footprint_planes: bool,
    /// Run the probe hierarchy ([`crate::Config::probes`], `kernels/gather_probes.cl`,
    /// decision 0020) instead of the full march: one grid (2 or 3 bands), [`PROBE_LEVELS`]
    /// pyramid levels, [`GatherParams::directions`] one of [`crate::config::PROBE_TABLES`].
    pub probes: bool,
    /// With the probe hierarchy, the frames its rays are spread over
    /// ([`crate::Config::temporal`]; 0 and 1: every frame complete).
    pub temporal: u32,
    /// The light's bounces ([`crate::Config::bounces`]; [`crate::bounce`] gathers each
    /// after the first with these same parameters).
    pub bounces: crate::Bounces,
    /// The gathered light is re-emitted by the surfaces (a bounce after the first,
    /// [`crate::bounce::gather_params`]): smooth, so the probe hierarchy's coarsest level
    /// reads coarser records ([`crate::config::probe_record_levels`]); false for the
    /// first bounce (decision 0033).
    pub reemitted: bool,
}

impl GatherParams {
    /// Whether the grid has two-sided cells ([`crate::Sides`], decision 0030): with the
    /// probe hierarchy where occluders count.
    pub fn two_sided(&self) -> bool {
        self.probes && self.occlusion
    }

    /// The parameters of a frame of `config` with `tuning` whose outermost grid is
    /// `outer` (`None` for the propagating transports).
    pub fn from_config(c: &crate::Config, t: &crate::Tuning, outer: &GridSpec) -> Option<GatherParams> {
        let probes = c.probes(t);
        (c.transport == crate::Transport::Gather).then(|| GatherParams {
            directions: c.directions_for(outer, probes),
            levels: if probes { PROBE_LEVELS } else { t.gather_levels() },
            occlusion: t.occlusion,
            planar: crate::sh::GATHER_PLANAR,
            bands: c.bands_for(t),
            rotation: t.rotate_directions,
            merge: true,
            footprint_planes: true,
            probes,
            temporal: c.temporal,
            bounces: c.bounces,
            reemitted: false,
        })
    }

    /// The directions cascade `k` of `n` (0 = the finest, or the single grid) gathers
    /// along: [`GatherParams::directions`], the outermost of several cascades
    /// [`CASCADE_OUTER_DIRECTIONS`] times that (at most [`MAX_GATHER_DIRECTIONS`]): it
    /// feeds the finer cascades' merged far field.
    pub fn directions_of(&self, k: usize, n: usize) -> u32 {
        if n > 1 && k + 1 == n {
            (self.directions * CASCADE_OUTER_DIRECTIONS).min(MAX_GATHER_DIRECTIONS)
        } else {
            self.directions
        }
    }

    /// Whether `cascades` cascades march with the merged far field ([`GatherParams::merge`]
    /// and more than one cascade).
    pub fn merged(&self, cascades: usize) -> bool {
        self.merge && cascades > 1
    }

    /// The merged far field's ramp at the frames' switch distance [`GATHER_SWITCH_CELLS`]
    /// ([`merge_ramp`]).
    pub fn merge_ramp(&self) -> (f32, f32) {
        merge_ramp(GATHER_SWITCH_CELLS as f32)
    }
}

/// The merged far field's ramp ([`CASCADE_MERGE_RAMP`], at most half the switch distance
/// `switch`) as the march uses it: `(start, 1 / length)`, in a cascade's own cells. Its far
/// part starts with the first cell its rays enter at `start` or later, and a ray meeting
/// light at distance `t` there gives the far part the weight `1 − clamp((switch − t) /
/// length, 0, 1)`; a finer cascade's rays start taking the coarser far field at `2·start`
/// of their cells and stop at `2·switch`.
pub fn merge_ramp(switch: f32) -> (f32, f32) {
    let len = CASCADE_MERGE_RAMP.min(0.5 * switch);
    (switch - len, 1.0 / len)
}

/// Floats per entry of the direction table: `u` (xyz, the way the ray looks), `c1·4π/D`
/// (band 1's weight per unit of `u`, for [`rotated_direction`]), then `Y_k(−u)·4π/D` for
/// k = 0..8 (the projection weights of light travelling `−u`; 4..8 are band 2, read by
/// 3-band grids only), padding.
pub use crate::sh::DIRECTION_FLOATS;
pub use crate::sh::{MARCH_WORDS, RECORD_FLOATS, ROTATION_FLOATS, ROTATION_ROW_CELLS};

/// Dims of mip level `l` of a grid of `dims` cells: `ceil(d / 2^l)` per axis.
pub fn level_dims(dims: [u32; 3], l: u32) -> [i32; 3] {
    dims.map(|d| d.div_ceil(1 << l) as i32)
}

/// Offset (in cells) of each of `levels` levels in the record pyramid of one grid, and the
/// total.
pub fn level_offsets(dims: [u32; 3], levels: u32) -> (Vec<usize>, usize) {
    let mut off = Vec::with_capacity(levels as usize);
    let mut total = 0usize;
    for l in 0..levels {
        off.push(total);
        let d = level_dims(dims, l);
        total += (d[0] * d[1] * d[2]) as usize;
    }
    (off, total)
}

/// One level of a gather's march: where its records start in the record buffer (cells),
/// its dims, and its minimum corner in cells of the level the march starts on (level 0),
/// from level 0's corner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Level {
    /// Cell offset of the level's first record.
    pub off: usize,
    /// Cells along x, y, z.
    pub dims: [i32; 3],
    /// Minimum corner, level-0 cells from level 0's minimum corner.
    pub org: [i32; 3],
}

/// Where every record lives in the gather's one record buffer for a set of cascades
/// (finest first; a single grid is one cascade): each cascade's level-0 records, then the
/// outermost cascade's coarser pyramid levels `1..levels`. A cascade's march
/// ([`RecordLayout::march`]) runs on its own cells, then on each coarser cascade, then on
/// the outermost one's pyramid: every level has cells twice the size of the one before.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordLayout {
    /// Cell offset of each cascade's records.
    pub cascade_off: Vec<usize>,
    /// The outermost cascade's level 0 (corner 0: its own frame).
    pub outer: Level,
    /// The outermost cascade's pyramid levels past 0, in its own frame.
    pub pyramid: Vec<Level>,
    /// Records in all.
    pub total: usize,
}

impl RecordLayout {
    /// The layout for cascades `specs` with `levels` pyramid levels on the outermost. Each
    /// cascade must have half the cell size of the next, an even cell count per axis, and
    /// lie inside the next one with its corner on that one's cell boundaries (so its cells
    /// pair up into the next one's).
    pub fn new(specs: &[GridSpec], levels: u32) -> Result<RecordLayout> {
        let outer = specs.last().ok_or_else(|| crate::Error::Config("gather: no grid".into()))?;
        for w in specs.windows(2) {
            let (f, c) = (&w[0], &w[1]);
            let corner = (f.origin - c.origin) / c.cell_size;
            let org = corner_in(f, c);
            let fits = (0..3).all(|a| {
                (corner[a] - org[a] as f32).abs() < 1e-3
                    && org[a] >= 0
                    && f.dims[a] % 2 == 0
                    && org[a] + f.dims[a] as i32 / 2 <= c.dims[a] as i32
            });
            if (c.cell_size - 2.0 * f.cell_size).abs() > 1e-5 * c.cell_size || !fits {
                return Err(crate::Error::Config(format!(
                    "cascades: grid {:?} at {} (cell {}) does not nest in {:?} at {} (cell {})",
                    f.dims, f.origin, f.cell_size, c.dims, c.origin, c.cell_size
                )));
            }
        }
        let mut cascade_off = Vec::with_capacity(specs.len());
        let mut total = 0usize;
        for s in specs {
            cascade_off.push(total);
            total += s.cell_count();
        }
        let outer =
            Level { off: *cascade_off.last().expect("one cascade"), dims: outer.dims.map(|d| d as i32), org: [0; 3] };
        let mut pyramid = Vec::new();
        for l in 1..levels {
            let dims = level_dims(outer.dims.map(|d| d as u32), l);
            pyramid.push(Level { off: total, dims, org: [0; 3] });
            total += (dims[0] * dims[1] * dims[2]) as usize;
        }
        Ok(RecordLayout { cascade_off, outer, pyramid, total })
    }

    /// The levels cascade `k`'s march visits, with corners in cascade `k`'s cells.
    pub fn march(&self, specs: &[GridSpec], k: usize) -> Vec<Level> {
        let base = &specs[k];
        let mut v: Vec<Level> = (k..specs.len())
            .map(|j| Level {
                off: self.cascade_off[j],
                dims: specs[j].dims.map(|d| d as i32),
                org: corner_in(&specs[j], base),
            })
            .collect();
        let outer_org = v.last().expect("k < specs.len()").org;
        v.extend(self.pyramid.iter().map(|l| Level { org: outer_org, ..*l }));
        v
    }

    /// The `gather_down` passes after every cascade's own records, in order, as `(finer,
    /// coarser, corner)`: each cascade's records downsampled over its footprint in the
    /// next coarser cascade (corner: its minimum corner in that one's cells), finest first,
    /// so that far light is read from the same records a single fine grid's pyramid would
    /// hold wherever a finer cascade saw it, consistent across cascades (decision 0013); then
    /// the outermost cascade's pyramid levels (corner 0). The fourth entry is the step's
    /// plane thresholds `(keep, fit)`: `keep` [`crate::config::CASCADE_FOOTPRINT_PLANE_COS`]
    /// for the finest cascade's footprint with `footprint_planes`
    /// ([`GatherParams::footprint_planes`]: the coarser cells there keep their own plane
    /// where the children's planes agree with it), `fit` `pyramid_fit` for the pyramid's
    /// levels ([`crate::config::pyramid_plane_cos`]: a coarser cell takes its children's
    /// static plane where their normals agree), else 0 (no planes).
    pub fn down_steps(
        &self,
        specs: &[GridSpec],
        footprint_planes: bool,
        pyramid_fit: f32,
    ) -> Vec<(Level, Level, [i32; 3], f32, f32)> {
        let level = |k: usize| Level { off: self.cascade_off[k], dims: specs[k].dims.map(|d| d as i32), org: [0; 3] };
        let keep = |k: usize| if k == 0 && footprint_planes { crate::config::CASCADE_FOOTPRINT_PLANE_COS } else { 0.0 };
        let mut steps: Vec<_> = (0..specs.len() - 1)
            .map(|k| (level(k), level(k + 1), corner_in(&specs[k], &specs[k + 1]), keep(k), 0.0))
            .collect();
        let mut prev = self.outer;
        for l in &self.pyramid {
            steps.push((prev, *l, [0; 3], 0.0, pyramid_fit));
            prev = *l;
        }
        steps
    }
}

/// Grid `a`'s minimum corner in cells of grid `b`, from `b`'s corner (rounded: cascades
/// are placed on whole cells).
pub(crate) fn corner_in(a: &GridSpec, b: &GridSpec) -> [i32; 3] {
    let d = (a.origin - b.origin) / b.cell_size;
    [d.x.round() as i32, d.y.round() as i32, d.z.round() as i32]
}

/// The direction table of `d` directions (a multiple of 8): `d/8` equal-area directions
/// in the octant x, y, z > 0 (z uniform in (0, 1), azimuth by the golden-ratio sequence),
/// mirrored into all 8 octants, so a scene mirrored across an axis plane gathers along the
/// mirrored directions (the grid mirrors, up to float summation order). Computed in f64
/// and rounded once; shared by the kernel and the twin.
pub fn directions(d: u32) -> Vec<f32> {
    // `d` not a multiple of 8 (refused by Config::validate) rounds down; 0 gives no table.
    let k = d / 8;
    let w = 4.0 * std::f64::consts::PI / (8 * k.max(1)) as f64;
    let (c0, c1) = (0.5 / std::f64::consts::PI.sqrt(), 0.5 * (3.0 / std::f64::consts::PI).sqrt());
    let conj = (5f64.sqrt() - 1.0) / 2.0;
    let mut t = Vec::with_capacity(8 * k as usize * DIRECTION_FLOATS);
    for oct in 0..8 {
        let s = [
            if oct & 1 == 0 { 1.0 } else { -1.0 },
            if oct & 2 == 0 { 1.0 } else { -1.0 },
            if oct & 4 == 0 { 1.0 } else { -1.0 },
        ];
        for i in 0..k {
            let z = 1.0 - (i as f64 + 0.5) / k as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = ((i as f64 + 0.5) * conj).fract() * std::f64::consts::FRAC_PI_2;
            let (x, y, z) = (s[0] * r * phi.cos(), s[1] * r * phi.sin(), s[2] * z);
            // Basis of ω = −u (src/sh.rs signs): S1 = −c1·ω_y, S2 = c1·ω_z, S3 = −c1·ω_x.
            let (ox, oy, oz) = (-x, -y, -z);
            let yw = [c0 * w, -c1 * oy * w, c1 * oz * w, -c1 * ox * w];
            t.extend([x as f32, y as f32, z as f32, (c1 * w) as f32]);
            t.extend(yw.map(|v| v as f32));
            t.extend(crate::sh::basis_band2([ox, oy, oz]).map(|v| (v * w) as f32));
            t.extend([0.0; 3]);
        }
    }
    t
}

/// The probe hierarchy's direction table of level `k` ([`GatherParams::probes`]): the
/// `8·4^k` spherical triangles of the octahedron (one face per octant) split `k` times in
/// 4 along great-circle arcs through the edges' midpoints, so entries `4i..4i + 3` of
/// level `k + 1` partition entry `i` of level `k`; each entry looks along its triangle's
/// normalised vertex mean, with the triangle's exact solid angle Ω (Van Oosterom and
/// Strackee) as its weight: `c1·Ω`, then `Y_k(−u)·Ω` for k = 0..8, in [`directions`]'
/// layout. Mirror-symmetric across the three axis planes, Σ Ω = 4π. Computed in f64 and
/// rounded once; shared by the kernels and the twin.
pub fn probe_directions(k: u32) -> Vec<f32> {
    type V = [f64; 3];
    let norm = |v: V| {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|x| x / l)
    };
    let dot = |a: V, b: V| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let cross = |a: V, b: V| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let mid = |a: V, b: V| norm([a[0] + b[0], a[1] + b[1], a[2] + b[2]]);
    let mut tris: Vec<[V; 3]> = (0..8)
        .map(|oct| {
            let s = [oct & 1, oct & 2, oct & 4].map(|b| if b == 0 { 1.0 } else { -1.0 });
            [[s[0], 0.0, 0.0], [0.0, s[1], 0.0], [0.0, 0.0, s[2]]]
        })
        .collect();
    for _ in 0..k {
        tris = tris
            .into_iter()
            .flat_map(|[a, b, c]| {
                let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
                [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
            })
            .collect();
    }
    let (c0, c1) = (0.5 / std::f64::consts::PI.sqrt(), 0.5 * (3.0 / std::f64::consts::PI).sqrt());
    let mut t = Vec::with_capacity(tris.len() * DIRECTION_FLOATS);
    for [a, b, c] in tris {
        let w = 2.0 * dot(a, cross(b, c)).abs().atan2(1.0 + dot(a, b) + dot(b, c) + dot(c, a));
        let u = norm([a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2]]);
        // Basis of ω = −u (src/sh.rs signs), as in `directions`.
        let o = u.map(|x| -x);
        t.extend([u[0] as f32, u[1] as f32, u[2] as f32, (c1 * w) as f32]);
        t.extend([c0 * w, -c1 * o[1] * w, c1 * o[2] * w, -c1 * o[0] * w].map(|v| v as f32));
        t.extend(crate::sh::basis_band2(o).map(|v| (v * w) as f32));
        t.extend([0.0; 3]);
    }
    t
}

/// Which rays and paths one launch of a probe level computes (the animated mode spreads
/// them over frames, [`crate::Config::temporal`]): the groups of directions `phase`,
/// `phase + stride`, … (a group: one direction at level 0, the 4 children of one finer
/// direction above), and the paths to the coarser probes of every `pstride`-th block of 16
/// probes from `pphase` (`pstride` 0: none; the others keep theirs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProbeSchedule {
    /// First group of directions.
    pub phase: u32,
    /// Step between groups.
    pub stride: u32,
    /// First block of 16 probes whose paths are recomputed.
    pub pphase: u32,
    /// Step between those blocks; 0: none.
    pub pstride: u32,
}

impl ProbeSchedule {
    /// Every ray and path.
    pub const ALL: ProbeSchedule = ProbeSchedule { phase: 0, stride: 1, pphase: 0, pstride: 1 };
}

/// The order in which the animated mode ([`crate::Config::temporal`]) spreads the groups
/// of a probe level's directions over its frames (frame `j` of `k` takes the groups at
/// positions `j, j + k, …`): the groups' directions `table` (a [`probe_directions`] table:
/// level 0's own, or above it the finer level's, each the parent of a group of 4) in
/// farthest-point order — entry 0, then each time the entry farthest (in angle) from all
/// taken (the lowest index on ties) — so that every frame's share spreads over the sphere.
/// In f64 from the table's f32 values.
pub fn temporal_order(table: &[f32]) -> Vec<u32> {
    let u: Vec<[f64; 3]> =
        table.chunks_exact(DIRECTION_FLOATS).map(|e| [e[0] as f64, e[1] as f64, e[2] as f64]).collect();
    let n = u.len();
    let mut order = Vec::with_capacity(n);
    let mut taken = vec![false; n];
    // The largest dot product with any taken entry: the smaller, the farther.
    let mut near = vec![f64::NEG_INFINITY; n];
    let mut next = 0;
    for _ in 0..n {
        order.push(next as u32);
        taken[next] = true;
        let v = u[next];
        for (i, w) in u.iter().enumerate() {
            near[i] = near[i].max(v[0] * w[0] + v[1] * w[1] + v[2] * w[2]);
        }
        next = (0..n).filter(|&i| !taken[i]).min_by(|&a, &b| near[a].total_cmp(&near[b])).unwrap_or(0);
    }
    order
}

/// `log4(d / 8)`: the level of [`probe_directions`] with `d` directions (one of
/// [`crate::config::PROBE_TABLES`]; others round down).
pub fn probe_table_level(d: u32) -> u32 {
    (d / 8).max(1).ilog2() / 2
}

/// The direction table's rotations for a grid of `dims` cells
/// ([`crate::Tuning::rotate_directions`]): one per [`ROTATION_ROW_CELLS`] cells of every row,
/// cell (x, y, z)'s at `((z·dy + y)·⌈dx/16⌉ + x/16)·`[`ROTATION_FLOATS`]. Each is uniformly
/// distributed over the rotations (Shoemake's unit quaternion from three uniforms hashed
/// from the row segment's indices (x/16, y, z) alone: the same in every frame and every
/// grid), computed in f64 and rounded once; shared by the kernels and the twin.
pub fn rotations(dims: [u32; 3]) -> Vec<f32> {
    let nsx = dims[0].div_ceil(ROTATION_ROW_CELLS as u32) as u64;
    let mut t = Vec::with_capacity((nsx * dims[1] as u64 * dims[2] as u64) as usize * ROTATION_FLOATS);
    // splitmix64: a well-mixed u64 of a key, its top 53 bits a uniform in [0, 1).
    let uniform = |key: u64| {
        let mut x = key.wrapping_add(0x9E37_79B9_7F4A_7C15);
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        x ^= x >> 31;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let tau = 2.0 * std::f64::consts::PI;
    for z in 0..dims[2] as u64 {
        for y in 0..dims[1] as u64 {
            for sx in 0..nsx {
                let key = ((z << 42) | (y << 21) | sx).wrapping_mul(3);
                let (u1, u2, u3) = (uniform(key), uniform(key + 1), uniform(key + 2));
                let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
                let (qx, qy, qz, qw) =
                    (a * (tau * u2).sin(), a * (tau * u2).cos(), b * (tau * u3).sin(), b * (tau * u3).cos());
                let m = [
                    1.0 - 2.0 * (qy * qy + qz * qz),
                    2.0 * (qx * qy - qz * qw),
                    2.0 * (qx * qz + qy * qw),
                    2.0 * (qx * qy + qz * qw),
                    1.0 - 2.0 * (qx * qx + qz * qz),
                    2.0 * (qy * qz - qx * qw),
                    2.0 * (qx * qz - qy * qw),
                    2.0 * (qy * qz + qx * qw),
                    1.0 - 2.0 * (qx * qx + qy * qy),
                ];
                t.extend(m.map(|v| v as f32));
            }
        }
    }
    t
}

/// The rotation of cell `c` of a grid of `dims` cells in its [`rotations`] table `rot`
/// (the layout `kernels/gather.cl`'s `ROTATION_INDEX` repeats).
pub fn rotation_of(rot: &[f32], dims: [i32; 3], c: [i32; 3]) -> &[f32] {
    let nsx = (dims[0] as usize).div_ceil(ROTATION_ROW_CELLS);
    let seg = (c[2] as usize * dims[1] as usize + c[1] as usize) * nsx + c[0] as usize / ROTATION_ROW_CELLS;
    &rot[seg * ROTATION_FLOATS..][..ROTATION_FLOATS]
}

/// Direction table entry `dd` ([`directions`]) rotated by `m` (one of [`rotations`]): `u' =
/// m·u`, band 0's weight as is, band 1's from `u'` and the entry's `c1·4π/D`; band 2 is
/// not rotated (3-band grids refuse the rotation: [`crate::Tuning::validate`]). In f32 in
/// the order `kernels/gather.cl`'s `load_direction` repeats (bit-identical).
pub fn rotated_direction(dd: &[f32], m: &[f32]) -> [f32; DIRECTION_FLOATS] {
    let mut e = [0f32; DIRECTION_FLOATS];
    e.copy_from_slice(&dd[..DIRECTION_FLOATS]);
    for r in 0..3 {
        e[r] = m[3 * r] * dd[0] + m[3 * r + 1] * dd[1] + m[3 * r + 2] * dd[2];
    }
    // S1 = −c1·ω_y, S2 = c1·ω_z, S3 = −c1·ω_x of ω = −u' ([`directions`]).
    let c1w = dd[3];
    e[5] = c1w * e[1];
    e[6] = -(c1w * e[2]);
    e[7] = c1w * e[0];
    e
}

/// How a cascade's directions `fine` (a [`directions`] table) read the next coarser
/// cascade's far field along its directions `coarse`: every coarse direction belongs to
/// the fine direction nearest it (largest dot product, the last on ties), and a fine
/// direction that no coarse one chose takes its own nearest coarse one, so every fine
/// direction reads at least one and equal counts pair one to one. As CSR: the coarse
/// indices of fine direction `d` are `idx[off[d]..off[d + 1]]`, ascending.
pub fn direction_groups(fine: &[f32], coarse: &[f32]) -> (Vec<u32>, Vec<u32>) {
    let unit = |t: &[f32]| t.chunks_exact(DIRECTION_FLOATS).map(|d| [d[0], d[1], d[2]]).collect::<Vec<[f32; 3]>>();
    let (f, c) = (unit(fine), unit(coarse));
    let dot = |a: &[f32; 3], b: &[f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let nearest = |v: &[f32; 3], among: &[[f32; 3]]| {
        (0..among.len()).max_by(|&a, &b| dot(&among[a], v).total_cmp(&dot(&among[b], v)))
    };
    let mut groups = vec![Vec::new(); f.len()];
    for (j, cj) in c.iter().enumerate() {
        if let Some(i) = nearest(cj, &f) {
            groups[i].push(j as u32);
        }
    }
    for (i, fi) in f.iter().enumerate() {
        if groups[i].is_empty() {
            groups[i].extend(nearest(fi, &c).map(|j| j as u32));
        }
    }
    let mut off = vec![0u32];
    for g in &groups {
        off.push(off.last().copied().unwrap_or(0) + g.len() as u32);
    }
    (off, groups.concat())
}

/// [`direction_groups`] seen from the coarser cascade, as its march adds its far part: the
/// finer cascade's direction slots of coarse direction `j` are `idx[off[j]..off[j + 1]]`
/// (ascending; one, or more where a fine direction no coarse one chose took `j` as its
/// nearest), and `gn3` holds each slot's group size, once per channel (`3·fine` floats:
/// the divisor of the slot's sum).
pub fn scatter_groups(fine: &[f32], coarse: &[f32]) -> (Vec<u32>, Vec<u32>, Vec<f32>) {
    let (goff, gidx) = direction_groups(fine, coarse);
    let nc = coarse.len() / DIRECTION_FLOATS;
    let mut slots = vec![Vec::new(); nc];
    let mut gn3 = Vec::with_capacity(3 * (goff.len() - 1));
    for (d, w) in goff.windows(2).enumerate() {
        for &j in &gidx[w[0] as usize..w[1] as usize] {
            slots[j as usize].push(d as u32);
        }
        gn3.extend([(w[1] - w[0]) as f32; 3]);
    }
    let mut off = vec![0u32];
    for s in &slots {
        off.push(off.last().copied().unwrap_or(0) + s.len() as u32);
    }
    (off, slots.concat(), gn3)
}

/// One cascade's gather input on the device: its injected grid `cur`, its RSM occluders
/// and, where used, the scene triangles' occluders ([`crate::voxel::occluders`]).
pub(crate) type ClInput<'a> = (&'a Buffer<f32>, &'a Buffer<f32>, Option<&'a Buffer<f32>>);

/// One march's level tables on the device: cell offsets (`uint`), dims (`int4`) and
/// corners (`int4`) per level ([`Level`]), with the level count.
pub(crate) struct LevelTables {
    offs: Buffer<u32>,
    dims: Buffer<i32>,
    orgs: Buffer<i32>,
    count: u32,
}

/// One cascade's part of the merged far field on the device ([`GatherParams::merged`]).
struct FarBuffers {
    /// Its own far part for the next finer cascade (every cascade but the finest), summed
    /// into that cascade's direction slots, with the CSR slots of each direction
    /// ([`scatter_groups`]: offsets, indices) and the slot count.
    out: Option<FarOut>,
    /// The next coarser cascade's far field at its cells and directions, with each slot's
    /// group size per float (every cascade but the outermost).
    input: Option<(Buffer<f32>, Buffer<f32>)>,
}

/// A cascade's far part on the device, summed into the finer cascade's direction slots.
struct FarOut {
    far: Buffer<f32>,
    /// [`scatter_groups`]' offsets and slot indices.
    off: Buffer<u32>,
    idx: Buffer<u32>,
    /// The finer cascade's direction count.
    slots: u32,
}

/// The two-sided cells of grid `spec` ([`crate::Sides`], decision 0030) from its scene
/// triangles' occluders `scene_occ` ([`crate::voxel::occluders`], [`OCC_FLOATS`] per
/// cell): every cell whose occluders form a plane at the gather's planarity
/// ([`crate::voxel::plane`] at [`crate::sh::GATHER_PLANAR`]: the plane its record
/// marks static), in cell order, with no values yet. Each side gets a site, numbered in
/// order (front first), but where the cell's centre lies on it at least
/// [`crate::config::SIDE_PROBE_OFFSET`] off the plane: the centre's value stands for it (a
/// centre nearer the plane, as in a thin wall's cell, sees both rooms: decision 0030).
/// Empty without occluders.
pub fn side_planes(spec: &GridSpec, scene_occ: &[f32]) -> crate::Sides {
    let n = spec.cell_count();
    if scene_occ.len() != n * OCC_FLOATS {
        return crate::Sides::default();
    }
    let d = crate::config::SIDE_PROBE_OFFSET;
    let (mut slot, mut planes, mut sites) = (vec![crate::Sides::NONE; n], Vec::new(), Vec::new());
    let mut next = 0u32;
    for (i, o) in scene_occ.chunks_exact(OCC_FLOATS).enumerate() {
        if let Some((h, nn)) = crate::voxel::plane(o, crate::sh::GATHER_PLANAR) {
            slot[i] = planes.len() as u32;
            planes.push([nn[0], nn[1], nn[2], h]);
            // The centre is `-h` off the plane along N: at least d in front where h ≤ -d, at
            // least d behind where h ≥ d; nearer, it stands for neither side.
            let mut site = |centre: bool| {
                if centre {
                    crate::Sides::NONE
                } else {
                    next += 1;
                    next - 1
                }
            };
            sites.push([site(h <= -d), site(h >= d)]);
        }
    }
    if planes.is_empty() {
        return crate::Sides::default();
    }
    crate::Sides::new(slot, planes, sites)
}

/// The positions of the sites of two-sided cells `sides` of grid `spec` ([`side_planes`])
/// in level-0 cells from the grid's corner, in site order: a front site at its cell's
/// centre plus `N·(h + `[`crate::config::SIDE_PROBE_OFFSET`]`)`, a back one at
/// `N·(h − …)`, rounded to the nearest centre of a lattice of [`SIDE_SITE_LATTICE`] steps
/// per cell (so never on a cell's face), inside the grid. World position:
/// `origin + cell_size·q`.
pub fn side_positions(spec: &GridSpec, sides: &crate::Sides) -> Vec<[f32; 3]> {
    let [nx, ny, _] = spec.dims.map(|d| d as usize);
    let d = crate::config::SIDE_PROBE_OFFSET;
    let mut out = Vec::with_capacity(sides.site_count());
    for (i, &j) in sides.slot.iter().enumerate() {
        if j == crate::Sides::NONE {
            continue;
        }
        let [px, py, pz, h] = sides.planes[j as usize];
        let c = [(i % nx) as f32, ((i / nx) % ny) as f32, (i / (nx * ny)) as f32];
        for (site, off) in sides.sites[j as usize].into_iter().zip([h + d, h - d]) {
            if site == crate::Sides::NONE {
                continue;
            }
            let n = [px, py, pz];
            // At the centres of a lattice of SIDE_SITE_LATTICE steps per cell, so that a
            // wall's sites lie at the same place in their cells and march together
            // (side_groups), and never on a cell's face (where a march starts on a boundary).
            let l = SIDE_SITE_LATTICE;
            out.push(std::array::from_fn(|k| {
                let m = (((c[k] + 0.5) + n[k] * off) * l - 0.5).round().clamp(0.0, spec.dims[k] as f32 * l - 1.0);
                (m + 0.5) / l
            }));
        }
    }
    out
}

/// [`side_positions`] in the lanes' frame of axis `a` ([`to_lanes`]), 4 floats a site (the
/// 4th 0): the probe hierarchy's sites. The gather writes site `s`'s SH to row `cells + s`
/// of its output ([`side_rows`]).
pub fn side_sites(spec: &GridSpec, sides: &crate::Sides, a: usize) -> Vec<f32> {
    side_positions(spec, sides)
        .into_iter()
        .flat_map(|q| {
            let l = to_lanes(q, a);
            [l[0], l[1], l[2], 0.0]
        })
        .collect()
}

/// The sites ([`side_sites`], 4 floats each) in groups of [`SIDE_GROUP`] that the
/// `gather_sides16` lanes march together: sites at the same place in their level-0 cells
/// (the same fractional position, bit for bit), rows of consecutive cells first, so that a
/// group's rays share one traversal (kernels/probe_ray.cl) and, along a row, one load per
/// record word. Site numbers, [`crate::Sides::NONE`] padding each group's tail.
pub fn side_groups(sites: &[f32]) -> Vec<u32> {
    let n = sites.len() / 4;
    let key = |i: usize| {
        let q = &sites[4 * i..4 * i + 3];
        let k = q.iter().map(|v| v.floor() as i32).collect::<Vec<_>>();
        let f: Vec<u32> = q.iter().zip(&k).map(|(v, &k)| (v - k as f32).to_bits()).collect();
        (f[0], f[1], f[2], k[2], k[1], k[0])
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| key(i));
    let mut out = Vec::with_capacity(n + SIDE_GROUP);
    let mut group: Vec<u32> = Vec::with_capacity(SIDE_GROUP);
    let mut place = None;
    for i in order {
        let k = key(i);
        let p = (k.0, k.1, k.2);
        if group.len() == SIDE_GROUP || (place.is_some() && place != Some(p)) {
            group.resize(SIDE_GROUP, crate::Sides::NONE);
            out.append(&mut group);
        }
        place = Some(p);
        group.push(i as u32);
    }
    if !group.is_empty() {
        group.resize(SIDE_GROUP, crate::Sides::NONE);
        out.append(&mut group);
    }
    out
}

/// The slots of the groups of sites `b` holds (a multiple of [`SIDE_GROUP`]; 0: none).
fn side_groups_len(b: &Option<(Buffer<f32>, Buffer<u32>, Vec<f32>)>) -> usize {
    b.as_ref().map_or(0, |s| if s.2.is_empty() { 0 } else { s.1.len() })
}

/// Sites lie on a lattice of this many points per cell and axis ([`side_positions`]): a
/// wall's sites then share their place in their cells (its plane offsets differ by a few
/// hundredths of a cell from cell to cell) and march together ([`side_groups`]).
pub const SIDE_SITE_LATTICE: f32 = 8.0;

/// Sites a `gather_sides16` work-item marches together ([`side_groups`]).
pub const SIDE_GROUP: usize = 16;

/// Rows of the gather's output for grid `spec` with two-sided cells `sides`: its cells,
/// then the sides' sites ([`crate::Sides::row`]); the output holds 12 floats a row (band
/// 2: 15).
pub fn side_rows(spec: &GridSpec, sides: &crate::Sides) -> usize {
    spec.cell_count() + sides.site_count()
}

/// The axis the probe hierarchy's lanes run along (0026): the grid's longest (x on ties),
/// so that a work-item's 16 probes lie in one row of its record copy whatever the scene's
/// orientation. The probes are computed in the lanes' frame, the grid's axes turned
/// cyclically so that this axis comes first ([`to_lanes`]); with x, the frame is the grid's.
pub fn row_axis(dims: [i32; 3]) -> usize {
    (1..3).fold(0, |a, k| if dims[k] > dims[a] { k } else { a })
}

/// `v` in the lanes' frame of axis `a` ([`row_axis`]): `(v[a], v[a + 1], v[a + 2])`, the
/// axes taken cyclically.
pub fn to_lanes<T: Copy>(v: [T; 3], a: usize) -> [T; 3] {
    [v[a % 3], v[(a + 1) % 3], v[(a + 2) % 3]]
}

/// `v` of the lanes' frame of axis `a` back in the grid's: the inverse of [`to_lanes`].
pub fn from_lanes<T: Copy>(v: [T; 3], a: usize) -> [T; 3] {
    to_lanes(v, (3 - a % 3) % 3)
}

/// A packed record ([`MARCH_WORDS`]) in the lanes' frame of axis `a`: the lobe direction,
/// the opacity tensor and the plane normal turned; the emission, the plane offset and the
/// plane flag as they are. Bit-exact: the bf16 halves only move (`gather_rows` does the same).
pub fn record_to_lanes(w: &[u32], a: usize) -> [u32; MARCH_WORDS] {
    let p = to_lanes([0, 1, 2], a);
    // Halves of words 6..10: d (3), M's diagonal (3), xy xz yz, the plane flag.
    let h: [u32; 10] = std::array::from_fn(|i| (w[6 + i / 2] >> (16 * (i % 2))) & 0xFFFF);
    let mut n = [0u32; 10];
    for i in 0..3 {
        n[i] = h[p[i]];
        n[3 + i] = h[3 + p[i]];
    }
    // The off-diagonal entry of axes (i, j), i < j, is half 5 + i + j.
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        n[5 + i + j] = h[5 + p[i] + p[j]];
    }
    n[9] = h[9];
    let mut out = [0u32; MARCH_WORDS];
    out[..6].copy_from_slice(&w[..6]);
    for k in 0..5 {
        out[6 + k] = n[2 * k] | (n[2 * k + 1] << 16);
    }
    out[11] = w[11];
    for i in 0..3 {
        out[12 + i] = w[12 + p[i]];
    }
    out
}

/// A probe direction table ([`probe_directions`]) in the lanes' frame of axis `a`: each
/// entry's direction turned, its weights (of the grid's frame) as they are.
pub fn table_to_lanes(t: &[f32], a: usize) -> Vec<f32> {
    let mut out = t.to_vec();
    for e in out.chunks_exact_mut(DIRECTION_FLOATS) {
        let u = to_lanes([e[0], e[1], e[2]], a);
        e[..3].copy_from_slice(&u);
    }
    out
}

/// Cells of zero padding on either side of every row of the probe rays' record copy
/// ([`RayRows`]): a work-item's 16 lanes span 16 cells of a row, so while one of them is
/// inside the grid the others are at most 15 cells outside it.
pub const RAY_ROW_PAD: usize = 16;

/// Where `gather_rows` (kernels/gather.cl) copies one record level's packed words for the
/// probe rays (kernels/probe_ray.cl), in the lanes' frame ([`row_axis`], [`record_to_lanes`]):
/// word k of the frame's cell (x, y, z) at
/// `base + k·plane + (z·ld[1] + y)·row + RAY_ROW_PAD + x` (`ld`: the level's dims in the
/// frame, [`to_lanes`]), rows `row = ld[0] + 2·`[`RAY_ROW_PAD`] words long (the padding
/// zero), so that the lanes of a row load each word contiguously.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RayRows {
    /// The level's first cell in the packed records.
    pub cells_from: usize,
    /// The level's cells per axis (the grid's frame).
    pub dims: [usize; 3],
    /// The level's first word in the copy.
    pub base: usize,
    /// Words per word plane of the level.
    pub plane: usize,
    /// Words per row.
    pub row: usize,
}

impl RayRows {
    /// The copies of record levels `levels` (their first cells and dims), one after the
    /// other, in the lanes' frame of axis `axis` ([`row_axis`]: rows along it), and the
    /// words they take together.
    pub fn layout(levels: &[(usize, [usize; 3])], axis: usize) -> (Vec<RayRows>, usize) {
        let mut base = 0;
        let rows = levels
            .iter()
            .map(|&(cells_from, dims)| {
                let ld = to_lanes(dims, axis);
                let row = ld[0] + 2 * RAY_ROW_PAD;
                let plane = row * ld[1] * ld[2];
                let r = RayRows { cells_from, dims, base, plane, row };
                base += plane * MARCH_WORDS;
                r
            })
            .collect();
        (rows, base)
    }
}

/// The gather's device buffers for one set of cascades and [`GatherParams`]
/// ([`ClGather::buffers`]).
pub(crate) struct GatherBuffers {
    /// The f32 records ([`RecordLayout`]), then their packed copies for the march.
    rec: Buffer<f32>,
    /// Every cascade's march tables.
    tables: Vec<LevelTables>,
    /// Every cascade's direction table ([`directions`]) and its length in directions.
    dirs: Vec<(Buffer<f32>, u32)>,
    /// Every cascade's merged far field buffers; empty when the cascades do not merge.
    far: Vec<FarBuffers>,
    /// Every cascade's direction rotations ([`rotations`]) with [`GatherParams::rotation`].
    rot: Vec<Buffer<f32>>,
    /// With [`GatherParams::probes`], per probe level (finest first) its direction table
    /// ([`probe_directions`]) with its length, and above level 0 its reduced far field
    /// and visibility (4 floats per probe and direction of the next finer level).
    probes: Vec<(Buffer<f32>, u32, Option<Buffer<f32>>)>,
    /// The probe levels' dims (the record pyramid's levels 0..[`PROBE_LEVELS`]).
    probe_dims: Vec<[usize; 3]>,
    /// Per probe level below the top, each probe's 8 path transmittances to the coarser
    /// probes (kept between frames: the animated mode refreshes a part per frame).
    probe_paths: Vec<Buffer<f32>>,
    /// The animated mode's partial grids ([`GatherParams::temporal`] of them, 12 floats
    /// per cell each; with 3 bands band 2's too, 15 per cell) and the frames computed with
    /// these buffers (the first is complete).
    probe_parts: Option<Buffer<f32>>,
    probe_parts2: Option<Buffer<f32>>,
    probe_frame: std::cell::Cell<u64>,
    /// With the animated mode, per probe level the order its groups of directions are
    /// spread over the frames in ([`temporal_order`]); empty otherwise.
    probe_order: Vec<Buffer<u32>>,
    /// With [`GatherParams::probes`], the probe rays' copy of the record levels they march
    /// ([`crate::config::probe_record_levels`]) and where each level lies in it.
    ray_rows: Option<(Buffer<f32>, Vec<RayRows>)>,
    /// With [`GatherParams::probes`], the lanes' frame ([`row_axis`]): its axis, the record
    /// pyramid's dims in it (4 ints per level) and the grid's dims.
    lanes: Option<(usize, Buffer<i32>, [i32; 3])>,
    /// With [`GatherParams::two_sided`], the two-sided cells' sites ([`side_sites`]), their
    /// groups ([`side_groups`]) and the host's copy of the sites uploaded
    /// ([`GatherBuffers::set_sites`]); none before the first.
    sites: Option<(Buffer<f32>, Buffer<u32>, Vec<f32>)>,
    /// Each site's 8 path transmittances to the coarser probes (kept between frames, as
    /// `probe_paths`).
    site_paths: Option<Buffer<f32>>,
    /// Whether these buffers are for a gather with two-sided cells.
    two_sided: bool,
}

impl GatherBuffers {
    /// Frames the probe hierarchy computed with these buffers (0: the next is complete).
    pub(crate) fn sequence_frame(&self) -> u64 {
        self.probe_frame.get()
    }

    /// Sets the two-sided cells' sites ([`side_sites`] in the lanes' frame, 4 floats a site,
    /// at most two per cell) the probe hierarchy computes after its cells: uploaded where
    /// they changed, which starts the animated mode's sequence again. Without two-sided
    /// cells ([`GatherParams::two_sided`]) only an empty list is taken.
    pub(crate) fn set_sites(&mut self, cl: &Cl, sites: &[f32]) -> Result<()> {
        if !self.two_sided {
            return match sites.is_empty() {
                true => Ok(()),
                false => Err(crate::Error::Config("gather: two-sided sites for a one-sided gather".into())),
            };
        }
        if self.sites.as_ref().map(|s| s.2.as_slice()) == Some(sites) {
            return Ok(());
        }
        if sites.len() / 4 > 2 * self.probe_dims.first().map_or(0, |d| d.iter().product::<usize>()) {
            return Err(crate::Error::Config(format!(
                "gather: {} two-sided sites, two a cell at most",
                sites.len() / 4
            )));
        }
        let groups = side_groups(sites);
        let (pos, gb) = (cl.buffer::<f32>(sites.len().max(4))?, cl.buffer::<u32>(groups.len().max(1))?);
        cl.upload(&pos, sites)?;
        cl.upload(&gb, &groups)?;
        self.site_paths = Some(cl.buffer::<f32>((sites.len() / 4 * 8).max(1))?);
        self.sites = Some((pos, gb, sites.to_vec()));
        self.probe_frame.set(0);
        Ok(())
    }

    /// The sites set ([`GatherBuffers::set_sites`]).
    fn site_count(&self) -> usize {
        self.sites.as_ref().map_or(0, |s| s.2.len() / 4)
    }
}

/// Checks that the merged far field of cascades `specs` with `g` fits the kernels' 32-bit
/// (signed) indices: 3 floats per cell and direction of each cascade; and that rotated
/// directions ([`GatherParams::rotation`]) come with neither the merged far field nor 3
/// bands ([`crate::Tuning::validate`] refuses both too).
pub fn check_far_field(specs: &[GridSpec], g: &GatherParams) -> Result<()> {
    if g.rotation && (g.merged(specs.len()) || g.bands == 3) {
        return Err(crate::Error::Config(
            "rotated gather directions: the plain march with 2 bands only (not the merged far field, not band 2)"
                .into(),
        ));
    }
    if !g.merged(specs.len()) {
        return Ok(());
    }
    for (k, s) in specs.iter().enumerate() {
        let floats = s.cell_count() as u64 * g.directions_of(k, specs.len()) as u64 * 3;
        if floats > i32::MAX as u64 {
            return Err(crate::Error::Config(format!(
                "cascade {k}: {} cells × {} directions × 3 floats of merged far field exceed the kernels' {} \
                 (fewer cells or directions, or the cascade merge off)",
                s.cell_count(),
                g.directions_of(k, specs.len()),
                i32::MAX
            )));
        }
    }
    Ok(())
}

kernel_args! {
    /// `gather_prep`: one record per cell from the injected grid and its occluders.
    struct PrepArgs<'a> {
        cur: &'a Buffer<f32>,
        occ: &'a Buffer<f32>,
        sop: Option<&'a Buffer<f32>>,
        occlusion: bool,
        planar: f32,
        sow: f32,
        nx: i32,
        ny: i32,
        nz: i32,
        px: i32,
        py: i32,
        pc: u32,
        cell: f32,
        roff: u32,
        rec: &'a Buffer<f32>,
    }
}
kernel_args! {
    /// `gather_down`: a coarser level's (or a finer cascade's footprint's) records.
    struct DownArgs<'a> {
        rec: &'a Buffer<f32>,
        foff: u32,
        fdx: i32,
        fdy: i32,
        fdz: i32,
        coff: u32,
        cdx: i32,
        cdy: i32,
        cdz: i32,
        cox: i32,
        coy: i32,
        coz: i32,
        rdx: i32,
        rdy: i32,
        rdz: i32,
        keep: f32,
        fit: f32,
    }
}
kernel_args! {
    /// `gather_pack`: the march's packed copies of the records.
    struct PackArgs<'a> { rec: &'a Buffer<f32>, n: u32, moff: u32 }
}
kernel_args! {
    /// `gather` / `gather16` (kernels/gather_march.cl): the march; optional buffers are
    /// null without their feature (band 2, the coarser far field in, this one's out, the
    /// rotations).
    struct MarchArgs<'a> {
        rec: &'a Buffer<f32>,
        moff: u32,
        lofs: &'a Buffer<u32>,
        ldims: &'a Buffer<i32>,
        lorg: &'a Buffer<i32>,
        levels: u32,
        dirs: &'a Buffer<f32>,
        ndir: u32,
        out: &'a Buffer<f32>,
        out2: Option<&'a Buffer<f32>>,
        fin: Option<&'a Buffer<f32>>,
        fout: Option<&'a Buffer<f32>>,
        soff: Option<&'a Buffer<u32>>,
        sidx: Option<&'a Buffer<u32>>,
        nslot: u32,
        rot: Option<&'a Buffer<f32>>,
    }
}
kernel_args! {
    /// `gather_probes` / `gather_probes16` (kernels/gather_probes.cl): one probe level;
    /// `fin` is null at the top level, `rout` at level 0, `out` above it.
    struct ProbeArgs<'a> {
        ldims: &'a Buffer<i32>,
        ax: u32,
        gdx: i32,
        gdy: i32,
        gdz: i32,
        lvl: u32,
        rl: u32,
        dirs: &'a Buffer<f32>,
        ndir: u32,
        lo: f32,
        hi: f32,
        phase: u32,
        stride: u32,
        order: Option<&'a Buffer<u32>>,
        pphase: u32,
        pstride: u32,
        paths: Option<&'a Buffer<f32>>,
        rows: &'a Buffer<f32>,
        rbase: u32,
        rplane: u32,
        rx: u32,
        rbase0: u32,
        rplane0: u32,
        rx0: u32,
        fin: Option<&'a Buffer<f32>>,
        rout: Option<&'a Buffer<f32>>,
        out: Option<&'a Buffer<f32>>,
        out2: Option<&'a Buffer<f32>>,
        ooff: u32,
        ooff2: u32,
    }
}
kernel_args! {
    /// `gather_sides` / `gather_sides16` (kernels/gather_probes.cl): level 0's probes at
    /// the two-sided cells' sites.
    struct SidesArgs<'a> {
        ldims: &'a Buffer<i32>,
        sites: &'a Buffer<f32>,
        groups: &'a Buffer<u32>,
        nslots: u32,
        dirs: &'a Buffer<f32>,
        ndir: u32,
        hi: f32,
        phase: u32,
        stride: u32,
        order: Option<&'a Buffer<u32>>,
        pphase: u32,
        pstride: u32,
        paths: &'a Buffer<f32>,
        rows: &'a Buffer<f32>,
        rbase0: u32,
        rplane0: u32,
        rx0: u32,
        fin: &'a Buffer<f32>,
        out: &'a Buffer<f32>,
        out2: Option<&'a Buffer<f32>>,
        ooff: u32,
        ooff2: u32,
    }
}
kernel_args! {
    /// `gather_rows`: one record level's copy for the probe rays ([`RayRows`]).
    struct RowsArgs<'a> {
        rec: &'a Buffer<f32>,
        moff: u32,
        loff: u32,
        dx: i32,
        dy: i32,
        dz: i32,
        ax: u32,
        rows: &'a Buffer<f32>,
        rbase: u32,
        rplane: u32,
        rx: u32,
    }
}
kernel_args! {
    /// `gather_probe_sum`: the animated mode's grid, the sum of its partial grids.
    struct ProbeSumArgs<'a> { parts: &'a Buffer<f32>, k: u32, n: u32, out: &'a Buffer<f32> }
}
kernel_args! {
    /// `gather_far`: the coarser cascade's far field at this cascade's cell centres.
    struct FarArgs<'a> {
        far: &'a Buffer<f32>,
        cdx: i32,
        cdy: i32,
        cdz: i32,
        ox: i32,
        oy: i32,
        oz: i32,
        fdx: i32,
        fdy: i32,
        fdz: i32,
        nf: u32,
        gn3: &'a Buffer<f32>,
        fin: &'a Buffer<f32>,
    }
}

/// The `#define`s of the gather's own constants that its kernels read
/// (`kernels/gather.cl`, `kernels/gather_march.cl`): the switch distance, the merged far
/// field's ramp ([`merge_ramp`]) and the scene occluders' coverage gain ([`crate::voxel`];
/// their weight is `gather_prep`'s argument), each the f32 the twin uses; then the rows'
/// padding [`RAY_ROW_PAD`].
pub fn cl_defines() -> String {
    let (start, inv_len) = merge_ramp(GATHER_SWITCH_CELLS as f32);
    [
        ("GATHER_SWITCH", GATHER_SWITCH_CELLS as f32),
        ("MERGE_START", start),
        ("MERGE_INV_LENGTH", inv_len),
        ("SCENE_OCC_GAIN", crate::voxel::SCENE_OCCLUDER_COVERAGE_GAIN),
        ("PROBE_VISIBILITY_FLOOR", crate::config::PROBE_VISIBILITY_FLOOR),
    ]
    .iter()
    .map(|(n, v)| format!("#define {n} {v:e}f\n"))
    .chain([format!("#define ROW_PAD {RAY_ROW_PAD}\n")])
    .collect()
}

/// The gather program's source: its defines, `kernels/gather.cl`, then the lane types
/// (`kernels/lanes.cl`) with the full march (`kernels/gather_march.cl`) and the probe
/// hierarchy (`kernels/gather_probes.cl`) twice: `gather` / `gather_probes` (one cell or
/// probe per work-item) and `gather16` / `gather_probes16` (16 per work-item in float16
/// lanes).
fn program_source() -> String {
    let lanes = format!(
        "{}{}\n{}\n{}\n{}{}",
        include_str!("../kernels/lanes.cl"),
        include_str!("../kernels/gather_march.cl"),
        include_str!("../kernels/probe_ray.cl"),
        include_str!("../kernels/probe_segment.cl"),
        include_str!("../kernels/gather_probes.cl"),
        include_str!("../kernels/lanes_end.cl")
    );
    format!(
        "{}{}\n#define LANES 1\n{lanes}\n#undef LANES\n#define LANES 16\n{lanes}\n#undef LANES\n",
        cl_defines(),
        include_str!("../kernels/gather.cl")
    )
}

/// Device side of the gather stage.
pub(crate) struct ClGather {
    prep: Kernel,
    down: Kernel,
    pack: Kernel,
    gather: Kernel,
    gather16: Kernel,
    probes: Kernel,
    probes16: Kernel,
    sides: Kernel,
    sides16: Kernel,
    probe_sum: Kernel,
    rows: Kernel,
    far: Kernel,
    /// March with `gather16` (16 cells of a row per work-item,
    /// [`crate::KernelLayout::Lanes16`]) instead of `gather` (one cell); same results. Set by
    /// `ClPipeline::set_kernel_layout`.
    pub lanes: bool,
}

impl ClGather {
    pub fn new(cl: &Cl) -> Result<ClGather> {
        let p = cl.program("gather", &program_source())?;
        Ok(ClGather {
            prep: cl.kernel::<PrepArgs>(&p, "gather_prep")?,
            down: cl.kernel::<DownArgs>(&p, "gather_down")?,
            pack: cl.kernel::<PackArgs>(&p, "gather_pack")?,
            gather: cl.kernel::<MarchArgs>(&p, "gather")?,
            gather16: cl.kernel::<MarchArgs>(&p, "gather16")?,
            probes: cl.kernel::<ProbeArgs>(&p, "gather_probes")?,
            probes16: cl.kernel::<ProbeArgs>(&p, "gather_probes16")?,
            sides: cl.kernel::<SidesArgs>(&p, "gather_sides")?,
            sides16: cl.kernel::<SidesArgs>(&p, "gather_sides16")?,
            probe_sum: cl.kernel::<ProbeSumArgs>(&p, "gather_probe_sum")?,
            rows: cl.kernel::<RowsArgs>(&p, "gather_rows")?,
            far: cl.kernel::<FarArgs>(&p, "gather_far")?,
            lanes: false,
        })
    }

    /// The gather's buffers for cascades `specs` (finest first) with `g`: the record buffer
    /// ([`RecordLayout`], `g.levels` pyramid levels), every cascade's march tables and
    /// direction table ([`GatherParams::directions_of`]) and, with the merged far field,
    /// its far field buffers (3 floats per cell and direction, twice for the middle
    /// cascades).
    pub fn buffers(cl: &Cl, specs: &[GridSpec], g: &GatherParams) -> Result<GatherBuffers> {
        check_far_field(specs, g)?;
        let layout = RecordLayout::new(specs, g.levels)?;
        let rec = cl.buffer::<f32>(layout.total * (RECORD_FLOATS + MARCH_WORDS))?;
        let (mut tables, mut dirs, mut far, mut rot) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let n = specs.len();
        let tables_d: Vec<Vec<f32>> = (0..n).map(|k| directions(g.directions_of(k, n))).collect();
        // Per pair of neighbouring cascades (k, k + 1): how k + 1's far part maps onto k's
        // directions, used by both (k + 1 scatters into it, k divides by its group sizes).
        let pairs: Vec<_> =
            if g.merged(n) { tables_d.windows(2).map(|w| scatter_groups(&w[0], &w[1])).collect() } else { Vec::new() };
        for k in 0..n {
            let lv = layout.march(specs, k);
            let offs = cl.buffer::<u32>(lv.len())?;
            cl.upload(&offs, &lv.iter().map(|l| l.off as u32).collect::<Vec<_>>())?;
            let int4 = |f: &dyn Fn(&Level) -> [i32; 3]| {
                lv.iter()
                    .flat_map(|l| {
                        let v = f(l);
                        [v[0], v[1], v[2], 0]
                    })
                    .collect::<Vec<i32>>()
            };
            let (d4, o4) = (int4(&|l| l.dims), int4(&|l| l.org));
            let (dims, orgs) = (cl.buffer::<i32>(d4.len())?, cl.buffer::<i32>(o4.len())?);
            cl.upload(&dims, &d4)?;
            cl.upload(&orgs, &o4)?;
            tables.push(LevelTables { offs, dims, orgs, count: lv.len() as u32 });
            let t = &tables_d[k];
            let buf = cl.buffer::<f32>(t.len().max(1))?;
            cl.upload(&buf, t)?;
            let nd = t.len() / DIRECTION_FLOATS;
            dirs.push((buf, nd as u32));
            if g.rotation {
                let r = rotations(specs[k].dims);
                let b = cl.buffer::<f32>(r.len())?;
                cl.upload(&b, &r)?;
                rot.push(b);
            }
            if g.merged(n) {
                let cells = specs[k].cell_count();
                let out = if k > 0 {
                    let (off, idx, gn3) = &pairs[k - 1];
                    let (bo, bi) = (cl.buffer::<u32>(off.len())?, cl.buffer::<u32>(idx.len())?);
                    cl.upload(&bo, off)?;
                    cl.upload(&bi, idx)?;
                    Some(FarOut {
                        far: cl.buffer::<f32>(cells * gn3.len())?,
                        off: bo,
                        idx: bi,
                        slots: (gn3.len() / 3) as u32,
                    })
                } else {
                    None
                };
                let input = if k + 1 < n {
                    let (_, _, gn3) = &pairs[k];
                    let b = cl.buffer::<f32>(gn3.len())?;
                    cl.upload(&b, gn3)?;
                    Some((cl.buffer::<f32>(cells * nd * 3)?, b))
                } else {
                    None
                };
                far.push(FarBuffers { out, input });
            }
        }
        let mut probes = Vec::new();
        let axis = row_axis(specs[0].dims.map(|d| d as i32));
        // The single grid's record pyramid (the probe hierarchy's levels).
        let lv = layout.march(specs, 0);
        if g.probes {
            let k0 = probe_table_level(g.directions);
            for l in 0..PROBE_LEVELS as usize {
                let t = table_to_lanes(&probe_directions(k0 + l as u32), axis);
                let buf = cl.buffer::<f32>(t.len())?;
                cl.upload(&buf, &t)?;
                let nd = (t.len() / DIRECTION_FLOATS) as u32;
                let far = if l > 0 {
                    // 16 floats past the end: a row's vload16 may reach past the last probe.
                    let probes = lv[l].dims.iter().map(|&d| d as usize).product::<usize>();
                    Some(cl.buffer::<f32>(probes * nd as usize / 4 * 4 + 16)?)
                } else {
                    None
                };
                probes.push((buf, nd, far));
            }
        }
        let probe_dims = if g.probes {
            lv.iter().take(PROBE_LEVELS as usize).map(|l| l.dims.map(|d| d as usize)).collect()
        } else {
            Vec::new()
        };
        let mut probe_paths = Vec::new();
        let (mut probe_parts, mut probe_parts2) = (None, None);
        let mut probe_order = Vec::new();
        if g.probes {
            for d in probe_dims.iter().take(PROBE_LEVELS as usize - 1) {
                probe_paths.push(cl.buffer::<f32>(d.iter().product::<usize>() * 8)?);
            }
            let k = g.temporal.max(1) as usize;
            if k > 1 {
                let per = if g.bands == 3 { 15 } else { 12 };
                let n = k * probe_dims[0].iter().product::<usize>() * per;
                if 3 * n > u32::MAX as usize {
                    return Err(crate::Error::Config(format!(
                        "temporal {k}: {n} floats of partial grids do not fit the kernels' 32-bit offsets"
                    )));
                }
                // Room for the two-sided cells' rows too: up to two per cell.
                let n = if g.two_sided() { 3 * n } else { n };
                probe_parts = Some(cl.buffer::<f32>(n / per * 12)?);
                if g.bands == 3 {
                    probe_parts2 = Some(cl.buffer::<f32>(n)?);
                }
                let k0 = probe_table_level(g.directions);
                for l in 0..PROBE_LEVELS {
                    let o = temporal_order(&probe_directions(k0 + l.saturating_sub(1)));
                    let buf = cl.buffer::<u32>(o.len())?;
                    cl.upload(&buf, &o)?;
                    probe_order.push(buf);
                }
            }
        }
        let ray_rows = if g.probes {
            let top =
                *crate::config::probe_record_levels(g.bands, g.reemitted).iter().max().expect("probe levels") as usize;
            let levels: Vec<_> = lv[..=top].iter().map(|l| (l.off, l.dims.map(|d| d as usize))).collect();
            let (rows, words) = RayRows::layout(&levels, axis);
            if words > i32::MAX as usize {
                return Err(crate::Error::Config(format!(
                    "gather: {words} words of the probe rays' records do not fit the kernels' 32-bit indices"
                )));
            }
            // Slack past the end: where a work-item's lanes lie in runs of two rows, a run
            // can read up to about a row past its own while the other keeps the ray going.
            let slack = 4 * rows.iter().map(|r| r.row).max().unwrap_or(0);
            Some((cl.buffer::<f32>(words + slack)?, rows))
        } else {
            None
        };
        let lanes = if g.probes {
            let d4: Vec<i32> = lv
                .iter()
                .flat_map(|l| {
                    let d = to_lanes(l.dims, axis);
                    [d[0], d[1], d[2], 0]
                })
                .collect();
            let buf = cl.buffer::<i32>(d4.len())?;
            cl.upload(&buf, &d4)?;
            Some((axis, buf, lv[0].dims))
        } else {
            None
        };
        Ok(GatherBuffers {
            sites: None,
            site_paths: None,
            two_sided: g.two_sided(),
            lanes,
            ray_rows,
            rec,
            tables,
            dirs,
            far,
            rot,
            probes,
            probe_dims,
            probe_paths,
            probe_parts,
            probe_parts2,
            probe_frame: std::cell::Cell::new(0),
            probe_order,
        })
    }

    /// Enqueues the probe hierarchy ([`GatherParams::probes`]) after the packed records,
    /// coarsest level first, each level reading the next coarser one's far field; level 0
    /// writes the radiance SH grid into `out.0` (and band 2 into `out.1`, a 3-band grid),
    /// then the two-sided cells' sites ([`GatherBuffers::set_sites`]) into its rows after
    /// the cells ([`side_rows`]).
    /// With `temporal` k > 1 (the animated mode)
    /// every frame after the first computes the k-th part of the rays and paths
    /// ([`ProbeSchedule`]), level 0 into its partial grid, and `out` is the sum of
    /// the k partial grids; the twin: `cpu::probes::gather_probes`.
    fn enqueue_probes(
        &self,
        cl: &Cl,
        b: &GatherBuffers,
        moff: u32,
        (out, out2): (&Buffer<f32>, Option<&Buffer<f32>>),
        (temporal, reemitted): (u32, bool),
        ev: &mut StageEvents,
    ) -> Result<()> {
        use ProbeSchedule as Schedule;
        if out2.is_some() != b.probe_parts2.is_some() && temporal > 1 {
            return Err(crate::Error::Config("gather: the animated mode's buffers have other bands".into()));
        }
        let dims = |l: usize| -> Result<[usize; 3]> {
            b.probe_dims.get(l).copied().ok_or_else(|| crate::Error::Config("gather: probe level missing".into()))
        };
        let bands = if out2.is_some() { 3 } else { 2 };
        let (bounds, record_levels) =
            (crate::config::probe_bounds(bands), crate::config::probe_record_levels(bands, reemitted));
        let k = temporal.max(1);
        let frame = b.probe_frame.get();
        let (full, phase) = (frame == 0 || k == 1, (frame % k as u64) as u32);
        let part = if full { Schedule::ALL } else { Schedule { phase, stride: k, pphase: phase, pstride: k } };
        let cells = dims(0)?.iter().product::<usize>();
        // The output's rows: the cells, then the two-sided cells' sites.
        let nsites = b.site_count();
        let rows_n = cells + nsites;
        let (axis, lane_dims, grid_dims) =
            b.lanes.as_ref().ok_or_else(|| crate::Error::Config("gather: the probes' frame missing".into()))?;
        let (rows, ray_rows) = b
            .ray_rows
            .as_ref()
            .ok_or_else(|| crate::Error::Config("gather: the probe rays' records missing".into()))?;
        for r in ray_rows {
            let n = r.dims.iter().product::<usize>();
            let [dx, dy, dz] = r.dims.map(|d| d as i32);
            let args = RowsArgs {
                rec: &b.rec,
                moff,
                loff: r.cells_from as u32,
                dx,
                dy,
                dz,
                ax: *axis as u32,
                rows,
                rbase: r.base as u32,
                rplane: r.plane as u32,
                rx: r.row as u32,
            };
            // 16 cells a work-item; at most 16 work-items a group (its private words, ~3 KiB a
            // work-item, overflowed PoCL's stack with the device's own group size).
            let wi = n.div_ceil(16);
            launch(cl, &self.rows, &[wi], Some(&[local_size(wi, 16)]), &args, "gather", ev)?;
        }
        let level = |l: usize,
                     sched: Schedule,
                     dst: &Buffer<f32>,
                     dst2: Option<&Buffer<f32>>,
                     (ooff, ooff2): (u32, u32),
                     ev: &mut StageEvents|
         -> Result<()> {
            let (dirs, nd, rout) = &b.probes[l];
            let [nx, ny, nz] = dims(l)?;
            let np = nx * ny * nz;
            let lo = if l == 0 { 0.0 } else { bounds[l - 1] };
            let rr = ray_rows
                .get(record_levels[l] as usize)
                .ok_or_else(|| crate::Error::Config("gather: a probe record level missing".into()))?;
            let rr0 = ray_rows.first().ok_or_else(|| crate::Error::Config("gather: record level 0 missing".into()))?;
            let (kern, gx, ls) =
                if self.lanes { (&self.probes16, np.div_ceil(16), 1) } else { (&self.probes, np, local_size(np, 64)) };
            launch(
                cl,
                kern,
                &[gx],
                Some(&[ls]),
                &ProbeArgs {
                    ldims: lane_dims,
                    ax: *axis as u32,
                    gdx: grid_dims[0],
                    gdy: grid_dims[1],
                    gdz: grid_dims[2],
                    lvl: l as u32,
                    rl: record_levels[l],
                    dirs,
                    ndir: *nd,
                    lo,
                    hi: bounds.get(l).copied().unwrap_or(f32::INFINITY),
                    phase: sched.phase,
                    stride: sched.stride,
                    order: b.probe_order.get(l),
                    pphase: sched.pphase,
                    pstride: sched.pstride,
                    paths: b.probe_paths.get(l),
                    rows,
                    rbase: rr.base as u32,
                    rplane: rr.plane as u32,
                    rx: rr.row as u32,
                    rbase0: rr0.base as u32,
                    rplane0: rr0.plane as u32,
                    rx0: rr0.row as u32,
                    fin: b.probes.get(l + 1).and_then(|p| p.2.as_ref()),
                    rout: rout.as_ref(),
                    out: (l == 0).then_some(dst),
                    out2: dst2.filter(|_| l == 0),
                    ooff,
                    ooff2,
                },
                "gather",
                ev,
            )
        };
        // Level 0's probes at the two-sided cells' sites, into rows `cells..` of the output
        // from float offsets `offs` (as `level` 0 with `sched`'s rays).
        let sides =
            |sched: Schedule, dst: &Buffer<f32>, dst2: Option<&Buffer<f32>>, offs: (u32, u32), ev: &mut StageEvents| {
                let Some((sites, groups, _)) = b.sites.as_ref().filter(|_| nsites > 0) else {
                    return Ok(());
                };
                // Every group's 16 slots (padding included: the kernels skip it).
                let nslots = side_groups_len(&b.sites);
                let (dirs, nd, _) = &b.probes[0];
                let rr0 =
                    ray_rows.first().ok_or_else(|| crate::Error::Config("gather: record level 0 missing".into()))?;
                let fin = b.probes.get(1).and_then(|p| p.2.as_ref());
                let fin = fin.ok_or_else(|| crate::Error::Config("gather: probe level 1 missing".into()))?;
                let paths =
                    b.site_paths.as_ref().ok_or_else(|| crate::Error::Config("gather: site paths missing".into()))?;
                let (kern, gx, ls) = if self.lanes {
                    (&self.sides16, nslots / SIDE_GROUP, 1)
                } else {
                    (&self.sides, nslots, local_size(nslots, 64))
                };
                let args = SidesArgs {
                    ldims: lane_dims,
                    sites,
                    groups,
                    nslots: nslots as u32,
                    dirs,
                    ndir: *nd,
                    hi: bounds[0],
                    phase: sched.phase,
                    stride: sched.stride,
                    order: b.probe_order.first(),
                    pphase: sched.pphase,
                    pstride: sched.pstride,
                    paths,
                    rows,
                    rbase0: rr0.base as u32,
                    rplane0: rr0.plane as u32,
                    rx0: rr0.row as u32,
                    fin,
                    out: dst,
                    out2: dst2,
                    ooff: offs.0 + (cells * 12) as u32,
                    ooff2: offs.1 + (cells * 15) as u32,
                };
                launch(cl, kern, &[gx], Some(&[ls]), &args, "gather", ev)
            };
        for l in (1..PROBE_LEVELS as usize).rev() {
            level(l, part, out, None, (0, 0), ev)?;
        }
        match &b.probe_parts {
            None => {
                level(0, Schedule::ALL, out, out2, (0, 0), ev)?;
                sides(Schedule::ALL, out, out2, (0, 0), ev)?;
            }
            Some(parts) => {
                // Level 0's share of each part: all k in a complete frame (the paths once),
                // else this frame's; the grid is the sum of the k parts.
                let todo: Vec<u32> = if full { (0..k).collect() } else { vec![phase] };
                for (n, &j) in todo.iter().enumerate() {
                    let sched = if full {
                        Schedule { phase: j, stride: k, pphase: 0, pstride: u32::from(n == 0) }
                    } else {
                        Schedule { phase: j, stride: k, pphase: phase, pstride: k }
                    };
                    let offs = ((j as usize * rows_n * 12) as u32, (j as usize * rows_n * 15) as u32);
                    level(0, sched, parts, b.probe_parts2.as_ref(), offs, ev)?;
                    sides(sched, parts, b.probe_parts2.as_ref(), offs, ev)?;
                }
                let n = rows_n * 12;
                let args = ProbeSumArgs { parts, k, n: n as u32, out };
                launch(cl, &self.probe_sum, &[n.div_ceil(16)], None, &args, "gather", ev)?;
                if let (Some(parts), Some(out)) = (&b.probe_parts2, out2) {
                    let n = rows_n * 15;
                    let args = ProbeSumArgs { parts, k, n: n as u32, out };
                    launch(cl, &self.probe_sum, &[n.div_ceil(16)], None, &args, "gather", ev)?;
                }
            }
        }
        b.probe_frame.set(frame + 1);
        Ok(())
    }

    /// Enqueues, for cascades `specs` (finest first; one grid is one cascade) with their
    /// injected grids `inputs` (`cur` planes 0..11 padded SoA, RSM occluders `occ`, scene
    /// occluders): every
    /// cascade's records into `b`'s record buffer ([`RECORD_FLOATS`] per cell,
    /// [`RecordLayout`]), the outermost cascade's coarser pyramid levels, then every
    /// cascade's gather (with the merged far field outermost first, each but the outermost
    /// after `gather_far` of the next coarser one's far part), which writes radiance SH
    /// into its `outs` buffer (12 floats per cell, and with two-sided cells per site after
    /// them, [`side_rows`]; with `g.bands` 3 band 2 into the second buffer, 15 per row).
    /// `b` is [`ClGather::buffers`]'s for the same `specs` and `g`.
    /// All on the one in-order queue, no host round trip.
    #[allow(clippy::too_many_arguments)]
    pub fn enqueue(
        &self,
        cl: &Cl,
        specs: &[GridSpec],
        inputs: &[ClInput],
        b: &GatherBuffers,
        g: &GatherParams,
        outs: &[(&Buffer<f32>, Option<&Buffer<f32>>)],
        ev: &mut StageEvents,
    ) -> Result<()> {
        let layout = RecordLayout::new(specs, g.levels)?;
        let rec = &b.rec;
        for (k, (spec, (cur, occ, scene_occ))) in specs.iter().zip(inputs).enumerate() {
            let pad = Padded::new(spec);
            let [nx, ny, nz] = spec.dims.map(|d| d as usize);
            launch(
                cl,
                &self.prep,
                &[nx, ny, nz],
                Some(&[local_size(nx, 64), 1, 1]),
                &PrepArgs {
                    cur,
                    occ,
                    sop: *scene_occ,
                    occlusion: g.occlusion,
                    planar: g.planar,
                    sow: crate::voxel::scene_occluder_weight(g.bands, g.reemitted),
                    nx: nx as i32,
                    ny: ny as i32,
                    nz: nz as i32,
                    px: pad.px as i32,
                    py: pad.py as i32,
                    pc: pad.pc as u32,
                    cell: spec.cell_size,
                    roff: layout.cascade_off[k] as u32,
                    rec,
                },
                "gather",
                ev,
            )?;
        }
        let pyramid_fit = crate::config::pyramid_plane_cos(g.bands);
        for (f, c, co, keep, fit) in layout.down_steps(specs, g.footprint_planes, pyramid_fit) {
            let rd = f.dims.map(|d| (d + 1) / 2);
            launch(
                cl,
                &self.down,
                &rd.map(|d| d as usize),
                None,
                &DownArgs {
                    rec,
                    foff: f.off as u32,
                    fdx: f.dims[0],
                    fdy: f.dims[1],
                    fdz: f.dims[2],
                    coff: c.off as u32,
                    cdx: c.dims[0],
                    cdy: c.dims[1],
                    cdz: c.dims[2],
                    cox: co[0],
                    coy: co[1],
                    coz: co[2],
                    rdx: rd[0],
                    rdy: rd[1],
                    rdz: rd[2],
                    keep,
                    fit,
                },
                "gather",
                ev,
            )?;
        }
        // The march's packed copies of every record (after the pyramid is complete).
        let moff = layout.total * RECORD_FLOATS;
        launch(
            cl,
            &self.pack,
            &[layout.total],
            None,
            &PackArgs { rec, n: layout.total as u32, moff: moff as u32 },
            "gather",
            ev,
        )?;
        let n = specs.len();
        let merged = g.merged(n);
        // The march indexes its packed records and far fields with ints (check_far_field
        // bounds the far fields); past that (never within the grid and cascade limits) the
        // frame is refused.
        if layout.total * MARCH_WORDS > i32::MAX as usize {
            return Err(crate::Error::Config(format!(
                "{} gather records: too many for the march's 32-bit indices",
                layout.total
            )));
        }
        if g.probes {
            let [(out, out2)] = outs else {
                return Err(crate::Error::Config("gather: the probe hierarchy computes one grid".into()));
            };
            let out2 = out2.filter(|_| g.bands == 3);
            return self.enqueue_probes(cl, b, moff as u32, (out, out2), (g.temporal, g.reemitted), ev);
        }
        let lanes = self.lanes;
        let order: Vec<usize> = if merged { (0..n).rev().collect() } else { (0..n).collect() };
        for k in order {
            let (spec, t, (out, out2), (dirs, nd)) = (&specs[k], &b.tables[k], outs[k], &b.dirs[k]);
            let [nx, ny, nz] = spec.dims.map(|d| d as usize);
            let far = b.far.get(k);
            if let (Some(FarBuffers { input: Some((fin, gn3)), .. }), Some(coarse)) = (far, b.far.get(k + 1)) {
                let FarOut { far: cfar, .. } = coarse
                    .out
                    .as_ref()
                    .ok_or_else(|| crate::Error::Config("gather: no far field of the coarser cascade".into()))?;
                let (cd, co) = (specs[k + 1].dims.map(|d| d as i32), corner_in(spec, &specs[k + 1]));
                launch(
                    cl,
                    &self.far,
                    &[nx, ny, nz],
                    Some(&[local_size(nx, 64), 1, 1]),
                    &FarArgs {
                        far: cfar,
                        cdx: cd[0],
                        cdy: cd[1],
                        cdz: cd[2],
                        ox: co[0],
                        oy: co[1],
                        oz: co[2],
                        fdx: nx as i32,
                        fdy: ny as i32,
                        fdz: nz as i32,
                        nf: *nd * 3,
                        gn3,
                        fin,
                    },
                    "gather",
                    ev,
                )?;
            }
            let fin = far.and_then(|f| f.input.as_ref()).map(|(f, _)| f);
            let fout = far.and_then(|f| f.out.as_ref());
            // gather16: one work-item per 16 cells of a row.
            let (kern, gx) = if lanes { (&self.gather16, nx.div_ceil(16)) } else { (&self.gather, nx) };
            // gather16 runs one work-item per work-group: left to PoCL, groups of up to
            // thousands of work-items (64-cell cascades: global [4, 63, 64]) overflowed the
            // worker thread's stack with the group's private data ("stack smashing detected"
            // / a segfault in gather16, `--grid 64 --cascades 3`, tests/cascades.rs); one per
            // group measured as fast (Sponza 45 against 44–67 ms, Cornell 212 against 212).
            let ls = if lanes { [1, 1, 1] } else { [local_size(nx, 64), 1, 1] };
            launch(
                cl,
                kern,
                &[gx, ny, nz],
                Some(&ls),
                &MarchArgs {
                    rec,
                    moff: moff as u32,
                    lofs: &t.offs,
                    ldims: &t.dims,
                    lorg: &t.orgs,
                    levels: t.count,
                    dirs,
                    ndir: *nd,
                    out,
                    out2: out2.filter(|_| g.bands == 3),
                    fin,
                    fout: fout.map(|f| &f.far),
                    soff: fout.map(|f| &f.off),
                    sidx: fout.map(|f| &f.idx),
                    nslot: fout.map_or(0, |f| f.slots),
                    rot: b.rot.get(k),
                },
                "gather",
                ev,
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probe_tables_nest_cover_the_sphere_and_project_a_constant_exactly() {
        let c0 = 0.5 / std::f64::consts::PI.sqrt();
        for k in 0..4u32 {
            let t = probe_directions(k);
            let n = 8 * 4usize.pow(k);
            assert_eq!(t.len(), n * DIRECTION_FLOATS);
            assert_eq!(probe_table_level(n as u32), k);
            let e: Vec<&[f32]> = t.chunks_exact(DIRECTION_FLOATS).collect();
            // Solid angles Ω = yw0 / c0: positive, summing to 4π; the direction inside its
            // octant's face; a constant projects onto band 0 alone.
            let omega: Vec<f64> = e.iter().map(|x| x[4] as f64 / c0).collect();
            assert!(omega.iter().all(|&w| w > 0.0));
            let total: f64 = omega.iter().sum();
            assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-5, "k {k}: Σ Ω = {total}");
            for (i, x) in e.iter().enumerate() {
                let len = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                assert!((len - 1.0).abs() < 1e-6, "k {k}: |u| = {len}");
                let oct = i * 8 / n;
                for (ax, bit) in [(0, 1), (1, 2), (2, 4)] {
                    assert_eq!(x[ax] < 0.0, oct & bit != 0, "k {k}, entry {i}: outside its octant");
                }
            }
            let w1: Vec<f64> = (0..3).map(|j| e.iter().map(|x| x[5 + j] as f64).sum()).collect();
            assert!(w1.iter().all(|v| v.abs() < 1e-5), "k {k}: band 1 of a constant {w1:?}");
            // Octant o holds the mirror images of octant 0, entry for entry (a mirrored scene
            // gathers along mirrored directions at the same indices).
            let per = n / 8;
            for o in 1..8 {
                for i in 0..per {
                    for ax in 0..3 {
                        assert_eq!(e[o * per + i][ax].abs(), e[i][ax].abs(), "k {k}, octant {o}, entry {i}");
                    }
                }
            }
            // Entries 4i..4i + 3 of the next level split entry i: their solid angles sum to
            // its own and their directions lie nearer to it than to any other entry.
            if k < 3 {
                let next = probe_directions(k + 1);
                let f: Vec<&[f32]> = next.chunks_exact(DIRECTION_FLOATS).collect();
                let dot = |a: &[f32], b: &[f32]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
                for i in 0..n {
                    let sum: f64 = (0..4).map(|c| f[4 * i + c][4] as f64 / c0).sum();
                    assert!(
                        (sum - omega[i]).abs() < 1e-6 * omega[i].max(1.0),
                        "k {k}, entry {i}: {sum} vs {}",
                        omega[i]
                    );
                    for c in 0..4 {
                        let own = dot(f[4 * i + c], e[i]);
                        assert!(e.iter().all(|o| dot(f[4 * i + c], o) <= own + 1e-6), "k {k}: child {c} of {i}");
                    }
                }
            }
        }
    }

    #[test]
    fn directions_are_unit_mirrored_and_project_a_constant_exactly() {
        for d in [8u32, 64, 128, 256, 512] {
            let t = directions(d);
            assert_eq!(t.len(), d as usize * DIRECTION_FLOATS);
            let (mut w0, mut w1) = (0f64, [0f64; 3]);
            for e in t.chunks_exact(DIRECTION_FLOATS) {
                let len = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                assert!((len - 1.0).abs() < 1e-6, "d {d}: |u| = {len}");
                w0 += e[4] as f64;
                for k in 0..3 {
                    w1[k] += e[5 + k] as f64;
                }
            }
            // A constant radiance L projects onto c0 = 2√π·L and nothing else.
            assert!((w0 - 2.0 * std::f64::consts::PI.sqrt()).abs() < 1e-5, "d {d}: Σ yw0 = {w0}");
            assert!(w1.iter().all(|v| v.abs() < 1e-5), "d {d}: band 1 of a constant {w1:?}");
            // Band 2 of a constant: zero for the cross terms (4, 5, 7: odd under the
            // mirrors); 6 (3z² − 1) only the z midpoints' small error; 8 (x² − y²) carries
            // the golden-ratio azimuths' quadrature error (measured 0.40, −0.17, −0.23, 0.07 at
            // 64, 128, 256, 512 directions against Σ yw0 = 3.54), one reason 3-band grids need
            // many directions (decision 0014).
            let w2: Vec<f64> =
                (0..5).map(|j| t.chunks_exact(DIRECTION_FLOATS).map(|e| e[8 + j] as f64).sum()).collect();
            assert!([0, 1, 3].iter().all(|&j| w2[j].abs() < 1e-5), "d {d}: band 2 cross terms {w2:?}");
            if d >= 64 {
                assert!(w2[2].abs() < 0.02 && w2[4].abs() < 0.45, "d {d}: band 2 of a constant {w2:?}");
            }
            eprintln!("d {d}: band-2 weights of a constant {w2:?}");
            // Octant o holds the mirror images of octant 0.
            let k = d as usize / 8;
            for o in 1..8 {
                for i in 0..k {
                    let (f, j) = (DIRECTION_FLOATS, o * k + i);
                    let (a, b) = (&t[i * f..i * f + 3], &t[j * f..j * f + 3]);
                    for ax in 0..3 {
                        assert_eq!(b[ax].abs(), a[ax].abs(), "d {d}, octant {o}, entry {i}");
                    }
                }
            }
        }
    }

    #[test]
    fn rotations_are_orthonormal_fixed_and_one_per_sixteen_cells_of_a_row() {
        let dims = [20, 3, 2];
        let r = rotations(dims);
        // ⌈20/16⌉ = 2 segments per row, 3 × 2 rows.
        assert_eq!(r.len(), 2 * 3 * 2 * ROTATION_FLOATS);
        assert_eq!(r, rotations(dims), "the rotations are a function of the dims alone");
        // A segment's rotation depends on its indices (x/16, y, z) only, not on the dims.
        let wide = rotations([40, 3, 2]);
        assert_eq!(&wide[..2 * ROTATION_FLOATS], &r[..2 * ROTATION_FLOATS], "row (0, 0): segments 0 and 1");
        let mats: Vec<&[f32]> = r.chunks_exact(ROTATION_FLOATS).collect();
        // rotation_of: cell (x, y, z) reads segment (z·3 + y)·2 + x/16.
        assert_eq!(rotation_of(&r, [20, 3, 2], [15, 2, 1]), mats[(3 + 2) * 2]);
        assert_eq!(rotation_of(&r, [20, 3, 2], [16, 2, 1]), mats[(3 + 2) * 2 + 1]);
        for (i, m) in mats.iter().enumerate() {
            for a in 0..3 {
                for b in 0..3 {
                    let d: f32 = (0..3).map(|k| m[3 * a + k] * m[3 * b + k]).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((d - want).abs() < 1e-6, "rotation {i}: rows {a}·{b} = {d}");
                }
            }
            let det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
                + m[2] * (m[3] * m[7] - m[4] * m[6]);
            assert!((det - 1.0).abs() < 1e-5, "rotation {i}: det {det} (a rotation, not a reflection)");
            for (j, n) in mats.iter().enumerate().skip(i + 1) {
                assert_ne!(m, n, "segments {i} and {j} share a rotation");
            }
        }
    }

    #[test]
    fn a_rotated_table_projects_a_constant_exactly_and_keeps_its_weights_consistent() {
        let t = directions(128);
        let c1 = 0.5 * (3.0 / std::f64::consts::PI).sqrt();
        let w = 4.0 * std::f64::consts::PI / 128.0;
        let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        for (k, e) in t.chunks_exact(DIRECTION_FLOATS).enumerate() {
            assert_eq!(e[3], (c1 * w) as f32, "entry {k}: c1·4π/D");
            // The identity gives the table's entry: the direction and band 0 bit for bit,
            // band 1 within the f32 rounding of one product.
            let r = rotated_direction(e, &identity);
            assert_eq!(&r[..5], &e[..5], "entry {k}");
            for j in 5..8 {
                assert!(
                    (r[j] - e[j]).abs() <= 1e-7 * e[3].abs().max(1e-30) * 2.0,
                    "entry {k}, weight {j}: {} against {}",
                    r[j],
                    e[j]
                );
            }
        }
        for m in rotations([48, 2, 1]).chunks_exact(ROTATION_FLOATS) {
            let (mut w0, mut w1) = (0f64, [0f64; 3]);
            for e in t.chunks_exact(DIRECTION_FLOATS) {
                let r = rotated_direction(e, m);
                let u = [r[0], r[1], r[2]];
                assert!(((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt() - 1.0).abs() < 1e-6, "|u'| = 1");
                // Band 1's weights are those of the rotated direction (S1 = c1·u_y, S2 =
                // −c1·u_z, S3 = c1·u_x per unit weight: the table's signs).
                let e1 = [r[5], r[6], r[7]];
                let want = [e[3] * u[1], -(e[3] * u[2]), e[3] * u[0]];
                assert_eq!(e1, want);
                w0 += r[4] as f64;
                for k in 0..3 {
                    w1[k] += r[5 + k] as f64;
                }
            }
            // The mirrored table stays mirrored (u and −u) under any rotation: a constant
            // projects onto band 0 alone.
            assert!((w0 - 2.0 * std::f64::consts::PI.sqrt()).abs() < 1e-5, "Σ yw0 = {w0}");
            assert!(w1.iter().all(|v| v.abs() < 1e-5), "band 1 of a constant {w1:?}");
        }
    }

    #[test]
    fn direction_groups_pair_equal_tables_and_give_every_coarse_direction_to_its_nearest() {
        let t = directions(64);
        let (off, idx) = direction_groups(&t, &t);
        assert_eq!(off, (0..=64).collect::<Vec<u32>>(), "equal tables pair one to one");
        assert_eq!(idx, (0..64).collect::<Vec<u32>>());
        let (fine, coarse) = (directions(128), directions(512));
        let (off, idx) = direction_groups(&fine, &coarse);
        assert_eq!(off.len(), 129);
        let u =
            |t: &[f32], i: usize| [t[i * DIRECTION_FLOATS], t[i * DIRECTION_FLOATS + 1], t[i * DIRECTION_FLOATS + 2]];
        let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let mut seen = vec![0u32; 512];
        for d in 0..128 {
            let g = &idx[off[d] as usize..off[d + 1] as usize];
            assert!(!g.is_empty(), "fine direction {d} reads no coarse direction");
            for &j in g {
                seen[j as usize] += 1;
                // No other fine direction is nearer this coarse one.
                let best = (0..128).map(|e| dot(u(&fine, e), u(&coarse, j as usize))).fold(f32::MIN, f32::max);
                assert_eq!(dot(u(&fine, d), u(&coarse, j as usize)), best, "coarse {j} in fine {d}'s group");
            }
        }
        // 4 coarse per fine on average, each coarse direction read once.
        assert!(
            seen.iter().all(|&n| n == 1),
            "coarse directions read {:?} times",
            seen.iter().filter(|&&n| n != 1).count()
        );
    }

    #[test]
    fn the_gathers_defines_are_the_twins_f32_values() {
        let (start, inv_len) = merge_ramp(GATHER_SWITCH_CELLS as f32);
        let want = [
            ("GATHER_SWITCH", GATHER_SWITCH_CELLS as f32),
            ("MERGE_START", start),
            ("MERGE_INV_LENGTH", inv_len),
            ("SCENE_OCC_GAIN", crate::voxel::SCENE_OCCLUDER_COVERAGE_GAIN),
            ("PROBE_VISIBILITY_FLOOR", crate::config::PROBE_VISIBILITY_FLOOR),
        ];
        let d = cl_defines();
        assert_eq!(d.lines().count(), want.len() + 1, "{d}");
        assert_eq!(d.lines().last(), Some(format!("#define ROW_PAD {RAY_ROW_PAD}").as_str()));
        for (line, (name, v)) in d.lines().zip(want) {
            let lit = line.strip_prefix(&format!("#define {name} ")).unwrap_or_else(|| panic!("{line:?}"));
            let got: f32 = lit.strip_suffix('f').expect("an f32 literal").parse().unwrap();
            assert_eq!(got.to_bits(), v.to_bits(), "{line}");
        }
        // The march's source holds both layouts, each defining its kernel once.
        let src = program_source();
        assert_eq!(src.matches("#define LANES").count(), 2);
        assert!(src.contains("__kernel void gather_prep(") && src.contains("__kernel void MARCH_KERNEL("));
        assert!(
            src.contains("__kernel void PROBE_KERNEL(")
                && src.matches("inline REALV SEGMENT_FN(").count() == 2
                && src.matches("inline REALV PROBE_RAY_FN(").count() == 2
        );
    }

    #[test]
    fn level_tables_cover_every_cell_once() {
        let (off, total) = level_offsets([33, 10, 22], 3);
        assert_eq!(off, vec![0, 33 * 10 * 22, 33 * 10 * 22 + 17 * 5 * 11]);
        assert_eq!(total, 33 * 10 * 22 + 17 * 5 * 11 + 9 * 3 * 6);
        assert_eq!(level_dims([1, 1, 1], 2), [1, 1, 1]);
    }
}
