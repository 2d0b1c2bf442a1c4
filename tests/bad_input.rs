//! Bad input through the whole pipeline (issue 5): each case is a clear error naming what
//! and where, or a defined, counted result — never a panic, a hang or silently lost light.
//!
//! Covered elsewhere, not repeated here (tests/scene.rs): NaN/Inf vertices in OBJ
//! (`nan_vertex_is_parse_error_with_line`, `inf_vertex_is_parse_error_with_line`) and given
//! programmatically (`programmatic_nan_is_invalid_triangle_with_index`), degenerate triangles
//! (`degenerate_triangle_is_skipped_and_counted`), an empty OBJ (`empty_obj_is_empty_scene`),
//! missing/malformed MTL (`missing_mtl_warns_and_uses_default_albedo`, `unknown_usemtl_warns`,
//! `short_kd_line_does_not_panic`, `albedo_from_mtl_out_of_range_is_invalid_triangle`),
//! malformed JSON (`malformed_json_is_scene_json_error_with_line`), unknown light types
//! (`unknown_light_type_is_error_listing_known_types`), negative or non-finite intensity
//! (`light_values_are_validated`), cutoff 0°/≥ 90° (`spot_cutoff_must_be_inside_0_90`) and
//! the seeded loader fuzzing (`fuzz_obj_mtl_and_json_never_panic`); zero intensity gives a
//! zero grid (tests/invariants.rs `no_light_or_zero_light_gives_a_zero_grid`).

mod common;

use glam::Vec3;
use lpv::config::MAX_RSM_RESOLUTION;
use lpv::grid::{MAX_COORD, MAX_GRID_DIM};
use lpv::{Config, Device, Error, GridPlacement, GridSpec, Light, Lpv, Scene, ShGrid, Triangle};

fn small(device: Device) -> Config {
    Config { device, rsm_resolution: 64, grid: GridPlacement::FitScene { cells: 12 }, ..Config::default() }
}

fn compute(scene: &Scene, cfg: Config) -> lpv::Result<ShGrid> {
    Lpv::new(cfg)?.compute(scene)
}

/// A computed grid that is finite and accounts for every VPL.
fn assert_sane(what: &str, g: &ShGrid) {
    assert!(g.data.iter().all(|v| v.is_finite()), "{what}: non-finite output");
    assert!(g.stats.vpls_outside <= g.stats.vpl_count, "{what}");
    for c in 0..3 {
        assert!(
            g.stats.injected_flux[c] <= g.stats.rsm_flux[c] * (1.0 + 1e-6),
            "{what}: injected more than the RSM holds"
        );
        assert!(g.stats.injected_flux[c].is_finite() && g.stats.rsm_flux[c].is_finite(), "{what}");
    }
}

fn scaled_cornell(scale: f32) -> lpv::Result<Scene> {
    let c = common::cornell();
    let tris = c.triangles.iter().map(|t| Triangle { v: t.v.map(|v| v * scale), albedo: t.albedo }).collect();
    let lights = c
        .lights
        .iter()
        .map(|l| match *l {
            Light::Spot { position, direction, cutoff_deg, intensity } => {
                Light::Spot { position: position * scale, direction, cutoff_deg, intensity }
            }
            other => other,
        })
        .collect();
    Scene::new(tris, lights)
}

#[test]
fn huge_coordinates_are_an_error_naming_the_triangle() {
    // Measured before the check: the Cornell box scaled by 1e19 or more gave a zero grid with
    // zero VPLs and no error (light silently lost); 1e18 still computed correctly.
    for scale in [1e16f32, 1e30] {
        match scaled_cornell(scale) {
            Err(e @ Error::InvalidTriangle { index: 0, .. }) => assert!(e.to_string().contains("1e15"), "{e}"),
            other => panic!("scale {scale:e}: expected InvalidTriangle 0, got {other:?}"),
        }
    }
    // A triangle at ±1e30 next to a normal scene: the error names it (before the check, its
    // size made every Cornell triangle count as degenerate: the threshold is relative).
    let mut tris = common::cornell().triangles;
    tris.push(Triangle {
        v: [Vec3::splat(-1e30), Vec3::new(1e30, -1e30, 0.0), Vec3::new(0.0, 1e30, 1e30)],
        albedo: Vec3::splat(0.5),
    });
    let n = tris.len() - 1;
    assert!(matches!(Scene::new(tris, vec![]), Err(Error::InvalidTriangle { index, .. }) if index == n));
    // A light position beyond the range.
    let far = Light::Point { position: Vec3::new(0.0, 1e20, 0.0), intensity: Vec3::ONE };
    assert!(matches!(Scene::new(common::cornell().triangles, vec![far]), Err(Error::InvalidLight { index: 0, .. })));
    // A hand-built Scene (fields are public) skips validation: Lpv::compute checks again
    // (the next test, on each device).
    // GridSpec::fit of bounds whose extent overflows f32, and far or tiny fixed grids.
    let e = GridSpec::fit(Vec3::splat(-3e38), Vec3::splat(3e38), 16).unwrap_err();
    assert!(e.to_string().contains("overflows"), "{e}");
    assert!(GridSpec::new([4, 4, 4], Vec3::splat(2.0 * MAX_COORD), 1.0).is_err());
    assert!(GridSpec::new([4, 4, 4], Vec3::ZERO, 1e-12).unwrap_err().to_string().contains("cell size"));
}

