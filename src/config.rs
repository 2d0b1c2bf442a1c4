//! Pipeline configuration.

use crate::error::{Error, Result};
use crate::grid::{GridSpec, MAX_GRID_DIM};
use glam::Vec3;

/// Largest RSM resolution per face accepted (texels per side).
pub const MAX_RSM_RESOLUTION: u32 = 4096;
/// Largest number of propagation steps accepted.
pub const MAX_STEPS: u32 = 4096;
/// Largest [`Config::gather_directions`].
pub const MAX_GATHER_DIRECTIONS: u32 = 4096;
/// How many times the inner cascades' directions the outermost cascade gathers along with
/// the merged far field by default ([`Config::cascade_directions_for`]).
pub const CASCADE_OUTER_DIRECTIONS: u32 = 4;
// Config::cascade_directions and GatherParams::cascade_directions hold one entry per
// cascade (a literal length: `MAX_CASCADES as usize` there made rustc 1.95 fail with an
// internal compiler error, "broken MIR", in closures that capture a Config).
const _: () = assert!(crate::cascade::MAX_CASCADES == 4);
/// Length of the ramp over which the merged far field takes over from a cascade's own
/// rays ([`Config::cascade_merge`]), in the coarser cascade's cells: light that the coarser
/// cascade's rays meet between `switch − ramp` and `switch` of its cells
/// ([`Config::gather_switch_cells`]) goes to its far part with a weight rising linearly
/// from 0 to 1, and the finer cascade's rays take the rest of it, over the same distances
/// (twice as many of their cells), before they stop at `2·switch`. Longer than a coarser
/// cell's diagonal (√3), so the far field interpolated between the coarser cell centres
/// meets the finer rays without a gap; with a hard switch, surfaces near it were lost (the
/// long room's image kept 0.930 of the reference's energy against the plain march's 0.957;
/// docs/ACCURACY.md, "Cascades"). At most `switch / 2` ([`GatherParams::merge_ramp`]).
pub const CASCADE_MERGE_RAMP: f32 = 3.0;
/// Where the finest cascade's records are downsampled over its footprint in the next
/// cascade ([`crate::gather::RecordLayout::down_steps`]), a coarser cell keeps the plane of
/// its own records (its own injection and scene triangles) when every child cell with a
/// plane has a normal within this |cos| of it (and at least one has): the finest cascade's
/// rays read those cells from 6 to 12 of their own cells out, where (our reading) a volume
/// cell moved a wall's light and opacity to the cell's centre (the long room's floor lies on
/// the coarser cells' faces: off the surfaces the finest cascade read 0.106 from the oracle against the
/// 64³ grid's 0.047, 0.057 with the planes; images over the sizes 0.196 → 0.184, the other
/// scenes within 0.001; docs/ACCURACY.md, "Cascades"). The further footprints and the
/// outermost cascade's pyramid keep volumes (planes there cost Sponza 0.288 → 0.294).
pub const CASCADE_FOOTPRINT_PLANE_COS: f32 = 0.99;
/// Largest [`Config::gather_levels`].
pub const MAX_GATHER_LEVELS: u32 = 4;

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
        /// Minimum corner.
        min: Vec3,
        /// Maximum corner.
        max: Vec3,
        /// Cells along the longest axis (3..=256).
        cells: u32,
    },
    /// Exactly this grid.
    Fixed(GridSpec),
}

/// What propagation does with negative 2-band intensity towards a face
/// (`../shared/reference/lpv-notes.md` §4, "energy trap").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnergyPolicy {
    /// The library's policy: negative face fluxes are clamped to 0 and each source
    /// cell's positive face fluxes are scaled so they sum to the flux its 2-band
    /// intensity carries (`2√π·c0`), so no step creates energy; the output grid is
    /// limited per cell to `|c₁| ≤ (√3/2)·c0`, the cone on which irradiance is
    /// non-negative for every normal (flux, i.e. `c0`, is left unchanged).
    ClampRescale,
    /// Clamp negative face fluxes to 0 and nothing else, as most implementations do;
    /// gains 13.8 % per step for a single VPL. For comparison only.
    Clamp,
    /// Propagate signed values; conserves flux but transports negative light.
    /// For comparison only.
    Signed,
}

