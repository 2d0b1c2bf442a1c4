//! `lpv grid` and the frame options it shares with `lpv render`.

use crate::DeviceArg;
use clap::ValueEnum;
use lpv::{output, Config, GridPlacement, Lpv, Result, Scene, ShGrid, Stats};
use std::path::PathBuf;

/// The grid placement options: the preset and the grid size. Part of [`FrameArgs`], and
/// all that `lpv oracle` takes (it must place its grid as `lpv grid` does).
#[derive(clap::Args)]
pub(crate) struct PlacementArgs {
    /// Preset the other options start from: fast (grid 16, RSM 256, 2 gather levels),
    /// balanced (grid 32, RSM 512, 3 levels), accurate (grid 32, RSM 1024, 3 levels, 256
    /// directions); all gather (steps 32 / 64 / 128 if propagating). With `lpv render
    /// --sweep`: chosen from that scene's measured front instead.
    #[arg(long, value_enum, default_value = "balanced")]
    pub(crate) quality: QualityArg,
    /// Grid cells along the scene's longest axis (one padding cell each side)
    /// [default: the preset's, 32].
    #[arg(long = "grid", value_name = "N")]
    pub(crate) cells: Option<u32>,
    /// Cascades: 1 = the single fitted grid; K > 1 = K nested N³ grids around the scene
    /// camera, cell size doubling outward, the outermost the fitted grid (gather only).
    #[arg(long, value_name = "K")]
    pub(crate) cascades: Option<u32>,
    /// How far ahead of the camera (fraction of each cascade's extent, along the view
    /// direction) the inner cascades are centred, in [-1, 1] (negative: behind the camera)
    /// [default: 0.5].
    #[arg(long, value_name = "F", allow_hyphen_values = true)]
    pub(crate) cascade_push: Option<f32>,
}

impl PlacementArgs {
    /// The preset `--quality` names, with `--grid` applied.
    pub(crate) fn config(&self) -> Config {
        let p = Config::preset(match self.quality {
            QualityArg::Fast => lpv::Quality::Fast,
            QualityArg::Balanced => lpv::Quality::Balanced,
            QualityArg::Accurate => lpv::Quality::Accurate,
        });
        let cells = match p.grid {
            GridPlacement::FitScene { cells } => cells,
            _ => unreachable!("presets fit the grid to the scene"),
        };
        Config {
            grid: GridPlacement::FitScene { cells: self.cells.unwrap_or(cells) },
            cascades: self.cascades.unwrap_or(p.cascades),
            cascade_push: self.cascade_push.unwrap_or(p.cascade_push),
            ..p
        }
    }
}

