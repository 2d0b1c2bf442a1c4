//! Where LPV fails, measured: flux gain per step, divergence over long runs, light
//! leaking through walls thinner than a cell (with lookup-side and GV-side mitigations),
//! and determinism. `lpv stability --out DIR` writes these figures to
//! `DIR/stability.json` (see [`Report::to_json`]).
//!
//! Nothing here changes the pipeline: the mitigations are either configuration
//! ([`lpv::Tuning::occlusion_first_step`], extra zero-power lights that only add geometry-volume
//! texels) or happen at lookup ([`irradiance_lookup`]).
//!
//! The path-traced leak ratio ([`measure_leak_reference`]) and the flicker of a slowly
//! moving light or camera ([`flicker`]) use the camera renderer ([`crate::render`])
//! and the path tracer ([`crate::reference`]).
//!
//! Transports: leak, flicker and determinism are measured with the default transport
//! ([`measured_transport`], the gather); the propagation-only figures (gain per step,
//! occluded gain, 1000-step runs, first-step occlusion) with the directional propagation
//! ([`PROPAGATION_TRANSPORT`]). `stability.json`'s `transport` object says which.

use crate::reference::{SurfacePoint, Tracer};
use glam::Vec3;
use lpv::cpu;
use lpv::error::{Error, Result};
use lpv::propagate::Padded;
use lpv::rsm::RsmTexels;
use lpv::scene::Camera;
use lpv::{
    Bounces, ClPipeline, Config, Device, GridPlacement, GridSpec, Light, Lpv, PropagateParams, Scene, ShGrid, Tuning,
};
use rayon::prelude::*;
use serde_json::{json, Value};

/// The transport of `lpv stability`'s propagation-only figures (flux gain per step, the
/// occluded gain, the 1000-step runs, and the first-step-occlusion leak variant): the
/// propagating, directional one. They have no meaning for the default gather, which has no
/// steps.
pub const PROPAGATION_TRANSPORT: lpv::Transport = lpv::Transport::Directional;

/// The transport of every other `lpv stability` figure (leak, flicker, determinism): the
/// default one ([`Config::default`]'s formulation, the gather).
pub fn measured_transport() -> lpv::Transport {
    Config::default().transport
}

/// The LPV image's largest per-frame change over the path-traced reference's largest in
/// the same sequence (`flicker_max_change_ratio`): a sequence can have a low mean change
/// and still pop; 0 when the reference never changes.
pub fn max_change_ratio(v: &FlickerVariant) -> f64 {
    if v.reference_max_change > 0.0 {
        v.lpv_max_change / v.reference_max_change
    } else {
        0.0
    }
}

mod flicker;
mod leak;
pub use flicker::*;
pub use leak::*;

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
        let mut g = GainRange {
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            max_abs_deviation: 0.0,
            steps: flux.len().saturating_sub(1),
        };
        for w in flux.windows(2) {
            for (before, after) in w[0].iter().zip(&w[1]) {
                if *before == 0.0 {
                    continue;
                }
                let gain = after / before;
                g.min = g.min.min(gain);
                g.max = g.max.max(gain);
                g.max_abs_deviation = g.max_abs_deviation.max((gain - 1.0).abs());
            }
        }
        g
    }
}

pub use lpv::propagate::flux_per_grid;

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
/// 48³ grid of unit cells, no occlusion, [`lpv::EnergyPolicy::ClampRescale`], the default
/// propagating transport ([`PROPAGATION_TRANSPORT`]), `steps` steps (the wavefront reaches the
/// border after 23 steps; see [`FREE_STEPS`]).
pub fn single_vpl_gain(device: Device, steps: u32) -> Result<GainRange> {
    let spec = GridSpec::new([48, 48, 48], Vec3::splat(-24.0), 1.0)?;
    let n = Vec3::new(1.0, -2.0, 0.5).normalize();
    let p = Vec3::new(0.3, -0.2, 0.1) - 0.5 * n;
    let rsm = RsmTexels {
        pos_area: vec![[p.x, p.y, p.z, 0.01]],
        nrm_flag: vec![[n.x, n.y, n.z, 1.0]],
        flux: vec![[1.0, 2.0, 3.0, 0.0]],
    };
    let pad = Padded::new(&spec);
    let params = PropagateParams::from_config(
        &Config { steps, transport: PROPAGATION_TRANSPORT, ..Config::default() },
        &Tuning { occlusion: false, ..Tuning::default() },
    )
    .expect("a propagating transport");
    let inj = cpu::inject::inject(&rsm, &spec, &pad, lpv::inject::VPL_OFFSET_PROPAGATION);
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
    let cfg = Config {
        grid: GridPlacement::FitScene { cells },
        rsm_resolution: rsm,
        steps,
        device,
        transport: PROPAGATION_TRANSPORT,
        ..Config::default()
    };
    let g = Lpv::with_tuning(cfg, Tuning { occlusion, ..Tuning::default() })?.compute(scene)?;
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
    let mut d = Determinism {
        cpu_runs_identical: bits(&a) == bits(&b),
        opencl_runs_identical: None,
        cpu_vs_opencl_identical: None,
        cpu_vs_opencl_worst_ratio_to_tolerance: None,
    };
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
        let worst = a
            .data
            .iter()
            .zip(&c.data)
            .map(|(&x, &y)| ((x - y).abs() / (1e-5 + 1e-4 * x.abs())) as f64)
            .fold(0f64, f64::max);
        d.cpu_vs_opencl_worst_ratio_to_tolerance = Some(worst);
    }
    Ok(d)
}