impl EnergyPolicy {
    /// The integer the kernels receive.
    pub fn id(self) -> i32 {
        match self {
            EnergyPolicy::Signed => 0,
            EnergyPolicy::Clamp => 1,
            EnergyPolicy::ClampRescale => 2,
        }
    }
}

/// The radiometric chain (`../shared/reference/lpv-notes.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Formulation {
    /// The default: the notes' radiometry (`I = Φ/π ⟨n,ω⟩₊`, face flux `Δω·I(ω_c)`, the
    /// energy policy) with a directional transport. Each face's flux is re-emitted along
    /// the direction it travels (the face's central direction `ω_c`, projected exactly:
    /// `Φ_f·basis(ω_c)`) instead of as a cosine lobe towards the face normal, and a cell's
    /// intensity towards a face is evaluated with band 1 sharpened by
    /// [`crate::sh::TRANSPORT_SHARPENING`]. The stored and returned grid is unchanged in
    /// meaning (the exact 2-band projection of the light in transit). Measured on the
    /// Cornell box at 32³, 64 steps: relative L2 0.41 against 1.28 for `Corrected`
    /// (README "Accuracy"): the notes' transport turns light sideways and back at every
    /// step, so it diffuses instead of travelling, and lit surfaces relight themselves.
    Directional,
    /// The notes' chain exactly (§4): `I = Φ/π ⟨n,ω⟩₊`, face flux `Δω·I(ω_c)`,
    /// reprojection `(Φ_f/π)·lobe(face normal)`, the energy policy.
    Corrected,
    /// Crytek 2009 as published, for comparison only: no `1/π` at injection, face flux
    /// `Δω/(4π)·I(ω_c)`, negative face fluxes clamped and nothing else (the energy policy
    /// setting is ignored). By linearity the kernels run the corrected injection and scale
    /// the output by `π`; [`crate::Stats`] flux figures stay those of the corrected units.
    Crytek2009,
    /// No propagation: every cell gathers the light arriving at its centre along
    /// [`Config::gather_directions`] fixed directions, marched cell by cell through the
    /// injected VPL grid and a two-sided opacity grid of the RSM surfels (`kernels/gather.cl`,
    /// `src/gather.rs`). The emission of a cell is read as the mixture of an isotropic and
    /// a clamped-cosine lobe that keeps its two bands, which a single surface's VPLs give
    /// exactly. It converges to the oracle where the propagation does not (docs/ACCURACY.md).
    Gather,
}

impl Formulation {
    /// The name the CLI (`--formulation`), `sweep.csv` and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Directional => "directional",
            Formulation::Corrected => "corrected",
            Formulation::Crytek2009 => "crytek2009",
            Formulation::Gather => "gather",
        }
    }

    /// Factor on every face's solid angle in propagation.
    pub(crate) fn face_scale(self) -> f32 {
        match self {
            Formulation::Directional | Formulation::Corrected | Formulation::Gather => 1.0,
            Formulation::Crytek2009 => (0.25 / std::f64::consts::PI) as f32,
        }
    }

    /// Factor on the output radiance (the `1/π` injection does not apply).
    pub(crate) fn out_scale(self) -> f32 {
        match self {
            Formulation::Directional | Formulation::Corrected | Formulation::Gather => 1.0,
            Formulation::Crytek2009 => std::f32::consts::PI,
        }
    }

    /// The lookup offset along the normal (cells) that reads this formulation's grid best,
    /// measured against the path tracer (docs/ACCURACY.md): 1 cell for the gather (mean
    /// relative L2 over the spot, point and directional Cornell boxes and the conference
    /// room 0.236 against 0.226 at 0.75 cell, but the only offset measured with every scene
    /// within its target: at 0.75 the Cornell box's energy is 0.936, at 1 0.954, the
    /// oracle's own 0.946 and 0.960), 0.5 for the propagating transports.
    pub fn default_offset_cells(self) -> f32 {
        match self {
            Formulation::Gather => 1.0,
            _ => 0.5,
        }
    }

    /// Whether the propagation uses the directional transport tables.
    pub(crate) fn directional(self) -> bool {
        self == Formulation::Directional
    }
}

