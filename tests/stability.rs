//! Stability where LPV fails (issue 5): energy and divergence, light leaking through a wall
//! thinner than a cell (GV off/on and mitigations), determinism, and `lpv stability`.
//! The bounds are the measured figures (README "Known limits") with a margin.

mod common;

use lpv::eval::stability::{self, Leak, LeakScene, Lookup, LEAK_WALL};
use lpv::{Config, Device, GridPlacement, Lpv, Scene};
use std::process::Command;

/// The devices to test: the CPU twin, and OpenCL when a device exists.
fn devices() -> Vec<Device> {
    let mut d = vec![Device::Cpu];
    if common::opencl().is_some() {
        d.push(Device::OpenCl);
    }
    d
}

#[test]
fn one_vpl_gains_1_within_1e_6_per_step_in_an_empty_grid() {
    // The same single-VPL set-up as tests/invariants.rs, through the function `lpv stability` uses.
    for device in devices() {
        let g = stability::single_vpl_gain(device, stability::FREE_STEPS).unwrap();
        assert_eq!(g.steps, stability::FREE_STEPS as usize);
        assert!(g.max_abs_deviation <= 1e-6, "{device:?}: gain range [{}, {}]", g.min, g.max);
    }
}

#[test]
fn with_occlusion_no_step_gains_energy_in_random_scenes() {
    // Cornell box: tests/invariants.rs. Here: seeded random scenes, occlusion from step 1 or 2.
    for device in devices() {
        for seed in [3u64, 17, 91] {
            let scene = common::random_scene(seed, 60);
            for first in [false, true] {
                let cfg = Config {
                    grid: GridPlacement::FitScene { cells: 14 },
                    rsm_resolution: 64,
                    steps: 24,
                    occlusion_first_step: first,
                    device,
                    formulation: stability::MEASURED_FORMULATION,
                    ..Config::default()
                };
                let g = Lpv::new(cfg).unwrap().compute(&scene).unwrap();
                let gains = stability::frame_gains(&g);
                assert!(gains.max <= 1.0 + 1e-6, "{device:?} seed {seed} first-step occlusion {first}: max gain {}", gains.max);
                // Occlusion really removes light somewhere along the way.
                assert!(gains.min < 0.999, "{device:?} seed {seed}: min gain {}", gains.min);
            }
        }
    }
}

#[test]
fn a_thousand_steps_stay_finite_and_bounded() {
    let cornell = common::cornell();
    let random = common::random_scene(5, 60);
    for device in devices() {
        for (name, scene, occlusion) in [("cornell", &cornell, true), ("cornell", &cornell, false), ("random", &random, true)] {
            let r = stability::long_run(scene, device, 12, 64, 1000, occlusion).unwrap();
            assert!(r.finite, "{device:?} {name} occlusion {occlusion}: non-finite value after 1000 steps");
            assert!(r.bounded(), "{device:?} {name} occlusion {occlusion}: {r:?}");
            eprintln!("{device:?} {name} occlusion {occlusion}: {r:?}");
        }
    }
}

fn leak(scene: &LeakScene, cfg: Config, lookup: Lookup) -> Leak {
    let g = Lpv::new(cfg).unwrap().compute(&scene.scene).unwrap();
    stability::measure_leak(&g, scene, lookup)
}

#[test]
fn the_leak_scene_has_a_lit_and_a_dark_room_and_a_sub_cell_wall() {
    let s = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let spec = stability::leak_grid(true).unwrap();
    assert!(s.wall < 0.25 * spec.cell_size, "wall {} vs cell {}", s.wall, spec.cell_size);
    // The wall's centre (x = 0) is in the middle of a cell.
    let u = (0.0 - spec.origin.x) / spec.cell_size;
    assert!((u.fract() - 0.5).abs() < 1e-4, "wall at cell coordinate {u}");
    // No direct light reaches the dark room: every VPL is in the lit room.
    let cfg = stability::leak_config(Device::Cpu, true, true).unwrap();
    let texels = lpv::cpu::rsm::render(&s.scene.triangles, &lpv::rsm::views_for_lights(&s.scene.lights, s.scene.bounds()), 256);
    let mut lit = 0;
    for (p, nf) in texels.pos_area.iter().zip(&texels.nrm_flag) {
        if nf[3] > 0.0 {
            assert!(p[0] <= -0.5 * LEAK_WALL + 1e-5, "VPL at x = {} outside the lit room", p[0]);
            lit += 1;
        }
    }
    assert!(lit > 1000, "{lit} VPLs");
    let g = Lpv::new(cfg).unwrap().compute(&s.scene).unwrap();
    assert!(g.stats.vpls_outside == 0 && g.stats.injected_flux[0] > 0.0);
}

