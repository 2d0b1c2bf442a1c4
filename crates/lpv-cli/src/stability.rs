//! `lpv stability`, `lpv bench` and `lpv report`.

use crate::{device, DeviceArg};
use lpv::{Result, Scene};
use std::path::PathBuf;

#[derive(clap::Args)]
pub(crate) struct StabilityArgs {
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub(crate) out: PathBuf,
    /// The occluded scene (Cornell box).
    #[arg(long, value_name = "SCENE.json", default_value = "scenes/cornell_spot.json")]
    pub(crate) scene: PathBuf,
    /// Implementation [default: OpenCL when a device exists, else the CPU twin].
    #[arg(long, value_enum, value_name = "DEVICE")]
    pub(crate) device: Option<DeviceArg>,
    /// Frames of the flicker sequences (the light moves 1/100 cell per frame; at least 2).
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub(crate) flicker_frames: usize,
    /// Fitted grid cells (longest axis) of the flicker sequences (3..=256; the gather's
    /// cost grows with the fourth power).
    #[arg(long, value_name = "N", default_value_t = 32)]
    pub(crate) flicker_cells: u32,
}

#[derive(clap::Args)]
pub(crate) struct BenchArgs {
    /// Scene JSON files [default: the repository's Cornell box and bunny, ../shared's
    /// Sponza and conference room; missing ones are skipped with a note].
    #[arg(value_name = "SCENE.json")]
    pub(crate) scenes: Vec<PathBuf>,
    /// Also write every figure of the tables as JSON to FILE (for a benchmark history and
    /// `scripts/report.sh`).
    #[arg(long, value_name = "FILE")]
    pub(crate) json: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct ReportArgs {
    /// The directory scripts/report.sh measured into.
    #[arg(value_name = "DIR")]
    pub(crate) dir: PathBuf,
    /// The repository root whose README.md and docs/ are rewritten.
    #[arg(long, value_name = "REPO", default_value = ".")]
    pub(crate) repo: PathBuf,
}

pub(crate) fn run_report(args: &ReportArgs) -> Result<()> {
    for line in lpv_eval::report::run(&args.dir, &args.repo)? {
        println!("report: {line}");
    }
    Ok(())
}

pub(crate) fn run_bench(args: &BenchArgs) -> Result<()> {
    use lpv_eval::bench;
    let scenes = if args.scenes.is_empty() { bench::default_scenes() } else { args.scenes.clone() };
    let report = bench::run(&scenes)?;
    print!("{}", report.table());
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report).expect("JSON of plain values");
        std::fs::write(path, text + "\n").map_err(|source| lpv::Error::Io { path: path.clone(), source })?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

pub(crate) fn run_stability(args: &StabilityArgs) -> Result<()> {
    let scene = Scene::from_json(&args.scene)?;
    if args.flicker_frames < 2 {
        return Err(lpv::Error::Config(format!("--flicker-frames {}: at least 2", args.flicker_frames)));
    }
    let flicker = lpv_eval::stability::FlickerSettings {
        frames: args.flicker_frames,
        cells: args.flicker_cells,
        ..Default::default()
    };
    let report = lpv_eval::stability::run(&scene, device(args.device), flicker)?;
    print!("{}", report.table());
    std::fs::create_dir_all(&args.out).map_err(|source| lpv::Error::Io { path: args.out.clone(), source })?;
    let path = args.out.join("stability.json");
    let text = serde_json::to_string_pretty(&report.to_json()).expect("JSON of plain values");
    std::fs::write(&path, text + "\n").map_err(|source| lpv::Error::Io { path: path.clone(), source })?;
    println!("wrote {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cli, Command};
    use clap::Parser;
    use lpv::Device;

    #[test]
    fn stability_flags() {
        match Cli::try_parse_from(["lpv", "stability", "--out", "o"]).unwrap().command {
            Command::Stability(a) => {
                assert_eq!((a.flicker_frames, a.flicker_cells), (100, 32));
                assert_eq!((a.out, a.scene), (PathBuf::from("o"), PathBuf::from("scenes/cornell_spot.json")));
                assert_eq!(device(a.device), Device::Auto);
            }
            _ => panic!("not a stability command"),
        }
        match Cli::try_parse_from(["lpv", "stability", "--out", "o", "--device", "cpu", "--scene", "s.json"])
            .unwrap()
            .command
        {
            Command::Stability(a) => assert_eq!((device(a.device), a.scene), (Device::Cpu, PathBuf::from("s.json"))),
            _ => panic!("not a stability command"),
        }
        assert!(Cli::try_parse_from(["lpv", "stability"]).is_err(), "--out is required");
    }
}