/// What the gather needs besides the grids.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GatherParams {
    /// Directions per cell ([`crate::Config::gather_directions`]).
    pub directions: u32,
    /// Levels of the record pyramid, 1 = the grid alone ([`crate::Config::gather_levels`]).
    pub levels: u32,
    /// Distance (level-0 cells) from which a ray may move to level 1; `2^l` times it to
    /// level `l + 1` ([`crate::Config::gather_switch_cells`]).
    pub switch_cells: u32,
    /// The opacity grid stops light ([`crate::Config::occlusion`]); without it every ray
    /// sees through all geometry.
    pub occlusion: bool,
    /// Planarity from which a cell's occluders act as one plane
    /// ([`crate::sh::GATHER_PLANAR`]; above 1 never: [`crate::Config::gather_planes`]).
    pub planar: f32,
    /// Cells without RSM surfels occlude with the scene triangles' occluders
    /// ([`crate::voxel`]; [`crate::Config::gather_scene_occluders`]).
    pub scene_occluders: bool,
    /// SH bands of the output: 2, or 3 to project band 2 too ([`crate::Config::bands`]).
    pub bands: u32,
    /// Cascades exchange a merged far field ([`crate::Config::cascade_merge`]; one grid
    /// ignores it: [`GatherParams::merged`]).
    pub merge: bool,
    /// Planes in the finest cascade's footprint ([`crate::Config::cascade_planes`]).
    pub footprint_planes: bool,
    /// Directions of each cascade, finest first; 0 = [`GatherParams::directions`]
    /// ([`GatherParams::directions_of`], [`crate::Config::cascade_directions`]).
    pub cascade_directions: [u32; 4],
    /// Rotate the direction table per row segment ([`crate::Config::gather_rotation`]).
    pub rotation: bool,
}

impl GatherParams {
    /// The directions cascade `k` (0 = the finest, or the single grid) gathers along.
    pub fn directions_of(&self, k: usize) -> u32 {
        match self.cascade_directions.get(k) {
            Some(&d) if d != 0 => d,
            _ => self.directions,
        }
    }

    /// Whether `cascades` cascades march with the merged far field ([`GatherParams::merge`]
    /// and more than one cascade).
    pub fn merged(&self, cascades: usize) -> bool {
        self.merge && cascades > 1
    }

    /// The merged far field's ramp ([`CASCADE_MERGE_RAMP`], at most half the switch
    /// distance) as the march uses it: `(start, 1 / length)`, in a cascade's own cells. Its
    /// far part starts with the first cell its rays enter at `start` or later, and a ray
    /// meeting light at distance `t` there gives the far part the weight
    /// `1 − clamp((switch − t) / length, 0, 1)`; a finer cascade's rays start taking the
    /// coarser far field at `2·start` of their cells and stop at `2·switch`.
    pub fn merge_ramp(&self) -> (f32, f32) {
        let sw = self.switch_cells as f32;
        let len = CASCADE_MERGE_RAMP.min(0.5 * sw);
        (sw - len, 1.0 / len)
    }
}

/// How VPLs and occluders are scattered into the grids (both deterministic).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Injection {
    /// [`crate::inject::INJECT_GRIDS`] work-items each fill a private grid from a fixed texel
    /// range, summed in a fixed order: float sums, fastest on CPU devices (PoCL).
    Privatised,
    /// One work-item per texel, `atom_add` of int64 fixed point (needs
    /// `cl_khr_int64_base_atomics`; refused with an error where the device lacks it): the
    /// GPU path. Differs from the privatised sums by at most the fixed-point rounding
    /// ([`crate::inject::FIXED_POINT_BITS`]) plus the float rounding of those sums.
    Atomic,
    /// [`Injection::Privatised`] on CPU devices (measured faster on PoCL,
    /// docs/PERFORMANCE.md), [`Injection::Atomic`] on every other device type.
    Auto,
}

/// How the data-parallel kernels map their work onto work-items: the gather's march
/// (`kernels/gather.cl`) and the RSM's triangle setup and binning (`kernels/rsm.cl`). Every
/// layout gives the CPU twin's result bit for bit (tested on PoCL); they differ in speed only.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelLayout {
    /// One work-item per item — a cell's rays one after another (`gather`), one triangle's
    /// setup (`rsm_bin_count`): the layout for GPUs, where neighbouring work-items are the
    /// SIMD lanes.
    Scalar,
    /// One work-item per 16 items in `float16`/`int16` lanes — 16 cells of a row marching
    /// their rays of one direction together (`gather16`), 16 triangles' setup
    /// (`rsm_bin_count16`): the layout for CPU devices, where PoCL vectorises only explicit
    /// vectors (on PoCL the gather 1.5–2.6× and the binning 2–5× faster than
    /// [`KernelLayout::Scalar`], docs/PERFORMANCE.md).
    Lanes16,
    /// [`KernelLayout::Lanes16`] on CPU devices, [`KernelLayout::Scalar`] on every other
    /// device type.
    Auto,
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

