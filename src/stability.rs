//! Where LPV fails, measured: flux gain per step, divergence over long runs, light
//! leaking through walls thinner than a cell (with lookup-side and GV-side mitigations),
//! and determinism. `lpv stability --out DIR` writes these figures to
//! `DIR/stability.json` (see [`Report::to_json`]).
//!
//! Nothing here changes the pipeline: the mitigations are either configuration
//! ([`Config::occlusion_first_step`], extra zero-power lights that only add geometry-volume
//! texels) or happen at lookup ([`irradiance_lookup`]).
//!
//! The path-traced leak ratio ([`measure_leak_reference`]) and the flicker of a slowly
//! moving light ([`flicker`]) use the camera renderer ([`crate::render`]) and the path
//! tracer ([`crate::reference`]).

use crate::cpu;
use crate::error::{Error, Result};
use crate::propagate::Padded;
use crate::reference::{SurfacePoint, Tracer};
use crate::scene::Camera;
use crate::rsm::RsmTexels;
use crate::{ClPipeline, Config, Device, GridPlacement, GridSpec, Light, Lpv, PropagateParams, Scene, ShGrid, Triangle};
use glam::Vec3;
use rayon::prelude::*;
use serde_json::{json, Value};

/// Min, max and largest deviation from 1 of per-step flux gains (over steps and channels).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GainRange {
    /// Smallest gain `flux_k / flux_{k−1}`.
    pub min: f64,
    /// Largest gain.
    pub max: f64,
    /// Largest `|gain − 1|`.
    pub max_abs_deviation: f64,
    /// Steps measured.
    pub steps: usize,
}

impl GainRange {
    /// The range of `flux[k][c] / flux[k−1][c]` over `k ≥ 1` and channels with non-zero flux.
    pub fn of(flux: &[[f64; 3]]) -> GainRange {
        let mut g = GainRange { min: f64::INFINITY, max: f64::NEG_INFINITY, max_abs_deviation: 0.0, steps: flux.len().saturating_sub(1) };
        for k in 1..flux.len() {
            for c in 0..3 {
                if flux[k - 1][c] == 0.0 {
                    continue;
                }
                let gain = flux[k][c] / flux[k - 1][c];
                g.min = g.min.min(gain);
                g.max = g.max.max(gain);
                g.max_abs_deviation = g.max_abs_deviation.max((gain - 1.0).abs());
            }
        }
        g
    }
}

/// Flux (W, RGB) of each grid in a propagation's partials (slot 0 = injected).
pub fn flux_per_grid(stats: &[f32], pad: &Padded) -> Vec<[f64; 3]> {
    stats
        .chunks_exact(pad.work_items() * 3)
        .map(|s| {
            let mut f = [0f64; 3];
            for w in s.chunks_exact(3) {
                for c in 0..3 {
                    f[c] += w[c] as f64;
                }
            }
            f
        })
        .collect()
}

/// The OpenCL pipeline if `device` allows it and one exists; `Ok(None)` for the CPU twin.
fn opencl_for(device: Device) -> Result<Option<ClPipeline>> {
    match device {
        Device::Cpu => Ok(None),
        Device::OpenCl => ClPipeline::new().map(Some),
        Device::Auto => match ClPipeline::new() {
            Ok(p) => Ok(Some(p)),
            Err(Error::NoDevice(_)) => Ok(None),
            Err(e) => Err(e),
        },
    }
}

/// Flux gain per step of one VPL (normal (1, −2, 0.5), flux (1, 2, 3) W) at the centre of a
/// 48³ grid of unit cells, no occlusion, [`crate::EnergyPolicy::ClampRescale`], `steps`
/// steps (the wavefront reaches the border after 23, carrying a negligible part of the flux).
pub fn single_vpl_gain(device: Device, steps: u32) -> Result<GainRange> {
    let spec = GridSpec::new([48, 48, 48], Vec3::splat(-24.0), 1.0)?;
    let n = Vec3::new(1.0, -2.0, 0.5).normalize();
    let p = Vec3::new(0.3, -0.2, 0.1) - 0.5 * n;
    let rsm = RsmTexels { pos_area: vec![[p.x, p.y, p.z, 0.01]], nrm_flag: vec![[n.x, n.y, n.z, 1.0]], flux: vec![[1.0, 2.0, 3.0, 0.0]] };
    let pad = Padded::new(&spec);
    let params = PropagateParams { steps, occlusion: false, occlusion_first_step: false, policy: crate::EnergyPolicy::ClampRescale.id(), formulation: crate::config::Formulation::Corrected };
    let inj = cpu::inject::inject(&rsm, &spec, &pad);
    let prop = match opencl_for(device)? {
        Some(mut cl) => cl.propagate(&spec, &inj, &params)?,
        None => cpu::propagate::run(&spec, &inj, &params),
    };
    Ok(GainRange::of(&flux_per_grid(&prop.stats, &pad)))
}

/// Per-step gains of a full frame (`injected → step 1 → …`) from its stats.
pub fn frame_gains(grid: &ShGrid) -> GainRange {
    let mut f = vec![grid.stats.injected_flux];
    f.extend_from_slice(&grid.stats.flux_per_step);
    GainRange::of(&f)
}

/// Outcome of a long run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LongRun {
    /// Every output coefficient and every per-step flux is finite.
    pub finite: bool,
    /// Largest per-step flux divided by the injected flux (over steps and channels).
    pub max_step_flux_over_injected: f64,
    /// Output grid flux divided by `(steps + 1)·injected` (the bound: no step gains).
    pub output_flux_over_bound: f64,
}

