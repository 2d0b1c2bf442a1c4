//! Speed against accuracy (`lpv sweep`): every configuration of a grid × steps × RSM ×
//! occlusion sweep is timed and its camera image compared with the path-traced reference.
//!
//! - **Reference**: computed once at `ref_spp` and cached in `DIR/reference/`
//!   (`reference.exr` + `reference.json`); reused when that JSON has the same `spp`,
//!   `seed`, `width` and `height`. Delete the folder to recompute (e.g. for another scene).
//! - **Time** of a configuration: the median `total_ms` of `repeats` (≥ 5) warm frames
//!   ([`lpv::Lpv::compute`], after one cold frame), on the device of `device`. The camera
//!   G-buffer (the same for every configuration) and the shading are not included; they are
//!   timed once and printed.
//! - **Error**: [`crate::compare::compare`] of the shaded image ([`crate::render::shade`],
//!   half-cell offset) against the reference.
//! - **Path tracer curve**: the reference renderer at each of `pt_spp` (another seed), its
//!   wall-clock time against its relative L2 to the cached reference.
//! - **Grid-space error** (`oracle_rays > 0`): for every grid size, the oracle grid
//!   ([`crate::oracle::compute`], `oracle_rays` directions per cell, its
//!   [`DEFAULT_SEED`](crate::oracle::DEFAULT_SEED)) at the frames' own placement
//!   (`FitScene` on the scene bounds), computed once and cached in `DIR/oracle_{cells}/`
//!   (`grid.exr` + the `grid.json` of `lpv oracle`); reused when that JSON has the same
//!   `rays_per_cell`, `seed` and placement. Each LPV grid is compared with it
//!   ([`crate::grid_compare::compare_grids`], boundary distance): relative L2 over all
//!   12 coefficients and the band-0 energy ratio. Cost: `rays · cells³` rays (decision
//!   0019). `oracle_rays = 0`: no oracle, the columns are empty.
//! - **Pareto front**: the LPV configurations no other is both faster than and at most as
//!   wrong as (sorted by time, each with a lower relative L2 than every faster one), by the
//!   image error.
//!
//! - **Bounces** (`bounces`, issue 27): every row is compared with the truth of the
//!   sweep's most bounces (`All` when listed, else the largest count): the reference and
//!   the oracles are computed with them (`DIR/reference_b{name}/`,
//!   `DIR/oracle_{cells}_b{name}/`; one bounce keeps the folders of before), so that one
//!   front weighs a one-bounce frame's missing light against a bouncing frame's cost.
//!   Bounces above one apply to single grids of the gather and the directional
//!   propagation; every other configuration is swept once, with one bounce.
//!
//! All three transports are swept by default: the gather (the default of [`Config`]), the
//! directional propagation and the notes' corrected one. Occlusion and the rotated
//! directions are the lab's settings ([`Tuning`]) the sweep varies.
//!
//! Writes `DIR/sweep.csv` and, when a TrueType font is found (`LPV_FONT`, else DejaVu Sans /
//! Liberation Sans in the usual system folders), `DIR/pareto.svg` and `DIR/pareto.png`:
//! time in ms (log x) against relative L2, occlusion on/off in two colours, the front as a
//! line, the path tracer's curve on the same axes. With an oracle also `DIR/pareto_grid.svg`
//! and `DIR/pareto_grid.png`, a second chart in the same style: time against the grid-space
//! relative L2, with that error's own front and no path tracer (it has no grid); a sweep
//! without an oracle removes stale ones.

use crate::compare::{compare_pixels, Metrics};
use crate::grid_compare::compare_grids;
use crate::reference::{render_reference, render_reference_bounces, write_reference};
use crate::render::{gbuffer, shade};
use lpv::config::{Bounces, Config, Device, GridPlacement, Transport, Tuning};
use lpv::error::{Error, Result};
use lpv::grid::{GridSpec, ShGrid};
use lpv::scene::Scene;
use lpv::Lpv;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSpec {
    /// Grid sizes (cells along the longest axis).
    pub grids: Vec<u32>,
    /// Propagation step counts.
    pub steps: Vec<u32>,
    /// RSM resolutions (texels per side).
    pub rsms: Vec<u32>,
    /// Occlusion settings ([`Tuning::occlusion`]).
    pub occlusion: Vec<bool>,
    /// Transports.
    pub transports: Vec<Transport>,
    /// Cascade counts ([`lpv::Config::cascades`]); counts above 1 apply to the gather
    /// only (propagation refuses cascades and is swept with one).
    pub cascades: Vec<u32>,
    /// Gather directions per cell ([`lpv::Config::directions`]; 0 = each grid's automatic
    /// count, the default); propagation ignores them and is swept once.
    pub directions: Vec<u32>,
    /// Rotated gather directions ([`Tuning::rotate_directions`], default off only); on
    /// applies to the gather's single grids (cascades merge their far field, which
    /// refuses the rotation): every other configuration is swept once, unrotated.
    pub rotation: Vec<bool>,
    /// The gather's probe hierarchy ([`Tuning::probes`], default on only); off sweeps the
    /// full march too. It applies to the gather's single 2-band grids: every other
    /// configuration is swept once.
    pub probes: Vec<bool>,
    /// Bounces ([`lpv::Config::bounces`], default one only): above one they apply to
    /// single grids of the gather and the directional propagation (every other
    /// configuration is swept once, with one); the
    /// reference and the oracles have the list's most ([`truth`]).
    pub bounces: Vec<Bounces>,
    /// Warm frames timed per configuration (median), at least 5.
    pub repeats: u32,
    /// Samples per pixel of the cached reference.
    pub ref_spp: u32,
    /// Seed of the reference.
    pub seed: u64,
    /// Samples per pixel of the path tracer's own time-against-error curve.
    pub pt_spp: Vec<u32>,
    /// Device of the LPV frames.
    pub device: Device,
    /// Directions per cell of the oracle grids (module docs); 0: no oracle, no grid-space
    /// error. Else `2..=`[`MAX_RAYS`](crate::oracle::MAX_RAYS).
    pub oracle_rays: u32,
}

