//! `lpv grid` and the frame options it shares with `lpv render`.

use crate::DeviceArg;
use clap::ValueEnum;
use lpv::{output, Config, GridPlacement, Lpv, Result, Scene, ShGrid, Stats, Tuning};
use std::path::PathBuf;

/// The grid placement options: the preset, the grid size and the cascades. Part of
/// [`FrameArgs`], and all that `lpv oracle` takes (it must place its grid as `lpv grid`
/// does).
#[derive(clap::Args)]
pub(crate) struct PlacementArgs {
    /// Preset the other options start from: fast (grid 16, RSM 256, 32 directions),
    /// balanced (grid 32, RSM 512, 32 directions), accurate (grid 32, RSM 1024, 128
    /// directions); all gather with the probe hierarchy (steps 32 / 64 / 128 if
    /// propagating). With `lpv render --sweep`: chosen from that scene's measured front
    /// instead.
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
}

impl PlacementArgs {
    /// The preset `--quality` names, with `--grid` and `--cascades` applied.
    pub(crate) fn config(&self) -> Config {
        let p = Config::preset(match self.quality {
            QualityArg::Fast => lpv::Quality::Fast,
            QualityArg::Balanced => lpv::Quality::Balanced,
            QualityArg::Accurate => lpv::Quality::Accurate,
        });
        let cells = p.cells().expect("presets fit the grid to the scene");
        Config {
            grid: GridPlacement::FitScene { cells: self.cells.unwrap_or(cells) },
            cascades: self.cascades.unwrap_or(p.cascades),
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
    /// Propagation steps of the propagating transports [default: the preset's, 64].
    #[arg(long, value_name = "K")]
    pub(crate) steps: Option<u32>,
    /// The transport: gather (default: every cell gathers the light arriving along
    /// --directions rays), directional (propagation with the directional transport),
    /// corrected (propagation with the notes' transport).
    #[arg(long, value_enum, default_value = "gather")]
    pub(crate) formulation: FormulationArg,
    /// Directions per cell of the gather: with the probe hierarchy (one grid) the
    /// cells' own near them, 8, 32, 128 or 512 (the coarser probes 4× and 16× that)
    /// [default: the preset's, 32; accurate 128]; with the full march (cascades,
    /// --tuning probes=off) a multiple of 8 [default: 4 per cell of the longest axis].
    #[arg(long, value_name = "D")]
    pub(crate) directions: Option<u32>,
    /// SH bands of the grid: 2, or 3 (gather only: band 2 in grid.exr layers sh4..sh8, read
    /// by `lpv render`) [default: 3 with the gather's probe hierarchy on ≥ 24 cells; else
    /// 2].
    #[arg(long, value_name = "B")]
    pub(crate) bands: Option<u32>,
    /// Implementation [default: OpenCL, falling back to the CPU twin with a warning].
    #[arg(long, value_enum, value_name = "DEVICE")]
    pub(crate) device: Option<DeviceArg>,
    /// Reuse the previous frame's RSM, injection and grids where their inputs did not
    /// change (OpenCL; what `--repeat` of a static scene then times).
    #[arg(long)]
    pub(crate) reuse: bool,
    /// The animated mode: spread the gather's probe hierarchy over K frames, each frame
    /// computing the K-th part of the rays (1: every frame complete) [default: 1]. With
    /// `--repeat`, frames after the first time the animated frame.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub(crate) temporal: u32,
    /// Bounces of the light: 1 (the RSM's VPLs), N (each after the first re-emitted from
    /// every surface and gathered again), or all (the series to convergence: one more
    /// bounce and its geometric tail) [default: 1]. One grid, the gather or the directional
    /// propagation (each bounce propagated again); with --temporal
    /// K > 1 only all, each frame re-emitting the last frame's grid (a feedback gather
    /// spread over the frames).
    #[arg(long, value_name = "N|all", default_value = "1", value_parser = lpv::Bounces::parse)]
    pub(crate) bounces: lpv::Bounces,
    /// The lab's settings (lpv::Tuning; their defaults are the product's), as
    /// KEY=VALUE[,KEY=VALUE…]: occlusion=on|off, probes=on|off, levels=1..4 (0: automatic),
    /// rotate-directions=on|off, rsm-blend=on|off, occlusion-first-step=on|off,
    /// kernel-layout=scalar|lanes16|auto, injection=privatised|atomic|auto.
    #[arg(long, value_name = "KEY=VALUE,..", value_parser = parse_tuning)]
    pub(crate) tuning: Option<Tuning>,
}

/// The keys `--tuning` takes, with their values.
pub(crate) const TUNING_KEYS: &str = "occlusion=on|off, probes=on|off, levels=0..4, rotate-directions=on|off, \
     rsm-blend=on|off, \
     occlusion-first-step=on|off, kernel-layout=scalar|lanes16|auto, injection=privatised|atomic|auto";

/// Parses `--tuning`: comma-separated `KEY=VALUE` pairs over [`Tuning::default`].
pub(crate) fn parse_tuning(s: &str) -> std::result::Result<Tuning, String> {
    let mut t = Tuning::default();
    for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        let (k, v) = item.split_once('=').ok_or_else(|| format!("{item:?}: expected KEY=VALUE ({TUNING_KEYS})"))?;
        let on = || match v {
            "on" => Ok(true),
            "off" => Ok(false),
            _ => Err(format!("{k}={v}: must be on or off")),
        };
        match k {
            "occlusion" => t.occlusion = on()?,
            "probes" => t.probes = on()?,
            "levels" => t.levels = v.parse().map_err(|e| format!("levels={v}: {e}"))?,
            "rotate-directions" => t.rotate_directions = on()?,
            "rsm-blend" => t.rsm_blend = on()?,
            "occlusion-first-step" => t.occlusion_first_step = on()?,
            "kernel-layout" => {
                t.kernel_layout = match v {
                    "scalar" => lpv::KernelLayout::Scalar,
                    "lanes16" => lpv::KernelLayout::Lanes16,
                    "auto" => lpv::KernelLayout::Auto,
                    _ => return Err(format!("kernel-layout={v}: must be scalar, lanes16 or auto")),
                }
            }
            "injection" => {
                t.injection = match v {
                    "privatised" => lpv::Injection::Privatised,
                    "atomic" => lpv::Injection::Atomic,
                    "auto" => lpv::Injection::Auto,
                    _ => return Err(format!("injection={v}: must be privatised, atomic or auto")),
                }
            }
            _ => return Err(format!("unknown key {k:?}; the keys: {TUNING_KEYS}")),
        }
    }
    Ok(t)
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
    Gather,
    Directional,
    Corrected,
}

pub(crate) fn config(args: &GridArgs) -> (Config, Tuning) {
    make_config(&args.frame)
}

/// The configuration and the lab's settings the frame options give.
pub(crate) fn make_config(f: &FrameArgs) -> (Config, Tuning) {
    let p = f.placement.config();
    let config = Config {
        rsm_resolution: f.rsm_resolution.unwrap_or(p.rsm_resolution),
        steps: f.steps.unwrap_or(p.steps),
        transport: transport(f.formulation),
        directions: f.directions.unwrap_or(p.directions),
        bands: f.bands.unwrap_or(p.bands),
        device: crate::device(f.device),
        reuse: f.reuse,
        temporal: f.temporal,
        bounces: f.bounces,
        ..p
    };
    (config, f.tuning.unwrap_or_default())
}

pub(crate) fn transport(f: FormulationArg) -> lpv::Transport {
    match f {
        FormulationArg::Gather => lpv::Transport::Gather,
        FormulationArg::Directional => lpv::Transport::Directional,
        FormulationArg::Corrected => lpv::Transport::Corrected,
    }
}

pub(crate) fn run_grid(args: &GridArgs) -> Result<()> {
    let scene = Scene::from_json(&args.scene)?;
    if scene.report.degenerate_skipped > 0 {
        println!("skipped {} degenerate triangles", scene.report.degenerate_skipped);
    }
    let (c, t) = config(args);
    let mut lpv = Lpv::with_tuning(c, t)?;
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
    let b = &st.bounces;
    if b.from_previous_frame {
        println!("bounces re-emitted from the previous frame's grid: {}", rgb(b.flux[0]));
    }
    for (j, f) in b.flux.iter().enumerate().filter(|_| !b.from_previous_frame) {
        let how = if j as u32 >= b.gathered { " (sets the tail)" } else { "" };
        println!("bounce {} re-emitted: {}{how}", j + 2, rgb(*f));
    }
    if let Some(t) = b.tail {
        println!("bounce {}: the geometric tail ×[{:.4}, {:.4}, {:.4}]", b.gathered + 1, t[0], t[1], t[2]);
    }
    if b.surfels > 0 {
        println!(
            "surfels re-emitting: {} ({} sides outside the grid, {} facing enclosed cells{})",
            b.surfels,
            b.surfels_outside,
            b.surfels_enclosed,
            if b.feedback_outside > 0 {
                format!(", {} outside the feedback grid", b.feedback_outside)
            } else {
                String::new()
            }
        );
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
        assert_eq!(config(&parse(&["lpv", "grid", "s.json", "--out", "o"])), (Config::default(), Tuning::default()));
        let (c, _) =
            config(&parse(&["lpv", "grid", "s.json", "--out", "o", "--grid", "16", "--rsm", "64", "--steps", "3"]));
        assert_eq!((c.grid, c.rsm_resolution, c.steps), (GridPlacement::FitScene { cells: 16 }, 64, 3));
        let (c, t) = config(&parse(&[
            "lpv",
            "grid",
            "s.json",
            "--out",
            "o",
            "--tuning",
            "occlusion=off,levels=2",
            "--device",
            "cpu",
        ]));
        assert_eq!((c.device, t.occlusion, t.levels), (Device::Cpu, false, 2));
        assert_eq!(config(&parse(&["lpv", "grid", "s", "--out", "o", "--device", "opencl"])).0.device, Device::OpenCl);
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
