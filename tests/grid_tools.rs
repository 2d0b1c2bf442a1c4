//! `lpv render --from-grid` and `lpv compare-grids` (`lpv::eval::grid_compare`).

mod common;

use glam::Vec3;
use lpv::eval::grid_compare::{boundary_distance, compare_grids, owned_cells, surface_distance};
use lpv::{GridSpec, ShGrid};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lpv(args: &[&OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lpv")).args(args).output().expect("lpv runs")
}

fn ok(args: &[&OsStr]) -> Output {
    let o = lpv(args);
    assert!(o.status.success(), "lpv {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    o
}

fn cornell() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell_spot.json")
}

#[test]
fn render_from_a_written_grid_equals_render() {
    let (g, r1, r2) = (common::Scratch::new("fg-grid"), common::Scratch::new("fg-r1"), common::Scratch::new("fg-r2"));
    let s = cornell();
    let opts = ["--grid", "8", "--rsm", "64", "--steps", "4", "--device", "cpu"].map(OsStr::new);
    ok(&[&[OsStr::new("grid"), s.as_os_str(), "--out".as_ref(), g.as_ref()][..], &opts].concat());
    ok(&[&[OsStr::new("render"), s.as_os_str(), "--out".as_ref(), r1.as_ref()][..], &opts].concat());
    ok(&[
        OsStr::new("render"),
        s.as_os_str(),
        "--out".as_ref(),
        r2.as_ref(),
        "--from-grid".as_ref(),
        g.as_ref(),
        "--device".as_ref(),
        "cpu".as_ref(),
    ]);
    let a = lpv::eval::image::read_rgb_exr(&r1.join("indirect.exr")).unwrap();
    let b = lpv::eval::image::read_rgb_exr(&r2.join("indirect.exr")).unwrap();
    assert!(a.rgb.iter().flatten().any(|&v| v > 0.0));
    let bits = |i: &lpv::eval::image::RgbImage| i.rgb.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b), "--from-grid differs from computing the same grid");
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(r2.join("render.json")).unwrap()).unwrap();
    assert_eq!(j["grid_source"], "from_grid");
    assert_eq!(j["from_grid"], g.display().to_string());
    assert_eq!(j["grid_dims"], serde_json::json!([8, 8, 8]));
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(r1.join("render.json")).unwrap()).unwrap();
    assert_eq!((j["grid_source"].as_str(), j["from_grid"].is_null()), (Some("computed"), true));
    // A directory without a grid is an error naming it.
    let o =
        lpv(&[OsStr::new("render"), s.as_os_str(), "--out".as_ref(), r2.as_ref(), "--from-grid".as_ref(), r1.as_ref()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("grid.json"));
}

/// A grid of seeded pseudo-random coefficients (positive band 0).
fn random_grid(spec: GridSpec, seed: u64) -> ShGrid {
    let mut r = common::Lcg(seed);
    let mut g = ShGrid::zeros(spec);
    for (j, v) in g.data.iter_mut().enumerate() {
        *v = if j % 4 == 0 { r.range(0.5, 2.0) } else { r.range(-0.5, 0.5) };
    }
    g
}

fn scaled(g: &ShGrid, k: f32) -> ShGrid {
    ShGrid { data: g.data.iter().map(|v| v * k).collect(), ..g.clone() }
}

#[test]
fn compare_grids_identity_scaling_and_placement() {
    let spec = GridSpec::new([6, 5, 4], Vec3::new(-1.0, 0.0, 2.0), 0.25).unwrap();
    let b = random_grid(spec, 9);
    let m = compare_grids(&b, &b, None).unwrap();
    assert_eq!((m.relative_l2, m.relative_l2_band0, m.relative_l2_band1), (0.0, 0.0, Some(0.0)));
    assert_eq!(m.energy_ratio, 1.0);
    assert_eq!(m.energy_ratio_rgb, [Some(1.0); 3]);
    // A = B against 2B: ‖B − 2B‖ / ‖2B‖ = 1/2, energy 1/2; A = 2B against B: 1 and 2.
    let m = compare_grids(&b, &scaled(&b, 2.0), None).unwrap();
    for v in [m.relative_l2, m.relative_l2_band0, m.relative_l2_band1.unwrap(), m.energy_ratio] {
        assert!((v - 0.5).abs() < 1e-12, "{m:?}");
    }
    let m = compare_grids(&scaled(&b, 2.0), &b, None).unwrap();
    assert!((m.relative_l2 - 1.0).abs() < 1e-12 && (m.energy_ratio - 2.0).abs() < 1e-12, "{m:?}");
    // Rows by distance to the boundary: the shell counts of a 6×5×4 grid.
    assert_eq!(m.distance_to, "boundary");
    let counts: Vec<usize> = m.by_distance.iter().map(|r| r.cells).collect();
    assert_eq!(counts, vec![120 - 24, 24, 0, 0, 0, 0, 0]);
    assert_eq!(m.by_distance[6].distance, ">=6");
    let (sa, sb): (f64, f64) =
        (m.by_distance.iter().map(|r| r.a0_sum).sum(), m.by_distance.iter().map(|r| r.b0_sum).sum());
    assert!((sa / sb - 2.0).abs() < 1e-12);
    // Another placement is an error.
    for other in [
        GridSpec::new([6, 5, 4], Vec3::new(-1.0, 0.0, 2.1), 0.25).unwrap(),
        GridSpec::new([6, 5, 4], Vec3::new(-1.0, 0.0, 2.0), 0.3).unwrap(),
        GridSpec::new([6, 5, 5], Vec3::new(-1.0, 0.0, 2.0), 0.25).unwrap(),
    ] {
        let e = compare_grids(&random_grid(other, 1), &b, None).unwrap_err().to_string();
        assert!(e.contains("placements differ"), "{e}");
    }
    assert!(compare_grids(&b, &ShGrid::zeros(spec), None).is_err(), "a zero reference");
}

