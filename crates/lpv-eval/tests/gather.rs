//! The gather transport against the lab's references: the oracle grid and the camera image
//! of a converged gather. Its invariants and twin-against-OpenCL checks: the library's
//! tests/gather.rs and tests/stages.rs.

#[path = "../../../tests/common/mod.rs"]
mod common;

use lpv::{Config, Device, GridPlacement, Lpv, Transport, Tuning};
use lpv_eval::grid_compare::compare_grids;

fn config(cells: u32, transport: Transport) -> Config {
    Config {
        grid: GridPlacement::FitScene { cells },
        rsm_resolution: 256,
        transport,
        device: Device::Cpu,
        ..Config::default()
    }
}

#[test]
fn the_gather_is_closer_to_the_oracle_than_propagation() {
    // Cornell box, 16³, grid space over all cells and coefficients. Measured 2026-12-23
    // (oracle of 1024 rays, noise ≈ 0.06; RSM 256): gather 0.268 (energy 1.022), directional
    // propagation 0.475 (energy 1.589).
    let scene = common::cornell();
    let (lo, hi) = scene.bounds();
    let spec = config(16, Transport::Gather).grid_spec(lo, hi).unwrap();
    let oracle = lpv_eval::oracle::grid(&scene, &spec, 1024, lpv_eval::oracle::DEFAULT_SEED).unwrap();
    let gather = Lpv::new(config(16, Transport::Gather)).unwrap().compute(&scene).unwrap();
    let prop = Lpv::new(config(16, Transport::Directional)).unwrap().compute(&scene).unwrap();
    assert_eq!(gather.spec, oracle.spec);
    let (g, p) = (compare_grids(&gather, &oracle, None).unwrap(), compare_grids(&prop, &oracle, None).unwrap());
    eprintln!(
        "grid relative L2 against the oracle: gather {:.3} (energy {:.3}), directional {:.3} (energy {:.3})",
        g.relative_l2, g.energy_ratio, p.relative_l2, p.energy_ratio
    );
    assert!(g.relative_l2 <= 0.40, "gather {}", g.relative_l2);
    assert!(g.relative_l2 + 0.08 <= p.relative_l2, "gather {} vs directional {}", g.relative_l2, p.relative_l2);
    // Band-0 energy: propagation holds ~1.6× the oracle's, the gather within 25 % (measured
    // on this set-up: gather 1.02, directional propagation 1.59).
    assert!((0.8..=1.25).contains(&g.energy_ratio), "gather energy {}", g.energy_ratio);
}

#[test]
fn rotated_directions_bring_few_directions_closer_to_the_converged_image() {
    // Tuning::rotate_directions: each row segment samples its own rotation of the table, so
    // the read's interpolation between cells averages their sampling errors instead of
    // every cell sharing one. Cornell box, 16³ on the twin, camera image against the same
    // gather converged (1024 directions, unrotated); measured (2026-12-21), relative L2 /
    // energy: 16 directions plain 1.105 / 1.309, rotated 0.531 / 0.967; 32 directions
    // 0.423 / 0.966 against 0.324 / 1.003.
    let scene = common::cornell();
    let frame = |directions: u32, rotation: bool| {
        let config = Config { directions, ..config(16, Transport::Gather) };
        let s = lpv_eval::render::RenderSettings {
            // The rotation is the full march's (the probe hierarchy's tables are not rotated).
            tuning: Tuning { rotate_directions: rotation, probes: false, ..Tuning::default() },
            ..lpv_eval::render::RenderSettings::new(config)
        };
        lpv_eval::render::render(&scene, &s).unwrap().rgb
    };
    let converged = frame(1024, false);
    let mut last = f64::INFINITY;
    for (d, gain) in [(16, 0.6), (32, 0.85)] {
        let width = scene.camera.unwrap().width;
        let e = |rotation| lpv_eval::compare::compare_pixels(&frame(d, rotation), &converged, width).unwrap();
        let (plain, rotated) = (e(false), e(true));
        eprintln!(
            "{d} directions against 1024: plain {:.3} / {:.3}, rotated {:.3} / {:.3}",
            plain.relative_l2, plain.energy_ratio, rotated.relative_l2, rotated.energy_ratio
        );
        assert!(
            rotated.relative_l2 <= gain * plain.relative_l2,
            "{d} directions: rotated {} against plain {}",
            rotated.relative_l2,
            plain.relative_l2
        );
        assert!((rotated.energy_ratio - 1.0).abs() < 0.1, "{d} directions: rotated energy {}", rotated.energy_ratio);
        assert!(rotated.relative_l2 < last, "{d} directions: the rotated error must fall with the directions");
        last = rotated.relative_l2;
    }
}
