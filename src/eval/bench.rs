//! `lpv bench`: per-stage OpenCL and CPU-twin milliseconds, achieved GB/s and GFLOP/s
//! against this machine's peak (measured in the same run by `kernels/peak.cl`), and how
//! the cost grows with triangles, RSM texels and grid cells.
//!
//! The byte and flop counts are models of what each stage must move or compute (listed
//! with [`PROPAGATE_FLOPS_PER_CELL`] and the functions below), not hardware counters.

use crate::error::Result;
use crate::{ClPipeline, Config, Device, GridPlacement, Lpv, Scene, ShGrid};
use std::path::{Path, PathBuf};

/// Flops per destination cell and step of `kernels/propagate.cl` with occlusion and the
/// rescale policy: 6 directions × (5 faces × (10 occlusion + 3 colours × 19)) = 2010,
/// plus the next step's rescale factors 30 faces × 3 colours × 10 = 900, plus 12
/// accumulation adds and the flux partial.
pub const PROPAGATE_FLOPS_PER_CELL: f64 = 2935.0;
/// Bytes per cell and step that propagation must move at least: read 15 + write 15
/// planes of the grid, read + write 12 of the accumulation, read 12 of the GV faces.
pub const PROPAGATE_BYTES_PER_CELL: f64 = 4.0 * (15.0 + 15.0 + 24.0 + 12.0);

/// The default scenes: the repository's Cornell box and bunny, and `../shared`'s Sponza
/// and conference room (skipped, with a note, where absent).
pub fn default_scenes() -> Vec<PathBuf> {
    ["scenes/cornell_spot.json", "scenes/bunny_spot.json", "../shared/scenes/dabrovic_sponza_spot.json", "../shared/scenes/conference_spot.json"]
        .iter()
        .map(PathBuf::from)
        .collect()
}

/// Median of a non-empty list.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Median stage milliseconds and total of `warm` frames after one cold frame.
fn time_frames(lpv: &mut Lpv, scene: &Scene, warm: usize) -> Result<(ShGrid, Vec<(String, f64)>, f64)> {
    let mut g = lpv.compute(scene)?;
    let mut runs = Vec::new();
    for _ in 0..warm {
        g = lpv.compute(scene)?;
        runs.push(g.stats.clone());
    }
    let stages = runs[0]
        .timings_ms
        .iter()
        .map(|(n, _)| {
            let v = runs.iter().map(|s| s.timings_ms.iter().find(|(m, _)| m == n).map_or(0.0, |x| x.1)).collect();
            (n.clone(), median(v))
        })
        .collect();
    let total = median(runs.iter().map(|s| s.total_ms).collect());
    Ok((g, stages, total))
}

fn config(device: Device, cells: u32, res: u32) -> Config {
    Config { grid: GridPlacement::FitScene { cells }, rsm_resolution: res, steps: 8, occlusion: true, device, ..Config::default() }
}

fn ms_of(stages: &[(String, f64)], name: &str) -> f64 {
    stages.iter().filter(|(n, _)| n == name).map(|(_, v)| v).sum()
}