impl Default for SweepSpec {
    /// The sweep of issue 3: grids 8–64, steps 1–64, RSM 64–1024, occlusion on/off.
    fn default() -> Self {
        SweepSpec {
            grids: vec![8, 16, 32, 64],
            steps: vec![1, 2, 4, 8, 16, 32, 64],
            rsms: vec![64, 128, 256, 512, 1024],
            occlusion: vec![true, false],
            transports: vec![Transport::Gather, Transport::Directional, Transport::Corrected],
            cascades: vec![1],
            directions: vec![0],
            rotation: vec![false],
            probes: vec![true],
            bounces: vec![Bounces::N(1)],
            repeats: 5,
            ref_spp: 4096,
            seed: crate::reference::DEFAULT_SEED,
            pt_spp: vec![1, 4, 16, 64, 256],
            device: Device::Auto,
            oracle_rays: crate::oracle::DEFAULT_RAYS,
        }
    }
}

/// One measured LPV configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    /// Grid cells along the longest axis.
    pub grid: u32,
    /// Propagation steps.
    pub steps: u32,
    /// RSM resolution.
    pub rsm: u32,
    /// Occlusion on.
    pub occlusion: bool,
    /// Transport.
    pub transport: Transport,
    /// Cascades (1 = the single fitted grid).
    pub cascades: u32,
    /// Gather directions per cell of the (finest) grid; 0 for propagation.
    pub directions: u32,
    /// Rotated gather directions ([`Tuning::rotate_directions`]).
    pub rotation: bool,
    /// The gather ran the probe hierarchy ([`lpv::Config::probes`]).
    pub probes: bool,
    /// The frame's bounces ([`lpv::Config::bounces`]).
    pub bounces: Bounces,
    /// Median warm frame time, ms.
    pub ms: f64,
    /// Error against the reference, with the share of blocks off
    /// ([`Metrics::blocks_off`]; read from a `sweep.csv`: see [`read_csv`]).
    pub metrics: Metrics,
    /// On the Pareto front.
    pub pareto: bool,
    /// Grid-space relative L2 against the oracle grid, all 12 coefficients
    /// (dimensionless); `None` without an oracle.
    pub grid_relative_l2: Option<f64>,
    /// Band-0 energy ratio `Σa₀ / Σb₀` against the oracle grid (dimensionless); `None`
    /// without an oracle.
    pub grid_energy_ratio: Option<f64>,
}

/// One point of the path tracer's curve.
#[derive(Clone, Debug, PartialEq)]
pub struct PtRow {
    /// Samples per pixel.
    pub spp: u32,
    /// Wall-clock ms.
    pub ms: f64,
    /// Error against the cached reference.
    pub metrics: Metrics,
}

/// One oracle grid of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct OracleRun {
    /// Grid cells along the longest axis.
    pub cells: u32,
    /// Cascades of its placement (1 = the single fitted grid).
    pub cascades: u32,
    /// Directions per cell.
    pub rays: u32,
    /// Wall-clock seconds of its computation (of the cached run when reused).
    pub seconds: f64,
    /// Its stated noise, [`crate::oracle::Noise::relative_l2`] (dimensionless).
    pub noise_relative_l2: f64,
    /// Read from `DIR/oracle_{cells}/` (`oracle_{cells}_c{cascades}/` with cascades)
    /// rather than computed.
    pub cached: bool,
}

/// Everything a sweep measured.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepResult {
    /// LPV configurations in sweep order.
    pub rows: Vec<SweepRow>,
    /// The path tracer's curve.
    pub pt: Vec<PtRow>,
    /// Device name of the LPV frames.
    pub device: String,
    /// ms of the camera G-buffer and of one shading pass (not in `rows[].ms`).
    pub gbuffer_ms: f64,
    /// Whether the charts were written (a font was found).
    pub charts: bool,
    /// The oracle grids, one per distinct grid size; empty when `oracle_rays = 0`.
    pub oracles: Vec<OracleRun>,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_owned(), source }
}

/// Bounces in increasing order: the counts, then `All`.
fn bounce_order(b: &Bounces) -> u32 {
    if let Bounces::N(n) = b {
        *n
    } else {
        u32::MAX
    }
}

/// The bounces a sweep of `list` compares with: `All` when listed, else the largest count.
pub fn truth(list: &[Bounces]) -> Bounces {
    list.iter().copied().max_by_key(bounce_order).unwrap_or(Bounces::N(1))
}

/// The folder suffix of a sweep's cached results for `bounces`: none for one bounce (the
/// folders of before), else `_b{name}`.
fn bounce_suffix(bounces: Bounces) -> String {
    if bounces.more_than_one() {
        format!("_b{}", bounces.name())
    } else {
        String::new()
    }
}

/// The `bounces` value a cached reference or oracle JSON has for `bounces` (null: absent).
fn bounces_json(bounces: Bounces) -> serde_json::Value {
    crate::reference::bounces_json(bounces).unwrap_or(serde_json::Value::Null)
}

/// Loads the cached reference of `dir/reference` (`reference_b{name}` with more than one
/// bounce) if it matches, else renders and caches it.
fn cached_reference(scene: &Scene, spp: u32, seed: u64, bounces: Bounces, dir: &Path) -> Result<Vec<[f32; 3]>> {
    let rdir = dir.join(format!("reference{}", bounce_suffix(bounces)));
    let cam = scene.camera.ok_or_else(|| Error::Config("the scene has no camera to sweep".into()))?;
    if let Ok(text) = std::fs::read_to_string(rdir.join(crate::reference::JSON_FILE)) {
        if let Ok(j) = serde_json::from_str::<serde_json::Value>(&text) {
            let same = j["spp"] == spp
                && j["seed"] == seed
                && j["width"] == cam.width
                && j["height"] == cam.height
                && j["bounces"] == bounces_json(bounces);
            if same {
                let img = crate::image::read_rgb_exr(&rdir.join(crate::reference::EXR_FILE))?;
                if (img.width, img.height) == (cam.width, cam.height) {
                    return Ok(img.rgb);
                }
            }
        }
    }
    let r = render_reference_bounces(scene, spp, seed, bounces)?;
    write_reference(&r, seed, &rdir)?;
    Ok(r.rgb)
}