impl LongRun {
    /// Finite, no step above the injected flux, output below its bound (1e-6 slack).
    pub fn bounded(&self) -> bool {
        self.finite && self.max_step_flux_over_injected <= 1.0 + 1e-6 && self.output_flux_over_bound <= 1.0 + 1e-6
    }
}

/// Runs `scene` for `steps` steps on `cells`³ (fitted) and checks the output.
pub fn long_run(scene: &Scene, device: Device, cells: u32, rsm: u32, steps: u32, occlusion: bool) -> Result<LongRun> {
    let cfg = Config { grid: GridPlacement::FitScene { cells }, rsm_resolution: rsm, steps, occlusion, device, ..Config::default() };
    let g = Lpv::new(cfg)?.compute(scene)?;
    let inj = g.stats.injected_flux;
    let mut finite = g.data.iter().all(|v| v.is_finite());
    let mut worst = 0f64;
    for f in &g.stats.flux_per_step {
        for c in 0..3 {
            finite &= f[c].is_finite();
            if inj[c] > 0.0 {
                worst = worst.max(f[c] / inj[c]);
            }
        }
    }
    let out = g.flux();
    let mut over = 0f64;
    for c in 0..3 {
        if inj[c] > 0.0 {
            over = over.max(out[c] / ((steps as f64 + 1.0) * inj[c]));
        }
    }
    Ok(LongRun { finite, max_step_flux_over_injected: worst, output_flux_over_bound: over })
}

/// An axis-aligned room (interior box).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Room {
    /// Minimum corner of the interior.
    pub lo: Vec3,
    /// Maximum corner of the interior.
    pub hi: Vec3,
}

impl Room {
    /// `per_side²` points on each of the 6 interior faces with the inward normal.
    pub fn surface_samples(&self, per_side: usize) -> Vec<(Vec3, Vec3)> {
        let mut out = Vec::new();
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for (c, sign) in [(self.lo[axis], 1.0), (self.hi[axis], -1.0)] {
                for i in 0..per_side {
                    for j in 0..per_side {
                        let mut p = Vec3::ZERO;
                        p[axis] = c;
                        p[u] = self.lo[u] + (self.hi[u] - self.lo[u]) * (i as f32 + 0.5) / per_side as f32;
                        p[v] = self.lo[v] + (self.hi[v] - self.lo[v]) * (j as f32 + 0.5) / per_side as f32;
                        let mut n = Vec3::ZERO;
                        n[axis] = sign;
                        out.push((p, n));
                    }
                }
            }
        }
        out
    }
}

/// The leak scene: two closed 1×1×1 rooms side by side along x, separated by a wall of
/// thickness `wall` (two faces at `x = ±wall/2`), a spot light in the lit room (x < 0)
/// at `(−0.5, 0.95, 0.5)` aimed at the floor with a 45° cutoff, albedo 0.8 everywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct LeakScene {
    /// The scene.
    pub scene: Scene,
    /// The lit room's interior.
    pub lit: Room,
    /// The dark room's interior.
    pub dark: Room,
    /// Wall thickness.
    pub wall: f32,
}

/// Two triangles covering the rectangle `[a, b]` in the plane `axis = c`.
pub fn quad(axis: usize, c: f32, a: [f32; 2], b: [f32; 2], albedo: Vec3) -> [Triangle; 2] {
    let p = |u: f32, v: f32| {
        let mut w = [0f32; 3];
        w[axis] = c;
        w[(axis + 1) % 3] = u;
        w[(axis + 2) % 3] = v;
        Vec3::from_array(w)
    };
    let (p00, p10, p11, p01) = (p(a[0], a[1]), p(b[0], a[1]), p(b[0], b[1]), p(a[0], b[1]));
    [Triangle { v: [p00, p10, p11], albedo }, Triangle { v: [p00, p11, p01], albedo }]
}

/// A closed box `[lo, hi]` as 12 triangles.
pub fn closed_box(lo: Vec3, hi: Vec3, albedo: Vec3) -> Vec<Triangle> {
    let mut t = Vec::new();
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for c in [lo[axis], hi[axis]] {
            t.extend(quad(axis, c, [lo[u], lo[v]], [hi[u], hi[v]], albedo));
        }
    }
    t
}

impl LeakScene {
    /// The two rooms with a wall `wall` thick and `extra` lights added after the spot.
    pub fn new(wall: f32, extra: &[Light]) -> Result<LeakScene> {
        let h = 0.5 * wall;
        let lit = Room { lo: Vec3::new(-1.0, 0.0, 0.0), hi: Vec3::new(-h, 1.0, 1.0) };
        let dark = Room { lo: Vec3::new(h, 0.0, 0.0), hi: Vec3::new(1.0, 1.0, 1.0) };
        let albedo = Vec3::splat(0.8);
        let mut tris = closed_box(lit.lo, lit.hi, albedo);
        tris.extend(closed_box(dark.lo, dark.hi, albedo));
        let mut lights = vec![Light::Spot {
            position: Vec3::new(-0.5, 0.95, 0.5),
            direction: Vec3::NEG_Y,
            cutoff_deg: 45.0,
            intensity: Vec3::splat(10.0),
        }];
        lights.extend_from_slice(extra);
        Ok(LeakScene { scene: Scene::new(tris, lights)?, lit, dark, wall })
    }
}

/// Cell size of the leak grid: 1/8 of a room; the 0.02 wall is 0.16 cell.
pub const LEAK_CELL: f32 = 0.125;
/// Wall thickness of the leak scene.
pub const LEAK_WALL: f32 = 0.02;

