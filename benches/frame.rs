//! A whole frame through `Lpv::compute` at the default preset (gather, grid 32, RSM 512²,
//! occlusion): OpenCL vs the CPU twin; then, per scene with a camera (the bench scenes and
//! the cascades' own: the long room and the yard), frames per cascade count
//! (`Config::cascades` 1, 2, 3 at 32 cells, 4 at 16) beside the single 64³ grid they are
//! meant to replace (decision 0013); the rotated gather directions
//! (`Tuning::rotate_directions`, the full march) beside the unrotated ones at 64 and 128
//! directions, which cost the same by design (9 multiply-adds per ray); and the default
//! probe hierarchy beside the full march and the yardstick (decision 0020).
mod common;
use criterion::{criterion_group, criterion_main, Criterion};
use lpv::{Config, Device, GridPlacement, Lpv, Tuning};

fn frame(c: &mut Criterion) {
    for (name, path) in common::SCENES {
        let Some(scene) = common::load(name, path) else { continue };
        let mut g = c.benchmark_group(format!("frame/{name}"));
        for (label, device) in [("opencl", Device::OpenCl), ("cpu", Device::Cpu)] {
            match Lpv::new(Config { device, ..Config::default() }) {
                Ok(mut lpv) => {
                    lpv.compute(&scene).unwrap();
                    g.bench_function(label, |b| b.iter(|| lpv.compute(&scene).unwrap()));
                }
                Err(e) => eprintln!("SKIPPED frame/{name}/{label}: {e}"),
            }
        }
        g.finish();
    }
}

/// The scenes of the cascades group: the bench scenes, then issue 11's long room and the
/// yard (a small view in a large scene, where cascades win: docs/ACCURACY.md).
const CASCADE_SCENES: [(&str, &str); 2] =
    [("long_room", "scenes/long_room_spot.json"), ("yard", "scenes/yard_spot.json")];

fn cascades(c: &mut Criterion) {
    for (name, path) in common::SCENES.into_iter().chain(CASCADE_SCENES) {
        let Some(scene) = common::load(name, path) else { continue };
        if scene.camera.is_none() {
            eprintln!("SKIPPED frame_cascades/{name}: no camera to centre cascades on");
            continue;
        }
        let mut g = c.benchmark_group(format!("frame_cascades/{name}"));
        // OpenCL for every configuration, the CPU twin beside the 3-cascade one.
        let configs = [
            ("32_x1", 32, 1, Device::OpenCl),
            ("32_x2", 32, 2, Device::OpenCl),
            ("32_x3", 32, 3, Device::OpenCl),
            ("32_x3_cpu", 32, 3, Device::Cpu),
            ("16_x4", 16, 4, Device::OpenCl),
            ("64_x1", 64, 1, Device::OpenCl),
        ];
        for (label, cells, cascades, device) in configs {
            let config = Config { grid: GridPlacement::FitScene { cells }, cascades, device, ..Config::default() };
            match Lpv::new(config) {
                Ok(mut lpv) => {
                    lpv.compute(&scene).unwrap();
                    g.bench_function(label, |b| b.iter(|| lpv.compute(&scene).unwrap()));
                }
                Err(e) => eprintln!("SKIPPED frame_cascades/{name}/{label}: {e}"),
            }
        }
        g.finish();
    }
}

fn rotation(c: &mut Criterion) {
    for (name, path) in common::SCENES {
        let Some(scene) = common::load(name, path) else { continue };
        let mut g = c.benchmark_group(format!("frame_rotation/{name}"));
        for directions in [64, 128] {
            for (suffix, rotate_directions) in [("", false), ("_rotated", true)] {
                let label = format!("32_d{directions}{suffix}");
                let config = Config { directions, device: Device::OpenCl, ..Config::default() };
                // The rotation is the full march's (probes off).
                match Lpv::with_tuning(config, Tuning { rotate_directions, probes: false, ..Tuning::default() }) {
                    Ok(mut lpv) => {
                        lpv.compute(&scene).unwrap();
                        g.bench_function(&label, |b| b.iter(|| lpv.compute(&scene).unwrap()));
                    }
                    Err(e) => eprintln!("SKIPPED frame_rotation/{name}/{label}: {e}"),
                }
            }
        }
        g.finish();
    }
}

/// The default frame (the probe hierarchy, decision 0020) beside the full march it
/// replaced (`Tuning::probes` off, its 128 automatic directions) and the yardstick of
/// issue 25 (classic LPV: the directional propagation at 16 cells and 16 steps).
fn probes(c: &mut Criterion) {
    for (name, path) in common::SCENES {
        let Some(scene) = common::load(name, path) else { continue };
        let mut g = c.benchmark_group(format!("frame_probes/{name}"));
        let yardstick = Config {
            transport: lpv::Transport::Directional,
            grid: GridPlacement::FitScene { cells: 16 },
            steps: 16,
            device: Device::OpenCl,
            ..Config::default()
        };
        for (label, config, probes) in [
            ("probes", Config { device: Device::OpenCl, ..Config::default() }, true),
            ("full_march", Config { device: Device::OpenCl, ..Config::default() }, false),
            ("yardstick", yardstick, true),
        ] {
            match Lpv::with_tuning(config, Tuning { probes, ..Tuning::default() }) {
                Ok(mut lpv) => {
                    lpv.compute(&scene).unwrap();
                    g.bench_function(label, |b| b.iter(|| lpv.compute(&scene).unwrap()));
                }
                Err(e) => eprintln!("SKIPPED frame_probes/{name}/{label}: {e}"),
            }
        }
        g.finish();
    }
}

criterion_group! { name = benches; config = common::criterion(); targets = frame, cascades, rotation, probes }
criterion_main!(benches);
