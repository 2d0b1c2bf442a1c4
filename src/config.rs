//! What a user configures ([`Config`], at most a dozen fields with presets) and what the
//! lab tunes ([`Tuning`]: settled options that the evaluation crate still measures).
//!
//! Every other option that measurement settled is a constant here or in [`crate::sh`],
//! each with a decision record in `docs/decisions/`.

use crate::error::{Error, Result};
use crate::grid::{GridSpec, MAX_GRID_DIM};
use glam::Vec3;

/// Largest RSM resolution per face accepted (texels per side).
pub const MAX_RSM_RESOLUTION: u32 = 4096;
/// Largest number of propagation steps accepted.
pub const MAX_STEPS: u32 = 4096;
/// Largest [`Config::directions`].
pub const MAX_GATHER_DIRECTIONS: u32 = 4096;
/// Largest [`Config::temporal`].
pub const MAX_TEMPORAL_FRAMES: u32 = 32;
/// Largest [`Config::bounces`] count ([`Bounces::N`]).
pub const MAX_BOUNCES: u32 = 16;
/// Largest [`Config::cascades`].
pub const MAX_CASCADES: u32 = 4;
/// Largest [`Tuning::levels`].
pub const MAX_GATHER_LEVELS: u32 = 4;
/// Gather directions per cell along the grid's longest axis when [`Config::directions`]
/// is 0 (decision 0015).
pub const DIRECTIONS_PER_CELL: u32 = 4;
/// Distance in cells from which a gather ray moves to the next coarser level of the
/// pyramid (`2^l` times it to level `l + 1`; decision 0004).
pub const GATHER_SWITCH_CELLS: u32 = 6;
/// Levels of the gather's record pyramid (the grid and two coarser levels; decision 0004);
/// [`Tuning::levels`] overrides it for the lab.
pub const GATHER_LEVELS: u32 = 3;
/// Levels of the gather's probe hierarchy ([`Tuning::probes`], decision 0020): probes at
/// the cell centres of the grid (level 0) and of the record pyramid's levels 1 and 2.
pub const PROBE_LEVELS: u32 = 3;
/// The fewest cells along a grid's longest axis at which automatic bands
/// ([`Config::bands_for`]) are 3: measured better from 24 cells on the five scenes, worse
/// at 16 (the fast preset; decision 0023).
pub const AUTO_BANDS_MIN_CELLS: u32 = 24;
/// Where each probe level's rays hand over to the next coarser level's far field, in
/// level-0 cells from the probe: level 0 marches `[0, 3)`, level 1 `[3, 8)`, level 2 from 8
/// to the grid's edge (decision 0020).
pub const PROBE_BOUNDS: [f32; PROBE_LEVELS as usize - 1] = [3.0, 8.0];
/// [`PROBE_BOUNDS`] of 3-band grids: level 0 marches `[0, 4)`, level 1 `[4, 10)`. With band
/// 2 the longer near field is better on every measured scene (over 24, 32 and 40 cells;
/// the leak lower), at 2 bands worse (decision 0024).
pub const PROBE_BOUNDS_3: [f32; PROBE_LEVELS as usize - 1] = [4.0, 10.0];

/// The probe hierarchy's hand-over distances for a grid of `bands` SH bands:
/// [`PROBE_BOUNDS_3`] with 3, else [`PROBE_BOUNDS`].
pub fn probe_bounds(bands: u32) -> [f32; PROBE_LEVELS as usize - 1] {
    if bands == 3 {
        PROBE_BOUNDS_3
    } else {
        PROBE_BOUNDS
    }
}
/// The record level each probe level's rays read (cells `2^r` level-0 cells wide): level
/// 0 the grid's own records, levels 1 and 2 the 2×-coarser ones (decision 0020). The
/// first bounce's far field holds the direct light's sharp shadows: with 3 bands too
/// (decision 0033).
pub const PROBE_RECORD_LEVELS: [u32; PROBE_LEVELS as usize] = [0, 1, 1];
/// [`PROBE_RECORD_LEVELS`] of 3-band gathers of re-emitted light (the bounces after the
/// first, [`crate::gather::GatherParams::reemitted`]), whose pyramid has planes
/// ([`PYRAMID_PLANE_COS`]): level 2 reads the 4×-coarser records. The re-emitted light is
/// smooth; [`PROBE_RECORD_LEVELS`] there lost the point and directional lights' bounces
/// (decisions 0027, 0033).
pub const PROBE_RECORD_LEVELS_REEMITTED: [u32; PROBE_LEVELS as usize] = [0, 1, 2];