on_each_device! {
    fn a_hand_built_scene_with_huge_coordinates_is_checked_again_by_compute(device: Device) {
        // A hand-built Scene (fields are public) skips validation: Lpv::compute checks again.
        let far = Light::Point { position: Vec3::new(0.0, 1e20, 0.0), intensity: Vec3::ONE };
        let mut raw = common::cornell();
        raw.triangles[3].v[1].x = 1e30;
        match compute(&raw, small(device)) {
            Err(e @ Error::InvalidTriangle { index: 3, .. }) => assert!(e.to_string().contains("vertex 1"), "{e}"),
            other => panic!("{device:?}: expected InvalidTriangle 3, got {other:?}"),
        }
        let mut raw = common::cornell();
        raw.lights.push(far);
        assert!(matches!(compute(&raw, small(device)), Err(Error::InvalidLight { index: 1, .. })));
    }
}

on_each_device! {
    fn large_and_small_scenes_inside_the_range_give_the_same_flux(device: Device) {
        // Spot flux is albedo·I·ω, independent of the scene's scale.
        let base = compute(&scaled_cornell(1.0).unwrap(), small(Device::Cpu)).unwrap();
        for scale in [1e-6f32, 1e12] {
            let g = compute(&scaled_cornell(scale).unwrap(), small(device)).unwrap();
            assert_sane(&format!("scale {scale:e}"), &g);
            for c in 0..3 {
                let rel = (g.stats.injected_flux[c] / base.stats.injected_flux[c] - 1.0).abs();
                assert!(
                    rel < 1e-3,
                    "{device:?} scale {scale:e}: injected flux {:?} vs {:?}",
                    g.stats.injected_flux,
                    base.stats.injected_flux
                );
            }
        }
        // Below the smallest cell the fitted grid is an error, not non-finite radiance
        // (measured before the check: scale 1e-12 gave non-finite output and lost every VPL).
        let e = compute(&scaled_cornell(1e-12).unwrap(), small(Device::Cpu)).unwrap_err();
        assert!(matches!(e, Error::Config(_)) && e.to_string().contains("cell size"), "{e}");
    }
}

#[test]
fn an_empty_scene_is_an_error() {
    assert!(matches!(Scene::new(vec![], vec![]), Err(Error::EmptyScene(_))));
    let degenerate = Triangle { v: [Vec3::ZERO, Vec3::X, Vec3::X * 2.0], albedo: Vec3::ONE };
    let e = Scene::new(vec![degenerate], vec![]).unwrap_err();
    assert!(e.to_string().contains("zero area"), "{e}");
    // A hand-built Scene bypassing validation: no bounds, a clear configuration error.
    let raw = Scene { triangles: vec![], lights: vec![], camera: None, report: Default::default() };
    assert!(matches!(compute(&raw, small(Device::Cpu)), Err(Error::Config(_))));
}

on_each_device! {
    fn a_light_inside_geometry_lights_only_the_inside(device: Device) {
        // A closed box (albedo 0.5) inside a closed room (albedo 0.8), the light in the box.
        let (lo, hi) = (Vec3::new(-0.2, 0.2, -0.2), Vec3::new(0.2, 0.6, 0.2));
        let mut tris = common::closed_box(Vec3::splat(-1.0), Vec3::splat(1.0), Vec3::splat(0.8));
        tris.extend(common::closed_box(lo, hi, Vec3::splat(0.5)));
        let inside =
            Scene::new(tris.clone(), vec![Light::Point { position: Vec3::new(0.0, 0.4, 0.0), intensity: Vec3::ONE }])
                .unwrap();
        // Exactly on the floor (a surface through the light).
        let on_floor =
            Scene::new(common::cornell().triangles, vec![Light::Point { position: Vec3::ZERO, intensity: Vec3::ONE }])
                .unwrap();
        let g = compute(&inside, small(device)).unwrap();
        assert_sane("light in a box", &g);
        let view = lpv::rsm::views_for_lights(&inside.lights, inside.bounds());
        let tex = lpv::cpu::rsm::render(&inside.triangles, &view, 64);
        for (p, nf) in tex.pos_area.iter().zip(&tex.nrm_flag) {
            if nf[3] > 0.0 {
                let q = Vec3::new(p[0], p[1], p[2]);
                assert!(
                    q.cmpge(lo - 1e-4).all() && q.cmple(hi + 1e-4).all(),
                    "VPL at {q} outside the box around the light"
                );
            }
        }
        // All light hits the box walls (albedo 0.5): 4π·0.5 W.
        assert!(
            (g.stats.rsm_flux[0] / (2.0 * std::f64::consts::PI) - 1.0).abs() < 0.01,
            "{device:?}: {:?}",
            g.stats.rsm_flux
        );
        let f = compute(&on_floor, small(device)).unwrap();
        assert_sane("light on the floor", &f);
        assert!(f.stats.vpl_count > 0);
    }
}