/// The oracle of `dir/oracle_{cells}` (`_c{cascades}`, `_b{bounces}` appended where more
/// than one) if its rays, seed, bounces and placement match `spec`, else computed and
/// cached there.
fn cached_oracle(
    scene: &Scene,
    specs: &[GridSpec],
    (cells, rays, bounces): (u32, u32, Bounces),
    dir: &Path,
) -> Result<(ShGrid, OracleRun)> {
    use crate::oracle;
    let cascades = specs.len() as u32;
    let name = if cascades > 1 { format!("oracle_{cells}_c{cascades}") } else { format!("oracle_{cells}") };
    let odir = dir.join(name + &bounce_suffix(bounces));
    let seed = oracle::DEFAULT_SEED;
    let json = lpv::output::output_paths(&odir).1;
    if let Some(j) = std::fs::read_to_string(json).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    {
        if j["rays_per_cell"] == rays && j["seed"] == seed && j["bounces"] == bounces_json(bounces) {
            if let Ok(g) = lpv::output::read_grid(&odir) {
                let same = |a: &GridSpec, b: &GridSpec| {
                    let tol = 1e-6 * b.cell_size;
                    a.dims == b.dims
                        && (a.cell_size - b.cell_size).abs() <= tol
                        && (a.origin - b.origin).abs().max_element() <= tol
                };
                let all = g.cascades();
                if all.len() == specs.len() && all.iter().zip(specs).all(|(a, b)| same(&a.spec, b)) {
                    let f = |k: &serde_json::Value| k.as_f64().unwrap_or(f64::NAN);
                    let (seconds, noise_relative_l2) = (f(&j["seconds"]), f(&j["noise"]["relative_l2"]));
                    return Ok((g, OracleRun { cells, cascades, rays, seconds, noise_relative_l2, cached: true }));
                }
            }
        }
    }
    let o = oracle::compute_cascades_bounces(scene, specs, rays, seed, 2, bounces)?;
    oracle::write_oracle(&o, &odir)?;
    let run =
        OracleRun { cells, cascades, rays, seconds: o.seconds, noise_relative_l2: o.noise.relative_l2, cached: false };
    Ok((o.grid, run))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Marks the Pareto front of `rows` (minimise ms and relative L2).
pub fn mark_pareto(rows: &mut [SweepRow]) {
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by(|&a, &b| {
        rows[a].ms.total_cmp(&rows[b].ms).then(rows[a].metrics.relative_l2.total_cmp(&rows[b].metrics.relative_l2))
    });
    let mut best = f64::INFINITY;
    for i in order {
        rows[i].pareto = rows[i].metrics.relative_l2 < best;
        best = best.min(rows[i].metrics.relative_l2);
    }
}

/// Every setting of `configs` with each of `values` set by `set`, `configs` outermost.
fn expand<T: Copy>(
    configs: &[(Config, Tuning)],
    values: &[T],
    set: impl Fn(&mut (Config, Tuning), T),
) -> Vec<(Config, Tuning)> {
    configs
        .iter()
        .flat_map(|c| {
            values.iter().map(|&v| {
                let mut c = *c;
                set(&mut c, v);
                c
            })
        })
        .collect()
}

/// Runs the sweep of `spec` on `scene`, writing into `dir` (module docs). `progress` shows an
/// indicatif bar on stderr.
pub fn run_sweep(scene: &Scene, spec: &SweepSpec, dir: &Path, progress: bool) -> Result<SweepResult> {
    if spec.repeats < 5 {
        return Err(Error::Config(format!("repeats {}: at least 5 warm frames are timed", spec.repeats)));
    }
    if [
        spec.grids.len(),
        spec.steps.len(),
        spec.rsms.len(),
        spec.occlusion.len(),
        spec.transports.len(),
        spec.cascades.len(),
        spec.directions.len(),
        spec.rotation.len(),
        spec.probes.len(),
        spec.bounces.len(),
    ]
    .contains(&0)
    {
        return Err(Error::Config("every swept list needs at least one value".into()));
    }
    let max_rays = crate::oracle::MAX_RAYS;
    if spec.oracle_rays != 0 && !(2..=max_rays).contains(&spec.oracle_rays) {
        return Err(Error::Config(format!(
            "oracle rays {}: must be 0 (no oracle) or 2..={max_rays}",
            spec.oracle_rays
        )));
    }
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let truth = truth(&spec.bounces);
    let reference = cached_reference(scene, spec.ref_spp, spec.seed, truth, dir)?;
    let width = scene.camera.expect("cached_reference refuses a scene without a camera").width;
    // Every combination of the lists, the first list outermost (one axis a line); then the
    // values that do not apply fold into one configuration: the gather has no steps (the
    // first count), cascades and directions are the gather's (Config::validate refuses
    // cascades otherwise), the probe hierarchy its single 2-band grids, the rotation the
    // full march of one grid, the bounces single grids but the corrected transport's.
    let mut all = vec![(Config { device: spec.device, ..Config::default() }, Tuning::default())];
    all = expand(&all, &spec.grids, |(c, _), cells| c.grid = GridPlacement::FitScene { cells });
    all = expand(&all, &spec.steps, |(c, _), k| c.steps = k);
    all = expand(&all, &spec.rsms, |(c, _), r| c.rsm_resolution = r);
    all = expand(&all, &spec.occlusion, |(_, t), o| t.occlusion = o);
    all = expand(&all, &spec.transports, |(c, _), f| c.transport = f);
    all = expand(&all, &spec.cascades, |(c, _), k| c.cascades = k);
    all = expand(&all, &spec.directions, |(c, _), d| c.directions = d);
    all = expand(&all, &spec.rotation, |(_, t), r| t.rotate_directions = r);
    all = expand(&all, &spec.probes, |(_, t), p| t.probes = p);
    all = expand(&all, &spec.bounces, |(c, _), b| c.bounces = b);
    let mut configs: Vec<(Config, Tuning)> = Vec::new();
    for (mut c, mut t) in all {
        if c.transport == Transport::Gather {
            c.steps = spec.steps[0];
        } else {
            (c.cascades, c.directions) = (1, 0);
        }
        if !(Config { bands: 2, ..c }).probes(&Tuning { probes: true, ..t }) {
            t.probes = true;
        }
        t.rotate_directions &= c.transport == Transport::Gather && c.cascades == 1 && !c.probes(&t);
        if c.transport == Transport::Corrected || c.cascades > 1 {
            c.bounces = Bounces::N(1);
        }
        if !configs.contains(&(c, t)) {
            configs.push((c, t));
        }
    }
    for (c, t) in &configs {
        c.validate()?;
        t.validate(c)?;
    }
    // One oracle per (grid size, cascade count) that a configuration uses.
    let mut sizes: Vec<(u32, u32)> =
        configs.iter().map(|(c, _)| (c.cells().expect("sweep grids are fitted"), c.cascades)).collect();
    sizes.sort_unstable();
    sizes.dedup();
    if spec.oracle_rays == 0 {
        sizes.clear();
    }
    let bar = if progress {
        indicatif::ProgressBar::new((sizes.len() + configs.len() + spec.pt_spp.len()) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} configurations, {elapsed} elapsed, ETA {eta} {msg}",
        )
        .expect("progress template"),
    );
    // The oracles first (all cores), so that they do not disturb the timings.
    let (mut oracle_grids, mut oracles) = (Vec::new(), Vec::new());
    for &(cells, cascades) in &sizes {
        bar.set_message(format!("oracle grid {cells}, {cascades} cascade(s) ({} rays per cell)", spec.oracle_rays));
        let specs = lpv::cascade::specs_for(
            &Config { grid: GridPlacement::FitScene { cells }, cascades, ..Config::default() },
            scene,
        )?;
        let (g, run) = cached_oracle(scene, &specs, (cells, spec.oracle_rays, truth), dir)?;
        oracle_grids.push(g);
        oracles.push(run);
        bar.inc(1);
    }
    // One Lpv per configuration (each owns its OpenCL pipeline); the G-buffer once.
    let mut rows = Vec::with_capacity(configs.len());
    let mut device = String::new();
    let mut gb = None;
    let mut gbuffer_ms = 0.0;
    for (c, t) in configs {
        let GridPlacement::FitScene { cells } = c.grid else { unreachable!("sweep grids are fitted") };
        bar.set_message(format!("grid {cells} steps {} rsm {} occl {}", c.steps, c.rsm_resolution, t.occlusion));
        let mut lpv = Lpv::with_tuning(c, t)?;
        device = lpv.device_name();
        let mut grid = lpv.compute(scene)?;
        let mut ms = Vec::with_capacity(spec.repeats as usize);
        for _ in 0..spec.repeats {
            grid = lpv.compute(scene)?;
            ms.push(grid.stats.total_ms);
        }
        if gb.is_none() {
            // The camera G-buffer once, on this configuration's own pipeline.
            let t = Instant::now();
            gb = Some(gbuffer(scene, lpv.opencl_pipeline())?);
            gbuffer_ms = t.elapsed().as_secs_f64() * 1e3;
        }
        drop(lpv);
        let img = shade(gb.as_ref().expect("set above"), &grid, c.surface_offset_cells(&t));
        let metrics = compare_pixels(&img, &reference, width)?;
        let gm = match sizes.iter().position(|&n| n == (cells, c.cascades)) {
            Some(k) => Some(compare_grids(&grid, &oracle_grids[k], None)?),
            None => None,
        };
        rows.push(SweepRow {
            grid: cells,
            steps: c.steps,
            rsm: c.rsm_resolution,
            occlusion: t.occlusion,
            transport: c.transport,
            cascades: c.cascades,
            directions: grid.stats.gather_directions,
            rotation: t.rotate_directions,
            probes: c.probes(&t),
            bounces: c.bounces,
            ms: median(ms),
            metrics,
            pareto: false,
            grid_relative_l2: gm.as_ref().map(|m| m.relative_l2),
            grid_energy_ratio: gm.as_ref().map(|m| m.energy_ratio),
        });
        bar.inc(1);
    }
    mark_pareto(&mut rows);
    let mut pt = Vec::new();
    for &spp in &spec.pt_spp {
        bar.set_message(format!("path tracer {spp} spp"));
        let r = render_reference(scene, spp, spec.seed ^ 0xA5A5_0000)?;
        pt.push(PtRow { spp, ms: r.seconds * 1e3, metrics: compare_pixels(&r.rgb, &reference, width)? });
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_csv(&rows, &pt, &dir.join(CSV_FILE))?;
    let with_grid = rows.iter().any(|r| r.grid_relative_l2.is_some());
    if !with_grid {
        for f in [GRID_SVG_FILE, GRID_PNG_FILE] {
            let _ = std::fs::remove_file(dir.join(f));
        }
    }
    let charts = match load_font() {
        Some(font) => {
            plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, font)
                .map_err(|_| Error::Config("the chart font is not a usable TrueType font".into()))?;
            let title = format!("{} configurations on {device}", rows.len());
            let mut panels = vec![(Panel::Image, SVG_FILE, PNG_FILE)];
            if with_grid {
                panels.push((Panel::Grid, GRID_SVG_FILE, GRID_PNG_FILE));
            }
            for (panel, svg, png) in panels {
                let err = |f: &'static str| move |e| Error::Config(format!("{}: chart: {e}", dir.join(f).display()));
                chart(plotters::backend::SVGBackend::new(&dir.join(svg), (960, 640)), &rows, &pt, &title, panel)
                    .map_err(err(svg))?;
                chart(plotters::backend::BitMapBackend::new(&dir.join(png), (960, 640)), &rows, &pt, &title, panel)
                    .map_err(err(png))?;
            }
            true
        }
        None => {
            eprintln!("warning: no TrueType font found (set LPV_FONT=path.ttf); sweep.csv written, charts skipped");
            false
        }
    };
    Ok(SweepResult { rows, pt, device, gbuffer_ms, charts, oracles })
}