/// The probe levels' record levels of a gather of `bands` SH bands:
/// [`PROBE_RECORD_LEVELS_REEMITTED`] with 3 where the light is `reemitted`, else
/// [`PROBE_RECORD_LEVELS`].
pub fn probe_record_levels(bands: u32, reemitted: bool) -> [u32; PROBE_LEVELS as usize] {
    if bands == 3 && reemitted {
        PROBE_RECORD_LEVELS_REEMITTED
    } else {
        PROBE_RECORD_LEVELS
    }
}
/// The offset along the normal, in cells, at which surfaces read a grid with two-sided
/// cells ([`Config::surface_offset_cells`]): nearer than a one-sided grid's cell, since a
/// wall's cell no longer mixes in the light behind the wall; 3/4 favoured the large scenes
/// more, and cost the Cornell box's directional light and the leak with bounces (decision
/// 0030).
pub const SIDED_READ_OFFSET_CELLS: f32 = 0.875;

/// How far off its plane (cells, along the normal) a two-sided cell's side is gathered
/// ([`crate::Sides`], [`crate::gather::side_sites`]), and from which the cell's centre
/// stands for the side it lies on: nearer the plane the gather's records, a cell wide,
/// model the surface too coarsely (decision 0030: 1/8 read best on the exact grid and
/// worst gathered; 3/8 to 5/8 alike).
pub const SIDE_PROBE_OFFSET: f32 = 0.375;
/// The probe hierarchy's far field is the visibility-weighted mean of the coarser probes
/// around a probe (each weighted by its trilinear weight, whether the finer probe sees it,
/// and how far it sees along the direction); where that total weight is below this floor
/// it is divided by the floor instead, so that the far field fades out continuously where
/// no coarser probe sees, rather than taking the mean of almost hidden ones (decision 0020).
pub const PROBE_VISIBILITY_FLOOR: f32 = 0.1;
/// The direction counts of the probe hierarchy's finest level: its geodesic tables have
/// 8·4^k directions (the octahedron's faces split k times in 4).
pub const PROBE_TABLES: [u32; 4] = [8, 32, 128, 512];
/// Directions of the probe hierarchy's finest level when [`Config::directions`] is 0: the
/// geodesic table of 32 (each coarser level 4× its finer one's; decision 0020).
pub const PROBE_DIRECTIONS: u32 = 32;
/// How many times the inner cascades' directions the outermost of several cascades
/// gathers along: it feeds their merged far field (decision 0013).
pub const CASCADE_OUTER_DIRECTIONS: u32 = 4;
/// Where the inner cascades are centred: this fraction of each cascade's extent ahead of
/// the camera along its view direction, so the camera sits at the cascade's back
/// (decision 0013).
pub const CASCADE_PUSH: f32 = 0.5;
/// Length of the ramp over which the merged far field takes over from a cascade's own
/// rays, in the coarser cascade's cells: light that the coarser cascade's rays meet
/// between `switch − ramp` and `switch` of its cells ([`GATHER_SWITCH_CELLS`]) goes to its
/// far part with a weight rising linearly from 0 to 1, and the finer cascade's rays take
/// the rest of it, over the same distances (twice as many of their cells), before they
/// stop at `2·switch`. Longer than a coarser cell's diagonal (√3), so the far field
/// interpolated between the coarser cell centres meets the finer rays without a gap; at
/// most `switch / 2` ([`crate::gather::GatherParams::merge_ramp`]; decision 0013).
pub const CASCADE_MERGE_RAMP: f32 = 3.0;
/// Where the finest cascade's records are downsampled over its footprint in the next
/// cascade ([`crate::gather::RecordLayout::down_steps`]), a coarser cell keeps the plane of
/// its own records (its own injection and scene triangles) when every child cell with a
/// plane has a normal within this |cos| of it (and at least one has): the finest cascade's
/// rays read those cells from 6 to 12 of their own cells out. The further footprints keep
/// volumes (decision 0013); the pyramid's levels fit planes ([`PYRAMID_PLANE_COS`]).
pub const CASCADE_FOOTPRINT_PLANE_COS: f32 = 0.99;
/// Where a level of the record pyramid of a 3-band grid is downsampled from the next finer
/// one ([`crate::gather::RecordLayout::down_steps`], [`pyramid_plane_cos`]), a coarser cell
/// whose children's static planes (the scene triangles', not the surfels' that come and go
/// with the light) all have normals within this |cos| of the first one's gets their plane
/// (that normal, the mean of their offsets), so that the coarser probes' rays meet a wall
/// as level 0's do, not as a volume that emits `b·cos` (decision 0027: most of the probes'
/// energy deficit). The image moved by at most 0.001 between 0.9 and 0.999.
pub const PYRAMID_PLANE_COS: f32 = 0.99;