/// The leak grid: cells of [`LEAK_CELL`], one padding cell around both rooms; the wall
/// (x = 0) lies in the middle of a cell (`wall_mid_cell`) or on a cell face.
pub fn leak_grid(wall_mid_cell: bool) -> Result<GridSpec> {
    let s = LEAK_CELL;
    let shift = if wall_mid_cell { 0.5 * s } else { 0.0 };
    let dims = [if wall_mid_cell { 19 } else { 18 }, 10, 10];
    GridSpec::new(dims, Vec3::new(-1.0 - s - shift, -s, -s), s)
}

/// How [`irradiance_lookup`] reads the grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lookup {
    /// Offset of the lookup point along the normal, in cells.
    pub offset_cells: f32,
    /// Directional-derivative damping (after CRYENGINE 3's LPV): per channel, scale the
    /// irradiance by `clamp(I(q + h·n) / I(q − h·n), 0, 1)` where `I` is the
    /// interpolated intensity (SH band 0), `q` the lookup point and `h` half a cell. Light
    /// whose intensity grows *behind* the surface came through it and is damped.
    pub derivative_damping: bool,
}

impl Default for Lookup {
    /// Half a cell along the normal, no damping: the plain [`ShGrid::irradiance`] at `p + s/2·n`.
    fn default() -> Self {
        Lookup { offset_cells: 0.5, derivative_damping: false }
    }
}

/// Irradiance (W/m², RGB) at surface point `p` with normal `n`, read as `lookup` says.
pub fn irradiance_lookup(grid: &ShGrid, p: Vec3, n: Vec3, lookup: Lookup) -> Vec3 {
    let s = grid.spec.cell_size;
    let q = p + lookup.offset_cells * s * n;
    let mut e = grid.irradiance(q, n);
    if lookup.derivative_damping {
        let h = 0.5 * s;
        let ahead = grid.radiance_at(q + h * n);
        let behind = grid.radiance_at(q - h * n);
        for c in 0..3 {
            let (a, b) = (ahead[c][0], behind[c][0]);
            let f = if b > 0.0 { (a / b).clamp(0.0, 1.0) } else { 1.0 };
            e[c] *= f;
        }
    }
    e
}

/// A leak measurement: mean irradiance (mean of RGB) on each room's interior surfaces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leak {
    /// Mean irradiance on the lit room's surfaces, W/m².
    pub lit: f64,
    /// Mean irradiance on the dark room's surfaces, W/m².
    pub dark: f64,
}

impl Leak {
    /// `dark / lit`.
    pub fn ratio(&self) -> f64 {
        self.dark / self.lit
    }
}

/// Samples per side of each room face.
pub const LEAK_SAMPLES: usize = 8;

/// Measures the leak in a computed grid of a [`LeakScene`].
pub fn measure_leak(grid: &ShGrid, rooms: &LeakScene, lookup: Lookup) -> Leak {
    let mean = |room: &Room| {
        let pts = room.surface_samples(LEAK_SAMPLES);
        let sum: f64 = pts.iter().map(|&(p, n)| irradiance_lookup(grid, p, n, lookup).to_array().iter().map(|&v| v as f64).sum::<f64>() / 3.0).sum();
        sum / pts.len() as f64
    };
    Leak { lit: mean(&rooms.lit), dark: mean(&rooms.dark) }
}

/// The leak experiment's frame settings: 256² RSM, 16 steps (two room widths).
pub fn leak_config(device: Device, wall_mid_cell: bool, occlusion: bool) -> Result<Config> {
    Ok(Config { grid: GridPlacement::Fixed(leak_grid(wall_mid_cell)?), rsm_resolution: 256, steps: 16, occlusion, device, ..Config::default() })
}

/// One leak variant: its JSON key, what it is, and the measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct LeakVariant {
    /// Key in `stability.json`.
    pub key: String,
    /// What was done.
    pub what: String,
    /// The measurement.
    pub leak: Leak,
}

/// Zero-power lights that only add geometry-volume texels: a point light at the dark
/// room's centre (its 6 faces see every dark-room surface from inside).
pub fn gv_point_in_dark_room() -> Light {
    Light::Point { position: Vec3::new(0.5, 0.5, 0.5), intensity: Vec3::ZERO }
}

/// A zero-irradiance directional light from above (sees only the two roofs of the closed rooms).
pub fn gv_directional_from_above() -> Light {
    Light::Directional { direction: Vec3::new(0.1, -1.0, 0.05), irradiance: Vec3::ZERO }
}