#[test]
fn compare_grids_owned_cells_are_the_cells_a_reader_of_the_cascades_uses() {
    // Two cascades: a 4×4×2 fine grid (cells 0.5) at (1, 1, 0), inside the 6×6×4 coarse
    // grid (cells 1) at the origin, on its cells 1..3 × 1..3 × 0..1: 8 coarse cells under it.
    let fine = GridSpec::new([4, 4, 2], Vec3::new(1.0, 1.0, 0.0), 0.5).unwrap();
    let coarse = GridSpec::new([6, 6, 4], Vec3::ZERO, 1.0).unwrap();
    let b = ShGrid { coarser: vec![random_grid(coarse, 4)], ..random_grid(fine, 3) };
    let owned = owned_cells(&b);
    assert_eq!(owned.len(), 32 + 144);
    assert!(owned[..32].iter().all(|&o| o), "every cell of the finest cascade");
    let under = |x: usize, y: usize, z: usize| (1..3).contains(&x) && (1..3).contains(&y) && z < 1;
    for z in 0..4 {
        for y in 0..6 {
            for x in 0..6 {
                assert_eq!(owned[32 + coarse.index(x, y, z)], !under(x, y, z), "coarse cell ({x}, {y}, {z})");
            }
        }
    }
    // A differs from B only in the coarse cells under the fine cascade: pooled and
    // per-cascade errors see it, the owned cells do not.
    let mut a = b.clone();
    for i in (0..144).filter(|&i| !owned[32 + i]) {
        for v in &mut a.coarser[0].data[12 * i..12 * i + 12] {
            *v *= 3.0;
        }
    }
    let m = compare_grids(&a, &b, None).unwrap();
    assert!(m.relative_l2 > 0.1 && m.cascade_relative_l2[1].unwrap() > 0.1, "{m:?}");
    assert_eq!((m.owned_relative_l2, m.owned_energy_ratio), (Some(0.0), Some(1.0)));
    // Twice B in the owned coarse cells only: ‖a − b‖ over the owned cells is ‖b‖ there.
    let mut a = b.clone();
    for i in (0..144).filter(|&i| owned[32 + i]) {
        for v in &mut a.coarser[0].data[12 * i..12 * i + 12] {
            *v *= 2.0;
        }
    }
    let m = compare_grids(&a, &b, None).unwrap();
    let sq = |c: &[f32]| c.iter().map(|&v| (v as f64).powi(2)).sum::<f64>();
    let changed: f64 = (0..144).filter(|&i| owned[32 + i]).map(|i| sq(&b.coarser[0].data[12 * i..12 * i + 12])).sum();
    let expect = (changed / (changed + sq(&b.data))).sqrt();
    assert!((m.owned_relative_l2.unwrap() - expect).abs() < 1e-9, "{:?} against {expect}", m.owned_relative_l2);
    // A single grid: its cells are all owned, the owned figures the pooled ones.
    let m = compare_grids(&scaled(&random_grid(fine, 3), 2.0), &random_grid(fine, 3), None).unwrap();
    assert!((m.owned_relative_l2.unwrap() - m.relative_l2).abs() < 1e-12, "{m:?}");
    assert!((m.owned_energy_ratio.unwrap() - m.energy_ratio).abs() < 1e-12, "{m:?}");
}