/// The pyramid's plane threshold for a grid of `bands` SH bands: [`PYRAMID_PLANE_COS`] with
/// 3; 0 (coarser cells stay volumes) with 2, where the planes did not pay on the fast
/// preset's 16 cells and raised the leak past its target (decision 0027).
pub fn pyramid_plane_cos(bands: u32) -> f32 {
    if bands == 3 {
        PYRAMID_PLANE_COS
    } else {
        0.0
    }
}

/// Where the grid goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GridPlacement {
    /// Fitted to the scene bounds: cubic cells, `cells` along the longest axis, one
    /// cell of padding on each side ([`GridSpec::fit`]).
    FitScene {
        /// Cells along the longest axis (3..=256).
        cells: u32,
    },
    /// Fitted to the given bounds instead of the scene's.
    FitBounds {
        /// Minimum corner (scene units).
        min: Vec3,
        /// Maximum corner (scene units).
        max: Vec3,
        /// Cells along the longest axis (3..=256).
        cells: u32,
    },
    /// Exactly this grid.
    Fixed(GridSpec),
}

/// How light gets from the injected grid to every cell (`../shared/reference/lpv-notes.md`;
/// the choice of the default: decision 0001).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transport {
    /// The default: every cell gathers the light arriving at its centre along
    /// [`Config::directions`] fixed directions, marched cell by cell through the injected
    /// VPL grid and the cells' occluders, where a cell whose occluders are planar emits
    /// and blocks as that plane (`kernels/gather.cl`, [`crate::gather`]). The grid holds
    /// the first-collision radiance the oracle computes exactly.
    Gather,
    /// Classic LPV propagation, [`Config::steps`] steps of the notes' radiometry (`I = Φ/π
    /// ⟨n,ω⟩₊`, face flux `Δω·I(ω_c)`, clamp and rescale) with the directional transport:
    /// each face's flux is re-emitted along the direction it travels, `Φ_f·basis(ω_c)`, and
    /// a cell's intensity towards a face is evaluated with band 1 sharpened by
    /// [`crate::sh::TRANSPORT_SHARPENING`] (decision 0002).
    Directional,
    /// Classic LPV propagation with the notes' chain exactly (§4): reprojection
    /// `(Φ_f/π)·lobe(face normal)`.
    Corrected,
}

impl Transport {
    /// The name the CLI (`--formulation`), `sweep.csv` and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Gather => "gather",
            Transport::Directional => "directional",
            Transport::Corrected => "corrected",
        }
    }

    /// The transport the name [`Transport::name`] gives, if any.
    pub fn from_name(name: &str) -> Option<Transport> {
        [Transport::Gather, Transport::Directional, Transport::Corrected].into_iter().find(|t| t.name() == name)
    }

    /// The offset along the normal, in cells, at which surfaces read this transport's grid
    /// where it has no two-sided cells (decision 0017): 1 cell for the gather, 0.5 for
    /// propagation. A grid with two-sided cells reads at [`SIDED_READ_OFFSET_CELLS`]
    /// ([`Config::surface_offset_cells`]).
    pub fn default_offset_cells(self) -> f32 {
        match self {
            Transport::Gather => 1.0,
            _ => 0.5,
        }
    }
}