/// Every leak variant on `device`: GV off/on for the wall mid-cell (the headline) and on a
/// cell face, and the mitigations.
pub fn leak_variants(device: Device) -> Result<Vec<LeakVariant>> {
    let base = LeakScene::new(LEAK_WALL, &[])?;
    let mut out = Vec::new();
    let mut push = |key: &str, what: &str, leak: Leak| out.push(LeakVariant { key: key.into(), what: what.into(), leak });
    let plain = Lookup::default();
    let frame = |scene: &Scene, cfg: Config| -> Result<ShGrid> { Lpv::new(cfg)?.compute(scene) };

    let off = frame(&base.scene, leak_config(device, true, false)?)?;
    push("leak_ratio_gv_off", "no occlusion, wall mid-cell", measure_leak(&off, &base, plain));
    let on = frame(&base.scene, leak_config(device, true, true)?)?;
    push("leak_ratio_gv_on", "GV occlusion (default config), wall mid-cell", measure_leak(&on, &base, plain));
    let off_face = frame(&base.scene, leak_config(device, false, false)?)?;
    push("leak_ratio_gv_off_wall_on_cell_face", "no occlusion, wall on a cell face", measure_leak(&off_face, &base, plain));
    let on_face = frame(&base.scene, leak_config(device, false, true)?)?;
    push("leak_ratio_gv_on_wall_on_cell_face", "GV occlusion, wall on a cell face", measure_leak(&on_face, &base, plain));

    for (key, d) in [("leak_ratio_gv_on_lookup_offset_0_25_cell", 0.25), ("leak_ratio_gv_on_lookup_offset_1_cell", 1.0), ("leak_ratio_gv_on_lookup_offset_1_5_cell", 1.5)] {
        push(key, &format!("GV on, lookup at p + {d}·s·n"), measure_leak(&on, &base, Lookup { offset_cells: d, derivative_damping: false }));
    }
    let damp = Lookup { offset_cells: 0.5, derivative_damping: true };
    push("leak_ratio_gv_on_derivative_damping", "GV on, directional-derivative damping at lookup", measure_leak(&on, &base, damp));
    push("leak_ratio_gv_off_derivative_damping", "GV off, directional-derivative damping at lookup", measure_leak(&off, &base, damp));

    let first = frame(&base.scene, Config { occlusion_first_step: true, ..leak_config(device, true, true)? })?;
    push("leak_ratio_gv_on_occlusion_first_step", "GV on, occlusion on the first step too", measure_leak(&first, &base, plain));

    let pt = LeakScene::new(LEAK_WALL, &[gv_point_in_dark_room()])?;
    let gv_pt = frame(&pt.scene, leak_config(device, true, true)?)?;
    push("leak_ratio_gv_on_extra_gv_point_view_dark_room", "GV on, + zero-intensity point light in the dark room (GV from its 6 faces)", measure_leak(&gv_pt, &pt, plain));
    let dir = LeakScene::new(LEAK_WALL, &[gv_directional_from_above()])?;
    let gv_dir = frame(&dir.scene, leak_config(device, true, true)?)?;
    push("leak_ratio_gv_on_extra_gv_directional_view", "GV on, + zero-irradiance directional light from above (sees the roofs only)", measure_leak(&gv_dir, &dir, plain));

    let both = frame(&pt.scene, Config { occlusion_first_step: true, ..leak_config(device, true, true)? })?;
    push(
        "leak_ratio_gv_on_combined",
        "GV on + dark-room GV view + first-step occlusion + derivative damping + lookup at 1 cell",
        measure_leak(&both, &pt, Lookup { offset_cells: 1.0, derivative_damping: true }),
    );
    Ok(out)
}

/// The surface point of a sample `(p, n)` of a [`Room`] as the tracer sees it (triangle,
/// albedo, normal facing into the room): a ray from `p + 1e-3·n` back along `−n`.
fn surface_at(tracer: &Tracer, p: Vec3, n: Vec3) -> Option<SurfacePoint> {
    tracer.hit(p + 1e-3 * n, -n, u32::MAX).map(|s| SurfacePoint { p, ..s })
}

/// Seed of the path-traced measurements here (leak and flicker).
pub const REFERENCE_SEED: u64 = crate::reference::DEFAULT_SEED;

/// The leak ratio of [`measure_leak`] with the path tracer: the one-bounce indirect
/// irradiance ([`Tracer::indirect_irradiance`], `spp` cosine samples, each with a shadow
/// ray to the light at the bounce point) at the same `per_side²` samples per face
/// (position, inward normal), mean of RGB, averaged per room. Sample `i` of the lit room
/// is stream `i`, of the dark room stream `2³² + i` under `seed`: deterministic.
pub fn measure_leak_reference(rooms: &LeakScene, per_side: usize, spp: u32, seed: u64) -> Leak {
    let tracer = Tracer::new(&rooms.scene);
    let mean = |room: &Room, stream0: u64| {
        let pts = room.surface_samples(per_side);
        let per: Vec<f64> = pts
            .par_iter()
            .enumerate()
            .map(|(i, &(p, n))| match surface_at(&tracer, p, n) {
                Some(s) => {
                    let (e, _) = tracer.indirect_irradiance(&s, spp, seed, stream0 + i as u64);
                    (e.x as f64 + e.y as f64 + e.z as f64) / 3.0
                }
                None => 0.0,
            })
            .collect();
        per.iter().sum::<f64>() / pts.len() as f64
    };
    Leak { lit: mean(&rooms.lit, 0), dark: mean(&rooms.dark, 1 << 32) }
}

/// Samples per reference leak sample point in `lpv stability`.
pub const LEAK_REFERENCE_SPP: u32 = 256;

/// Settings of the flicker measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlickerSettings {
    /// Frames (the light moves `1/100` cell between consecutive frames).
    pub frames: usize,
    /// Camera image side in pixels (square; the scene camera otherwise).
    pub image: u32,
    /// Fitted grid cells along the longest axis.
    pub cells: u32,
    /// RSM resolution.
    pub rsm: u32,
    /// Propagation steps.
    pub steps: u32,
    /// Path-traced samples per pixel of every reference frame (the same seed every frame).
    pub spp: u32,
}

impl Default for FlickerSettings {
    /// 100 frames, 64² image, 32 cells, 256² RSM, 8 steps, 32 spp.
    fn default() -> Self {
        FlickerSettings { frames: 100, image: 64, cells: 32, rsm: 256, steps: 8, spp: 32 }
    }
}

/// Fraction of a cell the light moves per frame.
pub const FLICKER_STEP_CELLS: f32 = 0.01;