/// CSV file name.
pub const CSV_FILE: &str = "sweep.csv";
/// SVG chart file name.
pub const SVG_FILE: &str = "pareto.svg";
/// PNG chart file name.
pub const PNG_FILE: &str = "pareto.png";
/// SVG file name of the grid-space chart (written with an oracle).
pub const GRID_SVG_FILE: &str = "pareto_grid.svg";
/// PNG file name of the grid-space chart (written with an oracle).
pub const GRID_PNG_FILE: &str = "pareto_grid.png";

/// Header of `sweep.csv`: one row per LPV configuration (`kind = lpv`) and per path-tracer
/// point (`kind = path_tracer`); `ms` is the median warm frame (LPV) or wall-clock (path
/// tracer) time; empty fields do not apply. `formulation` is the transport's name
/// ([`Transport::name`]); the grid-space error against the oracle (`grid_relative_l2`,
/// `grid_energy_ratio`) is empty without one and for the path tracer; `directions` is the
/// gather directions per cell of the (finest) grid (0 for propagation), `rotation` on or
/// off, `probes` whether the gather ran the probe hierarchy (on or off); `cascades`,
/// `directions`, `rotation` and `probes` are empty for the path tracer. `blocks_off`, the
/// last column (appended 2026-12-25), is the share of 16-pixel blocks off by more than
/// 30 % ([`Metrics::blocks_off`]), for both kinds of row. `bounces` (appended after it, for
/// issue 27) is the frame's [`Bounces::name`], empty for the path tracer (whose bounces
/// are the reference's, [`truth`]).
pub const CSV_HEADER: &str = "kind,formulation,grid,steps,rsm,occlusion,spp,ms,relative_l2,energy_ratio,p50,p90,p99,\
     pareto,grid_relative_l2,grid_energy_ratio,cascades,directions,rotation,probes,blocks_off,bounces";

