//! Stability where LPV fails (issue 5): energy and divergence, light leaking through a wall
//! thinner than a cell (GV off/on and mitigations), determinism, and `lpv stability`.
//! The bounds are the measured figures (README "Known limits") with a margin.

#[path = "../../../tests/common/mod.rs"]
mod common;

use lpv::{Config, Device, GridPlacement, Lpv, Scene, Tuning};
use lpv_eval::stability::{self, Leak, LeakScene, Lookup, LEAK_WALL};

on_each_device! {
    fn one_vpl_gains_1_within_1e_6_per_step_in_an_empty_grid(device: Device) {
        // The same single-VPL set-up as tests/invariants.rs, through the function `lpv stability` uses.
        let g = stability::single_vpl_gain(device, stability::FREE_STEPS).unwrap();
        assert_eq!(g.steps, stability::FREE_STEPS as usize);
        assert!(g.max_abs_deviation <= 1e-6, "{device:?}: gain range [{}, {}]", g.min, g.max);
    }
}

on_each_device! {
    fn with_occlusion_no_step_gains_energy_in_random_scenes(device: Device) {
        // Cornell box: tests/invariants.rs. Here: seeded random scenes, occlusion from step 1 or 2.
        for seed in [3u64, 17, 91] {
            let scene = common::random_scene(seed, 60);
            for first in [false, true] {
                let cfg = Config {
                    grid: GridPlacement::FitScene { cells: 14 },
                    rsm_resolution: 64,
                    steps: 24,
                    device,
                    transport: stability::PROPAGATION_TRANSPORT,
                    ..Config::default()
                };
                let g = Lpv::with_tuning(cfg, Tuning { occlusion_first_step: first, ..Tuning::default() })
                    .unwrap()
                    .compute(&scene)
                    .unwrap();
                let gains = stability::frame_gains(&g);
                assert!(
                    gains.max <= 1.0 + 1e-6,
                    "{device:?} seed {seed} first-step occlusion {first}: max gain {}",
                    gains.max
                );
                // Occlusion really removes light somewhere along the way.
                assert!(gains.min < 0.999, "{device:?} seed {seed}: min gain {}", gains.min);
            }
        }
    }
}

on_each_device! {
    fn a_thousand_steps_stay_finite_and_bounded(device: Device) {
        let cornell = common::cornell();
        let random = common::random_scene(5, 60);
        for (name, scene, occlusion) in
            [("cornell", &cornell, true), ("cornell", &cornell, false), ("random", &random, true)]
        {
            let r = stability::long_run(scene, device, 12, 64, 1000, occlusion).unwrap();
            assert!(r.finite, "{device:?} {name} occlusion {occlusion}: non-finite value after 1000 steps");
            assert!(r.bounded(), "{device:?} {name} occlusion {occlusion}: {r:?}");
            eprintln!("{device:?} {name} occlusion {occlusion}: {r:?}");
        }
    }
}

fn leak(scene: &LeakScene, (cfg, tuning): (Config, Tuning), lookup: Lookup) -> Leak {
    let g = Lpv::with_tuning(cfg, tuning).unwrap().compute(&scene.scene).unwrap();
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
    let texels =
        lpv::cpu::rsm::render(&s.scene.triangles, &lpv::rsm::views_for_lights(&s.scene.lights, s.scene.bounds()), 256);
    let mut lit = 0;
    for (p, nf) in texels.pos_area.iter().zip(&texels.nrm_flag) {
        if nf[3] > 0.0 {
            assert!(p[0] <= -0.5 * LEAK_WALL + 1e-5, "VPL at x = {} outside the lit room", p[0]);
            lit += 1;
        }
    }
    assert!(lit > 1000, "{lit} VPLs");
    let g = Lpv::with_tuning(cfg.0, cfg.1).unwrap().compute(&s.scene).unwrap();
    assert!(g.stats.vpls_outside == 0 && g.stats.injected_flux[0] > 0.0);
}

#[test]
fn the_default_lookup_is_the_plain_irradiance_half_a_cell_out() {
    let s = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let (c, t) = stability::leak_config(Device::Cpu, true, true).unwrap();
    let g = Lpv::with_tuning(c, t).unwrap().compute(&s.scene).unwrap();
    let h = 0.5 * g.spec.cell_size;
    for (p, n) in s.dark.surface_samples(3).into_iter().chain(s.lit.surface_samples(3)) {
        assert_eq!(stability::irradiance_lookup(&g, p, n, Lookup::default()), g.irradiance(p + h * n, n));
        let damped = stability::irradiance_lookup(&g, p, n, Lookup { derivative_damping: true, ..Lookup::default() });
        let plain = g.irradiance(p + h * n, n);
        for c in 0..3 {
            assert!(
                damped[c] <= plain[c] && damped[c] >= plain[c].min(0.0),
                "damping must only scale down: {damped} vs {plain}"
            );
        }
    }
}