/// Relative L1 change of each frame from the previous one:
/// `‖img_k − img_{k−1}‖₁ / ‖img_{k−1}‖₁` over all pixels and channels (`k ≥ 1`; 0 when the
/// previous frame is black).
pub fn relative_changes(frames: &[Vec<[f32; 3]>]) -> Vec<f64> {
    (1..frames.len())
        .map(|k| {
            let (mut d, mut n) = (0f64, 0f64);
            for (a, b) in frames[k].iter().zip(&frames[k - 1]) {
                for c in 0..3 {
                    d += (a[c] as f64 - b[c] as f64).abs();
                    n += (b[c] as f64).abs();
                }
            }
            if n > 0.0 {
                d / n
            } else {
                0.0
            }
        })
        .collect()
}

/// Mean of [`relative_changes`] (0 for fewer than 2 frames).
pub fn mean_relative_change(frames: &[Vec<[f32; 3]>]) -> f64 {
    let c = relative_changes(frames);
    c.iter().sum::<f64>() / c.len().max(1) as f64
}

/// Mean and largest relative change per frame.
fn change_stats(frames: &[Vec<[f32; 3]>]) -> (f64, f64) {
    let c = relative_changes(frames);
    (c.iter().sum::<f64>() / c.len().max(1) as f64, c.iter().cloned().fold(0.0, f64::max))
}

/// One flicker variant: the LPV sequence's mean relative change over the reference's.
#[derive(Clone, Debug, PartialEq)]
pub struct FlickerVariant {
    /// Key in `stability.json`.
    pub key: String,
    /// What was done.
    pub what: String,
    /// Mean relative change of the LPV image per frame.
    pub lpv_change: f64,
    /// Mean relative change of the path-traced image per frame (same light motion).
    pub reference_change: f64,
    /// Frames whose LPV grid was computed (the others repeat the previous frame exactly).
    pub distinct_lpv_frames: usize,
    /// Largest relative change of one LPV frame (a snapped sequence changes in jumps).
    pub lpv_max_change: f64,
    /// Largest relative change of one reference frame.
    pub reference_max_change: f64,
}

impl FlickerVariant {
    /// `lpv_change / reference_change`.
    pub fn ratio(&self) -> f64 {
        self.lpv_change / self.reference_change
    }
}

/// Target of the flicker ratio (issue 5).
pub const FLICKER_TARGET: f64 = 1.5;

/// `scene` seen by `cam`, its lights replaced by `light`.
fn with_light(scene: &Scene, cam: Camera, light: Light) -> Scene {
    Scene { lights: vec![light], camera: Some(cam), ..scene.clone() }
}

/// Rotation of `d` about +y by `a` radians.
fn yaw(d: Vec3, a: f32) -> Vec3 {
    let (s, c) = a.sin_cos();
    Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
}

/// Initial travel direction of the directional light of the flicker measurement: through
/// the Cornell box's open front (+z side), downward and toward +x.
pub fn flicker_directional() -> Vec3 {
    Vec3::new(0.5, -0.5, -1.0).normalize()
}