/// The frame options `lpv grid` and `lpv render` share. Unset options come from the
/// quality preset (`--quality`, default balanced: grid 32, RSM 512, the gather).
#[derive(clap::Args)]
pub(crate) struct FrameArgs {
    #[command(flatten)]
    pub(crate) placement: PlacementArgs,
    /// RSM resolution per light face, texels per side [default: the preset's, 512].
    #[arg(long = "rsm", value_name = "R")]
    pub(crate) rsm_resolution: Option<u32>,
    /// Propagation steps of the propagating formulations [default: the preset's, 64].
    #[arg(long, value_name = "K")]
    pub(crate) steps: Option<u32>,
    /// Disable occlusion (the gather's rays and propagation see through geometry).
    #[arg(long)]
    pub(crate) no_occlusion: bool,
    /// Radiometric chain and transport: gather (default: every cell gathers the light
    /// arriving along --directions rays), directional (propagation with the directional
    /// transport), corrected (the notes' transport), crytek2009 (uncorrected, for
    /// comparison).
    #[arg(long, value_enum, default_value = "gather")]
    pub(crate) formulation: FormulationArg,
    /// Directions per cell of the gather transport [default: the preset's, 128].
    #[arg(long, value_name = "D")]
    pub(crate) directions: Option<u32>,
    /// Gather directions of each cascade, finest first, comma-separated (0 = automatic:
    /// --directions for every cascade, 4× that for the outermost with the cascade merge)
    /// [default: automatic].
    #[arg(long, value_name = "D0,D1,..", value_parser = cascade_directions)]
    pub(crate) cascade_directions: Option<[u32; 4]>,
    /// Merged far field between cascades: each cascade's rays stop at twice the gather's
    /// switch distance and read the next coarser cascade's far field along their direction
    /// (so the outermost cascade's extra directions reach the finer ones) instead of
    /// marching on to the scene's edge [default: on].
    #[arg(long, value_enum, value_name = "on|off")]
    pub(crate) cascade_merge: Option<OnOff>,
    /// Planes in the finest cascade's footprint: where its records are downsampled into the
    /// next cascade, a coarser cell keeps its own plane where the finer cells' planes agree
    /// with it (off: a volume, as in the rest of the pyramid) [default: on].
    #[arg(long, value_enum, value_name = "on|off")]
    pub(crate) cascade_planes: Option<OnOff>,
    /// Rotate the gather's direction table per 16 cells of a row (a fixed random rotation
    /// each), so neighbouring cells sample different directions and the read averages their
    /// sampling error: at 32–64 directions about the image of twice as many, at no
    /// measurable cost. The plain march with 2 bands only (refused with merged cascades and
    /// with --bands 3) [default: off].
    #[arg(long, value_enum, value_name = "on|off")]
    pub(crate) rotate_directions: Option<OnOff>,
    /// Levels of the gather's cell pyramid (1 = the grid alone) [default: the preset's].
    #[arg(long, value_name = "L")]
    pub(crate) levels: Option<u32>,
    /// SH bands of the grid: 2, or 3 (gather only: band 2 in grid.exr layers sh4..sh8, read
    /// by `lpv render`) [default: 2].
    #[arg(long, value_name = "B", default_value_t = 2)]
    pub(crate) bands: u32,
    /// Implementation [default: OpenCL, falling back to the CPU twin with a warning].
    #[arg(long, value_enum, value_name = "DEVICE")]
    pub(crate) device: Option<DeviceArg>,
    /// Reuse the previous frame's RSM, injection and grids where their inputs did not
    /// change (OpenCL; what `--repeat` of a static scene then times).
    #[arg(long)]
    pub(crate) reuse: bool,
    /// Lattice blend of the RSM views (a spot's view direction and position, a directional
    /// light's direction and a point light's cube-face origins snap to lattices in the
    /// light's space, rendered from up to 4 nodes with weights summing to 1: slowly moving
    /// lights change slowly) [default: on].
    #[arg(long, value_enum, value_name = "on|off")]
    pub(crate) rsm_blend: Option<OnOff>,
    /// Work-item layout of the gather's march and the RSM binning: scalar (one cell or
    /// triangle per work-item, for GPUs), lanes16 (16 per work-item in float16 lanes, for CPU
    /// devices) or auto (by device type); the grid is the same bit for bit [default: auto].
    #[arg(long, value_enum, value_name = "LAYOUT")]
    pub(crate) kernel_layout: Option<KernelLayoutArg>,
}

/// Parses `--cascade-directions`: up to [`lpv::cascade::MAX_CASCADES`] comma-separated
/// counts, finest cascade first (the rest 0, automatic); `Config::validate` checks them.
fn cascade_directions(s: &str) -> std::result::Result<[u32; 4], String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() > lpv::cascade::MAX_CASCADES as usize {
        return Err(format!("{} counts: at most one per cascade, {}", v.len(), lpv::cascade::MAX_CASCADES));
    }
    let mut d = [0u32; 4];
    for (k, x) in v.iter().enumerate() {
        d[k] = x.parse().map_err(|e| format!("entry {} ({x:?}): {e}", k + 1))?;
    }
    Ok(d)
}

/// `--kernel-layout` values ([`lpv::KernelLayout`]).
#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub(crate) enum KernelLayoutArg {
    Scalar,
    Lanes16,
    Auto,
}

/// A switch given as `on` or `off`.
#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub(crate) enum OnOff {
    On,
    Off,
}