/// All settings of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Grid placement (default: fitted, 32 cells).
    pub grid: GridPlacement,
    /// RSM resolution per light face, texels per side (default 512).
    pub rsm_resolution: u32,
    /// Propagation steps (default 64).
    pub steps: u32,
    /// Geometry-volume occlusion during propagation (default on).
    pub occlusion: bool,
    /// Apply occlusion on the first step too (default off: the first step leaves the
    /// VPLs' own surfaces, which would otherwise shadow themselves).
    pub occlusion_first_step: bool,
    /// Negative-lobe policy (default [`EnergyPolicy::ClampRescale`]).
    pub energy_policy: EnergyPolicy,
    /// Radiometric chain and transport (default [`Formulation::Directional`]).
    pub formulation: Formulation,
    /// Limit each output channel's band 1 to `|c1| ≤ (√3/2)·c0` (propagating formulations,
    /// under [`EnergyPolicy::ClampRescale`]), so that even the linear read is never negative;
    /// the gather always returns its unmodified projection.
    /// `false` returns the unmodified 2-band projection of the light in transit, which
    /// [`crate::ShGrid::irradiance`] reads without going negative ([`crate::read`]).
    pub limit_output: bool,
    /// Directions each cell gathers along with [`Formulation::Gather`] (equal-area, mirrored
    /// into the 8 octants: a multiple of 8 up to [`MAX_GATHER_DIRECTIONS`]), or 0 (the presets' default): 4 per cell along the
    /// grid's longest axis ([`Config::directions_for`]: 64 at 16 cells, 128 at 32, 256 at
    /// 64), so a finer grid gets the angular resolution its smaller cells need. Cost grows
    /// linearly with it; ignored by the other formulations.
    pub gather_directions: u32,
    /// Levels of the gather's record pyramid (`1..=`[`MAX_GATHER_LEVELS`]; 1 = march the
    /// grid alone): past [`Config::gather_switch_cells`] cells a ray marches cells twice
    /// the size, past twice that four times, so far light is sampled as coarsely as the
    /// directions resolve it (cone-like) and costs fewer steps.
    pub gather_levels: u32,
    /// Distance in cells from which a gather ray may move to the next coarser level.
    pub gather_switch_cells: u32,
    /// Rotate the direction table per row segment ([`crate::gather::rotations`]: a random
    /// rotation per [`crate::sh::ROTATION_ROW_CELLS`] cells of a row, fixed per grid), so
    /// that neighbouring cells sample different directions and the reader's interpolation
    /// between them averages the rays' sampling error (interleaved sampling) instead of
    /// every cell sharing one table's error. Off by default. Measured (docs/ACCURACY.md,
    /// "Rotated directions"): at 32–64 directions about the image error of twice as many
    /// unrotated ones (Cornell 32³ at 64: 0.238 against 0.311; at 128 unrotated 0.190),
    /// from 128 on within the unrotated counts' spread without their swings from one
    /// count to the next; no measurable cost. The plain march only: refused
    /// with the merged far field of several cascades (its far field pairs directions by
    /// index) and with 3 bands (band 2 is not rotated).
    pub gather_rotation: bool,
    /// Surface planes in the gather's occluders: a cell whose RSM surfels are nearly one
    /// plane ([`crate::sh::GATHER_PLANAR`]) occludes only where a ray crosses that plane,
    /// fully for a wall that covers the cell, the ray's start cell included (so a cell
    /// centre behind a wall sees nothing through it); other cells occlude as a two-sided
    /// volume, the start cell not at all. Off: every cell occludes as a volume.
    pub gather_planes: bool,
    /// The gather's occluders include the scene's triangles ([`crate::voxel`]) where the RSM
    /// surfels do not cover a cell's surfaces (fading out as they do): unlit geometry stops
    /// light too.
    pub gather_scene_occluders: bool,
    /// Lattice blend of the RSM views ([`crate::rsm::blended_views`], issue 12, default on): a
    /// spot's view direction and position, a directional light's direction and each cube
    /// face's origin of a point light snap to lattices fixed in the light's own space, and
    /// the light (face) is rendered from the (up to 4) lattice nodes around it with bilinear
    /// weights that sum to 1, so that a moving light re-weights fixed samplings of the scene
    /// instead of re-sampling it (flicker ratios 2.5–4.5 → 1.0–1.2, a point light 2.5 → 1.4,
    /// docs/STABILITY.md). Costs
    /// up to 4× the RSM views and injection of a light.
    pub rsm_blend: bool,
    /// SH bands of the grid: 2 (the default, [`crate::ShGrid::data`] alone) or 3 (the gather
    /// only): [`crate::ShGrid::band2`] holds band 2 (coefficients 4..8) too, the read uses
    /// it ([`crate::read::irradiance_3`]) and `grid.exr` gains the layers `sh4`…`sh8`.
    /// The march is the same; the projection and the output grow by 9/4.
    pub bands: u32,
    /// Cascades ([`crate::cascade`]): 1 = the single fitted grid; `K` > 1 = `K` nested
    /// grids of [`GridPlacement`]'s cell count around the camera, cell size doubling
    /// outward, the outermost being the fitted grid (gather transport only, up to
    /// [`crate::cascade::MAX_CASCADES`]).
    pub cascades: u32,
    /// How far the inner cascades' centre lies ahead of the camera along its view
    /// direction, as a fraction of each cascade's extent (0 = on the camera; the default
    /// 0.5 puts the camera at the cascade's back, so that it covers what the camera sees:
    /// measured better than 0.25 on Sponza, the conference room and the long room,
    /// docs/ACCURACY.md "Cascades").
    pub cascade_push: f32,
    /// Merged far field between cascades (gather, `cascades` > 1; default on): marched
    /// outermost first, a cascade's rays stop `2·`[`Config::gather_switch_cells`] cells out
    /// and add the next coarser cascade's far field along their direction (that cascade's
    /// own rays from `switch − `[`CASCADE_MERGE_RAMP`] of its cells on, interpolated
    /// trilinearly between its cell centres and averaged over its directions nearest this
    /// one; the two parts meet over that ramp), instead of marching on to the scene's edge.
    /// So the outermost cascade, which has the fewest cells, can afford the most
    /// directions ([`Config::cascade_directions`]) and carry them into the finer ones. Off:
    /// every cascade's rays march to the edge themselves. Costs 2 × 3 floats per cell and
    /// direction of device memory per cascade; measured in docs/ACCURACY.md "Cascades".
    pub cascade_merge: bool,
    /// Planes in the finest cascade's footprint (default on; [`CASCADE_FOOTPRINT_PLANE_COS`]):
    /// where the finest cascade's records are downsampled into the next cascade, a coarser
    /// cell keeps its own plane where the finer cells' planes agree with it, instead of
    /// becoming a volume. Off: volumes there, as everywhere else the records are downsampled.
    pub cascade_planes: bool,
    /// Gather directions of each cascade, finest first (`cascades` entries used, the rest 0);
    /// 0 = automatic ([`Config::cascade_directions_for`]): [`Config::directions_for`] the
    /// outermost grid for every cascade, the outermost itself
    /// [`CASCADE_OUTER_DIRECTIONS`]× that with [`Config::cascade_merge`]. Each entry 0 or a
    /// multiple of 8 in `8..=`[`MAX_GATHER_DIRECTIONS`].
    pub cascade_directions: [u32; 4],
    /// Reuse what the previous frame of the same [`crate::Lpv`] computed when its inputs
    /// did not change (OpenCL pipeline): the RSM when neither the triangles nor the lights
    /// changed, a cascade's injection when its placement did not either, the gathered grids
    /// when nothing changed; the result is bit-identical to a full frame (tested). Off by
    /// default, so that repeated frames (`lpv grid --repeat`, benchmarks) time the whole
    /// pipeline; the CPU twin always computes everything.
    pub reuse: bool,
    /// Scatter of the injection stage (default [`Injection::Auto`]); the CPU twin mirrors
    /// the one chosen.
    pub injection: Injection,
    /// Work-item layout of the gather's march and the RSM binning (default
    /// [`KernelLayout::Auto`]); the result does not depend on it.
    pub kernel_layout: KernelLayout,
    /// Implementation (default [`Device::Auto`]).
    pub device: Device,
}

