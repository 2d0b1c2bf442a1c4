//! Speed against accuracy (`lpv sweep`): every configuration of a grid × steps × RSM ×
//! occlusion sweep is timed and its camera image compared with the path-traced reference.
//!
//! - **Reference**: computed once at `ref_spp` and cached in `DIR/reference/`
//!   (`reference.exr` + `reference.json`); reused when that JSON has the same `spp`,
//!   `seed`, `width` and `height`. Delete the folder to recompute (e.g. for another scene).
//! - **Time** of a configuration: the median `total_ms` of `repeats` (≥ 5) warm frames
//!   ([`crate::Lpv::compute`], after one cold frame), on the device of `device`. The camera
//!   G-buffer (the same for every configuration) and the shading are not included; they are
//!   timed once and printed.
//! - **Error**: [`crate::eval::compare::compare`] of the shaded image ([`crate::eval::render::shade`],
//!   half-cell offset) against the reference.
//! - **Path tracer curve**: the reference renderer at each of `pt_spp` (another seed), its
//!   wall-clock time against its relative L2 to the cached reference.
//! - **Pareto front**: the LPV configurations no other is both faster than and at most as
//!   wrong as (sorted by time, each with a lower relative L2 than every faster one).
//!
//! All three formulations are swept by default: the directional transport (the default of
//! [`Config`]), the notes' corrected chain, and the uncorrected Crytek-2009 one
//! ([`Formulation::Crytek2009`], for comparison only); the presets choose among the
//! corrected ones (directional and corrected) only.
//!
//! Writes `DIR/sweep.csv` and, when a TrueType font is found (`LPV_FONT`, else DejaVu Sans /
//! Liberation Sans in the usual system folders), `DIR/pareto.svg` and `DIR/pareto.png`:
//! time in ms (log x) against relative L2, occlusion on/off in two colours, the front as a
//! line, the path tracer's curve on the same axes.

use crate::eval::compare::{compare_pixels, Metrics};
use crate::config::{Config, Device, Formulation, GridPlacement};
use crate::error::{Error, Result};
use crate::eval::reference::{render_reference, write_reference};
use crate::eval::render::{gbuffer, shade, DEFAULT_OFFSET_CELLS};
use crate::scene::Scene;
use crate::Lpv;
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
    /// Occlusion settings.
    pub occlusion: Vec<bool>,
    /// Formulations.
    pub formulations: Vec<Formulation>,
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
}