/// How VPLs and occluders are scattered into the grids (both deterministic; decision
/// 0007). A lab setting ([`Tuning::injection`]): frames pick by device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Injection {
    /// [`crate::inject::INJECT_GRIDS`] work-items each fill a private grid from a fixed texel
    /// range, summed in a fixed order: float sums, the CPU devices' scatter.
    Privatised,
    /// One work-item per texel, `atom_add` of int64 fixed point (needs
    /// `cl_khr_int64_base_atomics`; refused with an error where the device lacks it): the
    /// GPU path. Differs from the privatised sums by at most the fixed-point rounding
    /// ([`crate::inject::FIXED_POINT_BITS`]) plus the float rounding of those sums.
    Atomic,
    /// [`Injection::Privatised`] on CPU devices, [`Injection::Atomic`] on every other
    /// device type.
    Auto,
}

/// How the data-parallel kernels map their work onto work-items: the gather's march
/// (`kernels/gather.cl`) and the RSM's triangle setup and binning (`kernels/rsm.cl`). Every
/// layout gives the CPU twin's result bit for bit (tested on PoCL); they differ in speed
/// only (decision 0006). A lab setting ([`Tuning::kernel_layout`]): frames pick by device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelLayout {
    /// One work-item per item — a cell's rays one after another, one triangle's setup:
    /// the layout for GPUs, where neighbouring work-items are the SIMD lanes.
    Scalar,
    /// One work-item per 16 items in `float16`/`int16` lanes — 16 cells of a row marching
    /// their rays of one direction together, 16 triangles' setup: the layout for CPU
    /// devices, where PoCL vectorises only explicit vectors.
    Lanes16,
    /// [`KernelLayout::Lanes16`] on CPU devices, [`KernelLayout::Scalar`] on every other
    /// device type.
    Auto,
}

/// How many times the light bounces off the scene's surfaces before the grid holds it
/// ([`Config::bounces`]; the reference path tracer's `--bounces` too).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bounces {
    /// Exactly this many, 1..=[`MAX_BOUNCES`] (1: the one bounce of the RSM's VPLs).
    N(u32),
    /// All of them: the series summed to convergence ([`crate::bounce`]'s geometric tail).
    All,
}

impl Default for Bounces {
    /// One bounce.
    fn default() -> Self {
        Bounces::N(1)
    }
}

impl Bounces {
    /// `"1"`, `"2"`, … or `"all"` (the CLI's and the JSON files' spelling).
    pub fn name(self) -> String {
        match self {
            Bounces::N(n) => n.to_string(),
            Bounces::All => "all".into(),
        }
    }

    /// Parses [`Bounces::name`]'s spelling; 0 and other words are errors.
    pub fn parse(s: &str) -> std::result::Result<Bounces, String> {
        match s {
            "all" => Ok(Bounces::All),
            _ => match s.parse::<u32>() {
                Ok(n) if n >= 1 => Ok(Bounces::N(n)),
                _ => Err(format!("bounces {s:?}: a count of at least 1, or all")),
            },
        }
    }

    /// Whether light bounces more than once.
    pub fn more_than_one(self) -> bool {
        self != Bounces::N(1)
    }
}

/// Which implementation computes the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// OpenCL if a device exists, otherwise the CPU twin with a warning on stderr.
    Auto,
    /// OpenCL only; an error when no device exists.
    OpenCl,
    /// The rayon CPU twin.
    Cpu,
}