#[test]
fn the_default_lookup_is_the_plain_irradiance_half_a_cell_out() {
    let s = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let g = Lpv::new(stability::leak_config(Device::Cpu, true, true).unwrap()).unwrap().compute(&s.scene).unwrap();
    let h = 0.5 * g.spec.cell_size;
    for (p, n) in s.dark.surface_samples(3).into_iter().chain(s.lit.surface_samples(3)) {
        assert_eq!(stability::irradiance_lookup(&g, p, n, Lookup::default()), g.irradiance(p + h * n, n));
        let damped = stability::irradiance_lookup(&g, p, n, Lookup { derivative_damping: true, ..Lookup::default() });
        let plain = g.irradiance(p + h * n, n);
        for c in 0..3 {
            assert!(damped[c] <= plain[c] && damped[c] >= plain[c].min(0.0), "damping must only scale down: {damped} vs {plain}");
        }
    }
}

#[test]
fn the_geometry_volume_leaks_less_than_no_occlusion_and_every_mitigation_less_than_that() {
    // Measured on PoCL and the twin (identical) with the notes' transport: GV off 0.1215,
    // GV on 0.0762; wall on a cell face 0.1209 / 0.0554; lookup at 1 cell 0.0473, 1.5 cells
    // 0.0363; derivative damping 0.0542; first-step occlusion 0.0720; dark-room GV view
    // 0.0507; directional GV view 0.0767; all combined 0.0213. The default (directional
    // transport, VPLs spread along the surface): GV off 0.1075, on 0.0775; wall on a cell
    // face 0.0597; lookup 1 cell 0.0637; damping 0.0716; first-step occlusion 0.0762;
    // dark-room view 0.0588; directional view 0.0673; combined 0.0502.
    let base = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let plain = Lookup::default();
    let cfg = |occ| stability::leak_config(Device::Cpu, true, occ).unwrap();
    let off = leak(&base, cfg(false), plain).ratio();
    let on = leak(&base, cfg(true), plain).ratio();
    assert!((0.08..=0.16).contains(&off), "GV off leak {off}");
    assert!(on <= 0.75 * off, "GV on {on} vs off {off}");
    let face_on = leak(&base, stability::leak_config(Device::Cpu, false, true).unwrap(), plain).ratio();
    assert!(face_on <= 0.85 * on, "wall on a cell face {face_on} vs mid-cell {on}");

    let g_on = Lpv::new(cfg(true)).unwrap().compute(&base.scene).unwrap();
    let at = |d: f32, damp: bool| stability::measure_leak(&g_on, &base, Lookup { offset_cells: d, derivative_damping: damp }).ratio();
    assert!(at(1.0, false) <= 0.9 * on && at(1.5, false) <= at(1.0, false), "lookup offsets {} {} vs {on}", at(1.0, false), at(1.5, false));
    assert!(at(0.25, false) > on, "a smaller offset leaks more: {}", at(0.25, false));
    assert!(at(0.5, true) < on, "derivative damping {} vs {on}", at(0.5, true));
    // Damping leaves the lit room's mean irradiance as it is (measured: unchanged to 4 digits).
    let lit_damped = stability::measure_leak(&g_on, &base, Lookup { derivative_damping: true, ..plain }).lit;
    let lit_plain = stability::measure_leak(&g_on, &base, plain).lit;
    assert!(lit_damped >= 0.95 * lit_plain, "damping darkened the lit room: {lit_damped} vs {lit_plain}");

    let first = leak(&base, Config { occlusion_first_step: true, ..cfg(true) }, plain).ratio();
    assert!(first < on, "first-step occlusion {first} vs {on}");

    let pt = LeakScene::new(LEAK_WALL, &[stability::gv_point_in_dark_room()]).unwrap();
    let gv_pt = leak(&pt, cfg(true), plain).ratio();
    eprintln!("GV on {on}, dark-room GV view {gv_pt}");
    assert!(gv_pt < on, "dark-room GV view {gv_pt} vs {on}");
    // A directional view of closed rooms sees only their roofs: little help.
    let dir = LeakScene::new(LEAK_WALL, &[stability::gv_directional_from_above()]).unwrap();
    let gv_dir = leak(&dir, cfg(true), plain).ratio();
    assert!((gv_dir - on).abs() <= 0.2 * on, "directional GV view {gv_dir} vs {on}");

    let best = leak(&pt, Config { occlusion_first_step: true, ..cfg(true) }, Lookup { offset_cells: 1.0, derivative_damping: true }).ratio();
    assert!(best <= 0.7 * on, "combined mitigations {best} (GV on {on})");
    eprintln!("leak: off {off:.4} on {on:.4} face {face_on:.4} offset1 {:.4} damp {:.4} first {first:.4} gv-point {gv_pt:.4} gv-dir {gv_dir:.4} best {best:.4}", at(1.0, false), at(0.5, true));
}

