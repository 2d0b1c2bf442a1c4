//! Pipeline configuration.

use crate::error::{Error, Result};
use crate::grid::{GridSpec, MAX_GRID_DIM};
use glam::Vec3;

/// Largest RSM resolution per face accepted (texels per side).
pub const MAX_RSM_RESOLUTION: u32 = 4096;
/// Largest number of propagation steps accepted.
pub const MAX_STEPS: u32 = 4096;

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
}

impl Formulation {
    /// The name the CLI (`--formulation`), `sweep.csv` and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Directional => "directional",
            Formulation::Corrected => "corrected",
            Formulation::Crytek2009 => "crytek2009",
        }
    }

    /// Factor on every face's solid angle in propagation.
    pub(crate) fn face_scale(self) -> f32 {
        match self {
            Formulation::Directional | Formulation::Corrected => 1.0,
            Formulation::Crytek2009 => (0.25 / std::f64::consts::PI) as f32,
        }
    }

    /// Factor on the output radiance (the `1/π` injection does not apply).
    pub(crate) fn out_scale(self) -> f32 {
        match self {
            Formulation::Directional | Formulation::Corrected => 1.0,
            Formulation::Crytek2009 => std::f32::consts::PI,
        }
    }

    /// Whether the propagation uses the directional transport tables.
    pub(crate) fn directional(self) -> bool {
        self == Formulation::Directional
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
    /// Limit each output channel's band 1 to `|c1| ≤ (√3/2)·c0` (under
    /// [`EnergyPolicy::ClampRescale`]), so that even the linear read is never negative.
    /// `false` returns the unmodified 2-band projection of the light in transit, which
    /// [`crate::ShGrid::irradiance`] reads without going negative ([`crate::read`]).
    pub limit_output: bool,
    /// Implementation (default [`Device::Auto`]).
    pub device: Device,
}

/// Scene-independent quality presets, shipped with the library (measured on the Cornell
/// box and the conference room, README "Accuracy"). With a scene's own `lpv sweep`,
/// [`crate::eval::sweep::choose`] picks from its measured front instead.
///
/// Measured (relative L2 against the path-traced references, Cornell / conference):
/// fast 0.38 / 0.34, balanced 0.41 / 0.39, accurate 0.41 / 0.39. On these two scenes the
/// finer grid buys spatial resolution (half the cell size), not a lower image error: the
/// 16-cell grid needs half the steps, so its light diffuses less.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// 16 cells, 32 steps, RSM 256: a tenth of the balanced frame time on the Cornell box.
    Fast,
    /// 32 cells, 64 steps, RSM 512 (the default): enough steps for light to cross the grid
    /// twice, past which more steps change the error by < 1 %.
    Balanced,
    /// 32 cells, 128 steps, RSM 1024: the converged limit of the 32-cell grid.
    Accurate,
}

impl Config {
    /// The preset `q` (directional transport, occlusion on, [`Device::Auto`]).
    pub fn preset(q: Quality) -> Config {
        let (cells, rsm_resolution, steps) = match q {
            Quality::Fast => (16, 256, 32),
            Quality::Balanced => (32, 512, 64),
            Quality::Accurate => (32, 1024, 128),
        };
        Config {
            grid: GridPlacement::FitScene { cells },
            rsm_resolution,
            steps,
            occlusion: true,
            occlusion_first_step: false,
            energy_policy: EnergyPolicy::ClampRescale,
            formulation: Formulation::Directional,
            limit_output: true,
            device: Device::Auto,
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

    /// The grid for a scene with bounds `[lo, hi]`.
    pub fn grid_spec(&self, lo: Vec3, hi: Vec3) -> Result<GridSpec> {
        match self.grid {
            GridPlacement::FitScene { cells } => GridSpec::fit(lo, hi, cells),
            GridPlacement::FitBounds { min, max, cells } => GridSpec::fit(min, max, cells),
            GridPlacement::Fixed(g) => GridSpec::new(g.dims, g.origin, g.cell_size),
        }
    }
}