/// Everything a user sets for a frame. Start from a preset ([`Config::preset`],
/// [`Config::default`] = [`Quality::Balanced`]) and change what you need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Where the grid goes and how many cells it has (the presets fit it to the scene).
    pub grid: GridPlacement,
    /// RSM resolution per light face, texels per side.
    pub rsm_resolution: u32,
    /// How light travels from the VPLs to the cells.
    pub transport: Transport,
    /// Directions each cell gathers along ([`Transport::Gather`]; 0: automatic,
    /// [`Config::directions_for`]). With the probe hierarchy (a single grid,
    /// [`Config::probes`]) the cells' own directions near them, 8·4^k (8, 32, 128 or 512;
    /// automatic [`PROBE_DIRECTIONS`]), the coarser probes 4× and 16× that; otherwise (the
    /// full march: cascades, probes=off) a multiple of 8 up to [`MAX_GATHER_DIRECTIONS`],
    /// automatic [`DIRECTIONS_PER_CELL`] per cell of the grid's longest axis. The gather's
    /// cost grows linearly with it.
    pub directions: u32,
    /// Propagation steps ([`Transport::Directional`], [`Transport::Corrected`]).
    pub steps: u32,
    /// SH bands of the grid: 2 ([`crate::ShGrid::data`] alone), 3 (the gather only:
    /// [`crate::ShGrid::band2`] holds band 2 too, the read uses it and `grid.exr` gains the
    /// layers `sh4`…`sh8`), or 0: automatic ([`Config::bands_for`]: 3 with the probe
    /// hierarchy on grids of at least [`AUTO_BANDS_MIN_CELLS`] cells, else 2).
    pub bands: u32,
    /// Cascades ([`crate::cascade`]; the gather only): 1 = the single fitted grid; `K` > 1 =
    /// `K` nested grids of the placement's cell count around the scene's camera, cell size
    /// doubling outward, the outermost the fitted grid, up to
    /// [`MAX_CASCADES`]. Worth it where the camera sees a small part of a
    /// large scene (decision 0013).
    pub cascades: u32,
    /// Which implementation computes the frame.
    pub device: Device,
    /// Reuse what the previous frame of the same [`crate::Lpv`] computed when its inputs
    /// did not change (OpenCL): the RSM when neither the triangles nor the lights changed,
    /// a cascade's injection when its placement did not either, the gathered grids when
    /// nothing changed; the result is bit-identical to a full frame (tested). Off in the
    /// presets, so that repeated frames time the whole pipeline; the CPU twin always
    /// computes everything.
    pub reuse: bool,
    /// The animated mode (decision 0021): the gather's probe hierarchy spread over this
    /// many frames, 1..=[`MAX_TEMPORAL_FRAMES`] (1, the presets: every frame complete).
    /// With `k` > 1 every frame gathers the `k`-th part of each probe's directions (the
    /// parts in turn) and of the probes' visibility of each other, and the grid is the sum
    /// of the last `k` parts: a fixed cost per frame of about 1/`k` of the gather, the full
    /// grid again `k` frames after the light stops (bit-identical from then on), and after a
    /// jump of the light the new light in full within about `2k` frames. The first frame of
    /// an [`crate::Lpv`], and the first after its grid or settings change, gathers every
    /// part. Deterministic for a given sequence of frames. The probe hierarchy only
    /// ([`Config::probes`]).
    pub temporal: u32,
    /// How many times light bounces ([`Bounces`]; 1 in the presets): each bounce after the
    /// first re-emits, from every surface of the scene (lit or not), its albedo times the
    /// irradiance the previous bounce's grid gives there, and gathers that again
    /// ([`crate::bounce`]); [`Bounces::All`] sums the series to convergence. One grid, the
    /// gather or the directional propagation (each bounce propagated again); in the
    /// animated mode ([`Config::temporal`] > 1) only [`Bounces::All`], accumulated through
    /// the previous frame's grid ([`crate::bounce::Feedback`], whose own gather spreads its
    /// rays over [`crate::bounce::FEEDBACK_TEMPORAL_FACTOR`]× the frames: after a jump of the
    /// light the bounces follow more slowly than the first bounce).
    pub bounces: Bounces,
}

/// The lab's settings: options that measurement settled (their defaults are the product;
/// each has a decision record) but that the evaluation crate (`lpv-eval`: the sweep, the
/// stability figures, the benchmarks) and the tests still vary. Pass them with
/// [`crate::Lpv::with_tuning`]; [`crate::Lpv::new`] uses [`Tuning::default`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tuning {
    /// Occluders stop light: the gather's rays, or propagation's geometry volume (decision
    /// 0011). Off only to measure what occlusion does.
    pub occlusion: bool,
    /// Levels of the gather's record pyramid, `1..=`[`MAX_GATHER_LEVELS`] (1 = the grid
    /// alone), or 0 for [`GATHER_LEVELS`] (decision 0004).
    pub levels: u32,
    /// Rotate the gather's direction table per [`crate::sh::ROTATION_ROW_CELLS`] cells of a
    /// row ([`crate::gather::rotations`]), so that neighbouring cells sample different
    /// directions (decision 0012). The plain march with 2 bands only: refused with several
    /// cascades (their merged far field pairs directions by index) and with 3 bands.
    pub rotate_directions: bool,
    /// The RSM lattice blend ([`crate::rsm::blended_views`], decision 0010): a light's
    /// view snaps to lattices fixed in the light's own space and is rendered from the (up
    /// to 4) lattice nodes around it with weights summing to 1, so that a moving light
    /// re-weights fixed samplings of the scene, at up to 4 RSM views and injections of a
    /// light.
    pub rsm_blend: bool,
    /// Propagation applies occlusion on its first step too (decision 0011; off: the first
    /// step leaves the VPLs' own surfaces, which would otherwise shadow themselves).
    pub occlusion_first_step: bool,
    /// The gather runs the probe hierarchy (decision 0020) where it can ([`Config::probes`]:
    /// one grid): every cell marches its own directions only to
    /// [`probe_bounds`]`(bands)[0]` cells, and takes the light beyond from probes at the coarser
    /// levels' cell centres, interpolated, with 4× the directions per level. Off: every
    /// cell marches its rays to the grid's edge (the full march, the default before).
    pub probes: bool,
    /// Work-item layout of the gather's march and the RSM binning.
    pub kernel_layout: KernelLayout,
    /// Scatter of the injection stage; the CPU twin mirrors the one chosen.
    pub injection: Injection,
}

