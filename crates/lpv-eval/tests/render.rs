//! `lpv render` / `lpv compare`: the camera G-buffer rasterized with the RSM raster agrees
//! with ray-cast primary hits, and the CLIs write what they document.

#[path = "../../../tests/common/mod.rs"]
mod common;

use lpv::{Camera, Scene};
use lpv_eval::render::{gbuffer, gbuffer_raycast, raster_size, GbufferSource};

fn cornell(w: u32, h: u32) -> Scene {
    let mut s = Scene::from_json(&common::repo().join("scenes/cornell_spot.json")).unwrap();
    s.camera = Some(Camera { width: w, height: h, ..s.camera.unwrap() });
    s
}

#[test]
fn raster_gbuffer_matches_ray_cast() {
    for (w, h) in [(48, 48), (64, 40), (40, 64)] {
        let scene = cornell(w, h);
        assert!(raster_size(scene.camera.as_ref().unwrap()).is_some());
        let r = gbuffer(&scene, None).unwrap();
        assert_eq!(r.source, GbufferSource::RsmCpuTwin);
        let c = gbuffer_raycast(&scene);
        let mut agree = 0;
        let n = r.px.len();
        for (a, b) in r.px.iter().zip(&c.px) {
            match (a, b) {
                (Some((pa, na, aa)), Some((pb, nb, ab)))
                    if (*pa - *pb).length() < 1e-3
                        && na.dot(*nb) > 0.9999
                        && (*aa - *ab).abs().max_element() < 1e-4 =>
                {
                    agree += 1
                }
                (None, None) => agree += 1,
                _ => {}
            }
        }
        // Pixels on silhouettes may pick the other triangle; nearly all must agree (measured
        // on the Cornell box: 99.65 %, 99.73 % and 99.34 % at 48×48, 64×40 and 40×64).
        assert!(agree as f64 >= 0.97 * n as f64, "{w}×{h}: {agree} of {n} pixels agree");
    }
    // Width and height of different parity: no centred square window, ray-cast instead.
    let scene = cornell(33, 32);
    assert_eq!(gbuffer(&scene, None).unwrap().source, GbufferSource::RayCast);
}

#[test]
fn shading_is_albedo_over_pi_times_grid_irradiance() {
    let scene = cornell(32, 32);
    let g = gbuffer(&scene, None).unwrap();
    let cfg = lpv::Config { device: lpv::Device::Cpu, rsm_resolution: 64, ..Default::default() };
    let grid = lpv::Lpv::new(cfg).unwrap().compute(&scene).unwrap();
    let img = lpv_eval::render::shade(&g, &grid, 0.5);
    let k = 16 * 32 + 16;
    let (p, n, a) = g.px[k].unwrap();
    let want = a / std::f32::consts::PI * grid.irradiance(p + n * 0.5 * grid.spec.cell_size, n);
    assert_eq!(img[k], want.to_array());
    assert!(img.iter().any(|p| p[1] > 0.0));
}

/// The G-buffer from `kernels/rsm.cl` equals the CPU twin's, and so do the renders.
#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn opencl_and_cpu_renders_are_identical() {
    let mut cl = common::opencl();
    let scene = cornell(64, 48);
    let a = gbuffer(&scene, Some(&mut cl)).unwrap();
    assert_eq!(a.source, GbufferSource::RsmKernel);
    let b = gbuffer(&scene, None).unwrap();
    assert_eq!(a.px, b.px);
    drop(cl);
    let render = |device| {
        let settings = lpv_eval::render::RenderSettings {
            config: lpv::Config { device, rsm_resolution: 128, steps: 4, ..Default::default() },
            ..Default::default()
        };
        lpv_eval::render::render(&scene, &settings).unwrap()
    };
    let (a, b) = (render(lpv::Device::OpenCl), render(lpv::Device::Cpu));
    assert_eq!(a.gbuffer, GbufferSource::RsmKernel);
    assert_eq!(b.gbuffer, GbufferSource::RsmCpuTwin);
    assert_eq!(a.rgb, b.rgb);
}

fn scratch(name: &str) -> common::Scratch {
    common::Scratch::new(&format!("render-{name}"))
}