fn write_csv(rows: &[SweepRow], pt: &[PtRow], path: &Path) -> Result<()> {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    let m = |m: &Metrics| format!("{},{},{},{},{}", m.relative_l2, m.energy_ratio, m.p50, m.p90, m.p99);
    let opt = |x: Option<f64>| x.map_or(String::new(), |x| x.to_string());
    for r in rows {
        s += &format!(
            "lpv,{},{},{},{},{},,{},{},{},{},{},{},{},{},{},{},{}\n",
            r.transport.name(),
            r.grid,
            r.steps,
            r.rsm,
            if r.occlusion { "on" } else { "off" },
            r.ms,
            m(&r.metrics),
            r.pareto,
            opt(r.grid_relative_l2),
            opt(r.grid_energy_ratio),
            r.cascades,
            r.directions,
            if r.rotation { "on" } else { "off" },
            if r.probes { "on" } else { "off" },
            r.metrics.blocks_off,
            r.bounces.name()
        );
    }
    for p in pt {
        s += &format!("path_tracer,,,,,,{},{},{},,,,,,,,{},\n", p.spp, p.ms, m(&p.metrics), p.metrics.blocks_off);
    }
    let mut f = std::fs::File::create(path).map_err(io_err(path))?;
    f.write_all(s.as_bytes()).map_err(io_err(path))
}

/// A TrueType font for the charts: `LPV_FONT`, else the first of the usual system paths.
fn load_font() -> Option<&'static [u8]> {
    let mut paths: Vec<PathBuf> = std::env::var_os("LPV_FONT").map(PathBuf::from).into_iter().collect();
    for p in [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
        "/Library/Fonts/Arial.ttf",
    ] {
        paths.push(p.into());
    }
    paths.iter().find_map(|p| std::fs::read(p).ok()).map(|b| &*Box::leak(b.into_boxed_slice()))
}

/// Which error a chart plots against time.
#[derive(Clone, Copy, PartialEq)]
enum Panel {
    /// The image's relative L2 against the reference, with the path tracer (`pareto.svg`).
    Image,
    /// The grid-space relative L2 against the oracle (`pareto_grid.svg`).
    Grid,
}

impl Panel {
    fn error(self, r: &SweepRow) -> Option<f64> {
        match self {
            Panel::Image => Some(r.metrics.relative_l2),
            Panel::Grid => r.grid_relative_l2,
        }
    }
}