impl Default for Tuning {
    /// The product's settings.
    fn default() -> Tuning {
        Tuning {
            occlusion: true,
            levels: 0,
            rotate_directions: false,
            rsm_blend: true,
            probes: true,
            occlusion_first_step: false,
            kernel_layout: KernelLayout::Auto,
            injection: Injection::Auto,
        }
    }
}

/// Scene-independent quality presets (decisions 0015, 0020). All three gather with the
/// probe hierarchy; the step counts apply when a propagating transport is chosen instead.
/// With a scene's own `lpv sweep`, `lpv_eval::sweep::choose` picks from its measured front
/// instead.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// 16 cells, RSM 256, automatic directions (32 near each cell), 32 steps if
    /// propagating.
    Fast,
    /// 32 cells, RSM 512, automatic directions (32 near each cell), 64 steps if
    /// propagating: the default.
    Balanced,
    /// 32 cells, RSM 1024, 128 directions near each cell, 128 steps if propagating.
    Accurate,
}

impl Config {
    /// The preset `q` (the gather, automatic bands, one grid, [`Device::Auto`]).
    pub fn preset(q: Quality) -> Config {
        // (cells, RSM, gather directions (0 = automatic), propagation steps).
        let (cells, rsm_resolution, directions, steps) = match q {
            Quality::Fast => (16, 256, 0, 32),
            Quality::Balanced => (32, 512, 0, 64),
            Quality::Accurate => (32, 1024, 128, 128),
        };
        Config {
            grid: GridPlacement::FitScene { cells },
            rsm_resolution,
            transport: Transport::Gather,
            directions,
            steps,
            bands: 0,
            cascades: 1,
            device: Device::Auto,
            reuse: false,
            temporal: 1,
            bounces: Bounces::N(1),
        }
    }

    /// The SH bands a frame of this configuration with `t` computes: [`Config::bands`], or
    /// when that is 0 (automatic) 3 where the gather runs the probe hierarchy
    /// ([`Config::probes`]) on a grid of at least
    /// [`AUTO_BANDS_MIN_CELLS`] cells along its longest axis (band 2 costs a few percent of
    /// the frame there and removes most of the 2-band read's patches; on coarser grids it
    /// loses, decision 0023), else 2.
    pub fn bands_for(&self, t: &Tuning) -> u32 {
        let cells = match self.grid {
            GridPlacement::FitScene { cells } | GridPlacement::FitBounds { cells, .. } => cells,
            GridPlacement::Fixed(spec) => spec.dims.iter().copied().max().unwrap_or(0),
        };
        match self.bands {
            0 if self.probes(t) && cells >= AUTO_BANDS_MIN_CELLS => 3,
            0 => 2,
            b => b,
        }
    }

    /// Whether this configuration's grid with `t` has two-sided cells ([`crate::Sides`]):
    /// the probe hierarchy's ([`Config::probes`]) where occluders count.
    pub fn two_sided(&self, t: &Tuning) -> bool {
        self.probes(t) && t.occlusion
    }

    /// The offset along the normal, in cells, at which surfaces read this configuration's
    /// grid: [`SIDED_READ_OFFSET_CELLS`] for a grid with two-sided cells
    /// ([`Config::two_sided`]), else its transport's ([`Transport::default_offset_cells`]).
    pub fn surface_offset_cells(&self, t: &Tuning) -> f32 {
        if self.two_sided(t) {
            SIDED_READ_OFFSET_CELLS
        } else {
            self.transport.default_offset_cells()
        }
    }