/// A tiny sweep: CSV rows for every configuration and path-tracer point, a Pareto front,
/// the reference and the oracle grids cached and reused, the grid-space error present.
#[test]
fn sweep_writes_csv_front_and_caches_the_reference() {
    let scene = cornell(32, 32);
    let spec = lpv_eval::sweep::SweepSpec {
        grids: vec![8, 16],
        steps: vec![2],
        rsms: vec![64],
        occlusion: vec![true, false],
        ref_spp: 16,
        pt_spp: vec![1, 4],
        device: lpv::Device::Cpu,
        oracle_rays: 64,
        ..Default::default()
    };
    let dir = scratch("sweep");
    let r = lpv_eval::sweep::run_sweep(&scene, &spec, &dir, false).unwrap();
    // 2 grids × 2 occlusion settings × 3 transports (gather, directional, corrected).
    assert_eq!((r.rows.len(), r.pt.len()), (12, 2));
    for f in [lpv::Transport::Gather, lpv::Transport::Directional, lpv::Transport::Corrected] {
        assert_eq!(r.rows.iter().filter(|r| r.transport == f).count(), 4, "{f:?} rows");
    }
    assert!(r.rows.iter().any(|r| r.pareto));
    assert!(r.rows.iter().all(|r| r.ms > 0.0 && r.metrics.relative_l2 > 0.0));
    for row in &r.rows {
        let (l2, e) = (row.grid_relative_l2.unwrap(), row.grid_energy_ratio.unwrap());
        assert!(
            l2.is_finite() && l2 > 0.0 && e.is_finite() && e > 0.0,
            "grid {} {:?}: {l2} {e}",
            row.grid,
            row.transport
        );
    }
    assert_eq!(
        r.oracles.iter().map(|o| (o.cells, o.rays, o.cached)).collect::<Vec<_>>(),
        [(8, 64, false), (16, 64, false)]
    );
    for n in [8, 16] {
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(format!("oracle_{n}/grid.json"))).unwrap()).unwrap();
        assert_eq!((json["rays_per_cell"].as_u64(), json["source"].as_str()), (Some(64), Some("oracle")));
    }
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().next().unwrap(), lpv_eval::sweep::CSV_HEADER);
    // The cascades column was appended after the grid-space ones (an extension), then the
    // directions, rotation, probes, the share of blocks off and the bounces.
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .ends_with(",grid_relative_l2,grid_energy_ratio,cascades,directions,rotation,probes,blocks_off,bounces"));
    assert_eq!(csv.lines().count(), 1 + 12 + 2);
    assert!(csv.lines().filter(|l| l.starts_with("path_tracer")).all(|l| l.contains(",,,,,,,")), "{csv}");
    let share = |r: &lpv_eval::sweep::SweepRow| r.metrics.blocks_off;
    assert!(r.rows.iter().all(|r| (0.0..=1.0).contains(&share(r)) && r.metrics.blocks > 0));
    assert!(r.rows.iter().any(|r| share(r) > 0.0), "some configuration is off somewhere");
    let back = lpv_eval::sweep::read_csv(&dir.join("sweep.csv")).unwrap();
    assert_eq!(
        back.iter().map(|r| r.transport).collect::<Vec<_>>(),
        r.rows.iter().map(|r| r.transport).collect::<Vec<_>>()
    );
    let grid_errs = |rows: &[lpv_eval::sweep::SweepRow]| {
        rows.iter().map(|r| (r.grid_relative_l2, r.grid_energy_ratio)).collect::<Vec<_>>()
    };
    assert_eq!(grid_errs(&back), grid_errs(&r.rows));
    assert_eq!(back.iter().map(share).collect::<Vec<_>>(), r.rows.iter().map(share).collect::<Vec<_>>());
    let chosen = lpv_eval::sweep::choose(&back, lpv_eval::sweep::Choice::Accurate).unwrap();
    let best = back.iter().map(|r| r.metrics.relative_l2).fold(f64::INFINITY, f64::min);
    assert_eq!(chosen.metrics.relative_l2, best, "accurate chooses the lowest error");
    if r.charts {
        for f in ["pareto.svg", "pareto.png", "pareto_grid.svg", "pareto_grid.png"] {
            assert!(dir.join(f).is_file(), "{f} missing");
        }
    }
    let modified = |f: &str| std::fs::metadata(dir.join(f)).unwrap().modified().unwrap();
    let cached = [modified("reference/reference.exr"), modified("oracle_8/grid.exr"), modified("oracle_16/grid.exr")];
    let again = lpv_eval::sweep::run_sweep(&scene, &spec, &dir, false).unwrap();
    assert_eq!(
        [modified("reference/reference.exr"), modified("oracle_8/grid.exr"), modified("oracle_16/grid.exr")],
        cached
    );
    assert!(again.oracles.iter().all(|o| o.cached));
    // The cached oracle gives the same grid-space error as the computed one.
    assert_eq!(grid_errs(&again.rows), grid_errs(&r.rows));
    // Everything but the timings is deterministic.
    let errs = |x: &lpv_eval::sweep::SweepResult| {
        x.rows.iter().map(|r| r.metrics).chain(x.pt.iter().map(|p| p.metrics)).collect::<Vec<_>>()
    };
    assert_eq!(errs(&again), errs(&r));
    assert!(lpv_eval::sweep::run_sweep(
        &scene,
        &lpv_eval::sweep::SweepSpec { repeats: 2, ..spec.clone() },
        &dir,
        false
    )
    .is_err());
    assert!(lpv_eval::sweep::run_sweep(
        &scene,
        &lpv_eval::sweep::SweepSpec { oracle_rays: 1, ..spec.clone() },
        &dir,
        false
    )
    .is_err());
    // Without an oracle the columns are empty and the grid-space chart is gone.
    let none = lpv_eval::sweep::SweepSpec { grids: vec![8], occlusion: vec![true], oracle_rays: 0, ..spec };
    let r = lpv_eval::sweep::run_sweep(&scene, &none, &dir, false).unwrap();
    assert!(
        r.oracles.is_empty() && r.rows.iter().all(|r| r.grid_relative_l2.is_none() && r.grid_energy_ratio.is_none())
    );
    assert!(!dir.join("pareto_grid.svg").exists() && !dir.join("pareto_grid.png").exists());
    let back = lpv_eval::sweep::read_csv(&dir.join("sweep.csv")).unwrap();
    assert_eq!((back.len(), back[0].grid_relative_l2), (3, None));
}