/// The flicker measurement on `scene` (the Cornell box, whose first light must be a spot):
/// the light moves by [`FLICKER_STEP_CELLS`] of the fitted grid's cell per frame.
///
/// * Spot: its position moves along +x by `0.01·s` per frame (`s` the fitted cell).
/// * Directional ([`flicker_directional`], irradiance 5 W/m²): its direction rotates about
///   +y by `0.01·s/D` rad per frame, `D` the scene's depth along z, so the lit pattern on
///   the back wall moves by about `0.01·s` per frame.
///
/// Per frame the LPV image is [`crate::render::shade`] of the scene camera's G-buffer
/// (`image²` pixels, the camera does not move) with the default offset; the reference is
/// [`crate::reference::render_reference`] with [`REFERENCE_SEED`] every frame (correlated
/// sampling: the sample directions are the same every frame, so the differences are those
/// of the light, not of Monte Carlo noise). Variants (keys `flicker_ratio_…`):
/// fitted grid (static, so already snapped: the headline `flicker_ratio` is the spot's);
/// a grid that follows the spot (the fitted grid translated by the spot's displacement),
/// unsnapped and snapped to whole cells; RSM texel snapping, approximated by quantising
/// the light (spot position to the RSM texel footprint on the floor, directional yaw to
/// one RSM texel over `D`) — the RSM views themselves cannot be changed here.
/// Grids are computed on `device` (the twin is bit-identical to OpenCL, see [`determinism`]).
pub fn flicker(scene: &Scene, device: Device, s: FlickerSettings) -> Result<Vec<FlickerVariant>> {
    let Some(&Light::Spot { position, direction, cutoff_deg, intensity }) = scene.lights.first() else {
        return Err(Error::Config("the flicker scene's first light must be a spot".into()));
    };
    let cam0 = scene.camera.ok_or_else(|| Error::Config("the flicker scene needs a camera".into()))?;
    let cam = Camera { width: s.image, height: s.image, ..cam0 };
    let (lo, hi) = scene.bounds();
    let cfg = Config { grid: GridPlacement::FitScene { cells: s.cells }, rsm_resolution: s.rsm, steps: s.steps, device, ..Config::default() };
    let cell = cfg.grid_spec(lo, hi)?.cell_size;
    let dx = FLICKER_STEP_CELLS * cell;
    let depth = hi.z - lo.z;
    let g = crate::render::gbuffer(&with_light(scene, cam, scene.lights[0]), None)?;
    let spot = |x: f32| Light::Spot { position: Vec3::new(x, position.y, position.z), direction, cutoff_deg, intensity };
    let dir = |a: f32| Light::Directional { direction: yaw(flicker_directional(), a), irradiance: Vec3::splat(5.0) };
    // One pipeline per grid placement in use (OpenCL programs are built once per pipeline).
    let mut pipes: Vec<(GridPlacement, Lpv)> = Vec::new();
    let mut lpv_frame = |light: Light, grid: GridPlacement| -> Result<Vec<[f32; 3]>> {
        let sc = with_light(scene, cam, light);
        let i = match pipes.iter().position(|(gp, _)| *gp == grid) {
            Some(i) => i,
            None => {
                if pipes.len() >= 4 {
                    pipes.remove(0);
                }
                pipes.push((grid, Lpv::new(Config { grid, ..cfg })?));
                pipes.len() - 1
            }
        };
        let grid = pipes[i].1.compute(&sc)?;
        Ok(crate::render::shade(&g, &grid, crate::render::DEFAULT_OFFSET_CELLS))
    };
    // A sequence of (light, grid) per frame; an unchanged pair repeats the previous image.
    let mut lpv_seq = |pairs: Vec<(Light, GridPlacement)>| -> Result<((f64, f64), usize)> {
        let mut imgs: Vec<Vec<[f32; 3]>> = Vec::with_capacity(pairs.len());
        let mut distinct = 0;
        for (k, &(l, gp)) in pairs.iter().enumerate() {
            if k > 0 && pairs[k - 1] == (l, gp) {
                let prev = imgs[k - 1].clone();
                imgs.push(prev);
            } else {
                imgs.push(lpv_frame(l, gp)?);
                distinct += 1;
            }
        }
        Ok((change_stats(&imgs), distinct))
    };
    let ref_seq = |lights: Vec<Light>| -> Result<(f64, f64)> {
        let imgs = lights
            .into_iter()
            .map(|l| crate::reference::render_reference(&with_light(scene, cam, l), s.spp, REFERENCE_SEED).map(|r| r.rgb))
            .collect::<Result<Vec<_>>>()?;
        Ok(change_stats(&imgs))
    };
    let ks: Vec<usize> = (0..s.frames).collect();
    let fitted = cfg.grid;
    let mut out = Vec::new();
    let mut push = |key: &str, what: String, ((lpv_change, lpv_max_change), distinct): ((f64, f64), usize), (reference_change, reference_max_change): (f64, f64)| {
        out.push(FlickerVariant { key: key.into(), what, lpv_change, reference_change, distinct_lpv_frames: distinct, lpv_max_change, reference_max_change })
    };

    // Spot.
    let xs: Vec<f32> = ks.iter().map(|&k| position.x + k as f32 * dx).collect();
    let spot_ref = ref_seq(xs.iter().map(|&x| spot(x)).collect())?;
    push("flicker_ratio", "spot moving along x, fitted (static) grid".into(), lpv_seq(xs.iter().map(|&x| (spot(x), fitted)).collect())?, spot_ref);
    let follow = |shift: f32| GridPlacement::FitBounds { min: lo + Vec3::X * shift, max: hi + Vec3::X * shift, cells: s.cells };
    push(
        "flicker_ratio_spot_grid_follows_light_unsnapped",
        "spot; grid translated with the spot (unsnapped)".into(),
        lpv_seq(xs.iter().map(|&x| (spot(x), follow(x - position.x))).collect())?,
        spot_ref,
    );
    push(
        "flicker_ratio_spot_grid_follows_light_snapped",
        "spot; grid translated with the spot, snapped to whole cells".into(),
        lpv_seq(xs.iter().map(|&x| (spot(x), follow(((x - position.x) / cell).round() * cell))).collect())?,
        spot_ref,
    );
    // Texel footprint on the floor (y = lo.y) of the spot's RSM.
    let texel = 2.0 * cutoff_deg.to_radians().tan() * (position.y - lo.y) / s.rsm as f32;
    push(
        "flicker_ratio_spot_rsm_texel_snapped",
        format!("spot; fitted grid; light x quantised to the RSM texel footprint on the floor ({texel:.5})"),
        lpv_seq(xs.iter().map(|&x| (spot(position.x + ((x - position.x) / texel).round() * texel), fitted)).collect())?,
        spot_ref,
    );

    // Directional.
    let da = dx / depth;
    let angles: Vec<f32> = ks.iter().map(|&k| k as f32 * da).collect();
    let dir_ref = ref_seq(angles.iter().map(|&a| dir(a)).collect())?;
    push("flicker_ratio_directional", "directional light rotating about y, fitted grid".into(), lpv_seq(angles.iter().map(|&a| (dir(a), fitted)).collect())?, dir_ref);
    let view = crate::rsm::views_for_lights(&[dir(0.0)], (lo, hi))[0];
    let tex_a = 2.0 * view.sx / s.rsm as f32 / depth;
    push(
        "flicker_ratio_directional_rsm_texel_snapped",
        format!("directional; fitted grid; yaw quantised to one RSM texel over the depth ({tex_a:.6} rad)"),
        lpv_seq(angles.iter().map(|&a| (dir((a / tex_a).round() * tex_a), fitted)).collect())?,
        dir_ref,
    );
    Ok(out)
}

/// Bit patterns of a grid's data.
fn bits(g: &ShGrid) -> Vec<u32> {
    g.data.iter().map(|v| v.to_bits()).collect()
}