#[test]
fn the_geometry_volume_leaks_less_than_no_occlusion_and_every_mitigation_less_than_that() {
    // The default transport (the gather's probe hierarchy with surface planes, placed by
    // the scene's triangles, scene occluders and two-sided cells), read at its default
    // offset (0.875 cells), measured (2026-12-24, decision 0030): GV off 0.1488, GV on
    // 0.0335, 3 bands 0.0328, wall on a cell face 0.1466 / 0.0296, lookup at 0.25 / 1 / 1.5
    // cells 0.0381 / 0.0332 / 0.0321, damping 0.0330, dark-room GV view 0.0135, directional
    // GV view 0.0300, all combined 0.0123. Before the two-sided cells, at 1 cell
    // (decision 0022; this grid is under
    // AUTO_BANDS_MIN_CELLS: 2 bands): GV off 0.1488, GV on 0.0466 (the target 0.05:
    // met); wall on a cell face 0.1463 / 0.0299; lookup at 0.25 / 1.5 cells 0.2457 /
    // 0.0493; derivative damping 0.0463; dark-room GV view 0.0261; directional GV view
    // 0.0437; all combined 0.0258. With 3 bands (checked below, their bounds, 0024): GV on
    // 0.0371. With decision 0020's occluder overlap of the coarser probes:
    // GV on 0.0429, face 0.0268, combined 0.0249. The full march: GV off
    // 0.1690, GV on 0.0467, face 0.1868 / 0.0343, 0.25 / 1.5 cells 0.2075 / 0.0478, damping
    // 0.0456, dark-room view 0.0238, directional view 0.0452, combined 0.0226. (Planes from the RSM surfels alone:
    // GV on 0.0387, 0.25 cell 0.0690. The gather before the planes, at 0.75 cell: GV on
    // 0.0783, face 0.0901, dark-room view 0.0218, combined 0.0198.) Directional propagation (half-cell lookup):
    // GV off 0.1075, on 0.0775, first-step occlusion 0.0762 (the notes' transport: 0.1215 /
    // 0.0762 / 0.0720).
    let base = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let plain = Lookup::for_config(stability::leak_config(Device::Cpu, true, true).unwrap());
    assert_eq!(plain.offset_cells, lpv::config::SIDED_READ_OFFSET_CELLS);
    let cfg = |occ| stability::leak_config(Device::Cpu, true, occ).unwrap();
    let off = leak(&base, cfg(false), plain).ratio();
    let on = leak(&base, cfg(true), plain).ratio();
    assert!((0.13..=0.20).contains(&off), "GV off leak {off}");
    assert!((0.03..=0.05).contains(&on) && on <= off / 3.0, "GV on {on} vs off {off}");
    // The default's 3 bands (a finer grid's automatic bands) keep the target.
    let (c3, t3) = cfg(true);
    let on3 = leak(&base, (Config { bands: 3, ..c3 }, t3), plain).ratio();
    eprintln!("GV on, 3 bands: {on3}");
    // Measured 0.0235: a 3-band first bounce's unlit surfaces are more opaque (decision 0039).
    assert!((0.015..=0.05).contains(&on3), "GV on, 3 bands: {on3}");
    let face = |occ| leak(&base, stability::leak_config(Device::Cpu, false, occ).unwrap(), plain).ratio();
    let (face_off, face_on) = (face(false), face(true));
    assert!(
        (0.13..=0.23).contains(&face_off) && (0.025..=0.045).contains(&face_on),
        "wall on a cell face: off {face_off} on {face_on}"
    );

    let (c_on, t_on) = cfg(true);
    let g_on = Lpv::with_tuning(c_on, t_on).unwrap().compute(&base.scene).unwrap();
    let at = |d: f32, damp: bool| {
        stability::measure_leak(&g_on, &base, Lookup { offset_cells: d, derivative_damping: damp }).ratio()
    };
    // The default lookup: the same figure.
    assert_eq!(at(lpv::config::SIDED_READ_OFFSET_CELLS, false), on);
    // Past a cell the offset hardly matters; closer, the read reaches the cells the wall's
    // planes split, where the two-sided cells give it the dark room's side (one-sided, a
    // quarter cell leaked 5× more).
    assert!((0.9 * on..=1.15 * on).contains(&at(1.5, false)), "lookup offset 1.5: {} vs {on}", at(1.5, false));
    assert!(at(0.25, false) <= 1.5 * on, "a quarter-cell lookup leaks {} against {on}", at(0.25, false));
    // Damping band 1 hardly changes the leak (and with band 2 it no longer lowers it).
    let damped = stability::measure_leak(&g_on, &base, Lookup { derivative_damping: true, ..plain }).ratio();
    assert!((damped / on - 1.0).abs() <= 0.05, "derivative damping {damped} vs {on}");
    // Damping leaves the lit room's mean irradiance as it is (measured: unchanged to 4 digits).
    let lit_damped = stability::measure_leak(&g_on, &base, Lookup { derivative_damping: true, ..plain }).lit;
    let lit_plain = stability::measure_leak(&g_on, &base, plain).lit;
    assert!(lit_damped >= 0.95 * lit_plain, "damping darkened the lit room: {lit_damped} vs {lit_plain}");

    // First-step occlusion only exists for propagation: measured on the directional one.
    let prop = stability::PROPAGATION_TRANSPORT;
    let pcfg = |occ| stability::leak_config_with(Device::Cpu, true, occ, prop).unwrap();
    let pplain = Lookup::for_config(stability::leak_config_with(Device::Cpu, true, true, prop).unwrap());
    let d_off = leak(&base, pcfg(false), pplain).ratio();
    let d_on = leak(&base, pcfg(true), pplain).ratio();
    assert!(
        (0.08..=0.14).contains(&d_off) && (0.06..=0.10).contains(&d_on) && d_on < d_off,
        "directional: off {d_off} on {d_on}"
    );
    let first_step = |(c, t): (Config, Tuning)| (c, Tuning { occlusion_first_step: true, ..t });
    let first = leak(&base, first_step(pcfg(true)), pplain).ratio();
    assert!(first < d_on && first >= 0.9 * d_on, "first-step occlusion {first} vs {d_on}");
    // …and is a no-op for the gather.
    assert_eq!(leak(&base, first_step(cfg(true)), plain).ratio(), on);

    let pt = LeakScene::new(LEAK_WALL, &[stability::gv_point_in_dark_room()]).unwrap();
    let gv_pt = leak(&pt, cfg(true), plain).ratio();
    eprintln!("GV on {on}, dark-room GV view {gv_pt}");
    // The extra view's surfels cover the wall's dark side: they halve the leak.
    assert!(gv_pt <= 0.6 * on, "dark-room GV view {gv_pt} vs {on}");
    // A directional view of closed rooms sees only their roofs: little help.
    let dir = LeakScene::new(LEAK_WALL, &[stability::gv_directional_from_above()]).unwrap();
    let gv_dir = leak(&dir, cfg(true), plain).ratio();
    assert!(gv_dir < on && gv_dir >= 0.85 * on, "directional GV view {gv_dir} vs {on}");

    let best = leak(&pt, first_step(cfg(true)), Lookup { offset_cells: 1.0, derivative_damping: true }).ratio();
    assert!(best <= 0.6 * on && best <= 0.03, "combined mitigations {best} (GV on {on})");
    eprintln!(
        "leak: off {off:.4} on {on:.4} face {face_off:.4}/{face_on:.4} offset0.25 {:.4} offset1 {:.4} \
         offset1.5 {:.4} damp {damped:.4} directional {d_off:.4}/{d_on:.4} first {first:.4} \
         gv-point {gv_pt:.4} gv-dir {gv_dir:.4} best {best:.4}",
        at(0.25, false),
        at(1.0, false),
        at(1.5, false)
    );
}

