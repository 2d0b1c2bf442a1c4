//! `lpv` command line: computes a Light Propagation Volume for a scene and writes
//! `grid.exr` + `grid.json`; one module per group of subcommands.

mod eval;
mod frame;
mod grids;
mod stability;

use clap::{Parser, Subcommand, ValueEnum};
use lpv::Device;
use std::process::ExitCode;

use eval::{CompareArgs, ReferenceArgs, RenderArgs, SweepArgs};
use frame::GridArgs;
use grids::{CompareGridsArgs, OracleArgs};
use stability::{BenchArgs, StabilityArgs};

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
    /// per-pixel relative error, and the share of 16×16-pixel blocks whose mean luminance
    /// is off by more than 30 % (among the blocks at least 5 % as bright as the image).
    Compare(CompareArgs),
    /// Times every configuration of a grid × steps × RSM × occlusion sweep and compares its
    /// camera image with a cached path-traced reference: writes DIR/sweep.csv,
    /// DIR/pareto.svg and DIR/pareto.png (reference cached in DIR/reference/).
    Sweep(SweepArgs),
    /// Ray-casts the oracle grid: at every cell centre of `lpv grid`'s placement, the exact
    /// 2-band SH projection of the incident one-bounce radiance (W/m²/sr); writes
    /// DIR/grid.exr and DIR/grid.json (with `source`, `rays_per_cell`, `seed`, `seconds`,
    /// `noise`).
    Oracle(OracleArgs),
    /// Compares grid A (estimate) with grid B (reference, same placement) in grid space:
    /// band-0 / band-1 relative L2, band-0 energy ratio, both by distance to the surfaces
    /// (--scene) or the grid boundary; writes a slice PNG (A | B | A − B).
    CompareGrids(CompareGridsArgs),
    /// Regenerates the documentation's figures (docs/img/cornell_compare.png and the tables
    /// between `<!-- report:begin NAME -->` markers in README.md and docs/) from the
    /// measurements scripts/report.sh wrote into DIR; measures nothing itself.
    Report(stability::ReportArgs),
}

#[derive(Clone, Copy, ValueEnum)]
enum DeviceArg {
    /// OpenCL only (an error when no device exists).
    Opencl,
    /// The rayon CPU twin.
    Cpu,
}

/// Frame options retired on 2026-12-23 (CHANGELOG), each with what replaced it: a script
/// that still passes one stops with status 2 and this message instead of running with a
/// different meaning.
const RETIRED: &[(&str, &str)] = &[
    ("--no-occlusion", "a lab setting now: use --tuning occlusion=off (decision 0011)"),
    (
        "--levels",
        "the pyramid's levels follow the grid size (decision 0004); the lab overrides them with --tuning levels=L",
    ),
    ("--rotate-directions", "a lab setting now: use --tuning rotate-directions=on (decision 0012)"),
    ("--rsm-blend", "a lab setting now: use --tuning rsm-blend=on|off (decision 0010)"),
    (
        "--kernel-layout",
        "chosen by device type now (decision 0006); the lab overrides it with --tuning kernel-layout=L",
    ),
    ("--cascade-push", "removed: the inner cascades are centred half their extent ahead of the camera (decision 0013)"),
    ("--cascade-merge", "removed: cascades always merge their far field (decision 0013)"),
    ("--cascade-planes", "removed: the finest cascade's footprint always keeps its planes (decision 0013)"),
    (
        "--cascade-directions",
        "removed: the outermost cascade gathers 4× --directions, the others --directions (decision 0013)",
    ),
];

/// The retired option among `args` (the command line after the program name), as the
/// message to print; `lpv sweep` keeps its own `--rotate-directions` list.
fn retired(args: &[String]) -> Option<String> {
    let sweep = args.first().is_some_and(|c| c == "sweep");
    for (i, a) in args.iter().enumerate() {
        let flag = a.split('=').next().unwrap_or(a);
        if let Some((f, why)) = RETIRED.iter().find(|(f, _)| *f == flag) {
            if !(sweep && *f == "--rotate-directions") {
                return Some(format!("{f} was retired: {why}"));
            }
        }
        let value =
            a.split_once('=').map(|(_, v)| v.to_string()).or_else(|| args.get(i + 1).cloned()).unwrap_or_default();
        if (flag == "--formulation" || flag == "--formulations") && value.split(',').any(|v| v.trim() == "crytek2009") {
            return Some(format!(
                "{flag} crytek2009 was retired: the uncorrected chain was removed (decision 0009); use corrected"
            ));
        }
    }
    None
}

fn main() -> ExitCode {
    // Die quietly on a closed pipe (`lpv grid … | head`), as command-line tools do, rather
    // than panic in println!.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args: Vec<String> = std::env::args_os().skip(1).map(|a| a.to_string_lossy().into_owned()).collect();
    if let Some(msg) = retired(&args) {
        eprintln!("error: {msg}");
        return ExitCode::from(2);
    }
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Grid(args) => frame::run_grid(args),
        Command::Bench(args) => stability::run_bench(args),
        Command::Report(args) => stability::run_report(args),
        Command::Stability(args) => stability::run_stability(args),
        Command::Reference(a) => eval::run_reference(a),
        Command::Render(a) => eval::run_render(a),
        Command::Compare(a) => eval::run_compare(a),
        Command::Sweep(a) => eval::run_sweep(a),
        Command::Oracle(a) => grids::run_oracle(a),
        Command::CompareGrids(a) => grids::run_compare_grids(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

pub(crate) fn device(arg: Option<DeviceArg>) -> Device {
    match arg {
        None => Device::Auto,
        Some(DeviceArg::Opencl) => Device::OpenCl,
        Some(DeviceArg::Cpu) => Device::Cpu,
    }
}
