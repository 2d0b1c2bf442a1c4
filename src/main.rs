//! `lpv` command line: computes a Light Propagation Volume for a scene and writes
//! `grid.exr` + `grid.json`.

use clap::{Parser, Subcommand, ValueEnum};
use lpv::{output, Config, Device, GridPlacement, Lpv, Result, Scene, ShGrid, Stats};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "lpv", version, about = "Light Propagation Volumes on OpenCL (with a CPU twin)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Computes one frame for a scene and writes DIR/grid.exr and DIR/grid.json.
    ///
    /// With --repeat N the frame is computed N more times after the first (cold) one; the
    /// printed table and grid.json's `timings_ms` then hold the median per-stage and total
    /// milliseconds of those N warm runs, and the grid written is the last one computed.
    Grid(GridArgs),
    /// Benchmarks every stage on OpenCL and on the CPU twin: ms, achieved GB/s and GFLOP/s
    /// against this machine's peak measured in the same run, and how the cost scales.
    Bench(BenchArgs),
    /// Measures where LPV fails (flux gain per step, 1000-step divergence, light leaking
    /// through a thin wall with mitigations, determinism); writes DIR/stability.json and
    /// prints a table.
    Stability(StabilityArgs),
    /// Path-traces the one-bounce indirect image of the scene's camera (ground truth):
    /// writes DIR/reference.exr (RGB f32, W/m²/sr) and DIR/reference.json.
    Reference(ReferenceArgs),
    /// Computes the grid and shades the scene camera's view from it: writes
    /// DIR/indirect.exr (RGB f32, W/m²/sr), DIR/indirect.png (preview) and DIR/render.json.
    Render(RenderArgs),
    /// Compares estimate A with reference B: relative L2, energy ratio, percentiles of the
    /// per-pixel relative error.
    Compare(CompareArgs),
    /// Times every configuration of a grid × steps × RSM × occlusion sweep and compares its
    /// camera image with a cached path-traced reference: writes DIR/sweep.csv,
    /// DIR/pareto.svg and DIR/pareto.png (reference cached in DIR/reference/).
    Sweep(SweepArgs),
}