#[test]
fn a_zero_power_light_adds_only_geometry_volume() {
    // Through Lpv::compute: the same injected flux, a different (more occluded) grid.
    let base = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let pt = LeakScene::new(LEAK_WALL, &[stability::gv_point_in_dark_room()]).unwrap();
    for device in devices() {
        let cfg = stability::leak_config(device, true, true).unwrap();
        let a = Lpv::new(cfg).unwrap().compute(&base.scene).unwrap();
        let b = Lpv::new(cfg).unwrap().compute(&pt.scene).unwrap();
        // Equal up to summation order: the zero texels shift the split between the 2 private grids.
        let close = |x: [f64; 3], y: [f64; 3]| (0..3).all(|c| (x[c] - y[c]).abs() <= 1e-6 * x[c].abs());
        assert!(close(a.stats.injected_flux, b.stats.injected_flux), "{device:?}: {:?} vs {:?}", a.stats.injected_flux, b.stats.injected_flux);
        assert!(close(a.stats.flux_per_step[0], b.stats.flux_per_step[0]), "{device:?}: step 1 is not occluded");
        assert!(b.stats.flux_per_step.last().unwrap()[0] < a.stats.flux_per_step.last().unwrap()[0], "{device:?}: the extra GV blocks nothing");
        assert!(b.stats.vpl_count > a.stats.vpl_count, "{device:?}: the zero light's texels are counted as VPLs of zero flux");
        // Alone, a zero light gives a zero grid (tests/invariants.rs) — GV without light.
        let dark = Scene::new(pt.scene.triangles.clone(), vec![stability::gv_point_in_dark_room()]).unwrap();
        let z = Lpv::new(cfg).unwrap().compute(&dark).unwrap();
        assert!(z.data.iter().all(|&v| v == 0.0));
    }
}

#[test]
fn leak_ratios_are_the_same_on_the_twin_and_opencl() {
    if common::opencl().is_none() {
        return;
    }
    let base = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let cpu = leak(&base, stability::leak_config(Device::Cpu, true, true).unwrap(), Lookup::default());
    let cl = leak(&base, stability::leak_config(Device::OpenCl, true, true).unwrap(), Lookup::default());
    assert_eq!(cpu, cl);
}

#[test]
fn frames_are_deterministic_and_the_twin_equals_opencl() {
    let cfg = Config { grid: GridPlacement::FitScene { cells: 16 }, rsm_resolution: 128, steps: 8, ..Config::default() };
    let d = stability::determinism(&common::cornell(), cfg, Device::Auto).unwrap();
    assert!(d.ok(), "{d:?}");
    assert!(d.cpu_runs_identical);
    if common::opencl().is_some() {
        // Measured on PoCL 3.1: bit-identical (the README promises the propagation tolerance).
        assert_eq!(d.opencl_runs_identical, Some(true));
        assert!(d.cpu_vs_opencl_worst_ratio_to_tolerance.unwrap() <= 1.0);
    }
}

