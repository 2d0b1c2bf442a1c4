//! The gather transport (`Formulation::Gather`, the default) against the oracle and its
//! invariants. Twin vs OpenCL: tests/stages.rs.

mod common;

use lpv::eval::grid_compare::compare_grids;
use lpv::{Config, Device, Formulation, GridPlacement, Lpv, Scene};

fn config(cells: u32, formulation: Formulation) -> Config {
    Config { grid: GridPlacement::FitScene { cells }, rsm_resolution: 256, formulation, device: Device::Cpu, ..Config::default() }
}

#[test]
fn the_gather_is_closer_to_the_oracle_than_propagation() {
    // Cornell box, 16³, grid space over all cells and coefficients. Measured (oracle of
    // 1024 rays, noise ≈ 0.06; RSM 256): gather 0.34, directional propagation 0.47.
    let scene = common::cornell();
    let (lo, hi) = scene.bounds();
    let spec = config(16, Formulation::Gather).grid_spec(lo, hi).unwrap();
    let oracle = lpv::oracle::grid(&scene, &spec, 1024, lpv::eval::oracle::DEFAULT_SEED).unwrap();
    let gather = Lpv::new(config(16, Formulation::Gather)).unwrap().compute(&scene).unwrap();
    let prop = Lpv::new(config(16, Formulation::Directional)).unwrap().compute(&scene).unwrap();
    assert_eq!(gather.spec, oracle.spec);
    let (g, p) = (compare_grids(&gather, &oracle, None).unwrap(), compare_grids(&prop, &oracle, None).unwrap());
    eprintln!("grid relative L2 against the oracle: gather {:.3} (energy {:.3}), directional {:.3} (energy {:.3})", g.relative_l2, g.energy_ratio, p.relative_l2, p.energy_ratio);
    assert!(g.relative_l2 <= 0.40, "gather {}", g.relative_l2);
    assert!(g.relative_l2 + 0.08 <= p.relative_l2, "gather {} vs directional {}", g.relative_l2, p.relative_l2);
    // Band-0 energy: propagation holds ~1.6× the oracle's, the gather within 25 %.
    assert!((0.8..=1.25).contains(&g.energy_ratio), "gather energy {}", g.energy_ratio);
}

#[test]
fn the_gathered_band_0_is_never_negative_and_no_light_gives_a_zero_grid() {
    for (name, scene) in [("cornell", common::cornell()), ("random", common::random_scene(5, 200))] {
        let g = Lpv::new(config(12, Formulation::Gather)).unwrap().compute(&scene).unwrap();
        assert!(g.data.chunks_exact(4).all(|c| c[0] >= 0.0), "{name}: a negative band 0");
        assert!(g.data.iter().any(|&v| v > 0.0), "{name}: no light gathered");
        assert!(g.stats.flux_per_step.is_empty(), "{name}: the gather has no steps");
        let dark = Scene::new(scene.triangles.clone(), vec![lpv::Light::Point { position: scene.bounds().1, intensity: glam::Vec3::ZERO }]).unwrap();
        let z = Lpv::new(config(12, Formulation::Gather)).unwrap().compute(&dark).unwrap();
        assert!(z.data.iter().all(|&v| v == 0.0), "{name}: light from a zero light");
    }
}

#[test]
fn occlusion_and_levels_change_the_gather_and_the_settings_are_checked() {
    let scene = common::cornell();
    let base = Lpv::new(config(12, Formulation::Gather)).unwrap().compute(&scene).unwrap();
    let open = Lpv::new(Config { occlusion: false, ..config(12, Formulation::Gather) }).unwrap().compute(&scene).unwrap();
    let flat = Lpv::new(Config { gather_levels: 1, ..config(12, Formulation::Gather) }).unwrap().compute(&scene).unwrap();
    // Without opacity every ray sees through all geometry: more light everywhere.
    let sum = |g: &lpv::ShGrid| g.data.chunks_exact(4).map(|c| c[0] as f64).sum::<f64>();
    assert!(sum(&open) > 1.2 * sum(&base), "no occlusion {} vs {}", sum(&open), sum(&base));
    assert_ne!(flat.data, base.data, "the pyramid levels must matter");
    for bad in [Config { gather_directions: 12, ..Config::default() }, Config { gather_levels: 0, ..Config::default() }, Config { gather_switch_cells: 0, ..Config::default() }] {
        let e = Lpv::new(bad).err().expect("invalid gather settings are refused").to_string();
        assert!(e.contains("gather"), "{e}");
    }
}