on_each_device! {
    fn grid_sizes_0_1_and_256(device: Device) {
        let scene = common::cornell();
        for cells in [0u32, 1, 2, MAX_GRID_DIM + 1] {
            let e = Lpv::new(Config { grid: GridPlacement::FitScene { cells }, ..small(Device::Cpu) })
                .err()
                .expect("rejected");
            assert!(e.to_string().contains(&format!("grid size {cells}")), "{e}");
        }
        assert!(GridSpec::new([0, 4, 4], Vec3::ZERO, 1.0).unwrap_err().to_string().contains("dims"));
        assert!(Config { grid: GridPlacement::FitScene { cells: 256 }, ..Config::default() }.validate().is_ok());
        // 1³ covering the whole box: VPLs are injected at p + s/2·n, so those within half a
        // cell (1.5) of the cell's far side along their normal land outside and are counted.
        let one = GridSpec::new([1, 1, 1], Vec3::new(-1.5, -0.5, -1.5), 3.0).unwrap();
        let g = compute(&scene, Config { grid: GridPlacement::Fixed(one), ..small(device) }).unwrap();
        assert_sane("1³", &g);
        assert!(g.stats.vpls_outside < g.stats.vpl_count && g.stats.injected_flux[0] > 0.0, "{:?}", g.stats);
        // 1³ elsewhere: every VPL outside, counted.
        let off = GridSpec::new([1, 1, 1], Vec3::new(-1.0, 0.0, -1.0), 0.5).unwrap();
        let g = compute(&scene, Config { grid: GridPlacement::Fixed(off), ..small(device) }).unwrap();
        assert_sane("1³ off", &g);
        // 256 cells along one axis (the full 256³ is covered by the memory estimate below).
        let long = GridSpec::new([256, 2, 2], Vec3::new(-1.0, 0.0, -1.0), 0.5).unwrap();
        let g = compute(&scene, Config { grid: GridPlacement::Fixed(long), ..small(device) }).unwrap();
        assert_sane("256×2×2", &g);
    }
}

on_each_device! {
    fn rsm_sizes_0_1_and_4096(device: Device) {
        let scene = common::cornell();
        for r in [0u32, MAX_RSM_RESOLUTION + 1] {
            let e = Lpv::new(Config { rsm_resolution: r, ..small(Device::Cpu) }).err().expect("rejected");
            assert!(e.to_string().contains(&format!("RSM resolution {r}")), "{e}");
        }
        let g = compute(&scene, Config { rsm_resolution: 1, ..small(device) }).unwrap();
        assert_sane("RSM 1²", &g);
        assert_eq!(g.stats.vpl_count, 1, "one texel, one VPL");
        // 4096² (16.8 M texels, one spot): ≈2 s on OpenCL (PoCL), ≈6 s on the twin.
        let g = compute(&scene, Config { rsm_resolution: MAX_RSM_RESOLUTION, ..small(device) }).unwrap();
        assert_sane("RSM 4096²", &g);
        let base = compute(&scene, Config { rsm_resolution: 256, ..small(device) }).unwrap();
        assert!(
            (g.stats.rsm_flux[0] / base.stats.rsm_flux[0] - 1.0).abs() < 0.01,
            "{:?} vs {:?}",
            g.stats.rsm_flux,
            base.stats.rsm_flux
        );
    }
}

on_each_device! {
    fn every_vpl_outside_the_grid_is_counted_and_gives_a_zero_grid(device: Device) {
        let scene = common::cornell();
        let far = GridSpec::new([8, 8, 8], Vec3::splat(100.0), 0.5).unwrap();
        let g = compute(&scene, Config { grid: GridPlacement::Fixed(far), ..small(device) }).unwrap();
        assert!(g.stats.vpl_count > 0);
        assert_eq!(g.stats.vpls_outside, g.stats.vpl_count, "{device:?}");
        assert!(g.stats.rsm_flux[0] > 1.0, "the lost light is reported");
        assert_eq!(g.stats.injected_flux, [0.0; 3]);
        assert!(g.data.iter().all(|&v| v == 0.0));
    }
}