#[test]
fn lpv_stability_writes_the_figures() {
    let out = common::Scratch::new("stability");
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["stability", "--flicker-frames", "4", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}\n{}", stdout, String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("leak_ratio_gv_on") && stdout.contains("flux_gain_per_step"), "{stdout}");
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("stability.json")).unwrap()).unwrap();
    let g = &j["flux_gain_per_step"];
    assert!(g["max_abs_deviation"].as_f64().unwrap() <= 1e-6, "{g}");
    assert!(g["min"].as_f64().unwrap() <= g["max"].as_f64().unwrap());
    assert!(j["flux_gain_per_step_occluded_max"].as_f64().unwrap() <= 1.0 + 1e-6);
    assert_eq!(j["finite_after_1000_steps"], serde_json::json!(true));
    assert_eq!(j["deterministic"], serde_json::json!(true));
    let (off, on) = (j["leak_ratio_gv_off"].as_f64().unwrap(), j["leak_ratio_gv_on"].as_f64().unwrap());
    assert!(on < off, "{on} {off}");
    for k in ["leak_ratio_gv_on_derivative_damping", "leak_ratio_gv_on_lookup_offset_1_cell", "leak_ratio_gv_on_extra_gv_point_view_dark_room", "leak_ratio_gv_on_occlusion_first_step", "leak_ratio_gv_on_combined"] {
        assert!(j[k].as_f64().unwrap() < on, "{k}: {} vs {on}", j[k]);
    }
    // Not measured here: they need the path tracer and the camera renderer.
    // The path-traced leak is exactly 0 (opaque wall, closed rooms).
    assert_eq!(j["leak_ratio_reference"].as_f64().unwrap(), 0.0);
    assert!(j["leak_reference_detail"]["lit_mean_irradiance"].as_f64().unwrap() > 0.1);
    assert_eq!(j["flicker_frames"], serde_json::json!(4));
    for k in ["flicker_ratio", "flicker_ratio_spot_grid_follows_light_unsnapped", "flicker_ratio_spot_grid_follows_light_snapped", "flicker_ratio_spot_rsm_texel_snapped", "flicker_ratio_directional", "flicker_ratio_directional_rsm_texel_snapped", "flicker_ratio_spot_rotating"] {
        let d = &j["flicker_detail"][k];
        assert!(j[k].as_f64().unwrap().is_finite() && d["reference_mean_relative_change"].as_f64().unwrap() > 0.0, "{k}: {d}");
    }
    assert!(j["flicker_ratio"].as_f64().unwrap() > 1.5 && j["flicker_target_met"] == serde_json::json!(false));
    // Pop-aware: the largest frame change over the reference's largest, headline and per
    // variant (the detail's two maxima divided).
    let d = &j["flicker_detail"]["flicker_ratio"];
    let want = d["lpv_max_relative_change"].as_f64().unwrap() / d["reference_max_relative_change"].as_f64().unwrap();
    assert!((j["flicker_max_change_ratio"].as_f64().unwrap() - want).abs() <= 1e-12 * want, "{}", j["flicker_max_change_ratio"]);
    assert_eq!(d["max_change_ratio"], j["flicker_max_change_ratio"]);
    assert!(want > 0.0);
}

#[test]
fn the_path_traced_leak_is_zero() {
    // The wall is opaque and both rooms are closed: every shadow ray from a bounce point in
    // the dark room to the spot is blocked, so the dark room's estimate is exactly 0.
    let base = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let r = stability::measure_leak_reference(&base, 4, 32, stability::REFERENCE_SEED);
    // (`lpv stability`: 8×8 samples per face at 256 spp, lit 2.4816 W/m², dark exactly 0.)
    eprintln!("reference leak: lit {} dark {}", r.lit, r.dark);
    assert!(r.lit > 0.1, "lit room {}", r.lit);
    assert_eq!(r.dark, 0.0);
    assert_eq!(r.ratio(), 0.0);
}