#[derive(clap::Args)]
struct StabilityArgs {
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The occluded scene (Cornell box).
    #[arg(long, value_name = "SCENE.json", default_value = "scenes/cornell_spot.json")]
    scene: PathBuf,
    /// Implementation [default: OpenCL when a device exists, else the CPU twin].
    #[arg(long, value_enum, value_name = "DEVICE")]
    device: Option<DeviceArg>,
    /// Frames of the flicker sequences (the light moves 1/100 cell per frame; at least 2).
    #[arg(long, value_name = "N", default_value_t = 100)]
    flicker_frames: usize,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Scene JSON files [default: the repository's Cornell box and bunny, ../shared's
    /// Sponza and conference room; missing ones are skipped with a note].
    #[arg(value_name = "SCENE.json")]
    scenes: Vec<PathBuf>,
}

#[derive(clap::Args)]
struct SweepArgs {
    /// Scene JSON with a camera.
    #[arg(value_name = "SCENE.json")]
    scene: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Grid sizes.
    #[arg(long, value_delimiter = ',', default_values_t = [8, 16, 32, 64])]
    grids: Vec<u32>,
    /// Propagation step counts.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2, 4, 8, 16, 32, 64])]
    steps: Vec<u32>,
    /// RSM resolutions.
    #[arg(long, value_delimiter = ',', default_values_t = [64, 128, 256, 512, 1024])]
    rsms: Vec<u32>,
    /// Occlusion settings (on, off).
    #[arg(long, value_delimiter = ',', default_values = ["on", "off"])]
    occlusion: Vec<OnOff>,
    /// Formulations: directional (the default transport), corrected (the notes' transport),
    /// crytek2009 (uncorrected, for comparison).
    #[arg(long, value_delimiter = ',', default_values = ["directional", "corrected", "crytek2009"])]
    formulations: Vec<FormulationArg>,
    /// Warm frames timed per configuration (median; at least 5).
    #[arg(long, default_value_t = 5)]
    repeats: u32,
    /// Samples per pixel of the cached reference.
    #[arg(long, default_value_t = 4096)]
    ref_spp: u32,
    /// Samples per pixel of the path tracer's own curve.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 4, 16, 64, 256])]
    pt_spp: Vec<u32>,
    /// Implementation [default: OpenCL, falling back to the CPU twin with a warning].
    #[arg(long, value_enum, value_name = "DEVICE")]
    device: Option<DeviceArg>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum FormulationArg {
    Directional,
    Corrected,
    Crytek2009,
}


#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum OnOff {
    On,
    Off,
}


#[derive(clap::Args)]
struct RenderArgs {
    /// Scene JSON with a camera.
    #[arg(value_name = "SCENE.json")]
    scene: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    frame: FrameArgs,
    /// Grid lookup offset along the normal, in cells.
    #[arg(long, value_name = "CELLS", default_value_t = lpv::render::DEFAULT_OFFSET_CELLS, allow_hyphen_values = true)]
    offset: f32,
    /// Pick grid, steps, RSM, occlusion and formulation from this scene's measured
    /// sweep.csv, overriding those options: by --max-error, else by --quality: fast
    /// (fastest measured), balanced (fastest within 10 % of the best relative L2), accurate
    /// (lowest relative L2).
    #[arg(long, value_name = "SWEEP.csv")]
    sweep: Option<PathBuf>,
    /// With --sweep: the fastest measured configuration with relative L2 ≤ E.
    #[arg(long, value_name = "E", requires = "sweep")]
    max_error: Option<f64>,
}

#[derive(Clone, Copy, ValueEnum)]
enum QualityArg {
    Fast,
    Balanced,
    Accurate,
}

#[derive(clap::Args)]
struct CompareArgs {
    /// The estimate (EXR with R, G, B).
    #[arg(value_name = "A.exr")]
    a: PathBuf,
    /// The reference (EXR with R, G, B).
    #[arg(value_name = "B.exr")]
    b: PathBuf,
    /// Print the metrics as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct ReferenceArgs {
    /// Scene JSON with a camera.
    #[arg(value_name = "SCENE.json")]
    scene: PathBuf,
    /// Samples per pixel.
    #[arg(long, value_name = "N", default_value_t = 256)]
    spp: u32,
    /// Random seed.
    #[arg(long, default_value_t = lpv::reference::DEFAULT_SEED)]
    seed: u64,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// The frame options `lpv grid` and `lpv render` share. Unset options come from the
/// quality preset (`--quality`, default balanced: grid 32, RSM 512, 64 steps).
#[derive(clap::Args)]
struct FrameArgs {
    /// Preset the other options start from: fast (grid 16, RSM 256, 32 steps), balanced
    /// (grid 32, RSM 512, 64 steps), accurate (grid 32, RSM 1024, 128 steps). With
    /// `lpv render --sweep`: chosen from that scene's measured front instead.
    #[arg(long, value_enum, default_value = "balanced")]
    quality: QualityArg,
    /// Grid cells along the scene's longest axis (one padding cell each side)
    /// [default: the preset's, 32].
    #[arg(long = "grid", value_name = "N")]
    cells: Option<u32>,
    /// RSM resolution per light face, texels per side [default: the preset's, 512].
    #[arg(long = "rsm", value_name = "R")]
    rsm_resolution: Option<u32>,
    /// Propagation steps [default: the preset's, 64].
    #[arg(long, value_name = "K")]
    steps: Option<u32>,
    /// Disable geometry-volume occlusion during propagation.
    #[arg(long)]
    no_occlusion: bool,
    /// Radiometric chain and transport: directional (default), corrected (the notes'
    /// transport), crytek2009 (uncorrected, for comparison).
    #[arg(long, value_enum, default_value = "directional")]
    formulation: FormulationArg,
    /// Implementation [default: OpenCL, falling back to the CPU twin with a warning].
    #[arg(long, value_enum, value_name = "DEVICE")]
    device: Option<DeviceArg>,
}

#[derive(clap::Args)]
struct GridArgs {
    /// Scene JSON (mesh path relative to it, lights, optional camera).
    #[arg(value_name = "SCENE.json")]
    scene: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    frame: FrameArgs,
    /// Warm runs after the first frame; reports (and writes) their median timings.
    #[arg(long, value_name = "N", default_value_t = 0)]
    repeat: u32,
}

#[derive(Clone, Copy, ValueEnum)]
enum DeviceArg {
    /// OpenCL only (an error when no device exists).
    Opencl,
    /// The rayon CPU twin.
    Cpu,
}

fn main() -> ExitCode {
    // Die quietly on a closed pipe (`lpv grid … | head`), as command-line tools do, rather
    // than panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Grid(args) => run_grid(args),
        Command::Bench(args) => {
            lpv::bench::run(&if args.scenes.is_empty() { lpv::bench::default_scenes() } else { args.scenes.clone() })
        }
        Command::Stability(args) => run_stability(args),
        Command::Reference(a) => run_reference(a),
        Command::Render(a) => run_render(a),
        Command::Compare(a) => run_compare(a),
        Command::Sweep(a) => run_sweep(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn device(arg: Option<DeviceArg>) -> Device {
    match arg {
        None => Device::Auto,
        Some(DeviceArg::Opencl) => Device::OpenCl,
        Some(DeviceArg::Cpu) => Device::Cpu,
    }
}

fn run_stability(args: &StabilityArgs) -> Result<()> {
    let scene = Scene::from_json(&args.scene)?;
    if args.flicker_frames < 2 {
        return Err(lpv::Error::Config(format!("--flicker-frames {}: at least 2", args.flicker_frames)));
    }
    let flicker = lpv::stability::FlickerSettings { frames: args.flicker_frames, ..Default::default() };
    let report = lpv::stability::run(&scene, device(args.device), flicker)?;
    print!("{}", report.table());
    std::fs::create_dir_all(&args.out).map_err(|source| lpv::Error::Io { path: args.out.clone(), source })?;
    let path = args.out.join("stability.json");
    let text = serde_json::to_string_pretty(&report.to_json()).expect("JSON of plain values");
    std::fs::write(&path, text + "\n").map_err(|source| lpv::Error::Io { path: path.clone(), source })?;
    println!("wrote {}", path.display());
    Ok(())
}

fn config(args: &GridArgs) -> Config {
    make_config(&args.frame)
}

fn make_config(f: &FrameArgs) -> Config {
    let p = Config::preset(match f.quality {
        QualityArg::Fast => lpv::Quality::Fast,
        QualityArg::Balanced => lpv::Quality::Balanced,
        QualityArg::Accurate => lpv::Quality::Accurate,
    });
    let cells = match p.grid {
        GridPlacement::FitScene { cells } => cells,
        _ => unreachable!("presets fit the grid to the scene"),
    };
    Config {
        grid: GridPlacement::FitScene { cells: f.cells.unwrap_or(cells) },
        rsm_resolution: f.rsm_resolution.unwrap_or(p.rsm_resolution),
        steps: f.steps.unwrap_or(p.steps),
        occlusion: !f.no_occlusion,
        formulation: formulation(f.formulation),
        device: crate::device(f.device),
        ..p
    }
}

fn formulation(f: FormulationArg) -> lpv::Formulation {
    match f {
        FormulationArg::Directional => lpv::Formulation::Directional,
        FormulationArg::Corrected => lpv::Formulation::Corrected,
        FormulationArg::Crytek2009 => lpv::Formulation::Crytek2009,
    }
}

fn run_grid(args: &GridArgs) -> Result<()> {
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

fn run_reference(a: &ReferenceArgs) -> Result<()> {
    let scene = Scene::from_json(&a.scene)?;
    let r = lpv::reference::render_reference(&scene, a.spp, a.seed)?;
    lpv::reference::write_reference(&r, a.seed, &a.out)?;
    let se = &r.std_error;
    println!(
        "{}×{} at {} spp in {:.2} s ({} threads): mean {:.4e} W/m²/sr, std error per pixel {:.3e}, \
         of the image mean {:.3e}, relative L2 noise {:.4}",
        r.width, r.height, r.spp, r.seconds, rayon::current_num_threads(), se.mean_value, se.mean_pixel,
        se.image_mean, se.relative_l2
    );
    println!("wrote {}", a.out.join(lpv::reference::EXR_FILE).display());
    Ok(())
}

fn run_render(a: &RenderArgs) -> Result<()> {
    let scene = Scene::from_json(&a.scene)?;
    let mut config = make_config(&a.frame);
    if let Some(csv) = &a.sweep {
        use lpv::sweep::Choice;
        let how = match (a.frame.quality, a.max_error) {
            (_, Some(e)) => Choice::MaxError(e),
            (QualityArg::Fast, None) => Choice::Fast,
            (QualityArg::Accurate, None) => Choice::Accurate,
            (QualityArg::Balanced, None) => Choice::Balanced,
        };
        let rows = lpv::sweep::read_csv(csv)?;
        let best = rows.iter().map(|r| r.metrics.relative_l2).fold(f64::INFINITY, f64::min);
        let r = lpv::sweep::choose(&rows, how).ok_or_else(|| {
            lpv::Error::Config(format!("no configuration in {} meets {how:?}; the best measured relative L2 is {best:.4}", csv.display()))
        })?;
        println!(
            "chosen from {} ({how:?}): {} grid {} steps {} rsm {} occlusion {} (measured {:.2} ms, relative L2 {:.4})",
            csv.display(), lpv::sweep::formulation_name(r.formulation), r.grid, r.steps, r.rsm, r.occlusion, r.ms,
            r.metrics.relative_l2
        );
        config = Config {
            grid: GridPlacement::FitScene { cells: r.grid },
            rsm_resolution: r.rsm,
            steps: r.steps,
            occlusion: r.occlusion,
            formulation: r.formulation,
            ..config
        };
    }
    let settings = lpv::render::RenderSettings { config, offset_cells: a.offset };
    let r = lpv::render::render(&scene, &settings)?;
    lpv::render::write_render(&r, &settings, &a.out)?;
    let d = r.grid.spec.dims;
    println!("device: {}; G-buffer: {:?}; grid {}×{}×{}", r.device, r.gbuffer, d[0], d[1], d[2]);
    for (stage, ms) in &r.timings_ms {
        println!("{stage:<14} {ms:>10.3} ms");
    }
    println!("{:<14} {:>10.3} ms", "total", r.total_ms);
    println!("wrote {}", a.out.join(lpv::render::EXR_FILE).display());
    Ok(())
}

fn run_compare(a: &CompareArgs) -> Result<()> {
    let m = lpv::compare::compare(&lpv::image::read_rgb_exr(&a.a)?, &lpv::image::read_rgb_exr(&a.b)?)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&m).expect("JSON"));
    } else {
        println!("relative L2    {:.5}", m.relative_l2);
        println!("energy ratio   {:.5}", m.energy_ratio);
        println!(
            "per-pixel relative error (pixels > 1 % of the reference mean: {} of {}): p50 {:.4}  p90 {:.4}  p99 {:.4}",
            m.masked_pixels, m.pixels, m.p50, m.p90, m.p99
        );
    }
    Ok(())
}

fn run_sweep(a: &SweepArgs) -> Result<()> {
    let scene = Scene::from_json(&a.scene)?;
    let spec = lpv::sweep::SweepSpec {
        grids: a.grids.clone(),
        steps: a.steps.clone(),
        rsms: a.rsms.clone(),
        occlusion: a.occlusion.iter().map(|o| *o == OnOff::On).collect(),
        formulations: a
            .formulations
            .iter()
            .map(|&f| formulation(f))
            .collect(),
        repeats: a.repeats,
        ref_spp: a.ref_spp,
        pt_spp: a.pt_spp.clone(),
        device: crate::device(a.device),
        ..Default::default()
    };
    let r = lpv::sweep::run_sweep(&scene, &spec, &a.out, !a.quiet)?;
    println!("device: {}; camera G-buffer {:.1} ms (not in the frame times)", r.device, r.gbuffer_ms);
    println!("Pareto front (median warm frame ms, relative L2, energy ratio):");
    let mut front: Vec<_> = r.rows.iter().filter(|r| r.pareto).collect();
    front.sort_by(|x, y| x.ms.total_cmp(&y.ms));
    for f in front {
        println!(
            "  grid {:>3} steps {:>3} rsm {:>4} occlusion {:<3} {:>9.2} ms  rel L2 {:.4}  energy {:.4}",
            f.grid, f.steps, f.rsm, if f.occlusion { "on" } else { "off" }, f.ms, f.metrics.relative_l2, f.metrics.energy_ratio
        );
    }
    for p in &r.pt {
        println!("  path tracer {:>5} spp {:>10.1} ms  rel L2 {:.4}", p.spp, p.ms, p.metrics.relative_l2);
    }
    println!("wrote {}{}", a.out.join(lpv::sweep::CSV_FILE).display(), if r.charts { " and the charts" } else { "" });
    Ok(())
}

/// Median of `v` (mean of the two middle values for an even count); `None` when empty.
fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// Median per-stage milliseconds (stages in the order they first appear) and median total.
fn median_timings(runs: &[Stats]) -> (Vec<(String, f64)>, f64) {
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

fn rgb(v: [f64; 3]) -> String {
    format!("[{:.6e}, {:.6e}, {:.6e}] W", v[0], v[1], v[2])
}

fn print_summary(grid: &ShGrid, cold: &Stats, repeat: u32) {
    let (s, st) = (&grid.spec, &grid.stats);
    println!("grid: {}×{}×{} cells of {} (origin {})", s.dims[0], s.dims[1], s.dims[2], s.cell_size, s.origin);
    println!("VPLs: {} ({} outside the grid)", st.vpl_count, st.vpls_outside);
    println!("RSM flux:      {}", rgb(st.rsm_flux));
    println!("injected flux: {}", rgb(st.injected_flux));
    if let Some(last) = st.flux_per_step.last() {
        println!("flux after {} steps: {}", st.flux_per_step.len(), rgb(*last));
    }
    print_timings(cold, (repeat > 0).then_some((st, repeat)));
}

fn print_timings(cold: &Stats, warm: Option<(&Stats, u32)>) {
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
    fn stability_flags() {
        match Cli::try_parse_from(["lpv", "stability", "--out", "o"]).unwrap().command {
            Command::Stability(a) => {
                assert_eq!((a.out, a.scene), (PathBuf::from("o"), PathBuf::from("scenes/cornell_spot.json")));
                assert_eq!(device(a.device), Device::Auto);
            }
            _ => panic!("not a stability command"),
        }
        match Cli::try_parse_from(["lpv", "stability", "--out", "o", "--device", "cpu", "--scene", "s.json"]).unwrap().command {
            Command::Stability(a) => assert_eq!((device(a.device), a.scene), (Device::Cpu, PathBuf::from("s.json"))),
            _ => panic!("not a stability command"),
        }
        assert!(Cli::try_parse_from(["lpv", "stability"]).is_err(), "--out is required");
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