/// Runs the benchmark and prints its tables to stdout.
pub fn run(scenes: &[PathBuf]) -> Result<()> {
    let mut cl = ClPipeline::new()?;
    let (peak_gbs, peak_gflops) = cl.peak()?;
    println!("device: {} — peak measured now: {peak_gbs:.1} GB/s (float16 triad, 3×12 MiB), {peak_gflops:.0} GFLOP/s (float16 FMA)", cl.device_name());
    println!("config: grid 32 along the longest axis, RSM 512² per face, 8 steps, occlusion on; OpenCL: median of 5 warm frames, CPU twin: median of 2\n");
    println!("{:<22} {:>7} {:<10} {:>9} {:>9} {:>7} {:>8} {:>6} {:>9} {:>6}", "scene", "tris", "stage", "CL ms", "CPU ms", "CPU/CL", "GB/s", "%BW", "GFLOP/s", "%FLOP");
    let mut loaded = Vec::new();
    for path in scenes {
        let scene = match Scene::from_json(path) {
            Ok(s) => s,
            Err(e) => {
                println!("{:<22} skipped: {e}", short(path));
                continue;
            }
        };
        let mut lcl = Lpv::new(config(Device::OpenCl, 32, 512))?;
        let (g, st, total) = time_frames(&mut lcl, &scene, 5)?;
        let mut lcpu = Lpv::new(config(Device::Cpu, 32, 512))?;
        let (_, sc, total_cpu) = time_frames(&mut lcpu, &scene, 2)?;
        let cells = g.spec.cell_count() as f64;
        let texels = crate::rsm::views_for_lights(&scene.lights, scene.bounds()).len() as f64 * 512.0 * 512.0;
        let vpls = g.stats.vpl_count as f64;
        let name = short(path);
        let ntri = scene.triangles.len();
        let row = |stage: &str, cl_ms: f64, cpu_ms: f64, bytes: Option<f64>, flops: Option<f64>| {
            let gbs = bytes.map(|b| b / (cl_ms * 1e-3) / 1e9);
            let gfl = flops.map(|f| f / (cl_ms * 1e-3) / 1e9);
            let f = |v: Option<f64>, w: usize, p: usize| v.map_or(format!("{:>w$}", "—"), |x| format!("{x:>w$.p$}"));
            println!(
                "{name:<22} {ntri:>7} {stage:<10} {cl_ms:>9.3} {cpu_ms:>9.3} {:>7.1} {} {} {} {}",
                cpu_ms / cl_ms,
                f(gbs, 8, 1),
                f(gbs.map(|g| 100.0 * g / peak_gbs), 6, 0),
                f(gfl, 9, 1),
                f(gfl.map(|g| 100.0 * g / peak_gflops), 6, 0)
            );
        };
        // Models: RSM resolve writes 48 B and reads 8 B per texel; injection reads 48 B per
        // texel and read-modify-writes 12 floats per VPL and 4 per surfel, then reduces.
        row("rsm", ms_of(&st, "rsm"), ms_of(&sc, "rsm"), Some(texels * 56.0), None);
        let inject_bytes = texels * 48.0 + vpls * 96.0 + texels * 32.0 + 4.0 * cells * 48.0;
        row("inject", ms_of(&st, "inject"), ms_of(&sc, "inject"), Some(inject_bytes), None);
        let steps = 8.0;
        row(
            "propagate",
            ms_of(&st, "propagate") + ms_of(&st, "finalize"),
            ms_of(&sc, "propagate"),
            Some(cells * steps * PROPAGATE_BYTES_PER_CELL),
            Some(cells * steps * PROPAGATE_FLOPS_PER_CELL),
        );
        row("frame", total, total_cpu, None, None);
        loaded.push((path.clone(), scene));
    }
    scaling(&loaded)
}

fn short(p: &Path) -> String {
    p.file_stem().map_or_else(|| p.display().to_string(), |s| s.to_string_lossy().into_owned())
}

/// How the OpenCL cost grows: RSM and injection against texels, propagation against cells.
fn scaling(scenes: &[(PathBuf, Scene)]) -> Result<()> {
    let Some((path, scene)) = scenes.iter().max_by_key(|(_, s)| s.triangles.len().min(100_000)) else { return Ok(()) };
    println!("\nscaling on {} ({} triangles); OpenCL median of 3 warm frames", short(path), scene.triangles.len());
    println!("{:<14} {:>10} {:>10} {:>10} {:>12}", "RSM per face", "texels", "rsm ms", "inject ms", "ns / texel");
    for res in [256u32, 512, 1024] {
        let (g, st, _) = time_frames(&mut Lpv::new(config(Device::OpenCl, 32, res))?, scene, 3)?;
        let texels = crate::rsm::views_for_lights(&scene.lights, scene.bounds()).len() as f64 * (res * res) as f64;
        let (r, i) = (ms_of(&st, "rsm"), ms_of(&st, "inject"));
        let _ = g;
        println!("{:<14} {texels:>10} {r:>10.3} {i:>10.3} {:>12.2}", format!("{res}²"), (r + i) * 1e6 / texels);
    }
    println!("{:<14} {:>10} {:>14} {:>14}", "grid N", "cells", "ms / step", "ns / cell·step");
    for n in [16u32, 32, 64] {
        let (g, st, _) = time_frames(&mut Lpv::new(config(Device::OpenCl, n, 512))?, scene, 3)?;
        let per_step = (ms_of(&st, "propagate")) / 8.0;
        let cells = g.spec.cell_count() as f64;
        println!("{:<14} {cells:>10} {per_step:>14.4} {:>14.2}", n, per_step * 1e6 / cells);
    }
    println!("{:<22} {:>10} {:>10} {:>14}", "triangles (scene)", "tris", "rsm ms", "ns / triangle");
    for (path, scene) in scenes {
        let (_, st, _) = time_frames(&mut Lpv::new(config(Device::OpenCl, 32, 512))?, scene, 3)?;
        let r = ms_of(&st, "rsm");
        println!("{:<22} {:>10} {r:>10.3} {:>14.1}", short(path), scene.triangles.len(), r * 1e6 / scene.triangles.len() as f64);
    }
    Ok(())
}