/// Scene-independent quality presets, shipped with the library (measured on the Cornell
/// box and the conference room, README "Accuracy"). With a scene's own `lpv sweep`,
/// `lpv_eval::sweep::choose` picks from its measured front instead.
///
/// All three use the gather transport ([`Formulation::Gather`], 4 directions per cell
/// along the longest axis unless stated); the step counts apply when a propagating
/// formulation is chosen instead. Measured on the Cornell box against a 4096-spp path
/// tracer (relative L2 / energy ratio, docs/ACCURACY.md): fast 0.27 / 1.03, balanced
/// 0.19 / 1.00, accurate 0.17 / 1.02 (the directional propagation at 32³: 0.41 / 1.06).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// 16 cells, RSM 256, 2 gather levels (64 directions; 32 steps if propagating).
    Fast,
    /// 32 cells, RSM 512, 3 gather levels (128 directions; 64 steps if propagating): the
    /// default.
    Balanced,
    /// 32 cells, RSM 1024, 3 gather levels, 256 directions (128 steps if propagating).
    Accurate,
}

impl Config {
    /// The preset `q` (gather transport, occlusion on, [`Device::Auto`]).
    pub fn preset(q: Quality) -> Config {
        // (cells, RSM, propagation steps, gather levels, gather directions (0 = auto)).
        let (cells, rsm_resolution, steps, gather_levels, gather_directions) = match q {
            Quality::Fast => (16, 256, 32, 2, 0),
            Quality::Balanced => (32, 512, 64, 3, 0),
            Quality::Accurate => (32, 1024, 128, 3, 256),
        };
        Config {
            grid: GridPlacement::FitScene { cells },
            rsm_resolution,
            steps,
            occlusion: true,
            occlusion_first_step: false,
            energy_policy: EnergyPolicy::ClampRescale,
            formulation: Formulation::Gather,
            limit_output: true,
            gather_directions,
            gather_levels,
            gather_switch_cells: 6,
            gather_rotation: false,
            gather_planes: true,
            gather_scene_occluders: true,
            rsm_blend: true,
            bands: 2,
            cascades: 1,
            cascade_push: 0.5,
            cascade_merge: true,
            cascade_planes: true,
            cascade_directions: [0; 4],
            reuse: false,
            injection: Injection::Auto,
            kernel_layout: KernelLayout::Auto,
            device: Device::Auto,
        }
    }