#[test]
fn the_sweep_sweeps_gather_directions_and_their_rotation_where_they_apply() {
    let scene = cornell(32, 32);
    let spec = lpv_eval::sweep::SweepSpec {
        grids: vec![8],
        steps: vec![2],
        rsms: vec![64],
        occlusion: vec![true],
        transports: vec![lpv::Transport::Gather, lpv::Transport::Directional],
        cascades: vec![1, 2],
        directions: vec![8, 32],
        rotation: vec![false, true],
        probes: vec![true, false],
        ref_spp: 16,
        pt_spp: vec![1],
        device: lpv::Device::Cpu,
        oracle_rays: 0,
        ..Default::default()
    };
    let dir = scratch("sweep-directions");
    let r = lpv_eval::sweep::run_sweep(&scene, &spec, &dir, false).unwrap();
    // The gather: one grid at 2 direction counts with the probe hierarchy (not rotated: its
    // tables are not) and with the full march, rotated and not; then 2 merged cascades at
    // each count (the full march, not rotated: the merge refuses it); propagation once
    // (directions, rotation and probes do not apply).
    let keys: Vec<_> = r.rows.iter().map(|r| (r.transport, r.cascades, r.directions, r.rotation, r.probes)).collect();
    let g = lpv::Transport::Gather;
    assert_eq!(
        keys,
        [
            (g, 1, 8, false, true),
            (g, 1, 8, false, false),
            (g, 1, 8, true, false),
            (g, 1, 32, false, true),
            (g, 1, 32, false, false),
            (g, 1, 32, true, false),
            (g, 2, 8, false, false),
            (g, 2, 32, false, false),
            (lpv::Transport::Directional, 1, 0, false, false)
        ]
    );
    let m = |d, rot, probes| {
        r.rows
            .iter()
            .find(|x| {
                x.cascades == 1 && x.directions == d && x.rotation == rot && x.probes == probes && x.transport == g
            })
            .unwrap()
            .metrics
            .relative_l2
    };
    assert_ne!(m(8, false, false), m(8, true, false), "the rotation must change the image");
    assert_ne!(m(32, false, false), m(32, false, true), "the probe hierarchy must change the image");
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert!(csv.lines().any(|l| l.starts_with("lpv,gather,8,") && l.contains(",1,8,on,off,")), "{csv}");
    assert!(csv.lines().any(|l| l.starts_with("lpv,gather,8,") && l.contains(",1,32,off,on,")), "{csv}");
    let back = lpv_eval::sweep::read_csv(&dir.join("sweep.csv")).unwrap();
    assert_eq!(
        back.iter().map(|r| (r.transport, r.cascades, r.directions, r.rotation, r.probes)).collect::<Vec<_>>(),
        keys
    );
    // A sweep written before the last five columns is refused with a message naming its width.
    let old: String = csv.lines().map(|l| l.rsplitn(6, ',').nth(5).unwrap().to_string() + "\n").collect();
    std::fs::write(dir.join("old.csv"), old).unwrap();
    let e = lpv_eval::sweep::read_csv(&dir.join("old.csv")).unwrap_err().to_string();
    assert!(e.contains("17 columns") && e.contains("lpv sweep again"), "{e}");
    let bad = csv.replacen(",1,8,on,off,", ",1,8,yes,off,", 1);
    std::fs::write(dir.join("bad.csv"), bad).unwrap();
    let e = lpv_eval::sweep::read_csv(&dir.join("bad.csv")).unwrap_err().to_string();
    assert!(e.contains("rotation must be on or off"), "{e}");
}

#[test]
fn view_depth_is_the_distance_to_what_the_pixels_see() {
    // The Cornell camera at z = 3.9 looks at the box (back wall at z = -1.04, 4.94 away on
    // the axis): every hit lies between the front opening (2.9 away) and the back corners
    // (about 5.2 away), and most pixels see the back wall or the floor and ceiling near it.
    let scene = cornell(64, 64);
    let g = gbuffer_raycast(&scene);
    let eye = scene.camera.as_ref().unwrap().position;
    let (lo, hi) = scene.bounds();
    let v = lpv_eval::render::view_depth(&g, eye, (hi - lo).max_element()).expect("the camera sees the box");
    assert!((2.9..=5.3).contains(&v.p50) && (4.5..=5.3).contains(&v.p90) && v.p50 <= v.p90, "{v:?}");
    assert!((v.extent - 2.03).abs() < 0.02 && (v.extent_over_p90 - v.extent / v.p90).abs() < 1e-6, "{v:?}");
    // A G-buffer that sees nothing has no view depth.
    let empty = lpv_eval::render::Gbuffer { px: vec![None; g.px.len()], ..g };
    assert!(lpv_eval::render::view_depth(&empty, eye, 1.0).is_none());
}