#[test]
fn flicker_of_a_slowly_moving_light() {
    // Small version of `lpv stability`'s measurement (20 frames, 32² image, 16 spp; the
    // full one is 100 frames, 64², 32 spp); CPU twin = OpenCL. The snapped grid makes no
    // whole-cell jump in 20 frames, so it equals the fitted grid. Figures below.
    let s = stability::FlickerSettings { frames: 20, image: 32, cells: 32, rsm: 256, steps: 8, spp: 16 };
    let v = stability::flicker(&common::cornell(), Device::Cpu, s).unwrap();
    for f in &v {
        eprintln!("{:<50} ratio {:.3} lpv {:.3e} ref {:.3e} distinct {}", f.key, f.ratio(), f.lpv_change, f.reference_change, f.distinct_lpv_frames);
    }
    let r = |k: &str| v.iter().find(|f| f.key == k).unwrap_or_else(|| panic!("no {k}"));
    let keys = ["flicker_ratio", "flicker_ratio_spot_grid_follows_light_unsnapped", "flicker_ratio_spot_grid_follows_light_snapped", "flicker_ratio_spot_rsm_texel_snapped", "flicker_ratio_directional", "flicker_ratio_directional_rsm_texel_snapped", "flicker_ratio_spot_rotating"];
    assert_eq!(v.iter().map(|f| f.key.as_str()).collect::<Vec<_>>(), keys);
    for f in &v {
        assert!(f.reference_change > 1e-4 && f.lpv_change.is_finite(), "{f:?}");
    }
    let fitted = r("flicker_ratio").ratio();
    // The plain LPV flickers far more than the path-traced image: the target 1.5 is not met.
    // Measured with the default (directional transport, VPLs spread linearly along the
    // surface): fitted 8.04, following 8.43, texel snapped 1.23, directional 5.97,
    // directional snapped 2.39. Directional transport with nearest-cell VPLs: 17.66 /
    // 13.22 / 1.50 / 14.89 / 4.46; the notes' transport, nearest cell: 8.81 / 5.83 / 0.95 /
    // 5.40 / 1.80.
    assert!((4.0..=15.0).contains(&fitted), "spot, fitted grid: {fitted}");
    assert!(fitted > stability::FLICKER_TARGET);
    let follow = r("flicker_ratio_spot_grid_follows_light_unsnapped").ratio();
    // With VPLs spread along the surface, moving the grid no longer helps: it only adds the
    // grid's own resampling to the light's motion.
    assert!((0.8 * fitted..=1.3 * fitted).contains(&follow) && follow > stability::FLICKER_TARGET, "grid following the spot: {follow} vs {fitted}");
    // 20 frames move the spot 0.2 cell: the snapped grid never jumps, i.e. it is the fitted grid.
    assert_eq!(r("flicker_ratio_spot_grid_follows_light_snapped").ratio(), fitted);
    let texel = r("flicker_ratio_spot_rsm_texel_snapped");
    assert!(texel.ratio() <= 1.5, "spot quantised to RSM texels: {}", texel.ratio());
    assert!(texel.distinct_lpv_frames >= 2 && texel.distinct_lpv_frames < s.frames, "{texel:?}");
    // …but it changes in jumps: the held light pops by far more than the reference ever
    // changes in one frame (`lpv stability`: 1.9e-2 vs at most 2.0e-3).
    assert!(texel.lpv_max_change > 5.0 * texel.reference_max_change, "{texel:?}");
    let dir = r("flicker_ratio_directional").ratio();
    assert!((2.5..=12.0).contains(&dir), "directional: {dir}");
    let dir_q = r("flicker_ratio_directional_rsm_texel_snapped").ratio();
    assert!(dir_q <= 0.5 * dir && dir_q > 1.0, "directional quantised: {dir_q} vs {dir}");
    // A spot rotating by 0.05° per frame: measured 16.6 here (20 frames), 14.6 in `lpv
    // stability` (100 frames): the worst sequence, far from the 1.5 target.
    let rot = r("flicker_ratio_spot_rotating").ratio();
    assert!((8.0..=30.0).contains(&rot) && rot > stability::FLICKER_TARGET, "rotating spot: {rot}");
}

#[test]
fn the_path_traced_change_is_not_monte_carlo_noise() {
    // Correlated sampling (the same seed every frame): the reference's frame-to-frame change
    // hardly depends on spp (measured at 30 frames, 64²: spot 1.097e-3 / 1.148e-3 / 1.115e-3
    // at 8 / 32 / 128 spp), and an unmoving light changes nothing.
    let mut sc = common::cornell();
    sc.camera = Some(lpv::Camera { width: 24, height: 24, ..sc.camera.unwrap() });
    let a = lpv::eval::reference::render_reference(&sc, 8, stability::REFERENCE_SEED).unwrap();
    let b = lpv::eval::reference::render_reference(&sc, 8, stability::REFERENCE_SEED).unwrap();
    assert_eq!(stability::mean_relative_change(&[a.rgb.clone(), b.rgb]), 0.0);
    let c = |spp| {
        let s = stability::FlickerSettings { frames: 6, image: 24, cells: 16, rsm: 64, steps: 4, spp };
        stability::flicker(&sc, Device::Cpu, s).unwrap()[0].reference_change
    };
    let (lo, hi) = (c(8), c(64));
    assert!(lo > 0.0 && (lo / hi - 1.0).abs() <= 0.35, "reference change {lo} at 8 spp vs {hi} at 64");
}