    /// The gather directions this configuration uses for grid `spec`:
    /// [`Config::gather_directions`], or 4 per cell along the longest axis when that is 0
    /// (clamped to `16..=`[`MAX_GATHER_DIRECTIONS`]).
    pub fn directions_for(&self, spec: &GridSpec) -> u32 {
        match self.gather_directions {
            0 => (4 * spec.dims.iter().copied().max().unwrap_or(1)).clamp(16, MAX_GATHER_DIRECTIONS).next_multiple_of(8),
            d => d,
        }
    }

    /// The gather directions of cascade `k` (0 = the finest) when the outermost cascade is
    /// `outer`: [`Config::cascade_directions`]`[k]`, or when that is 0
    /// [`Config::directions_for`]`(outer)`, times [`CASCADE_OUTER_DIRECTIONS`] (at most
    /// [`MAX_GATHER_DIRECTIONS`]) for the outermost of several cascades with
    /// [`Config::cascade_merge`]. One grid: [`Config::directions_for`].
    pub fn cascade_directions_for(&self, k: usize, outer: &GridSpec) -> u32 {
        let d = self.directions_for(outer);
        match self.cascade_directions.get(k) {
            Some(&given) if given != 0 && self.cascades > 1 => given,
            _ if self.cascade_merge && self.cascades > 1 && k + 1 == self.cascades as usize => {
                (d * CASCADE_OUTER_DIRECTIONS).min(MAX_GATHER_DIRECTIONS)
            }
            _ => d,
        }
    }
}

impl Default for Config {
    /// [`Quality::Balanced`].
    fn default() -> Self {
        Config::preset(Quality::Balanced)
    }
}