/// Determinism of full frames of `scene`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Determinism {
    /// Two CPU-twin frames are bit-identical.
    pub cpu_runs_identical: bool,
    /// Two OpenCL frames are bit-identical (`None` without a device).
    pub opencl_runs_identical: Option<bool>,
    /// CPU twin and OpenCL grids are bit-identical (`None` without a device).
    pub cpu_vs_opencl_identical: Option<bool>,
    /// Largest `|cl − cpu| / (1e-5 + 1e-4·|cpu|)`: ≤ 1 is the promised tolerance (README).
    pub cpu_vs_opencl_worst_ratio_to_tolerance: Option<f64>,
}

impl Determinism {
    /// Runs bit-identical on each device and CPU vs OpenCL within the promised tolerance.
    pub fn ok(&self) -> bool {
        self.cpu_runs_identical
            && self.opencl_runs_identical.unwrap_or(true)
            && self.cpu_vs_opencl_worst_ratio_to_tolerance.map_or(true, |r| r <= 1.0)
    }
}

/// Two frames on each device (OpenCL only when `device` is not [`Device::Cpu`] and one exists).
pub fn determinism(scene: &Scene, base: Config, device: Device) -> Result<Determinism> {
    let mut cpu = Lpv::new(Config { device: Device::Cpu, ..base })?;
    let (a, b) = (cpu.compute(scene)?, cpu.compute(scene)?);
    let mut d = Determinism { cpu_runs_identical: bits(&a) == bits(&b), opencl_runs_identical: None, cpu_vs_opencl_identical: None, cpu_vs_opencl_worst_ratio_to_tolerance: None };
    let cl = match device {
        Device::Cpu => None,
        Device::OpenCl => Some(Lpv::new(Config { device: Device::OpenCl, ..base })?),
        Device::Auto => match Lpv::new(Config { device: Device::OpenCl, ..base }) {
            Ok(l) => Some(l),
            Err(Error::NoDevice(_)) => None,
            Err(e) => return Err(e),
        },
    };
    if let Some(mut cl) = cl {
        let (c, e) = (cl.compute(scene)?, cl.compute(scene)?);
        d.opencl_runs_identical = Some(bits(&c) == bits(&e));
        d.cpu_vs_opencl_identical = Some(bits(&a) == bits(&c));
        let worst = a.data.iter().zip(&c.data).map(|(&x, &y)| ((x - y).abs() / (1e-5 + 1e-4 * x.abs())) as f64).fold(0f64, f64::max);
        d.cpu_vs_opencl_worst_ratio_to_tolerance = Some(worst);
    }
    Ok(d)
}

/// Everything `lpv stability` reports.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// What computed the frames.
    pub device: String,
    /// Single VPL, 48³ empty grid, no occlusion, 40 steps.
    pub gain_free: GainRange,
    /// Cornell box with occlusion, 16-cell grid, 24 steps.
    pub gain_occluded: GainRange,
    /// 1000 steps on 12³ (Cornell box, occlusion on), per device run.
    pub long_runs: Vec<(String, LongRun)>,
    /// Leak variants.
    pub leaks: Vec<LeakVariant>,
    /// Determinism on the Cornell box.
    pub determinism: Determinism,
    /// The path-traced leak of the base leak scene ([`LEAK_SAMPLES`]² per face,
    /// [`LEAK_REFERENCE_SPP`] samples each).
    pub leak_reference: Leak,
    /// Flicker settings and variants.
    pub flicker_settings: FlickerSettings,
    /// Flicker variants (the first is the headline `flicker_ratio`).
    pub flicker: Vec<FlickerVariant>,
}

/// Steps of the free single-VPL gain measurement.
pub const FREE_STEPS: u32 = 40;

/// Runs every measurement. `cornell` is the occluded scene (`scenes/cornell_spot.json`,
/// also the flicker scene: its first light must be a spot, it needs a camera).
pub fn run(cornell: &Scene, device: Device, flicker_settings: FlickerSettings) -> Result<Report> {
    let have_cl = opencl_for(device)?.is_some();
    let main_device = if have_cl { Device::OpenCl } else { Device::Cpu };
    let device_name = Lpv::new(Config { device: main_device, ..Config::default() })?.device_name();
    let gain_free = single_vpl_gain(main_device, FREE_STEPS)?;
    let occ_cfg = Config { grid: GridPlacement::FitScene { cells: 16 }, rsm_resolution: 128, steps: 24, device: main_device, ..Config::default() };
    let gain_occluded = frame_gains(&Lpv::new(occ_cfg)?.compute(cornell)?);
    let mut long_runs = vec![("cpu".to_string(), long_run(cornell, Device::Cpu, 12, 64, 1000, true)?)];
    if have_cl {
        long_runs.push(("opencl".to_string(), long_run(cornell, Device::OpenCl, 12, 64, 1000, true)?));
    }
    let leaks = leak_variants(main_device)?;
    let det_cfg = Config { grid: GridPlacement::FitScene { cells: 16 }, rsm_resolution: 128, steps: 8, ..Config::default() };
    let determinism = determinism(cornell, det_cfg, if have_cl { Device::OpenCl } else { Device::Cpu })?;
    let leak_reference = measure_leak_reference(&LeakScene::new(LEAK_WALL, &[])?, LEAK_SAMPLES, LEAK_REFERENCE_SPP, REFERENCE_SEED);
    let flicker = flicker(cornell, main_device, flicker_settings)?;
    Ok(Report { device: device_name, gain_free, gain_occluded, long_runs, leaks, determinism, leak_reference, flicker_settings, flicker })
}

fn gain_json(g: &GainRange) -> Value {
    json!({ "min": g.min, "max": g.max, "max_abs_deviation": g.max_abs_deviation, "steps": g.steps })
}