on_each_device! {
    fn an_extremely_bright_light_is_an_overflow_error_not_a_wrong_grid(device: Device) {
        // Injection sums f32 (no fixed point). Measured before the check: a 1e30 W/sr spot gave a
        // finite grid whose band-1 coefficients had silently become 0 (|c₁|² overflowed in
        // finalize) — 5 019 of 20 019 non-zero coefficients left. Now an error before any stage.
        let cornell = common::cornell();
        let bright = |i: f32| {
            let mut s = cornell.clone();
            if let Light::Spot { intensity, .. } = &mut s.lights[0] {
                *intensity = Vec3::splat(i);
            }
            s
        };
        let sun = Scene::new(
            cornell.triangles.clone(),
            vec![Light::Directional { direction: -Vec3::Y, irradiance: Vec3::splat(1e30) }],
        )
        .unwrap();
        for (what, s) in [("spot 1e30", bright(1e30)), ("spot 1e20", bright(1e20)), ("directional 1e30", sun.clone())] {
            match compute(&s, small(device)) {
                Err(e @ Error::Overflow(_)) => assert!(e.to_string().contains("light 0"), "{e}"),
                other => panic!("{device:?} {what}: expected Overflow, got {other:?}"),
            }
        }
        // 1e10 W/sr is fine and scales linearly.
        let a = compute(&bright(1e10), small(device)).unwrap();
        let b = compute(&bright(1.0), small(device)).unwrap();
        assert_sane("spot 1e10", &a);
        assert!((a.stats.injected_flux[0] / b.stats.injected_flux[0] / 1e10 - 1.0).abs() < 1e-5);
        let nz = |g: &ShGrid| g.data.iter().filter(|&&v| v != 0.0).count();
        assert_eq!(nz(&a), nz(&b), "{device:?}: coefficients lost at 1e10");
    }
}

on_each_device! {
    fn a_frame_larger_than_memory_is_an_error_naming_the_sizes(device: Device) {
        // The example of the issue: 256³, RSM 4096², one point light = 6·4096² texels · 48 B.
        let cornell = common::cornell();
        let point = |n: usize| {
            Scene::new(
                cornell.triangles.clone(),
                vec![Light::Point { position: Vec3::new(0.0, 1.0, 0.0), intensity: Vec3::ONE }; n],
            )
            .unwrap()
        };
        let cfg = |device| Config {
            grid: GridPlacement::FitScene { cells: 256 },
            rsm_resolution: 4096,
            device,
            ..Config::default()
        };
        let spec = cfg(Device::Cpu).grid_spec(cornell.bounds().0, cornell.bounds().1).unwrap();
        let one = lpv::memory_estimate(&cfg(Device::Cpu), &point(1), &spec);
        assert_eq!(one.rsm_texels, 6 * 4096 * 4096);
        assert!(one.total >= 6 * 4096 * 4096 * 48, "{one:?}");
        // Ten point lights: 60 faces, 1.0e9 texels, ≈ 55 GB; more lights (doubling) until the
        // frame needs more than twice this host's memory and more than 1 TiB (beyond any
        // device's), so that the frame never fits and the test never has to be skipped.
        let host = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|t| {
                t.lines().find(|l| l.starts_with("MemTotal:"))?.split_whitespace().nth(1)?.parse::<u64>().ok()
            })
            .expect("the host's MemTotal in /proc/meminfo (what the twin's memory check reads)");
        let mut lights = 10;
        while lpv::memory_estimate(&cfg(Device::Cpu), &point(lights), &spec).total <= (2 * host * 1024).max(1 << 40) {
            lights *= 2;
        }
        let many = point(lights);
        let est = lpv::memory_estimate(&cfg(Device::Cpu), &many, &spec);
        eprintln!(
            "estimate: one point light {:.2} GB, {lights} {:.2} GB (host {:.2} GB)",
            one.total as f64 / 1e9,
            est.total as f64 / 1e9,
            (host * 1024) as f64 / 1e9
        );
        match compute(&many, cfg(device)) {
            Err(e @ Error::OutOfMemory(_)) => {
                let m = e.to_string();
                assert!(m.contains("GiB") && m.contains("256]") && m.contains("4096²"), "{m}");
                eprintln!("{device:?}: {m}");
            }
            other => panic!("{device:?}: expected OutOfMemory, got {:?}", other.map(|g| g.spec)),
        }
    }
}

#[test]
fn a_kernel_build_error_carries_the_build_log() {
    // There is no public hook to build a broken kernel (kernels/*.cl are compiled in); this
    // pins what the error carries when ClPipeline::new meets one.
    let e = Error::KernelBuild {
        kernel: "rsm".into(),
        log: "<source>:12:3: error: use of undeclared identifier 'x'".into(),
    };
    let m = e.to_string();
    assert!(m.contains("kernels/rsm.cl") && m.contains("undeclared identifier 'x'"), "{m}");
}