/// Everything `lpv stability` reports.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// What computed the frames.
    pub device: String,
    /// Single VPL, 48³ empty grid, no occlusion, [`FREE_STEPS`] steps (directional propagation).
    pub gain_free: GainRange,
    /// Cornell box with occlusion, 16-cell grid, 24 steps (directional propagation).
    pub gain_occluded: GainRange,
    /// 1000 steps on 12³ (Cornell box, occlusion on, directional propagation), per device run.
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
    /// The animated mode after a jump of the light ([`animated_jump`]): each frame's image
    /// against the complete frame's, from the first frame after the jump.
    pub animated_jump: Vec<f64>,
    /// [`Report::animated_jump`] with all bounces, against the complete frame's all
    /// bounces (issue 27).
    pub animated_jump_bounces: Vec<f64>,
    /// [`Report::animated_jump`] in the fast preset's animated mode ([`Animated::Fast`]),
    /// against the fast preset's complete frames.
    pub animated_fast_jump: Vec<f64>,
}

/// Steps of the free single-VPL gain measurement: 20, so that no light reaches the 48³
/// grid's border (1 cell per step at most; the directional transport carries a large part
/// of the flux at the front, so after 23 steps flux leaves the grid and the gain drops).
pub const FREE_STEPS: u32 = 20;

