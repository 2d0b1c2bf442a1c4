//! `lpv render --from-grid` and `lpv compare-grids` through the binary (the comparison
//! itself: crates/lpv-eval/tests/grid_tools.rs).

#[path = "../../../tests/common/mod.rs"]
mod common;

use glam::Vec3;
use lpv::GridSpec;
use std::ffi::OsStr;
use std::path::PathBuf;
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
    common::repo().join("scenes/cornell_spot.json")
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
    let a = lpv_eval::image::read_rgb_exr(&r1.join("indirect.exr")).unwrap();
    let b = lpv_eval::image::read_rgb_exr(&r2.join("indirect.exr")).unwrap();
    assert!(a.rgb.iter().flatten().any(|&v| v > 0.0));
    let bits = |i: &lpv_eval::image::RgbImage| i.rgb.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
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

/// The indirect image's pixels as bits.
fn image_bits(dir: &std::path::Path) -> Vec<u32> {
    let i = lpv_eval::image::read_rgb_exr(&dir.join("indirect.exr")).unwrap();
    assert!(i.rgb.iter().flatten().any(|&v| v > 0.0), "{}: a black image", dir.display());
    i.rgb.iter().flatten().map(|v| v.to_bits()).collect()
}

#[test]
fn render_from_a_written_cascaded_grid_equals_render_and_a_missing_cascade_is_named() {
    let (g, r1, r2) = (common::Scratch::new("fc-grid"), common::Scratch::new("fc-r1"), common::Scratch::new("fc-r2"));
    let s = cornell();
    let opts =
        ["--grid", "8", "--rsm", "64", "--directions", "16", "--device", "cpu", "--cascades", "2"].map(OsStr::new);
    ok(&[&[OsStr::new("grid"), s.as_os_str(), "--out".as_ref(), g.as_ref()][..], &opts].concat());
    for f in ["grid.exr", "grid.json", "grid_c0.exr", "grid_c1.exr"] {
        assert!(g.join(f).exists(), "lpv grid --cascades 2 wrote no {f}");
    }
    ok(&[&[OsStr::new("render"), s.as_os_str(), "--out".as_ref(), r1.as_ref()][..], &opts].concat());
    let from_grid = |out: &common::Scratch| {
        lpv(&[
            OsStr::new("render"),
            s.as_os_str(),
            "--out".as_ref(),
            out.as_ref(),
            "--from-grid".as_ref(),
            g.as_ref(),
            "--device".as_ref(),
            "cpu".as_ref(),
        ])
    };
    let o = from_grid(&r2);
    assert!(o.status.success(), "lpv render --from-grid failed:\n{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image_bits(&r1), image_bits(&r2), "--from-grid of 2 cascades differs from computing them");
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(r2.join("render.json")).unwrap()).unwrap();
    assert_eq!(j["grid_source"], "from_grid");
    // Both cascades were read, and shade the same pixels as when computed.
    let computed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r1.join("render.json")).unwrap()).unwrap();
    assert_eq!((j["cascades"].as_u64(), computed["cascades"].as_u64()), (Some(2), Some(2)));
    assert_eq!(j["cascade_pixels"], computed["cascade_pixels"]);
    assert!(j["cascade_pixels"].as_array().unwrap().iter().all(|n| n.as_u64() > Some(0)), "{}", j["cascade_pixels"]);
    // The outer cascade's file missing: an error naming it, from both readers.
    std::fs::remove_file(g.join("grid_c1.exr")).unwrap();
    let missing = g.join("grid_c1.exr").display().to_string();
    let o = from_grid(&r2);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(&missing) && !err.contains("panicked"), "{err}");
    let o = lpv(&[OsStr::new("compare-grids"), g.as_ref(), g.as_ref()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains(&missing) && !err.contains("panicked"), "{err}");
}

#[test]
fn render_from_a_grid_holding_a_nan_refuses_naming_the_cell() {
    let (g, r) = (common::Scratch::new("nan-grid"), common::Scratch::new("nan-r"));
    let s = cornell();
    let opts = ["--grid", "8", "--rsm", "64", "--directions", "8", "--device", "cpu"].map(OsStr::new);
    ok(&[&[OsStr::new("grid"), s.as_os_str(), "--out".as_ref(), g.as_ref()][..], &opts].concat());
    // Coefficient 6 (sh2.G) of cell (5, 2, 3) becomes NaN, written back as `lpv grid` writes.
    let mut grid = lpv::output::read_grid(&g).unwrap();
    let i = grid.spec.index(5, 2, 3) * 12 + 6;
    assert!(grid.data[i].is_finite());
    grid.data[i] = f32::NAN;
    lpv::output::write_grid(&grid, &g).unwrap();
    let o = lpv(&[
        OsStr::new("render"),
        s.as_os_str(),
        "--out".as_ref(),
        r.as_ref(),
        "--from-grid".as_ref(),
        g.as_ref(),
        "--device".as_ref(),
        "cpu".as_ref(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("non-finite value NaN") && err.contains("at cell (5, 2, 3), coefficient 6"),
        "the error must name the cell and coefficient: {err}"
    );
    assert!(err.contains(&g.join("grid.exr").display().to_string()), "the error must name the file: {err}");
    assert!(!r.join("indirect.exr").exists(), "no image from a grid holding a NaN");
}

#[test]
fn compare_grids_cli_json_png_and_errors() {
    let (a, b, c) = (common::Scratch::new("cg-a"), common::Scratch::new("cg-b"), common::Scratch::new("cg-c"));
    let spec = GridSpec::new([5, 4, 3], Vec3::new(0.0, 0.0, 0.0), 0.5).unwrap();
    let gb = common::random_grid(spec, 3);
    lpv::output::write_grid(&common::scaled(&gb, 0.5), &a).unwrap();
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
    lpv::output::write_grid(&common::random_grid(GridSpec::new([5, 4, 4], Vec3::ZERO, 0.5).unwrap(), 1), &c).unwrap();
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