#[test]
fn surface_distance_of_planes() {
    let spec = GridSpec::new([4, 8, 4], Vec3::ZERO, 1.0).unwrap();
    // A plane through the middle of layer y = 2, overhanging the grid.
    let plane = common::quad(1, 2.5, [-1.0, -1.0], [5.0, 5.0], Vec3::ONE);
    let d = surface_distance(&plane, &spec);
    for y in 0..8 {
        assert_eq!(d[spec.index(1, y, 3)], (y as i64 - 2).unsigned_abs() as u32, "layer {y}");
    }
    // A plane on the face between layers 2 and 3 marks both; a small triangle one cell.
    let d = surface_distance(&common::quad(1, 3.0, [-1.0, -1.0], [5.0, 5.0], Vec3::ONE), &spec);
    assert_eq!((0..8).map(|y| d[spec.index(0, y, 0)]).collect::<Vec<_>>(), vec![2, 1, 0, 0, 1, 2, 3, 4]);
    let tri = lpv::Triangle {
        v: [Vec3::new(1.2, 5.2, 2.2), Vec3::new(1.8, 5.2, 2.2), Vec3::new(1.2, 5.8, 2.8)],
        albedo: Vec3::ONE,
    };
    let d = surface_distance(&[tri], &spec);
    assert_eq!(d.iter().filter(|&&v| v == 0).count(), 1);
    assert_eq!(d[spec.index(1, 5, 2)], 0);
    assert_eq!(d[spec.index(3, 1, 0)], 4, "Chebyshev: max(2, 4, 2)");
    assert!(surface_distance(&common::quad(1, 50.0, [0.0, 0.0], [1.0, 1.0], Vec3::ONE), &spec)
        .iter()
        .all(|&v| v == u32::MAX));
    assert_eq!(boundary_distance(&spec)[spec.index(1, 3, 2)], 1);
}

#[test]
fn compare_grids_cli_json_png_and_errors() {
    let (a, b, c) = (common::Scratch::new("cg-a"), common::Scratch::new("cg-b"), common::Scratch::new("cg-c"));
    let spec = GridSpec::new([5, 4, 3], Vec3::new(0.0, 0.0, 0.0), 0.5).unwrap();
    let gb = random_grid(spec, 3);
    lpv::output::write_grid(&scaled(&gb, 0.5), &a).unwrap();
    lpv::output::write_grid(&gb, &b).unwrap();
    let o = ok(&[OsStr::new("compare-grids"), a.as_ref(), b.as_ref(), "--json".as_ref()]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("--json prints JSON");
    for k in [
        "dims",
        "relative_l2_band0",
        "relative_l2_band1",
        "relative_l2",
        "energy_ratio_rgb",
        "energy_ratio",
        "distance_to",
        "by_distance",
        "cascade_relative_l2",
        "owned_relative_l2",
        "owned_energy_ratio",
    ] {
        assert!(!j[k].is_null(), "key {k} missing: {j}");
    }
    assert!((j["relative_l2"].as_f64().unwrap() - 0.5).abs() < 1e-6);
    assert!((j["energy_ratio"].as_f64().unwrap() - 0.5).abs() < 1e-6);
    assert!((j["owned_relative_l2"].as_f64().unwrap() - 0.5).abs() < 1e-6, "a single grid owns every cell");
    for k in ["distance", "cells", "a0_sum", "b0_sum", "relative_l2"] {
        assert!(!j["by_distance"][0][k].is_null(), "row key {k} missing");
    }
    let png = std::fs::File::open(a.join("compare_grids.png")).expect("default PNG in A_DIR");
    let info = png::Decoder::new(png).read_info().unwrap().info().clone();
    assert!(info.width > 3 * 128 && info.height > 3 * 96, "{}×{}", info.width, info.height);
    // With --scene and --png.
    let scene = common::Scratch::new("cg-scene");
    let obj = scene.join("plane.obj");
    std::fs::write(&obj, "v 0 0.75 0\nv 3 0.75 0\nv 3 0.75 2\nv 0 0.75 2\nf 1 2 3 4\n").unwrap();
    let sj = scene.join("s.json");
    std::fs::write(
        &sj,
        r#"{"mesh": "plane.obj", "lights": [{"type": "point", "position": [1, 2, 1], "intensity": [1, 1, 1]}]}"#,
    )
    .unwrap();
    let out_png = scene.join("slices.png");
    let o = ok(&[
        OsStr::new("compare-grids"),
        a.as_ref(),
        b.as_ref(),
        "--json".as_ref(),
        "--scene".as_ref(),
        sj.as_os_str(),
        "--png".as_ref(),
        out_png.as_os_str(),
    ]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["distance_to"], "surface");
    let cells: Vec<u64> = j["by_distance"].as_array().unwrap().iter().map(|r| r["cells"].as_u64().unwrap()).collect();
    assert_eq!(cells, vec![15, 30, 15, 0, 0, 0, 0], "plane at y = 0.75 is inside layer 1 of 4");
    assert!(out_png.exists());
    // Mismatched placement: exit 1, both directories named.
    lpv::output::write_grid(&random_grid(GridSpec::new([5, 4, 4], Vec3::ZERO, 0.5).unwrap(), 1), &c).unwrap();
    let o = lpv(&[OsStr::new("compare-grids"), a.as_ref(), c.as_ref()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&a.display().to_string())
            && err.contains(&c.display().to_string())
            && err.contains("placements differ"),
        "{err}"
    );
}