#[derive(clap::Args)]
pub(crate) struct GridArgs {
    /// Scene JSON (mesh path relative to it, lights, optional camera).
    #[arg(value_name = "SCENE.json")]
    pub(crate) scene: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) frame: FrameArgs,
    /// Warm runs after the first frame; reports (and writes) their median timings.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub(crate) repeat: u32,
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum QualityArg {
    Fast,
    Balanced,
    Accurate,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub(crate) enum FormulationArg {
    Directional,
    Corrected,
    Crytek2009,
    Gather,
}

pub(crate) fn config(args: &GridArgs) -> Config {
    make_config(&args.frame)
}

pub(crate) fn make_config(f: &FrameArgs) -> Config {
    let p = f.placement.config();
    Config {
        rsm_resolution: f.rsm_resolution.unwrap_or(p.rsm_resolution),
        steps: f.steps.unwrap_or(p.steps),
        occlusion: !f.no_occlusion,
        formulation: formulation(f.formulation),
        gather_directions: f.directions.unwrap_or(p.gather_directions),
        gather_levels: f.levels.unwrap_or(p.gather_levels),
        cascade_merge: f.cascade_merge.map_or(p.cascade_merge, |m| m == OnOff::On),
        cascade_planes: f.cascade_planes.map_or(p.cascade_planes, |m| m == OnOff::On),
        gather_rotation: f.rotate_directions.map_or(p.gather_rotation, |m| m == OnOff::On),
        cascade_directions: f.cascade_directions.unwrap_or(p.cascade_directions),
        bands: f.bands,
        device: crate::device(f.device),
        reuse: f.reuse,
        rsm_blend: f.rsm_blend.map_or(p.rsm_blend, |b| b == OnOff::On),
        kernel_layout: match f.kernel_layout {
            None => p.kernel_layout,
            Some(KernelLayoutArg::Scalar) => lpv::KernelLayout::Scalar,
            Some(KernelLayoutArg::Lanes16) => lpv::KernelLayout::Lanes16,
            Some(KernelLayoutArg::Auto) => lpv::KernelLayout::Auto,
        },
        ..p
    }
}

pub(crate) fn formulation(f: FormulationArg) -> lpv::Formulation {
    match f {
        FormulationArg::Directional => lpv::Formulation::Directional,
        FormulationArg::Corrected => lpv::Formulation::Corrected,
        FormulationArg::Crytek2009 => lpv::Formulation::Crytek2009,
        FormulationArg::Gather => lpv::Formulation::Gather,
    }
}

pub(crate) fn run_grid(args: &GridArgs) -> Result<()> {
    let scene = Scene::from_json(&args.scene)?;
    if scene.report.degenerate_skipped > 0 {
        println!("skipped {} degenerate triangles", scene.report.degenerate_skipped);
    }
    let mut lpv = Lpv::new(config(args))?;
    println!("device: {}", lpv.device_name());
    let mut grid = lpv.compute(&scene)?;
    let cold = grid.stats.clone();
    if args.repeat > 0 {
        let mut warm = Vec::with_capacity(args.repeat as usize);
        for _ in 0..args.repeat {
            grid = lpv.compute(&scene)?;
            warm.push(grid.stats.clone());
        }
        let (stages, total) = median_timings(&warm);
        grid.stats.timings_ms = stages;
        grid.stats.total_ms = total;
    }
    print_summary(&grid, &cold, args.repeat);
    output::write_grid(&grid, &args.out)?;
    let (exr, json) = output::output_paths(&args.out);
    println!("wrote {} and {}", exr.display(), json.display());
    Ok(())
}

/// Median of `v` (mean of the two middle values for an even count); `None` when empty.
pub(crate) fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// Median per-stage milliseconds (stages in the order they first appear) and median total.
pub(crate) fn median_timings(runs: &[Stats]) -> (Vec<(String, f64)>, f64) {
    let mut names: Vec<&str> = Vec::new();
    for (name, _) in runs.iter().flat_map(|s| &s.timings_ms) {
        if !names.contains(&name.as_str()) {
            names.push(name);
        }
    }
    let stages = names
        .iter()
        .filter_map(|&name| {
            let ms = runs.iter().flat_map(|s| &s.timings_ms).filter(|(n, _)| n == name).map(|(_, ms)| *ms);
            median(ms.collect()).map(|m| (name.to_string(), m))
        })
        .collect();
    let total = median(runs.iter().map(|s| s.total_ms).collect()).unwrap_or(0.0);
    (stages, total)
}

pub(crate) fn rgb(v: [f64; 3]) -> String {
    format!("[{:.6e}, {:.6e}, {:.6e}] W", v[0], v[1], v[2])
}

pub(crate) fn print_summary(grid: &ShGrid, cold: &Stats, repeat: u32) {
    let (s, st) = (&grid.spec, &grid.stats);
    println!("grid: {}×{}×{} cells of {} (origin {})", s.dims[0], s.dims[1], s.dims[2], s.cell_size, s.origin);
    if !grid.coarser.is_empty() {
        for (k, c) in grid.cascades().iter().enumerate() {
            let (d, cs) = (c.spec.dims, &c.stats);
            println!(
                "  cascade {k}: {}×{}×{} cells of {} (origin {}), {} gather directions, {} VPLs outside it",
                d[0], d[1], d[2], c.spec.cell_size, c.spec.origin, cs.gather_directions, cs.vpls_outside
            );
        }
    }
    println!("VPLs: {} ({} outside the grid)", st.vpl_count, st.vpls_outside);
    println!("RSM flux:      {}", rgb(st.rsm_flux));
    println!("injected flux: {}", rgb(st.injected_flux));
    if let Some(last) = st.flux_per_step.last() {
        println!("flux after {} steps: {}", st.flux_per_step.len(), rgb(*last));
    }
    print_timings(cold, (repeat > 0).then_some((st, repeat)));
}

pub(crate) fn print_timings(cold: &Stats, warm: Option<(&Stats, u32)>) {
    let width = cold.timings_ms.iter().map(|(n, _)| n.len()).max().unwrap_or(0).max(5);
    match warm {
        None => println!("{:<width$}  {:>10}", "stage", "ms"),
        Some((_, n)) => println!("{:<width$}  {:>10}  {:>14}", "stage", "first ms", format!("median of {n}")),
    }
    let mut rows: Vec<(&str, f64)> = cold.timings_ms.iter().map(|(n, ms)| (n.as_str(), *ms)).collect();
    rows.push(("total", cold.total_ms));
    for (name, ms) in rows {
        match warm {
            None => println!("{name:<width$}  {ms:>10.3}"),
            Some((w, _)) => {
                let m = if name == "total" {
                    Some(w.total_ms)
                } else {
                    w.timings_ms.iter().find(|(n, _)| n == name).map(|(_, ms)| *ms)
                };
                let m = m.map_or("-".to_string(), |m| format!("{m:.3}"));
                println!("{name:<width$}  {ms:>10.3}  {m:>14}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cli, Command};
    use clap::Parser;
    use lpv::Device;

    fn parse(args: &[&str]) -> GridArgs {
        match Cli::try_parse_from(args).unwrap().command {
            Command::Grid(a) => a,
            _ => panic!("not a grid command: {args:?}"),
        }
    }

    #[test]
    fn defaults_and_flags_map_to_config() {
        let c = config(&parse(&["lpv", "grid", "s.json", "--out", "o"]));
        assert_eq!(c, Config::default());
        let c = config(&parse(&["lpv", "grid", "s.json", "--out", "o", "--grid", "16", "--rsm", "64", "--steps", "3"]));
        assert_eq!((c.grid, c.rsm_resolution, c.steps), (GridPlacement::FitScene { cells: 16 }, 64, 3));
        let c = config(&parse(&["lpv", "grid", "s.json", "--out", "o", "--no-occlusion", "--device", "cpu"]));
        assert_eq!((c.device, c.occlusion), (Device::Cpu, false));
        assert_eq!(config(&parse(&["lpv", "grid", "s", "--out", "o", "--device", "opencl"])).device, Device::OpenCl);
        assert!(Cli::try_parse_from(["lpv", "grid", "s", "--out", "o", "--device", "gpu"]).is_err());
    }

    #[test]
    fn median_timings_per_stage() {
        let run = |t: &[(&str, f64)], total| Stats {
            timings_ms: t.iter().map(|(n, ms)| (n.to_string(), *ms)).collect(),
            total_ms: total,
            ..Stats::default()
        };
        let runs = [run(&[("rsm", 3.0), ("inject", 1.0)], 9.0), run(&[("rsm", 1.0), ("inject", 2.0)], 5.0)];
        let (stages, total) = median_timings(&runs);
        assert_eq!(stages, vec![("rsm".to_string(), 2.0), ("inject".to_string(), 1.5)]);
        assert_eq!(total, 7.0);
        let runs = [run(&[("a", 5.0)], 1.0), run(&[("a", 1.0), ("b", 4.0)], 3.0), run(&[("a", 2.0)], 2.0)];
        let (stages, total) = median_timings(&runs);
        assert_eq!(stages, vec![("a".to_string(), 2.0), ("b".to_string(), 4.0)]);
        assert_eq!(total, 2.0);
    }
}