impl Report {
    /// The `stability.json` object.
    pub fn to_json(&self) -> Value {
        let mut m = serde_json::Map::new();
        m.insert("device".into(), json!(self.device));
        m.insert("flux_gain_per_step".into(), gain_json(&self.gain_free));
        m.insert("flux_gain_per_step_occluded_max".into(), json!(self.gain_occluded.max));
        m.insert("finite_after_1000_steps".into(), json!(self.long_runs.iter().all(|(_, r)| r.bounded())));
        m.insert(
            "finite_after_1000_steps_detail".into(),
            Value::Object(
                self.long_runs
                    .iter()
                    .map(|(d, r)| {
                        (d.clone(), json!({ "finite": r.finite, "max_step_flux_over_injected": r.max_step_flux_over_injected, "output_flux_over_bound": r.output_flux_over_bound }))
                    })
                    .collect(),
            ),
        );
        let mut detail = serde_json::Map::new();
        for v in &self.leaks {
            m.insert(v.key.clone(), json!(v.leak.ratio()));
            detail.insert(v.key.clone(), json!({ "what": v.what, "lit_mean_irradiance": v.leak.lit, "dark_mean_irradiance": v.leak.dark }));
        }
        m.insert("leak_detail".into(), Value::Object(detail));
        m.insert("deterministic".into(), json!(self.determinism.ok()));
        let d = &self.determinism;
        m.insert(
            "deterministic_detail".into(),
            json!({
                "cpu_runs_bit_identical": d.cpu_runs_identical,
                "opencl_runs_bit_identical": d.opencl_runs_identical,
                "cpu_vs_opencl_bit_identical": d.cpu_vs_opencl_identical,
                "cpu_vs_opencl_worst_ratio_to_tolerance": d.cpu_vs_opencl_worst_ratio_to_tolerance,
            }),
        );
        let r = &self.leak_reference;
        m.insert("leak_ratio_reference".into(), json!(r.ratio()));
        m.insert(
            "leak_reference_detail".into(),
            json!({ "what": "path-traced one-bounce indirect irradiance (Tracer::indirect_irradiance) at the same surface samples as measure_leak; no grid", "samples_per_point": LEAK_REFERENCE_SPP, "seed": REFERENCE_SEED, "lit_mean_irradiance": r.lit, "dark_mean_irradiance": r.dark }),
        );
        let f = &self.flicker_settings;
        m.insert("flicker_frames".into(), json!(f.frames));
        m.insert(
            "flicker_settings".into(),
            json!({ "frames": f.frames, "image": [f.image, f.image], "cells": f.cells, "rsm": f.rsm, "steps": f.steps, "reference_spp": f.spp, "reference_seed": REFERENCE_SEED, "step_cells_per_frame": FLICKER_STEP_CELLS, "device": self.device, "target": FLICKER_TARGET }),
        );
        let mut fd = serde_json::Map::new();
        for v in &self.flicker {
            m.insert(v.key.clone(), json!(v.ratio()));
            fd.insert(
                v.key.clone(),
                json!({ "what": v.what, "lpv_mean_relative_change": v.lpv_change, "reference_mean_relative_change": v.reference_change, "distinct_lpv_frames": v.distinct_lpv_frames, "lpv_max_relative_change": v.lpv_max_change, "reference_max_relative_change": v.reference_max_change, "target_met": v.ratio() <= FLICKER_TARGET }),
            );
        }
        m.insert("flicker_detail".into(), Value::Object(fd));
        if let Some(h) = self.flicker.first() {
            m.insert("flicker_target_met".into(), json!(h.ratio() <= FLICKER_TARGET));
        }
        Value::Object(m)
    }

    /// A human-readable table of the figures.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let g = &self.gain_free;
        let _ = writeln!(s, "device: {}", self.device);
        let _ = writeln!(s, "{:<52} value", "figure");
        let _ = writeln!(s, "{:<52} [{:.9}, {:.9}] (max |gain-1| {:.2e}, {} steps)", "flux_gain_per_step (single VPL, no occlusion)", g.min, g.max, g.max_abs_deviation, g.steps);
        let _ = writeln!(s, "{:<52} {:.9}", "flux_gain_per_step_occluded_max (Cornell)", self.gain_occluded.max);
        for (d, r) in &self.long_runs {
            let _ = writeln!(s, "{:<52} {} (max step/injected {:.6}, output/bound {:.6})", format!("finite_after_1000_steps [{d}]"), r.bounded(), r.max_step_flux_over_injected, r.output_flux_over_bound);
        }
        for v in &self.leaks {
            let _ = writeln!(s, "{:<52} {:.4}  (lit {:.4e}, dark {:.4e} W/m²)", v.key, v.leak.ratio(), v.leak.lit, v.leak.dark);
        }
        let _ = writeln!(s, "{:<52} {}", "deterministic", self.determinism.ok());
        let r = &self.leak_reference;
        let _ = writeln!(s, "{:<52} {:.4e}  (lit {:.4e}, dark {:.4e} W/m², path-traced, {} spp)", "leak_ratio_reference", r.ratio(), r.lit, r.dark, LEAK_REFERENCE_SPP);
        for v in &self.flicker {
            let _ = writeln!(
                s,
                "{:<52} {:.3}  (LPV {:.3e}, reference {:.3e} per frame, max {:.3e} / {:.3e}, {} frames, target ≤ {FLICKER_TARGET}: {})",
                v.key,
                v.ratio(),
                v.lpv_change,
                v.reference_change,
                v.lpv_max_change,
                v.reference_max_change,
                self.flicker_settings.frames,
                if v.ratio() <= FLICKER_TARGET { "met" } else { "not met" }
            );
        }
        s
    }
}