    /// Whether the gather of this configuration with `t` runs the probe hierarchy
    /// ([`Tuning::probes`]): a single grid (2 or 3 bands); cascades run the full march.
    pub fn probes(&self, t: &Tuning) -> bool {
        self.transport == Transport::Gather && t.probes && self.cascades == 1
    }

    /// The gather directions of a grid `spec` (one grid, or every cascade but the
    /// outermost of several): [`Config::directions`], or when that is 0, with the probe
    /// hierarchy (`probes`, [`Config::probes`]) [`PROBE_DIRECTIONS`], else
    /// [`DIRECTIONS_PER_CELL`] per cell along its longest axis (clamped to
    /// `16..=`[`MAX_GATHER_DIRECTIONS`]).
    pub fn directions_for(&self, spec: &GridSpec, probes: bool) -> u32 {
        match self.directions {
            0 if probes => PROBE_DIRECTIONS,
            0 => (DIRECTIONS_PER_CELL * spec.dims.iter().copied().max().unwrap_or(1))
                .clamp(16, MAX_GATHER_DIRECTIONS)
                .next_multiple_of(8),
            d => d,
        }
    }

    /// Checks every value against its limit and the combinations only one transport has
    /// (3 bands and cascades are the gather's).
    pub fn validate(&self) -> Result<()> {
        if !(1..=MAX_RSM_RESOLUTION).contains(&self.rsm_resolution) {
            return Err(Error::Config(format!(
                "RSM resolution {}: must be 1..={MAX_RSM_RESOLUTION}",
                self.rsm_resolution
            )));
        }
        if self.directions != 0 && (!(8..=MAX_GATHER_DIRECTIONS).contains(&self.directions) || self.directions % 8 != 0)
        {
            return Err(Error::Config(format!(
                "gather directions {}: must be 0 (automatic) or a multiple of 8 in 8..={MAX_GATHER_DIRECTIONS}",
                self.directions
            )));
        }
        if ![0, 2, 3].contains(&self.bands) {
            return Err(Error::Config(format!("bands {}: must be 0 (automatic), 2 or 3", self.bands)));
        }
        if self.bands == 3 && self.transport != Transport::Gather {
            return Err(Error::Config(format!(
                "bands 3 with --formulation {}: only the gather projects band 2 (propagation carries 2 bands)",
                self.transport.name()
            )));
        }
        if !(1..=MAX_CASCADES).contains(&self.cascades) {
            return Err(Error::Config(format!("cascades {}: must be 1..={}", self.cascades, MAX_CASCADES)));
        }
        if self.cascades > 1 && self.transport != Transport::Gather {
            return Err(Error::Config(format!(
                "{} cascades with --formulation {}: only the gather carries light from coarser cascades into \
                 finer ones (a propagating cascade would miss every VPL outside it); use the gather or 1 cascade",
                self.cascades,
                self.transport.name()
            )));
        }
        if matches!(self.grid, GridPlacement::Fixed(_)) && self.cascades > 1 {
            return Err(Error::Config(
                "cascades with a fixed grid placement: cascades are placed around a fitted grid".into(),
            ));
        }
        if !(1..=MAX_TEMPORAL_FRAMES).contains(&self.temporal) {
            return Err(Error::Config(format!(
                "temporal {}: must be 1..={MAX_TEMPORAL_FRAMES} (1: every frame complete)",
                self.temporal
            )));
        }
        if let Bounces::N(n) = self.bounces {
            if !(1..=MAX_BOUNCES).contains(&n) {
                return Err(Error::Config(format!("bounces {n}: must be 1..={MAX_BOUNCES}, or all")));
            }
        }
        if self.bounces.more_than_one() {
            let why = if self.transport == Transport::Corrected {
                Some(
                    "--formulation corrected: its bounces gain energy (2.2–4.9× the path tracer's on the Cornell \
                     box, decision 0025); use --formulation directional or the gather"
                        .to_string(),
                )
            } else if self.cascades > 1 {
                Some(format!("{} cascades: bounces re-emit into one grid (--cascades 1)", self.cascades))
            } else {
                None
            };
            if let Some(why) = why {
                return Err(Error::Config(format!("bounces {} with {why}", self.bounces.name())));
            }
            if self.temporal > 1 && self.bounces != Bounces::All {
                return Err(Error::Config(format!(
                    "bounces {} with temporal {}: the animated mode accumulates every bounce through the previous \
                     frame's grid (use --bounces all, or 1)",
                    self.bounces.name(),
                    self.temporal
                )));
            }
        }
        if self.steps > MAX_STEPS {
            return Err(Error::Config(format!("steps {}: must be 0..={MAX_STEPS}", self.steps)));
        }
        match self.grid {
            GridPlacement::FitScene { cells } | GridPlacement::FitBounds { cells, .. } => {
                if !(3..=MAX_GRID_DIM).contains(&cells) {
                    return Err(Error::Config(format!("grid size {cells}: must be 3..={MAX_GRID_DIM}")));
                }
            }
            GridPlacement::Fixed(g) => {
                GridSpec::new(g.dims, g.origin, g.cell_size)?;
            }
        }
        Ok(())
    }