impl Config {
    /// Checks every value against its limit.
    pub fn validate(&self) -> Result<()> {
        if !(1..=MAX_RSM_RESOLUTION).contains(&self.rsm_resolution) {
            return Err(Error::Config(format!(
                "RSM resolution {}: must be 1..={MAX_RSM_RESOLUTION}",
                self.rsm_resolution
            )));
        }
        if self.gather_directions != 0
            && (!(8..=MAX_GATHER_DIRECTIONS).contains(&self.gather_directions) || self.gather_directions % 8 != 0)
        {
            return Err(Error::Config(format!(
                "gather directions {}: must be 0 (auto) or a multiple of 8 in 8..={MAX_GATHER_DIRECTIONS}",
                self.gather_directions
            )));
        }
        for (k, &d) in self.cascade_directions.iter().enumerate() {
            if d != 0 && k >= self.cascades as usize {
                return Err(Error::Config(format!(
                    "cascade directions: {d} given for cascade {k} (the finest is 0), but there are {} cascades",
                    self.cascades
                )));
            }
            if d != 0 && (!(8..=MAX_GATHER_DIRECTIONS).contains(&d) || d % 8 != 0) {
                return Err(Error::Config(format!(
                    "cascade {k}'s directions {d}: must be 0 (auto) or a multiple of 8 in 8..={MAX_GATHER_DIRECTIONS}"
                )));
            }
        }
        if !(1..=MAX_GATHER_LEVELS).contains(&self.gather_levels) {
            return Err(Error::Config(format!("gather levels {}: must be 1..={MAX_GATHER_LEVELS}", self.gather_levels)));
        }
        if self.gather_switch_cells == 0 {
            return Err(Error::Config("gather switch distance 0: must be at least 1 cell".into()));
        }
        if !(2..=3).contains(&self.bands) {
            return Err(Error::Config(format!("bands {}: must be 2 or 3", self.bands)));
        }
        if self.bands == 3 && self.formulation != Formulation::Gather {
            return Err(Error::Config(format!(
                "bands 3 with --formulation {}: only the gather projects band 2 (propagation carries 2 bands)",
                self.formulation.name()
            )));
        }
        if !(1..=crate::cascade::MAX_CASCADES).contains(&self.cascades) {
            return Err(Error::Config(format!("cascades {}: must be 1..={}", self.cascades, crate::cascade::MAX_CASCADES)));
        }
        if self.cascades > 1 && self.formulation != Formulation::Gather {
            return Err(Error::Config(format!(
                "{} cascades with --formulation {}: only the gather carries light from coarser cascades into \
                 finer ones (a propagating cascade would miss every VPL outside it); use the gather or 1 cascade",
                self.cascades,
                self.formulation.name()
            )));
        }
        if !(self.cascade_push.is_finite() && (-1.0..=1.0).contains(&self.cascade_push)) {
            return Err(Error::Config(format!("cascade push {}: must be in [-1, 1] (fraction of a cascade's extent)", self.cascade_push)));
        }
        if self.gather_rotation && self.cascade_merge && self.cascades > 1 {
            return Err(Error::Config(format!(
                "rotated directions with {} merged cascades: the merged far field pairs each cascade's directions \
                 with the next one's by index, which per-row rotations break; use --cascade-merge off or no rotation",
                self.cascades
            )));
        }
        if self.gather_rotation && self.bands == 3 {
            return Err(Error::Config(
                "rotated directions with 3 bands: band 2's projection weights are not rotated; use 2 bands or no rotation".into(),
            ));
        }
        if matches!(self.grid, GridPlacement::Fixed(_)) && self.cascades > 1 {
            return Err(Error::Config("cascades with a fixed grid placement: cascades are placed around a fitted grid".into()));
        }
        if self.steps > MAX_STEPS {
            return Err(Error::Config(format!("steps {}: must be 0..={MAX_STEPS}", self.steps)));
        }
        if self.formulation == Formulation::Directional && self.energy_policy == EnergyPolicy::Signed {
            return Err(Error::Config(
                "energy policy Signed with the directional transport: its sharpened evaluation grows band 1 \
                 without bound when negative face fluxes propagate; use Formulation::Corrected for Signed"
                    .into(),
            ));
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