fn chart<DB: plotters::prelude::DrawingBackend>(
    backend: DB,
    rows: &[SweepRow],
    pt: &[PtRow],
    title: &str,
    panel: Panel,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    use plotters::prelude::*;
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let pt = if panel == Panel::Image { pt } else { &[] };
    let all_ms: Vec<f64> = rows.iter().map(|r| r.ms).chain(pt.iter().map(|p| p.ms)).filter(|m| *m > 0.0).collect();
    let all_err: Vec<f64> =
        rows.iter().filter_map(|r| panel.error(r)).chain(pt.iter().map(|p| p.metrics.relative_l2)).collect();
    let xmin = all_ms.iter().cloned().fold(f64::INFINITY, f64::min).max(1e-3) * 0.7;
    let xmax = all_ms.iter().cloned().fold(0.0, f64::max).max(xmin * 2.0) * 1.4;
    let ymax = all_err.iter().cloned().fold(0.0, f64::max).max(0.1) * 1.05;
    let mut c = ChartBuilder::on(&root)
        .caption(
            match panel {
                Panel::Image => format!("time vs relative L2 — {title}"),
                Panel::Grid => format!("time vs grid L2 — {title}"),
            },
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d((xmin..xmax).log_scale(), 0.0..ymax)
        .map_err(e)?;
    let y_desc = match panel {
        Panel::Image => "relative L2 vs reference",
        Panel::Grid => "grid relative L2 vs oracle (12 coefficients)",
    };
    c.configure_mesh().x_desc("time per frame, ms (log)").y_desc(y_desc).draw().map_err(e)?;
    let on = RGBColor(40, 90, 200);
    let off = RGBColor(230, 140, 30);
    let series = [
        (Transport::Gather, true, on, "LPV gather (default), occlusion on"),
        (Transport::Gather, false, off, "LPV gather (default), occlusion off"),
        (Transport::Directional, true, on, "LPV directional, occlusion on"),
        (Transport::Directional, false, off, "LPV directional, occlusion off"),
        (Transport::Corrected, true, on, "LPV corrected (notes' transport), occlusion on"),
        (Transport::Corrected, false, off, "LPV corrected (notes' transport), occlusion off"),
    ];
    // Cascaded gathers: filled triangles, one series and shade of green per cascade count.
    let mut counts: Vec<u32> = rows.iter().map(|r| r.cascades).filter(|&k| k > 1).collect();
    counts.sort_unstable();
    counts.dedup();
    for k in counts {
        let shades = [RGBColor(20, 150, 90), RGBColor(120, 200, 40), RGBColor(0, 100, 60)];
        let colour = shades[(k as usize - 2) % shades.len()];
        let pts: Vec<(f64, f64)> =
            rows.iter().filter(|r| r.cascades == k).filter_map(|r| Some((r.ms, panel.error(r)?))).collect();
        if !pts.is_empty() {
            c.draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 5, colour.filled())))
                .map_err(e)?
                .label(format!("LPV gather, {k} cascades"))
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, colour.filled()));
        }
    }
    // More than one bounce (single gathered grids): filled squares, a shade of red a count.
    let mut many: Vec<Bounces> = rows.iter().map(|r| r.bounces).filter(|b| b.more_than_one()).collect();
    many.sort_by_key(bounce_order);
    many.dedup();
    for (i, b) in many.into_iter().enumerate() {
        let shades = [RGBColor(170, 20, 60), RGBColor(230, 80, 110), RGBColor(110, 10, 30)];
        let colour = shades[i % shades.len()];
        let pts: Vec<(f64, f64)> =
            rows.iter().filter(|r| r.bounces == b).filter_map(|r| Some((r.ms, panel.error(r)?))).collect();
        let square = move |(x, y): (f64, f64)| {
            EmptyElement::at((x, y)) + plotters::element::Rectangle::new([(-4, -4), (4, 4)], colour.filled())
        };
        c.draw_series(pts.into_iter().map(square))
            .map_err(e)?
            .label(format!("LPV gather, {} bounces", b.name()))
            .legend(move |(x, y)| {
                plotters::element::Rectangle::new([(x + 6, y - 4), (x + 14, y + 4)], colour.filled())
            });
    }
    // Rotated gathers (single grids): triangles in purple shades.
    let (rot_on, rot_off) = (RGBColor(140, 50, 190), RGBColor(205, 130, 225));
    for (occl, colour, label) in [
        (true, rot_on, "LPV gather, rotated directions, occlusion on"),
        (false, rot_off, "LPV gather, rotated directions, occlusion off"),
    ] {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.rotation && r.occlusion == occl && !r.bounces.more_than_one())
            .filter_map(|r| Some((r.ms, panel.error(r)?)))
            .collect();
        if !pts.is_empty() {
            c.draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 4, colour.filled())))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, colour.filled()));
        }
    }
    // The probe hierarchy (single grids): crosses in orange shades.
    let (pr_on, pr_off) = (RGBColor(230, 120, 0), RGBColor(245, 190, 110));
    for (occl, colour, label) in [
        (true, pr_on, "LPV gather, probe hierarchy, occlusion on"),
        (false, pr_off, "LPV gather, probe hierarchy, occlusion off"),
    ] {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.probes && r.occlusion == occl && !r.bounces.more_than_one())
            .filter_map(|r| Some((r.ms, panel.error(r)?)))
            .collect();
        if !pts.is_empty() {
            c.draw_series(pts.iter().map(|&p| Cross::new(p, 4, colour.stroke_width(2))))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| Cross::new((x + 10, y), 4, colour.stroke_width(2)));
        }
    }
    for (form, occl, colour, label) in series {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| {
                r.occlusion == occl
                    && r.transport == form
                    && r.cascades == 1
                    && !r.rotation
                    && !r.probes
                    && !r.bounces.more_than_one()
            })
            .filter_map(|r| Some((r.ms, panel.error(r)?)))
            .collect();
        if pts.is_empty() {
            continue;
        }
        // Gather: filled triangles; directional: filled circles; corrected: open circles.
        if form == Transport::Gather {
            c.draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 4, colour.filled())))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, colour.filled()));
        } else if form == Transport::Directional {
            c.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
        } else {
            c.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.stroke_width(1))))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.stroke_width(1)));
        }
    }
    // The front of this panel's error: sorted by time, each below every faster one; beside
    // it the front without the probe hierarchy (the full march's, before it), when the
    // sweep has both.
    let front_of = |keep: &dyn Fn(&SweepRow) -> bool| {
        let mut pts: Vec<(f64, f64)> =
            rows.iter().filter(|r| keep(r)).filter_map(|r| Some((r.ms, panel.error(r)?))).collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let (mut front, mut best) = (Vec::new(), f64::INFINITY);
        for p in pts {
            if p.1 < best {
                best = p.1;
                front.push(p);
            }
        }
        front
    };
    if rows.iter().any(|r| r.probes) && rows.iter().any(|r| r.transport == Transport::Gather && !r.probes) {
        let grey = RGBColor(120, 120, 120);
        c.draw_series(LineSeries::new(front_of(&|r: &SweepRow| !r.probes), grey.stroke_width(2)))
            .map_err(e)?
            .label("Pareto front without the probe hierarchy")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2)));
    }
    c.draw_series(LineSeries::new(front_of(&|_: &SweepRow| true), BLACK.stroke_width(2)))
        .map_err(e)?
        .label(if panel == Panel::Image { "Pareto front (LPV)" } else { "Pareto front (LPV, grid-space error)" })
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    if !pt.is_empty() {
        let red = RGBColor(200, 30, 30);
        let curve: Vec<(f64, f64)> = pt.iter().map(|p| (p.ms, p.metrics.relative_l2)).collect();
        c.draw_series(LineSeries::new(curve.clone(), red.stroke_width(2)))
            .map_err(e)?
            .label("path tracer (spp sweep)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
        c.draw_series(curve.iter().map(|&p| TriangleMarker::new(p, 5, red.filled()))).map_err(e)?;
    }
    c.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).draw().map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// How to pick a configuration from a measured sweep ([`choose`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Choice {
    /// The fastest configuration measured.
    Fast,
    /// The fastest configuration whose relative L2 is within 10 % of the best measured.
    Balanced,
    /// The configuration with the lowest relative L2.
    Accurate,
    /// The fastest configuration with relative L2 ≤ the value.
    MaxError(f64),
}

/// Reads the LPV rows of a `sweep.csv` written by [`run_sweep`] ([`CSV_HEADER`]); the
/// 21-column file before issue 27 (no `bounces` column: every row had one bounce), the
/// 20-column file of 2026-12-24 (no `blocks_off` column either) and the 19-column file of
/// 2026-12-21 (no `probes` column either: every gather row ran the full march) are read
/// too. The shorter headers of sweeps written before 2026-12-21 (14, 16 or 17 columns) are
/// refused with a message to sweep again (CHANGELOG).
///
/// The file holds no pixel or block counts: the rows' `masked_pixels`, `pixels` and
/// `blocks` are 0, and their `blocks_off` is NaN (not measured) from a file without the
/// column.
pub fn read_csv(path: &Path) -> Result<Vec<SweepRow>> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, msg: &str| Error::Parse { path: path.to_owned(), line, msg: msg.to_string() };
    let mut lines = text.lines().enumerate();
    let fields = match lines.next() {
        Some((_, h)) if h == CSV_HEADER => 22,
        Some((_, h)) if Some(h) == CSV_HEADER.strip_suffix(",bounces") => 21,
        Some((_, h)) if Some(h) == CSV_HEADER.strip_suffix(",blocks_off,bounces") => 20,
        Some((_, h)) if Some(h) == CSV_HEADER.strip_suffix(",probes,blocks_off,bounces") => 19,
        Some((_, h)) if CSV_HEADER.starts_with(h) && h.starts_with("kind,formulation,") => {
            let n = h.split(',').count();
            return Err(bad(
                1,
                &format!(
                    "a sweep.csv of {n} columns, written before 2026-12-21; run lpv sweep again for the 22-column file"
                ),
            ));
        }
        _ => return Err(bad(1, "not a sweep.csv: the header differs")),
    };
    let mut rows = Vec::new();
    for (i, line) in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != fields {
            return Err(bad(i + 1, &format!("expected {fields} fields")));
        }
        if f[0] != "lpv" {
            continue;
        }
        let transport = match (f[1], Transport::from_name(f[1])) {
            (_, Some(t)) => t,
            ("crytek2009", None) => {
                return Err(bad(i + 1, "field 2: the crytek2009 formulation was removed (decision 0009)"))
            }
            _ => return Err(bad(i + 1, "field 2: formulation must be gather, directional or corrected")),
        };
        let num = |k: usize| f[k].parse::<f64>().map_err(|_| bad(i + 1, &format!("field {} is not a number", k + 1)));
        // An absent (old file) or empty grid-space field: no oracle.
        let opt = |k: usize| match f.get(k) {
            None | Some(&"") => Ok(None),
            Some(_) => num(k).map(Some),
        };
        let metrics = Metrics {
            relative_l2: num(8)?,
            energy_ratio: num(9)?,
            p50: num(10)?,
            p90: num(11)?,
            p99: num(12)?,
            masked_pixels: 0,
            pixels: 0,
            // Absent from the older files: not measured.
            blocks_off: opt(20)?.unwrap_or(f64::NAN),
            blocks: 0,
        };
        rows.push(SweepRow {
            grid: num(2)? as u32,
            steps: num(3)? as u32,
            rsm: num(4)? as u32,
            occlusion: f[5] == "on",
            transport,
            cascades: f[16].parse().map_err(|_| bad(i + 1, "field 17: cascades is not a whole number"))?,
            directions: f[17].parse().map_err(|_| bad(i + 1, "field 18: directions is not a whole number"))?,
            rotation: match f[18] {
                "off" => false,
                "on" => true,
                _ => return Err(bad(i + 1, "field 19: rotation must be on or off")),
            },
            probes: match f.get(19) {
                None | Some(&"off") => false,
                Some(&"on") => true,
                _ => return Err(bad(i + 1, "field 20: probes must be on or off")),
            },
            bounces: match f.get(21) {
                None => Bounces::N(1),
                Some(b) => Bounces::parse(b).map_err(|e| bad(i + 1, &format!("field 22: {e}")))?,
            },
            ms: num(7)?,
            metrics,
            pareto: f[13] == "true",
            grid_relative_l2: opt(14)?,
            grid_energy_ratio: opt(15)?,
        });
    }
    Ok(rows)
}