impl Default for SweepSpec {
    /// The sweep of issue 3: grids 8–64, steps 1–64, RSM 64–1024, occlusion on/off.
    fn default() -> Self {
        SweepSpec {
            grids: vec![8, 16, 32, 64],
            steps: vec![1, 2, 4, 8, 16, 32, 64],
            rsms: vec![64, 128, 256, 512, 1024],
            occlusion: vec![true, false],
            formulations: vec![Formulation::Directional, Formulation::Corrected, Formulation::Crytek2009],
            repeats: 5,
            ref_spp: 4096,
            seed: crate::eval::reference::DEFAULT_SEED,
            pt_spp: vec![1, 4, 16, 64, 256],
            device: Device::Auto,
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
    /// Formulation.
    pub formulation: Formulation,
    /// Median warm frame time, ms.
    pub ms: f64,
    /// Error against the reference.
    pub metrics: Metrics,
    /// On the Pareto front.
    pub pareto: bool,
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
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_owned(), source }
}

/// Loads the cached reference of `dir/reference` if it matches, else renders and caches it.
fn cached_reference(scene: &Scene, spp: u32, seed: u64, dir: &Path) -> Result<Vec<[f32; 3]>> {
    let rdir = dir.join("reference");
    let cam = scene.camera.ok_or_else(|| Error::Config("the scene has no camera to sweep".into()))?;
    if let Ok(text) = std::fs::read_to_string(rdir.join(crate::eval::reference::JSON_FILE)) {
        if let Ok(j) = serde_json::from_str::<serde_json::Value>(&text) {
            let same = j["spp"] == spp && j["seed"] == seed && j["width"] == cam.width && j["height"] == cam.height;
            if same {
                let img = crate::eval::image::read_rgb_exr(&rdir.join(crate::eval::reference::EXR_FILE))?;
                if (img.width, img.height) == (cam.width, cam.height) {
                    return Ok(img.rgb);
                }
            }
        }
    }
    let r = render_reference(scene, spp, seed)?;
    write_reference(&r, seed, &rdir)?;
    Ok(r.rgb)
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
    order.sort_by(|&a, &b| rows[a].ms.total_cmp(&rows[b].ms).then(rows[a].metrics.relative_l2.total_cmp(&rows[b].metrics.relative_l2)));
    let mut best = f64::INFINITY;
    for i in order {
        rows[i].pareto = rows[i].metrics.relative_l2 < best;
        best = best.min(rows[i].metrics.relative_l2);
    }
}

/// Runs the sweep of `spec` on `scene`, writing into `dir` (module docs). `progress` shows an
/// indicatif bar on stderr.
pub fn run_sweep(scene: &Scene, spec: &SweepSpec, dir: &Path, progress: bool) -> Result<SweepResult> {
    if spec.repeats < 5 {
        return Err(Error::Config(format!("repeats {}: at least 5 warm frames are timed", spec.repeats)));
    }
    if [spec.grids.len(), spec.steps.len(), spec.rsms.len(), spec.occlusion.len(), spec.formulations.len()].contains(&0) {
        return Err(Error::Config("every swept list needs at least one value".into()));
    }
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let reference = cached_reference(scene, spec.ref_spp, spec.seed, dir)?;
    let configs: Vec<Config> = spec
        .grids
        .iter()
        .flat_map(|&g| {
            spec.steps.iter().flat_map(move |&k| {
                spec.rsms.iter().flat_map(move |&r| {
                    spec.occlusion.iter().flat_map(move |&o| {
                        spec.formulations.iter().map(move |&f| Config {
                            grid: GridPlacement::FitScene { cells: g },
                            rsm_resolution: r,
                            steps: k,
                            occlusion: o,
                            formulation: f,
                            device: spec.device,
                            ..Config::default()
                        })
                    })
                })
            })
        })
        .collect();
    for c in &configs {
        c.validate()?;
    }
    let bar = if progress {
        indicatif::ProgressBar::new((configs.len() + spec.pt_spp.len()) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} configurations, {elapsed} elapsed, ETA {eta} {msg}")
            .expect("progress template"),
    );
    // One Lpv per configuration (each owns its OpenCL pipeline); the G-buffer once.
    let mut rows = Vec::with_capacity(configs.len());
    let mut device = String::new();
    let mut gb = None;
    let mut gbuffer_ms = 0.0;
    for c in configs {
        let GridPlacement::FitScene { cells } = c.grid else { unreachable!("sweep grids are fitted") };
        bar.set_message(format!("grid {cells} steps {} rsm {} occl {}", c.steps, c.rsm_resolution, c.occlusion));
        let mut lpv = Lpv::new(c)?;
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
        let img = shade(gb.as_ref().expect("set above"), &grid, DEFAULT_OFFSET_CELLS);
        let metrics = compare_pixels(&img, &reference)?;
        rows.push(SweepRow {
            grid: cells,
            steps: c.steps,
            rsm: c.rsm_resolution,
            occlusion: c.occlusion,
            formulation: c.formulation,
            ms: median(ms),
            metrics,
            pareto: false,
        });
        bar.inc(1);
    }
    mark_pareto(&mut rows);
    let mut pt = Vec::new();
    for &spp in &spec.pt_spp {
        bar.set_message(format!("path tracer {spp} spp"));
        let r = render_reference(scene, spp, spec.seed ^ 0xA5A5_0000)?;
        pt.push(PtRow { spp, ms: r.seconds * 1e3, metrics: compare_pixels(&r.rgb, &reference)? });
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_csv(&rows, &pt, &dir.join(CSV_FILE))?;
    let charts = match load_font() {
        Some(font) => {
            plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, font)
                .map_err(|_| Error::Config("the chart font is not a usable TrueType font".into()))?;
            let title = format!("{} configurations on {device}", rows.len());
            chart(plotters::backend::SVGBackend::new(&dir.join(SVG_FILE), (960, 640)), &rows, &pt, &title)
                .map_err(|e| Error::Config(format!("{}: chart: {e}", dir.join(SVG_FILE).display())))?;
            chart(plotters::backend::BitMapBackend::new(&dir.join(PNG_FILE), (960, 640)), &rows, &pt, &title)
                .map_err(|e| Error::Config(format!("{}: chart: {e}", dir.join(PNG_FILE).display())))?;
            true
        }
        None => {
            eprintln!("warning: no TrueType font found (set LPV_FONT=path.ttf); sweep.csv written, charts skipped");
            false
        }
    };
    Ok(SweepResult { rows, pt, device, gbuffer_ms, charts })
}

/// CSV file name.
pub const CSV_FILE: &str = "sweep.csv";
/// SVG chart file name.
pub const SVG_FILE: &str = "pareto.svg";
/// PNG chart file name.
pub const PNG_FILE: &str = "pareto.png";

/// Header of `sweep.csv`: one row per LPV configuration (`kind = lpv`) and per path-tracer
/// point (`kind = path_tracer`); `ms` is the median warm frame (LPV) or wall-clock (path
/// tracer) time; empty fields do not apply.
pub const CSV_HEADER: &str =
    "kind,formulation,grid,steps,rsm,occlusion,spp,ms,relative_l2,energy_ratio,p50,p90,p99,pareto";

fn write_csv(rows: &[SweepRow], pt: &[PtRow], path: &Path) -> Result<()> {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    let m = |m: &Metrics| format!("{},{},{},{},{}", m.relative_l2, m.energy_ratio, m.p50, m.p90, m.p99);
    for r in rows {
        s += &format!(
            "lpv,{},{},{},{},{},,{},{},{}\n",
            r.formulation.name(),
            r.grid,
            r.steps,
            r.rsm,
            if r.occlusion { "on" } else { "off" },
            r.ms,
            m(&r.metrics),
            r.pareto
        );
    }
    for p in pt {
        s += &format!("path_tracer,,,,,,{},{},{},\n", p.spp, p.ms, m(&p.metrics));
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

fn chart<DB: plotters::prelude::DrawingBackend>(
    backend: DB,
    rows: &[SweepRow],
    pt: &[PtRow],
    title: &str,
) -> std::result::Result<(), String>
where
    DB::ErrorType: 'static,
{
    use plotters::prelude::*;
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let all_ms: Vec<f64> = rows.iter().map(|r| r.ms).chain(pt.iter().map(|p| p.ms)).filter(|m| *m > 0.0).collect();
    let all_err: Vec<f64> = rows.iter().map(|r| r.metrics.relative_l2).chain(pt.iter().map(|p| p.metrics.relative_l2)).collect();
    let xmin = all_ms.iter().cloned().fold(f64::INFINITY, f64::min).max(1e-3) * 0.7;
    let xmax = all_ms.iter().cloned().fold(0.0, f64::max).max(xmin * 2.0) * 1.4;
    let ymax = all_err.iter().cloned().fold(0.0, f64::max).max(0.1) * 1.05;
    let mut c = ChartBuilder::on(&root)
        .caption(format!("time vs relative L2 — {title}"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d((xmin..xmax).log_scale(), 0.0..ymax)
        .map_err(e)?;
    c.configure_mesh().x_desc("time per frame, ms (log)").y_desc("relative L2 vs reference").draw().map_err(e)?;
    let on = RGBColor(40, 90, 200);
    let off = RGBColor(230, 140, 30);
    let series = [
        (Formulation::Directional, true, on, "LPV directional (default), occlusion on"),
        (Formulation::Directional, false, off, "LPV directional (default), occlusion off"),
        (Formulation::Corrected, true, on, "LPV corrected (notes' transport), occlusion on"),
        (Formulation::Corrected, false, off, "LPV corrected (notes' transport), occlusion off"),
        (Formulation::Crytek2009, true, on, "LPV Crytek 2009 (uncorrected), occlusion on"),
        (Formulation::Crytek2009, false, off, "LPV Crytek 2009 (uncorrected), occlusion off"),
    ];
    for (form, occl, colour, label) in series {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.occlusion == occl && r.formulation == form)
            .map(|r| (r.ms, r.metrics.relative_l2))
            .collect();
        if pts.is_empty() {
            continue;
        }
        // Directional: filled circles; corrected: open circles; uncorrected: crosses.
        if form == Formulation::Directional {
            c.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
        } else if form == Formulation::Corrected {
            c.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.stroke_width(1))))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.stroke_width(1)));
        } else {
            c.draw_series(pts.iter().map(|&p| Cross::new(p, 4, colour.stroke_width(1))))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| Cross::new((x + 10, y), 4, colour.stroke_width(1)));
        }
    }
    let mut front: Vec<(f64, f64)> = rows.iter().filter(|r| r.pareto).map(|r| (r.ms, r.metrics.relative_l2)).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    c.draw_series(LineSeries::new(front, BLACK.stroke_width(2)))
        .map_err(e)?
        .label("Pareto front (LPV)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    let red = RGBColor(200, 30, 30);
    let curve: Vec<(f64, f64)> = pt.iter().map(|p| (p.ms, p.metrics.relative_l2)).collect();
    c.draw_series(LineSeries::new(curve.clone(), red.stroke_width(2)))
        .map_err(e)?
        .label("path tracer (spp sweep)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
    c.draw_series(curve.iter().map(|&p| TriangleMarker::new(p, 5, red.filled()))).map_err(e)?;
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

/// Reads the LPV rows of a `sweep.csv` written by [`run_sweep`].
pub fn read_csv(path: &Path) -> Result<Vec<SweepRow>> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let bad = |line: usize, msg: &str| Error::Parse { path: path.to_owned(), line, msg: msg.to_string() };
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h == CSV_HEADER => {}
        _ => return Err(bad(1, "not a sweep.csv: the header differs")),
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 14 {
            return Err(bad(i + 1, "expected 14 fields"));
        }
        if f[0] != "lpv" {
            continue;
        }
        let formulation = match f[1] {
            "directional" => Formulation::Directional,
            "corrected" => Formulation::Corrected,
            "crytek2009" => Formulation::Crytek2009,
            _ => return Err(bad(i + 1, "field 2: formulation must be directional, corrected or crytek2009")),
        };
        let num = |k: usize| f[k].parse::<f64>().map_err(|_| bad(i + 1, &format!("field {} is not a number", k + 1)));
        let metrics = Metrics {
            relative_l2: num(8)?,
            energy_ratio: num(9)?,
            p50: num(10)?,
            p90: num(11)?,
            p99: num(12)?,
            masked_pixels: 0,
            pixels: 0,
        };
        rows.push(SweepRow {
            grid: num(2)? as u32,
            steps: num(3)? as u32,
            rsm: num(4)? as u32,
            occlusion: f[5] == "on",
            formulation,
            ms: num(7)?,
            metrics,
            pareto: f[13] == "true",
        });
    }
    Ok(rows)
}