/// Runs every measurement. `cornell` is the occluded scene (`scenes/cornell_spot.json`,
/// also the flicker scene: its first light must be a spot, it needs a camera).
pub fn run(cornell: &Scene, device: Device, flicker_settings: FlickerSettings) -> Result<Report> {
    let have_cl = opencl_for(device)?.is_some();
    let main_device = if have_cl { Device::OpenCl } else { Device::Cpu };
    let device_name = Lpv::new(Config { device: main_device, ..Config::default() })?.device_name();
    let gain_free = single_vpl_gain(main_device, FREE_STEPS)?;
    // Gain per step is a property of the propagating transports: measured on the directional
    // one (the default gather has no steps).
    let occ_cfg = Config {
        grid: GridPlacement::FitScene { cells: 16 },
        rsm_resolution: 128,
        steps: 24,
        device: main_device,
        transport: PROPAGATION_TRANSPORT,
        ..Config::default()
    };
    let gain_occluded = frame_gains(&Lpv::new(occ_cfg)?.compute(cornell)?);
    let mut long_runs = vec![("cpu".to_string(), long_run(cornell, Device::Cpu, 12, 64, 1000, true)?)];
    if have_cl {
        long_runs.push(("opencl".to_string(), long_run(cornell, Device::OpenCl, 12, 64, 1000, true)?));
    }
    let leaks = leak_variants(main_device)?;
    let det_cfg = Config {
        grid: GridPlacement::FitScene { cells: 16 },
        rsm_resolution: 128,
        steps: 8,
        transport: measured_transport(),
        ..Config::default()
    };
    let determinism = determinism(cornell, det_cfg, if have_cl { Device::OpenCl } else { Device::Cpu })?;
    let leak_reference =
        measure_leak_reference(&LeakScene::new(LEAK_WALL, &[])?, LEAK_SAMPLES, LEAK_REFERENCE_SPP, REFERENCE_SEED);
    let flicker = flicker(cornell, main_device, flicker_settings)?;
    let jump = |bounces, mode| animated_jump(cornell, main_device, flicker_settings, bounces, mode);
    let animated_jump_bounces = jump(Bounces::All, Animated::Balanced)?;
    let animated_fast_jump = jump(Bounces::N(1), Animated::Fast)?;
    let animated_jump = jump(Bounces::N(1), Animated::Balanced)?;
    Ok(Report {
        device: device_name,
        gain_free,
        gain_occluded,
        long_runs,
        leaks,
        determinism,
        leak_reference,
        flicker_settings,
        flicker,
        animated_jump,
        animated_jump_bounces,
        animated_fast_jump,
    })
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
                        let run = json!({
                            "finite": r.finite,
                            "max_step_flux_over_injected": r.max_step_flux_over_injected,
                            "output_flux_over_bound": r.output_flux_over_bound
                        });
                        (d.clone(), run)
                    })
                    .collect(),
            ),
        );
        let mut detail = serde_json::Map::new();
        for v in &self.leaks {
            m.insert(v.key.clone(), json!(v.leak.ratio()));
            detail.insert(
                v.key.clone(),
                json!({
                    "what": v.what,
                    "lit_mean_irradiance": v.leak.lit,
                    "dark_mean_irradiance": v.leak.dark,
                    "transport": v.transport.name(),
                    "lookup_offset_cells": v.lookup.offset_cells,
                    "derivative_damping": v.lookup.derivative_damping
                }),
            );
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
            json!({
                "what": "path-traced one-bounce indirect irradiance (Tracer::indirect_irradiance) \
                         at the same surface samples as measure_leak; no grid",
                "samples_per_point": LEAK_REFERENCE_SPP,
                "seed": REFERENCE_SEED,
                "lit_mean_irradiance": r.lit,
                "dark_mean_irradiance": r.dark
            }),
        );
        let f = &self.flicker_settings;
        m.insert("flicker_frames".into(), json!(f.frames));
        m.insert(
            "flicker_settings".into(),
            json!({
                "frames": f.frames,
                "image": [f.image, f.image],
                "cells": f.cells,
                "rsm": f.rsm,
                "steps": f.steps,
                "reference_spp": f.spp,
                "reference_seed": REFERENCE_SEED,
                "step_cells_per_frame": FLICKER_STEP_CELLS,
                "device": self.device,
                "target": FLICKER_TARGET,
                "max_change_target": FLICKER_MAX_CHANGE_TARGET,
                "transport": measured_transport().name(),
                "camera_cascades": CAMERA_CASCADES,
                "camera_step_finest_cells_per_frame": f.camera_step_cells,
                "camera_reference_spp": f.camera_spp
            }),
        );
        let mut fd = serde_json::Map::new();
        for v in &self.flicker {
            m.insert(v.key.clone(), json!(v.ratio()));
            fd.insert(
                v.key.clone(),
                json!({
                    "what": v.what,
                    "lpv_mean_relative_change": v.lpv_change,
                    "reference_mean_relative_change": v.reference_change,
                    "distinct_lpv_frames": v.distinct_lpv_frames,
                    "lpv_max_relative_change": v.lpv_max_change,
                    "reference_max_relative_change": v.reference_max_change,
                    "max_change_ratio": max_change_ratio(v),
                    "target_met": v.ratio() <= FLICKER_TARGET,
                    "max_change_target_met": max_change_ratio(v) <= FLICKER_MAX_CHANGE_TARGET,
                    "grid_moves": v.grid_moves,
                    "cascade_moves": v.cascade_moves,
                    "lpv_max_relative_change_at_grid_moves": v.lpv_max_change_at_grid_moves,
                    "transport": v.transport.name()
                }),
            );
            if !v.vs_complete.is_empty() {
                // The animated mode's image against the complete frame's, once converged.
                m.insert(format!("{}_vs_complete", v.key), json!(converged_error(&v.vs_complete)));
                if let Some(Value::Object(d)) = fd.get_mut(&v.key) {
                    d.insert("vs_complete".into(), json!(v.vs_complete));
                }
            }
        }
        m.insert(
            "animated_frames_to_converge".into(),
            frames_to_converge(&self.animated_jump).map_or(Value::Null, |n| json!(n)),
        );
        m.insert(
            "animated".into(),
            json!({
                "temporal": ANIMATED_TEMPORAL,
                "fast_temporal": ANIMATED_FAST_TEMPORAL,
                "tolerance": ANIMATED_TOLERANCE,
                "jump": {"frames_before": ANIMATED_JUMP.0, "frames_after": ANIMATED_JUMP.1,
                         "fraction_of_extent": ANIMATED_JUMP.2},
                "jump_vs_complete": self.animated_jump,
                "jump_bounces_vs_complete": self.animated_jump_bounces,
                "fast_jump_vs_complete": self.animated_fast_jump,
            }),
        );
        m.insert(
            "animated_fast_frames_to_converge".into(),
            frames_to_converge(&self.animated_fast_jump).map_or(Value::Null, |n| json!(n)),
        );
        m.insert(
            "animated_bounces_frames_to_converge".into(),
            frames_to_converge(&self.animated_jump_bounces).map_or(Value::Null, |n| json!(n)),
        );
        // The cascades' pops with the camera moving: the largest change of a frame where a
        // cascade moved over the fitted grid's change in that frame.
        let find = |k: &str| self.flicker.iter().find(|v| v.key == k);
        if let (Some(c), Some(f)) =
            (find("flicker_ratio_camera_moving"), find("flicker_ratio_camera_moving_fitted_grid"))
        {
            if let Some(Value::Object(d)) = fd.get_mut(&c.key) {
                d.insert("grid_move_frames".into(), json!(c.grid_move_frames));
                d.insert("max_change_over_fitted_grid_at_grid_moves".into(), json!(pop_over(c, f)));
                d.insert("mean_change_over_fitted_grid".into(), json!(c.lpv_change / f.lpv_change));
            }
        }
        m.insert("flicker_detail".into(), Value::Object(fd));
        if let Some(h) = self.flicker.first() {
            m.insert("flicker_target_met".into(), json!(h.ratio() <= FLICKER_TARGET));
            // Pop-aware: the largest single frame change against the reference's largest.
            m.insert("flicker_max_change_ratio".into(), json!(max_change_ratio(h)));
        }
        // Which transport measured each group of figures.
        let (prop, meas) = (PROPAGATION_TRANSPORT.name(), measured_transport().name());
        let leak_tr: serde_json::Map<String, Value> =
            self.leaks.iter().map(|v| (v.key.clone(), json!(v.transport.name()))).collect();
        m.insert(
            "transport".into(),
            json!({
                "default": lpv::Config::default().transport.name(),
                "flux_gain_per_step": prop,
                "flux_gain_per_step_occluded_max": prop,
                "finite_after_1000_steps": prop,
                "deterministic": meas,
                "leak": meas,
                "leak_variants": leak_tr,
                "leak_ratio_reference": "path tracer",
                "flicker": meas,
            }),
        );
        Value::Object(m)
    }

    /// A human-readable table of the figures.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let g = &self.gain_free;
        let _ = writeln!(s, "device: {}", self.device);
        let _ = writeln!(s, "{:<52} value", "figure");
        let _ = writeln!(
            s,
            "{:<52} [{:.9}, {:.9}] (max |gain-1| {:.2e}, {} steps)",
            "flux_gain_per_step (single VPL, no occlusion)", g.min, g.max, g.max_abs_deviation, g.steps
        );
        let _ = writeln!(s, "{:<52} {:.9}", "flux_gain_per_step_occluded_max (Cornell)", self.gain_occluded.max);
        for (d, r) in &self.long_runs {
            let _ = writeln!(
                s,
                "{:<52} {} (max step/injected {:.6}, output/bound {:.6})",
                format!("finite_after_1000_steps [{d}]"),
                r.bounded(),
                r.max_step_flux_over_injected,
                r.output_flux_over_bound
            );
        }
        for v in &self.leaks {
            let _ = writeln!(
                s,
                "{:<52} {:.4}  (lit {:.4e}, dark {:.4e} W/m²)",
                v.key,
                v.leak.ratio(),
                v.leak.lit,
                v.leak.dark
            );
        }
        let _ = writeln!(s, "{:<52} {}", "deterministic", self.determinism.ok());
        let r = &self.leak_reference;
        let _ = writeln!(
            s,
            "{:<52} {:.4e}  (lit {:.4e}, dark {:.4e} W/m², path-traced, {} spp)",
            "leak_ratio_reference",
            r.ratio(),
            r.lit,
            r.dark,
            LEAK_REFERENCE_SPP
        );
        for v in &self.flicker {
            let _ = writeln!(
                s,
                "{:<52} {:.3}  (LPV {:.3e}, reference {:.3e} per frame, max {:.3e} / {:.3e} = {:.2}, {} frames, \
                 {} grids, {} moves {:?}, target ≤ {FLICKER_TARGET}: {})",
                v.key,
                v.ratio(),
                v.lpv_change,
                v.reference_change,
                v.lpv_max_change,
                v.reference_max_change,
                max_change_ratio(v),
                self.flicker_settings.frames,
                v.distinct_lpv_frames,
                v.grid_moves,
                v.cascade_moves,
                if v.ratio() <= FLICKER_TARGET { "met" } else { "not met" }
            );
        }
        s
    }
}