/// Picks a configuration from measured rows (see [`Choice`]); `None` when no row qualifies.
/// The cost of choosing is the sweep that measured the rows (minutes per scene; see the
/// README), choosing itself is a scan.
pub fn choose(rows: &[SweepRow], how: Choice) -> Option<&SweepRow> {
    let rows = rows.iter();
    let fastest =
        |limit: f64| rows.clone().filter(|r| r.metrics.relative_l2 <= limit).min_by(|a, b| a.ms.total_cmp(&b.ms));
    let best = rows.clone().map(|r| r.metrics.relative_l2).fold(f64::INFINITY, f64::min);
    match how {
        Choice::Fast => fastest(f64::INFINITY),
        Choice::Balanced => fastest(best * 1.1),
        Choice::Accurate => rows.clone().min_by(|a, b| a.metrics.relative_l2.total_cmp(&b.metrics.relative_l2)),
        Choice::MaxError(e) => fastest(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(ms: f64, err: f64) -> SweepRow {
        let metrics = Metrics {
            relative_l2: err,
            energy_ratio: 1.0,
            p50: 0.0,
            p90: 0.0,
            p99: 0.0,
            masked_pixels: 1,
            pixels: 1,
            blocks_off: 0.25 * err,
            blocks: 1,
        };
        SweepRow {
            grid: 8,
            steps: 1,
            rsm: 64,
            occlusion: true,
            transport: Transport::Corrected,
            cascades: 1,
            directions: 0,
            rotation: false,
            probes: false,
            bounces: Bounces::N(1),
            ms,
            metrics,
            pareto: false,
            grid_relative_l2: None,
            grid_energy_ratio: None,
        }
    }

    #[test]
    fn pareto_front() {
        let mut r = vec![row(1.0, 0.9), row(2.0, 0.95), row(3.0, 0.5), row(0.5, 1.2), row(4.0, 0.5)];
        mark_pareto(&mut r);
        let front: Vec<bool> = r.iter().map(|r| r.pareto).collect();
        assert_eq!(front, vec![true, false, true, true, false]);
        assert_eq!(choose(&r, Choice::Fast).unwrap().ms, 0.5);
        assert_eq!(choose(&r, Choice::Accurate).unwrap().ms, 3.0);
        assert_eq!(choose(&r, Choice::Balanced).unwrap().ms, 3.0);
        assert_eq!(choose(&r, Choice::MaxError(0.92)).unwrap().ms, 1.0);
        assert!(choose(&r, Choice::MaxError(0.1)).is_none());
    }

    #[test]
    fn csv_round_trip() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut r = vec![row(1.0, 0.9), row(0.5, 1.2)];
        r[1].occlusion = false;
        r[1].cascades = 3;
        (r[0].directions, r[0].rotation, r[1].directions, r[1].probes) = (64, true, 128, true);
        r[1].bounces = Bounces::All;
        (r[0].grid_relative_l2, r[0].grid_energy_ratio) = (Some(0.123_456_789_012_345_6), Some(0.75));
        mark_pareto(&mut r);
        let p = dir.join("sweep.csv");
        let pt = PtRow { spp: 4, ms: 12.5, metrics: r[0].metrics };
        write_csv(&r, &[pt], &p).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with(&format!("{CSV_HEADER}\n")));
        assert!(CSV_HEADER
            .ends_with(",grid_relative_l2,grid_energy_ratio,cascades,directions,rotation,probes,blocks_off,bounces"));
        // The path tracer's grid-space fields and bounces, and those of a row without an
        // oracle, are empty; its share of blocks off is the one before last, as the LPV
        // rows'.
        assert!(text.lines().all(|l| l.split(',').count() == 22));
        assert!(text.lines().last().unwrap().ends_with(",,,,,,,0.225,"), "{text}");
        assert!(
            text.lines().nth(1).unwrap().ends_with(",1,64,on,off,0.225,1")
                && text.lines().nth(2).unwrap().ends_with(",3,128,off,on,0.3,all"),
            "{text}"
        );
        let back = read_csv(&p).unwrap();
        assert_eq!(
            back,
            r.iter()
                .map(|r| SweepRow {
                    metrics: Metrics { masked_pixels: 0, pixels: 0, blocks: 0, ..r.metrics },
                    ..r.clone()
                })
                .collect::<Vec<_>>()
        );
        assert_eq!(
            (back[0].ms, back[0].metrics.relative_l2, back[1].occlusion, back[1].pareto, back[1].metrics.blocks_off),
            (1.0, 0.9, false, true, 0.3)
        );
        let drop_last = |text: &str, k: usize| -> String {
            text.lines().map(|l| format!("{}\n", l.rsplitn(k + 1, ',').last().unwrap())).collect()
        };
        // The 21-column file before the bounces reads as one bounce.
        std::fs::write(&p, drop_last(&text, 1)).unwrap();
        let back21 = read_csv(&p).unwrap();
        assert_eq!(back21.iter().map(|r| r.bounces).collect::<Vec<_>>(), vec![Bounces::N(1); 2]);
        assert_eq!(back21[1].metrics.blocks_off, 0.3);
        // The 20-column file of 2026-12-24 (before blocks_off) reads as before, its share
        // of blocks off not measured (NaN).
        let old20 = drop_last(&text, 2);
        assert!(old20.starts_with(&format!("{}\n", CSV_HEADER.strip_suffix(",blocks_off,bounces").unwrap())));
        std::fs::write(&p, old20).unwrap();
        let back20 = read_csv(&p).unwrap();
        assert!(back20.iter().all(|r| r.metrics.blocks_off.is_nan()));
        let known = |rows: &[SweepRow]| {
            rows.iter()
                .map(|r| (r.ms, r.metrics.relative_l2, r.metrics.p99, r.probes, r.directions, r.grid_relative_l2))
                .collect::<Vec<_>>()
        };
        assert_eq!(known(&back20), known(&back));
        // The 19-column file of 2026-12-21 reads as the full march.
        std::fs::write(&p, drop_last(&text, 3)).unwrap();
        let back19 = read_csv(&p).unwrap();
        assert_eq!(back19.iter().map(|r| r.probes).collect::<Vec<_>>(), vec![false, false]);
        assert_eq!(back19.iter().map(|r| r.directions).collect::<Vec<_>>(), vec![64, 128]);
        assert!(back19.iter().all(|r| r.metrics.blocks_off.is_nan()));
        // The shorter headers of older sweeps are refused with a message naming them.
        std::fs::write(
            &p,
            "kind,formulation,grid,steps,rsm,occlusion,spp,ms,relative_l2,energy_ratio,p50,p90,p99,pareto\n",
        )
        .unwrap();
        let e = read_csv(&p).unwrap_err().to_string();
        assert!(e.contains("14 columns") && e.contains("run lpv sweep again"), "{e}");
        std::fs::write(&p, format!("{CSV_HEADER}\nlpv,crytek2009,8,1,64,on,,1,0.9,1,0,0,0,true,,,1,0,off,off,0,1\n"))
            .unwrap();
        assert!(read_csv(&p).unwrap_err().to_string().contains("removed"));
        std::fs::write(&p, "a,b\n").unwrap();
        assert!(matches!(read_csv(&p), Err(Error::Parse { line: 1, .. })));
        std::fs::write(&p, format!("{CSV_HEADER}\nlpv,corrected,8,1,64,on,,1,0.9,1,0,0,0,true\n")).unwrap();
        assert!(matches!(read_csv(&p), Err(Error::Parse { line: 2, .. })), "14 fields under the 22-column header");
        std::fs::write(&p, format!("{CSV_HEADER}\nlpv,gather,8,1,64,on,,1,0.9,1,0,0,0,true,,,1,0,off,off,0,0\n"))
            .unwrap();
        assert!(read_csv(&p).unwrap_err().to_string().contains("field 22"), "bounces 0 is refused");
    }

    #[test]
    fn oracle_is_cached_and_recomputed_when_rays_differ() {
        let tmp = tempfile::tempdir().unwrap();
        let scene =
            Scene::from_json(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/cornell_spot.json").as_ref()).unwrap();
        let (lo, hi) = scene.bounds();
        let spec = GridSpec::fit(lo, hi, 6).unwrap();
        let (a, ra) = cached_oracle(&scene, &[spec], (6, 8, Bounces::N(1)), tmp.path()).unwrap();
        assert!(!ra.cached && tmp.path().join("oracle_6/grid.exr").is_file());
        let (b, rb) = cached_oracle(&scene, &[spec], (6, 8, Bounces::N(1)), tmp.path()).unwrap();
        assert!(rb.cached && rb.noise_relative_l2 == ra.noise_relative_l2);
        assert_eq!((a.spec, &a.data), (b.spec, &b.data), "the cache is lossless");
        let (_, rc) = cached_oracle(&scene, &[spec], (6, 16, Bounces::N(1)), tmp.path()).unwrap();
        assert!(!rc.cached);
        // Another placement under the same name (e.g. another scene's bounds): recomputed.
        let moved = GridSpec::fit(lo, hi + glam::Vec3::X, 6).unwrap();
        assert!(!cached_oracle(&scene, &[moved], (6, 16, Bounces::N(1)), tmp.path()).unwrap().1.cached);
        // Cascades are cached under their own name and compared cascade by cascade.
        let mut scene = scene;
        scene.camera.as_mut().unwrap().position = glam::Vec3::new(0.0, 1.0, 0.5);
        let specs = lpv::cascade::specs_for(
            &Config { grid: GridPlacement::FitScene { cells: 6 }, cascades: 2, ..Config::default() },
            &scene,
        )
        .unwrap();
        let (c, rc) = cached_oracle(&scene, &specs, (6, 8, Bounces::N(1)), tmp.path()).unwrap();
        assert!(!rc.cached && rc.cascades == 2 && tmp.path().join("oracle_6_c2/grid_c1.exr").is_file());
        assert_eq!(c.cascades().len(), 2);
        assert!(cached_oracle(&scene, &specs, (6, 8, Bounces::N(1)), tmp.path()).unwrap().1.cached);
        // Bounces are cached under their own name and never mistaken for one bounce's.
        let (_, rb) = cached_oracle(&scene, &[spec], (6, 8, Bounces::N(2)), tmp.path()).unwrap();
        assert!(!rb.cached && tmp.path().join("oracle_6_b2/grid.exr").is_file());
        assert!(cached_oracle(&scene, &[spec], (6, 8, Bounces::N(2)), tmp.path()).unwrap().1.cached);
    }

    #[test]
    fn truth_is_the_most_bounces() {
        assert_eq!(truth(&[Bounces::N(1)]), Bounces::N(1));
        assert_eq!(truth(&[Bounces::N(3), Bounces::N(1)]), Bounces::N(3));
        assert_eq!(truth(&[Bounces::N(2), Bounces::All, Bounces::N(1)]), Bounces::All);
        assert_eq!((bounce_suffix(Bounces::N(1)), bounce_suffix(Bounces::All)), (String::new(), "_ball".into()));
    }
}