/// Picks a configuration from measured rows (see [`Choice`]); `None` when no row qualifies.
/// The cost of choosing is the sweep that measured the rows (minutes per scene; see the
/// README), choosing itself is a scan.
pub fn choose(rows: &[SweepRow], how: Choice) -> Option<&SweepRow> {
    // The uncorrected formulation is measured for comparison, never chosen.
    let rows: Vec<&SweepRow> = rows.iter().filter(|r| r.formulation != Formulation::Crytek2009).collect();
    let rows = rows.into_iter();
    let fastest = |limit: f64| {
        rows.clone().filter(|r| r.metrics.relative_l2 <= limit).min_by(|a, b| a.ms.total_cmp(&b.ms))
    };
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
        let metrics =
            Metrics { relative_l2: err, energy_ratio: 1.0, p50: 0.0, p90: 0.0, p99: 0.0, masked_pixels: 1, pixels: 1 };
        SweepRow { grid: 8, steps: 1, rsm: 64, occlusion: true, formulation: Formulation::Corrected, ms, metrics, pareto: false }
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
        mark_pareto(&mut r);
        let p = dir.join("sweep.csv");
        write_csv(&r, &[], &p).unwrap();
        let back = read_csv(&p).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!((back[0].ms, back[0].metrics.relative_l2, back[1].occlusion, back[1].pareto), (1.0, 0.9, false, true));
        std::fs::write(&p, "a,b\n").unwrap();
        assert!(matches!(read_csv(&p), Err(Error::Parse { line: 1, .. })));
    }
}