    /// Cells along the longest axis of the fitted grid (`None` for a fixed grid).
    pub fn cells(&self) -> Option<u32> {
        match self.grid {
            GridPlacement::FitScene { cells } | GridPlacement::FitBounds { cells, .. } => Some(cells),
            GridPlacement::Fixed(_) => None,
        }
    }

    /// The grid for a scene with bounds `[lo, hi]`.
    pub fn grid_spec(&self, lo: Vec3, hi: Vec3) -> Result<GridSpec> {
        match self.grid {
            GridPlacement::FitScene { cells } => GridSpec::fit(lo, hi, cells),
            GridPlacement::FitBounds { min, max, cells } => GridSpec::fit(min, max, cells),
            GridPlacement::Fixed(g) => GridSpec::new(g.dims, g.origin, g.cell_size),
        }
    }
}

impl Default for Config {
    /// [`Quality::Balanced`].
    fn default() -> Self {
        Config::preset(Quality::Balanced)
    }
}

impl Tuning {
    /// The gather's pyramid levels: [`Tuning::levels`], or [`GATHER_LEVELS`] when 0.
    pub fn gather_levels(&self) -> u32 {
        if self.levels == 0 {
            GATHER_LEVELS
        } else {
            self.levels
        }
    }

    /// Checks the lab's settings, alone and with `config`.
    pub fn validate(&self, config: &Config) -> Result<()> {
        if self.levels > MAX_GATHER_LEVELS {
            return Err(Error::Config(format!(
                "gather levels {}: must be 1..={MAX_GATHER_LEVELS} (0: automatic)",
                self.levels
            )));
        }
        if self.rotate_directions && config.cascades > 1 {
            return Err(Error::Config(format!(
                "rotated directions with {} cascades: their merged far field pairs each cascade's directions \
                 with the next one's by index, which per-row rotations break; use one grid or no rotation",
                config.cascades
            )));
        }
        if config.probes(self) {
            if self.rotate_directions {
                return Err(Error::Config(
                    "rotated directions with the probe hierarchy: its tables nest level by level and are not \
                     rotated; use probes=off for the rotated full march"
                        .into(),
                ));
            }
            let d0 = if config.directions == 0 { PROBE_DIRECTIONS } else { config.directions };
            if config.temporal > d0 {
                return Err(Error::Config(format!(
                    "temporal {}: the animated mode spreads {d0} directions over at most as many frames",
                    config.temporal
                )));
            }
            if config.directions != 0 && !PROBE_TABLES.contains(&config.directions) {
                return Err(Error::Config(format!(
                    "gather directions {}: the probe hierarchy's geodesic tables have {PROBE_TABLES:?} directions \
                     (0: automatic, {PROBE_DIRECTIONS}); other counts need the full march (probes=off)",
                    config.directions
                )));
            }
        }
        if config.temporal > 1 && !config.probes(self) {
            return Err(Error::Config(format!(
                "temporal {}: the animated mode spreads the gather's probe hierarchy over frames (the gather of one \
                 grid, probes=on)",
                config.temporal
            )));
        }
        if self.rotate_directions && config.bands_for(self) == 3 {
            return Err(Error::Config(
                "rotated directions with 3 bands: band 2's projection weights are not rotated; \
                 use 2 bands or no rotation"
                    .into(),
            ));
        }
        Ok(())
    }
}