on_each_device! {
    fn a_zero_power_light_adds_only_geometry_volume(device: Device) {
        // Through Lpv::compute: the same injected flux, a different (more occluded) grid. On the
        // directional propagation, whose per-step flux shows where the extra GV blocks light;
        // with the gather the extra view lowers the dark room's leak (the test above).
        let base = LeakScene::new(LEAK_WALL, &[]).unwrap();
        let pt = LeakScene::new(LEAK_WALL, &[stability::gv_point_in_dark_room()]).unwrap();
        let (c, t) = stability::leak_config_with(device, true, true, stability::PROPAGATION_TRANSPORT).unwrap();
        let a = Lpv::with_tuning(c, t).unwrap().compute(&base.scene).unwrap();
        let b = Lpv::with_tuning(c, t).unwrap().compute(&pt.scene).unwrap();
        // Equal up to summation order: the zero texels shift the split between the 2 private grids.
        let close = |x: [f64; 3], y: [f64; 3]| (0..3).all(|c| (x[c] - y[c]).abs() <= 1e-6 * x[c].abs());
        assert!(
            close(a.stats.injected_flux, b.stats.injected_flux),
            "{device:?}: {:?} vs {:?}",
            a.stats.injected_flux,
            b.stats.injected_flux
        );
        assert!(close(a.stats.flux_per_step[0], b.stats.flux_per_step[0]), "{device:?}: step 1 is not occluded");
        assert!(
            b.stats.flux_per_step.last().unwrap()[0] < a.stats.flux_per_step.last().unwrap()[0],
            "{device:?}: the extra GV blocks nothing"
        );
        assert!(
            b.stats.vpl_count > a.stats.vpl_count,
            "{device:?}: the zero light's texels are counted as VPLs of zero flux"
        );
        // Alone, a zero light gives a zero grid (tests/invariants.rs) — GV without light.
        let dark = Scene::new(pt.scene.triangles.clone(), vec![stability::gv_point_in_dark_room()]).unwrap();
        let z = Lpv::with_tuning(c, t).unwrap().compute(&dark).unwrap();
        assert!(z.data.iter().all(|&v| v == 0.0));
    }
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn leak_ratios_are_the_same_on_the_twin_and_opencl() {
    let base = LeakScene::new(LEAK_WALL, &[]).unwrap();
    let cpu = leak(&base, stability::leak_config(Device::Cpu, true, true).unwrap(), Lookup::default());
    let cl = leak(&base, stability::leak_config(Device::OpenCl, true, true).unwrap(), Lookup::default());
    assert_eq!(cpu, cl);
}

/// The determinism check's frame (the Cornell box, 16 cells, RSM 128², 8 steps).
fn determinism_config() -> Config {
    Config { grid: GridPlacement::FitScene { cells: 16 }, rsm_resolution: 128, steps: 8, ..Config::default() }
}

#[test]
fn frames_are_deterministic_on_the_twin() {
    let d = stability::determinism(&common::cornell(), determinism_config(), Device::Cpu).unwrap();
    assert!(d.ok(), "{d:?}");
    assert!(d.cpu_runs_identical);
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn frames_are_deterministic_and_the_twin_equals_opencl() {
    let d = stability::determinism(&common::cornell(), determinism_config(), Device::OpenCl).unwrap();
    assert!(d.ok(), "{d:?}");
    assert!(d.cpu_runs_identical);
    // Measured on PoCL 3.1: bit-identical (the README promises the propagation tolerance).
    assert_eq!(d.opencl_runs_identical, Some(true));
    assert!(d.cpu_vs_opencl_worst_ratio_to_tolerance.unwrap() <= 1.0);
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
    // Small version of `lpv stability`'s measurement on the default transport (the gather):
    // 20 frames, 32² image, 16 cells, 16 spp; the camera moves 0.2 of the finest cascade's
    // cell per frame (4 cells in all), its reference at 64 spp (the full one: 100 frames,
    // 64², 32 cells, 32 spp, 0.05 cell, 512 spp). CPU twin = OpenCL. The snapped grid makes
    // no whole-cell jump in 20 frames, so it equals the fitted grid. Figures below.
    let s = stability::FlickerSettings {
        frames: 20,
        image: 32,
        cells: 16,
        rsm: 256,
        steps: 8,
        spp: 16,
        camera_step_cells: 0.2,
        camera_spp: 64,
    };
    let v = stability::flicker(&common::cornell(), Device::Cpu, s).unwrap();
    for f in &v {
        eprintln!(
            "{:<50} ratio {:.3} max-change ratio {:.3} lpv {:.3e} ref {:.3e} distinct {} moves {} {:?} \
             max at moves {:.3e} max {:.3e}",
            f.key,
            f.ratio(),
            stability::max_change_ratio(f),
            f.lpv_change,
            f.reference_change,
            f.distinct_lpv_frames,
            f.grid_moves,
            f.cascade_moves,
            f.lpv_max_change_at_grid_moves,
            f.lpv_max_change
        );
    }
    let r = |k: &str| v.iter().find(|f| f.key == k).unwrap_or_else(|| panic!("no {k}"));
    assert_eq!(v.iter().map(|f| f.key.as_str()).collect::<Vec<_>>(), common::FLICKER_KEYS);
    for f in &v {
        assert!(f.reference_change > 1e-4 && f.lpv_change.is_finite(), "{f:?}");
        assert_eq!(f.transport, lpv::Transport::Gather);
    }
    let mcr = |k: &str| stability::max_change_ratio(r(k));
    // Measured here (ratio / max-change ratio; 16 cells: 2 bands, decision 0023) with the
    // probe hierarchy (the default since 2026-12-24, decision 0022): spot 0.887 / 0.665,
    // grid following the spot 2.012 / 1.829, texel-snapped 0.695 / 3.60, directional 1.250 /
    // 1.92, directional snapped 1.290 / 4.89, rotating spot 1.173 / 1.93, point light 1.113 /
    // 1.200; blend off 1.258 / 1.009, 3.605 / 5.01, 3.378 / 1.71, point 1.858 / 2.33 (its
    // smoother far field flickers less without the blend, so the blend gains less); camera
    // moving with cascades 0.585 / 0.747, with the fitted grid 0.452 / 0.585. With 3 bands
    // (the 32-cell default; bounds 3, 8 then): spot 0.854, blend off 1.182, directional
    // 1.067, rotating 1.143, point 1.078. With decision 0020's overlap: spot 0.911 / 0.697, following 2.066,
    // directional 1.293 / 2.02, rotating 1.196 / 2.01, point 1.145 / 1.234; blend off 1.311,
    // 3.764, 3.581, 1.903. The full march before it, with the RSM lattice blend (the default)
    // and the scene occluders fading out with the surfels' coverage: spot 1.084 / 1.143,
    // grid following the spot 2.652 / 1.935, spot texel-snapped 0.779 / 3.94, directional
    // 1.499 / 2.33, directional snapped 1.379 / 5.25, rotating spot 1.335 / 2.55, point light
    // 0.896 / 1.172; blend off 1.725 / 1.290, 3.916 / 5.13, 4.525 / 2.16, point 2.031 /
    // 3.118; camera moving with cascades 0.648 / 0.835,
    // with the fitted grid 0.634 / 0.808. Before the blend and the fading occluders (the
    // gather's planes placed by the scene's triangles): spot 1.758 / 1.311, following 2.988,
    // texel-snapped 0.707 / 3.58, directional 3.923 / 5.12, directional snapped 2.138 /
    // 11.6, rotating 4.618 / 2.191. The full `lpv stability` (32 cells, 100 frames):
    // docs/STABILITY.md. The directional propagation at 32 cells gave 8.04 / 8.43 / 1.23 /
    // 5.97 / 2.39 / 16.6 for the first six and the rotating spot. The clamped-radiance read
    // (decision 0031) lowered every ratio here: spot 0.887 / 0.704 → 0.853 / 0.658,
    // directional 1.198 / 1.793 → 0.964 / 1.552, its texel-snapped 1.222 → 0.984, without
    // the blend 3.665 / 4.94 → 3.006 / 4.11, rotating spot 1.152 → 1.106, point light
    // 1.144 → 1.069 (the bounds' lower ends moved with them). The clamped-incoming read
    // (decision 0032) moved the full run's ratios by 2 % or less (spot 0.908 → 0.891). The
    // own cell's hidden lobe (decision 0038) took the directional light's 0.964 / 1.552 to
    // 0.923 / 1.110: its corner cells' outside light had popped as the light turned.
    let fitted = r("flicker_ratio").ratio();
    assert!(
        (0.7..=1.4).contains(&fitted) && mcr("flicker_ratio") <= 2.0,
        "spot, fitted grid: {fitted} (max-change ratio {})",
        mcr("flicker_ratio")
    );
    let off = r("flicker_ratio_rsm_blend_off").ratio();
    assert!((1.1..=2.2).contains(&off) && fitted <= 0.8 * off, "spot without the blend: {off} (with: {fitted})");
    let follow = r("flicker_ratio_spot_grid_follows_light_unsnapped").ratio();
    // Moving the grid does not help: it adds the grid's own resampling to the light's
    // motion (and moves the grid against the blend's lattice, which is fixed in space).
    assert!((fitted..=3.5 * fitted).contains(&follow), "grid following the spot: {follow} vs {fitted}");
    // 20 frames move the spot 0.19 cell: the snapped grid never jumps, i.e. it is the fitted grid.
    assert_eq!(r("flicker_ratio_spot_grid_follows_light_snapped").ratio(), fitted);
    let texel = r("flicker_ratio_spot_rsm_texel_snapped");
    assert!((0.4..=1.0).contains(&texel.ratio()), "spot quantised to RSM texels: {}", texel.ratio());
    assert!(texel.distinct_lpv_frames >= 2 && texel.distinct_lpv_frames < s.frames, "{texel:?}");
    // …but it changes in jumps: the held light pops by more than the reference ever
    // changes in one frame, which the blend does not.
    assert!(texel.lpv_max_change > 2.0 * texel.reference_max_change, "{texel:?}");
    assert!(
        mcr("flicker_ratio_spot_rsm_texel_snapped") > 2.0 * mcr("flicker_ratio"),
        "the quantised spot pops, the blended one does not"
    );
    let dir = r("flicker_ratio_directional").ratio();
    assert!(
        (0.8..=1.8).contains(&dir) && (1.0..=3.0).contains(&mcr("flicker_ratio_directional")),
        "directional: {dir} (max-change ratio {})",
        mcr("flicker_ratio_directional")
    );
    let dir_off = r("flicker_ratio_directional_rsm_blend_off").ratio();
    assert!(
        (2.5..=5.0).contains(&dir_off) && (3.5..=8.0).contains(&mcr("flicker_ratio_directional_rsm_blend_off")),
        "directional without the blend: {dir_off}"
    );
    let dir_q = r("flicker_ratio_directional_rsm_texel_snapped").ratio();
    assert!(dir_q > dir && dir_q < dir_off, "directional quantised: {dir_q} vs {dir} blended, {dir_off} unblended");
    assert!(
        mcr("flicker_ratio_directional_rsm_texel_snapped") > mcr("flicker_ratio_directional"),
        "the quantised light pops"
    );
    let rot = r("flicker_ratio_spot_rotating").ratio();
    assert!(
        (1.0..=1.8).contains(&rot) && (1.5..=3.0).contains(&mcr("flicker_ratio_spot_rotating")),
        "rotating spot: {rot} (max-change ratio {})",
        mcr("flicker_ratio_spot_rotating")
    );
    let point = r("flicker_ratio_point").ratio();
    let point_off = r("flicker_ratio_point_rsm_blend_off").ratio();
    assert!(
        (0.6..=1.3).contains(&point) && mcr("flicker_ratio_point") <= 2.0,
        "point light: {point} (max-change ratio {})",
        mcr("flicker_ratio_point")
    );
    assert!(
        (1.5..=2.6).contains(&point_off) && point <= 0.65 * point_off,
        "point light without the blend: {point_off} (with: {point})"
    );
    let rot_off = r("flicker_ratio_spot_rotating_rsm_blend_off").ratio();
    assert!(
        (3.0..=7.5).contains(&rot_off) && rot <= 0.5 * rot_off,
        "rotating spot without the blend: {rot_off} (with: {rot})"
    );
    // The animated mode (temporal 8) on the three target sequences: the flicker targets
    // hold (measured here 0.793 / 1.188, 1.292 / 1.634, 0.901 / 0.704; the full run of
    // 2026-12-24, 32 cells, 3 bands: 0.914 / 1.59, 0.961 / 1.32, 0.883 / 1.11), and once it
    // has had 16 frames each image is within 0.03 of the complete frame's (the full run:
    // 0.014, 0.011, 0.008). The fast preset's animated mode (temporal 4) keeps the same
    // bounds against its own complete frames (measured here 0.895 / 1.039, 1.363 / 1.450,
    // 1.101 / 1.308; the full run 1.119 / 3.02, 1.229 / 2.41, 1.110 / 1.81, within 0.012,
    // 0.012, 0.008).
    let animated: Vec<&str> = common::FLICKER_KEYS
        .into_iter()
        .filter(|k| k.starts_with("flicker_ratio_animated") && !k.contains("bounces"))
        .collect();
    assert_eq!(animated.len(), 6, "{animated:?}");
    for k in animated {
        let f = r(k);
        assert!(
            f.ratio() <= stability::FLICKER_TARGET && mcr(k) <= stability::FLICKER_MAX_CHANGE_TARGET,
            "{k}: {} (max-change ratio {})",
            f.ratio(),
            mcr(k)
        );
        assert_eq!(f.vs_complete.len(), s.frames, "{k}");
        // The first frame is complete: the same rays as the full frame's, summed as k parts
        // (so rounding only: measured 7e-8).
        assert!(f.vs_complete[0] < 1e-5, "{k}: the first frame is complete ({})", f.vs_complete[0]);
        // Within the target's 0.03 of the complete frames once converged, except the
        // directional light here: this 20-frame sequence moves it 5× as far per frame as the
        // run's 100 frames, and the complete image's own largest steps come at frames 15–17
        // (its RSM blend's views change), which the animated mode follows over k frames
        // (measured here 0.041 at frame 16, 0.028 by frame 19; the full run 0.013).
        let bound = if k.ends_with("directional") { 0.05 } else { stability::ANIMATED_TOLERANCE };
        let e = stability::converged_error(&f.vs_complete);
        assert!(e > 0.0 && e <= bound, "{k}: {e} against the complete frames");
    }
    assert!(v.iter().filter(|f| !f.key.contains("animated")).all(|f| f.vs_complete.is_empty()));
    // All bounces (issue 27), against the path tracer's all-bounce frames. Complete frames
    // keep the flicker targets (measured here 0.804 / 0.618, 1.068 / 1.635, 1.016 / 2.209;
    // the full run 0.964 / 3.15, 0.718 / 1.19, 0.817 / 2.41). The animated mode with all
    // bounces keeps the ratio target in the full run (1.191 / 4.20, 1.310 / 4.23, 1.194 /
    // 3.45) but not its max-change ratio; this 20-frame run, 5× the motion per frame, is
    // mostly its first 2k frames (here 1.520 / 1.657, 1.711 / 1.274, 3.183 / 3.301;
    // decision 0025). Bounded here so that a change shows.
    for k in ["flicker_ratio_bounces_spot", "flicker_ratio_bounces_directional", "flicker_ratio_bounces_spot_rotating"]
    {
        assert!(
            r(k).ratio() <= stability::FLICKER_TARGET && mcr(k) <= stability::FLICKER_MAX_CHANGE_TARGET,
            "{k}: {} (max-change ratio {})",
            r(k).ratio(),
            mcr(k)
        );
    }
    for (k, bound) in [
        ("flicker_ratio_animated_bounces_spot", 2.0),
        ("flicker_ratio_animated_bounces_directional", 2.5),
        ("flicker_ratio_animated_bounces_spot_rotating", 4.0),
    ] {
        let f = r(k);
        assert!(f.ratio() <= bound && f.vs_complete.len() == s.frames, "{k}: {} against {bound}", f.ratio());
    }

    // The camera moving: the fitted grid never moves (one grid for all frames), the
    // cascades move only after the camera moved more than one of their cells (hysteresis),
    // the outermost (the fitted grid) never.
    let fit = r("flicker_ratio_camera_moving_fitted_grid");
    assert_eq!((fit.grid_moves, fit.distinct_lpv_frames), (0, 1), "{fit:?}");
    let cas = r("flicker_ratio_camera_moving");
    assert_eq!(cas.cascade_moves.len(), 3);
    assert_eq!(cas.distinct_lpv_frames, cas.grid_moves + 1);
    assert!(
        cas.cascade_moves[0] >= 2 && cas.cascade_moves[0] <= 4,
        "finest cascade: {:?} over 4 of its cells",
        cas.cascade_moves
    );
    assert!(cas.cascade_moves[1] <= 2 && cas.cascade_moves[2] == 0, "{:?}", cas.cascade_moves);
    // Both see the same camera path, so the same reference.
    assert_eq!((cas.reference_change, cas.reference_max_change), (fit.reference_change, fit.reference_max_change));
    // The camera's own motion dominates (measured: ratio 0.652 / 0.603, max-change ratio
    // 0.809 / 0.759, the reference's change biased up by Monte Carlo noise since a moving
    // camera decorrelates the paths); the cascades change the LPV image about as much as
    // the fitted grid (1.075× marching to the edge, 0.98× with the merged far field's hard
    // switch, 0.92× with its ramp, the default since 2026-12-20).
    for (f, lo, hi) in [(cas, 0.4, 0.9), (fit, 0.35, 0.85)] {
        assert!((lo..=hi).contains(&f.ratio()) && (0.5..=1.2).contains(&stability::max_change_ratio(f)), "{f:?}");
    }
    // Since 2026-12-24 the fitted grid runs the probe hierarchy, whose image changes less
    // (0.472 against 0.634), the cascades the full march: measured 1.240× (0.92× when both
    // ran the full march).
    let extra = cas.lpv_change / fit.lpv_change;
    assert!((0.8..=1.4).contains(&extra), "cascades vs fitted grid, camera moving: {extra}");
    // A cascade move changes its frame by more than the fitted grid's frame changes.
    let pop = stability::pop_over(cas, fit);
    eprintln!("camera moving: cascades / fitted change {extra:.3}, at cascade moves up to {pop:.3}");
    // Measured 1.106 with every cascade marching to the edge, 1.406 with the merged far
    // field's hard switch (a moved cascade also re-reads the coarser cascade's far field at
    // its new cell centres), 1.154 with its ramp (config::CASCADE_MERGE_RAMP, the default),
    // 1.605 against the fitted grid's probe hierarchy (2026-12-24; its own changes smaller).
    assert!(pop > 1.0 && pop <= 1.8, "pop {pop}");
    assert_eq!(stability::pop_over(fit, cas), 0.0);
}

#[test]
fn the_fitted_grid_does_not_move_with_the_camera() {
    // Through Lpv::compute: the camera path of the camera-moving flicker, first and last frame.
    let sc = common::cornell();
    let (lo, hi) = sc.bounds();
    let cfg = Config {
        grid: GridPlacement::FitScene { cells: 8 },
        rsm_resolution: 32,
        device: Device::Cpu,
        ..Config::default()
    };
    let c0 = stability::flicker_camera(lo, hi, sc.camera.unwrap(), 16);
    let mut lpv = Lpv::new(cfg).unwrap();
    let mut specs = Vec::new();
    for k in [0.0f32, 0.5, 5.0] {
        let d = stability::flicker_camera_direction() * k;
        let cam = lpv::Camera { position: c0.position + d, look_at: c0.look_at + d, ..c0 };
        let g = lpv.compute(&Scene { camera: Some(cam), ..sc.clone() }).unwrap();
        assert!(g.coarser.is_empty());
        specs.push(g.spec);
    }
    assert!(specs.iter().all(|s| *s == specs[0]), "{specs:?}");
}

#[test]
fn the_path_traced_change_is_not_monte_carlo_noise() {
    // Correlated sampling (the same seed every frame): the reference's frame-to-frame change
    // hardly depends on spp (measured at 30 frames, 64²: spot 1.097e-3 / 1.148e-3 / 1.115e-3
    // at 8 / 32 / 128 spp), and an unmoving light changes nothing.
    let mut sc = common::cornell();
    sc.camera = Some(lpv::Camera { width: 24, height: 24, ..sc.camera.unwrap() });
    let a = lpv_eval::reference::render_reference(&sc, 8, stability::REFERENCE_SEED).unwrap();
    let b = lpv_eval::reference::render_reference(&sc, 8, stability::REFERENCE_SEED).unwrap();
    assert_eq!(stability::mean_relative_change(&[a.rgb.clone(), b.rgb]), 0.0);
    let c = |spp| {
        let s = stability::FlickerSettings {
            frames: 6,
            image: 24,
            cells: 8,
            rsm: 64,
            steps: 4,
            spp,
            camera_step_cells: 0.05,
            camera_spp: spp,
        };
        stability::flicker(&sc, Device::Cpu, s).unwrap()[0].reference_change
    };
    let (lo, hi) = (c(8), c(64));
    assert!(lo > 0.0 && (lo / hi - 1.0).abs() <= 0.35, "reference change {lo} at 8 spp vs {hi} at 64");
}

#[test]
fn the_animated_mode_recovers_from_a_jump_within_30_frames() {
    // The spot jumps by a quarter of the box; each frame's image against the complete
    // frame's (measured here, 16 cells: within 0.03 after 12 frames, from frame 15 on
    // 9.2e-8, the complete frame's summation order; the full run, 32 cells: 14 frames).
    let s = stability::FlickerSettings { image: 32, cells: 16, rsm: 256, ..Default::default() };
    let e =
        stability::animated_jump(&common::cornell(), Device::Cpu, s, lpv::Bounces::N(1), stability::Animated::Balanced)
            .unwrap();
    eprintln!("after the jump: {:?}", e.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>());
    assert_eq!(e.len(), stability::ANIMATED_JUMP.1);
    assert!(e[0] > 0.1, "the jump must show: {}", e[0]);
    let n = stability::frames_to_converge(&e).expect("converges");
    assert!(n > 1 && n <= 30, "{n} frames to converge");
    assert!(e[3 * stability::ANIMATED_TEMPORAL as usize..].iter().all(|&x| x < 1e-6), "{e:?}");
    // The fast preset's animated mode (temporal 4) against the fast preset's complete frames
    // (measured here: 5 frames, exact from frame 7 on).
    let f = stability::animated_jump(&common::cornell(), Device::Cpu, s, lpv::Bounces::N(1), stability::Animated::Fast)
        .unwrap();
    eprintln!("fast, after the jump: {:?}", f.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>());
    let nf = stability::frames_to_converge(&f).expect("the fast mode converges");
    assert!(f[0] > 0.1 && nf > 1 && nf <= n, "fast: {nf} frames to converge (temporal 8: {n})");
    assert!(f[3 * stability::ANIMATED_FAST_TEMPORAL as usize..].iter().all(|&x| x < 1e-6), "{f:?}");
    assert_eq!(stability::frames_to_converge(&[0.5, 0.2, 0.01, 0.04, 0.02]), Some(5));
    assert_eq!(stability::frames_to_converge(&[0.5, 0.04]), None);
    assert_eq!(stability::frames_to_converge(&[0.01]), Some(1));
}
