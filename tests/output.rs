//! `grid.exr` / `grid.json`: layout, lossless round trip, independent read with the exr
//! crate's generic reader, JSON keys and values, error paths.

use glam::Vec3;
use lpv::output::{self, read_grid_exr, write_grid, write_grid_exr, write_grid_json};
use lpv::{Error, GridSpec, ShGrid, Stats};
use serde_json::Value;
use std::path::PathBuf;

const DIMS: [u32; 3] = [3, 4, 5];

/// A distinct, exactly representable value for coefficient `k` of colour `c` of cell
/// `(x, y, z)`, negative for odd `x + y + z`.
fn encode(x: usize, y: usize, z: usize, c: usize, k: usize) -> f32 {
    let v = (x + 10 * y + 100 * z + 1000 * c + 10000 * k) as f32 + 0.25;
    if (x + y + z) % 2 == 1 {
        -v
    } else {
        v
    }
}

fn stats() -> Stats {
    Stats {
        vpl_count: 262_144,
        vpls_outside: 17,
        rsm_flux: [1.5, 2.25, 3.125],
        injected_flux: [1.25, 2.0, 3.0],
        flux_per_step: vec![[1.0, 2.0, 3.0], [0.5, 0.75, 0.875]],
        timings_ms: vec![("rsm".into(), 1.5), ("inject".into(), 0.25), ("propagate".into(), 3.0)],
        total_ms: 5.5,
        gather_directions: 128,
        bounces: Default::default(),
    }
}

fn test_grid() -> ShGrid {
    let spec = GridSpec::new(DIMS, Vec3::new(-1.5, 0.25, 2.0), 0.125).unwrap();
    let mut grid = ShGrid::zeros(spec);
    for z in 0..DIMS[2] as usize {
        for y in 0..DIMS[1] as usize {
            for x in 0..DIMS[0] as usize {
                let i = spec.index(x, y, z);
                for c in 0..3 {
                    for k in 0..4 {
                        grid.data[12 * i + 4 * c + k] = encode(x, y, z, c, k);
                    }
                }
            }
        }
    }
    grid.stats = stats();
    grid
}

/// A path inside a fresh temp directory that is removed when the returned guard drops.
fn tmp_dir(name: &str) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::Builder::new().prefix(&format!("lpv-output-{name}-")).tempdir().unwrap();
    let p = d.path().join(name);
    (d, p)
}

#[test]
fn exr_round_trip_with_own_reader() {
    let grid = test_grid();
    let (_guard, dir) = tmp_dir("own");
    write_grid(&grid, &dir).unwrap();
    let data = read_grid_exr(&dir.join("grid.exr"), DIMS).unwrap();
    assert_eq!(data.len(), grid.data.len());
    for (a, b) in data.iter().zip(&grid.data) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
}

#[test]
fn read_grid_restores_placement_and_data_and_names_a_bad_json() {
    let grid = test_grid();
    let (_guard, dir) = tmp_dir("read-grid");
    write_grid(&grid, &dir).unwrap();
    let back = lpv::output::read_grid(&dir).unwrap();
    assert_eq!(back.spec, grid.spec);
    assert_eq!(
        back.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        grid.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    std::fs::write(dir.join("grid.json"), r#"{"dims": [4, 3, 2], "origin": [0, 0, 0]}"#).unwrap();
    let e = lpv::output::read_grid(&dir).unwrap_err().to_string();
    assert!(e.contains("grid.json") && e.contains("cell_size"), "{e}");
    std::fs::write(dir.join("grid.json"), r#"{"dims": [5, 3, 2], "origin": [0, 0, 0], "cell_size": 1}"#).unwrap();
    let e = lpv::output::read_grid(&dir).unwrap_err().to_string();
    assert!(e.contains("grid.exr"), "{e}");
}

#[test]
fn exr_is_lossless_for_any_f32() {
    let spec = GridSpec::new([7, 3, 2], Vec3::ZERO, 1.0).unwrap();
    let mut grid = ShGrid::zeros(spec);
    let special = [f32::MAX, f32::MIN_POSITIVE, 1e-42, -0.0, f32::INFINITY, f32::NEG_INFINITY, 1.0 / 3.0];
    let mut s = 0x1234_5678u32;
    for (j, v) in grid.data.iter_mut().enumerate() {
        s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        *v = if j % 5 == 0 { special[j / 5 % special.len()] } else { f32::from_bits(s & 0xbfff_ffff) };
    }
    let (_guard, path) = tmp_dir("lossless.exr");
    write_grid_exr(&grid, &path).unwrap();
    let data = read_grid_exr(&path, spec.dims).unwrap();
    for (a, b) in data.iter().zip(&grid.data) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
}

/// Reads the file with the exr crate's generic reader, independently of `read_grid_exr`.
#[test]
fn exr_layout_with_generic_reader() {
    use exr::prelude::*;
    let grid = test_grid();
    let (_guard, dir) = tmp_dir("generic");
    write_grid(&grid, &dir).unwrap();
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(dir.join("grid.exr"))
        .unwrap();
    assert_eq!(image.layer_data.len(), 1, "one part");
    let layer = &image.layer_data[0];
    assert_eq!(layer.size, Vec2(3, 20));
    assert_eq!(layer.attributes.layer_position, Vec2(0, 0));
    let attr = |name: &str| layer.attributes.other.get(&Text::from(name)).cloned();
    assert_eq!(attr("lpvDims"), Some(AttributeValue::IntVec3((3, 4, 5))));
    assert_eq!(attr("lpvOrigin"), Some(AttributeValue::FloatVec3((-1.5, 0.25, 2.0))));
    assert_eq!(attr("lpvCellSize"), Some(AttributeValue::F32(0.125)));

    // Group the channels by layer, OpenEXR convention `layer.channel`.
    let mut layers: Vec<(String, Vec<String>)> = Vec::new();
    for ch in &layer.channel_data.list {
        let full = ch.name.to_string();
        let (l, c) = full.rsplit_once('.').expect("layer.channel name");
        match layers.iter_mut().find(|(n, _)| n == l) {
            Some((_, cs)) => cs.push(c.to_string()),
            None => layers.push((l.to_string(), vec![c.to_string()])),
        }
        assert!(matches!(ch.sample_data, FlatSamples::F32(_)), "{full} is not f32");
    }
    layers.sort();
    for (_, cs) in &mut layers {
        cs.sort();
    }
    let rgb = vec!["B".to_string(), "G".into(), "R".into()];
    let expect: Vec<(String, Vec<String>)> = (0..4).map(|k| (format!("sh{k}"), rgb.clone())).collect();
    assert_eq!(layers, expect);

    let (nx, ny) = (DIMS[0] as usize, DIMS[1] as usize);
    for k in 0..4 {
        for (c, cname) in ["R", "G", "B"].iter().enumerate() {
            let name = format!("sh{k}.{cname}");
            let ch = layer.channel_data.list.iter().find(|ch| ch.name.to_string() == name).unwrap();
            let FlatSamples::F32(s) = &ch.sample_data else { panic!("{name} not f32") };
            for z in 0..DIMS[2] as usize {
                for y in 0..ny {
                    for x in 0..nx {
                        let row = z * ny + y;
                        assert_eq!(s[row * nx + x], encode(x, y, z, c, k), "{name} col {x} row {row}");
                    }
                }
            }
        }
    }
}

#[test]
fn json_keys_and_values() {
    let grid = test_grid();
    let (_guard, dir) = tmp_dir("json");
    write_grid(&grid, &dir).unwrap();
    let text = std::fs::read_to_string(dir.join("grid.json")).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&str> = obj.keys().map(|k| k.as_str()).collect();
    keys.sort();
    // `cascades` was added by the cascades issue (an extension: every earlier key is kept).
    assert_eq!(keys, ["cascades", "cell_size", "dims", "exr", "layout", "origin", "stats", "units"]);
    assert_eq!(
        v["cascades"],
        serde_json::json!([{"dims": [3, 4, 5], "origin": [-1.5, 0.25, 2.0], "cell_size": 0.125, "steps": 2,
                            "exr": "grid.exr", "injected_flux": [1.25, 2.0, 3.0], "vpls_outside": 17,
                            "directions": 128}])
    );
    assert_eq!(v["dims"], serde_json::json!([3, 4, 5]));
    assert_eq!(v["origin"], serde_json::json!([-1.5, 0.25, 2.0]));
    assert_eq!(v["cell_size"], 0.125);
    assert_eq!(v["units"], output::UNITS);
    assert!(output::UNITS.starts_with("SH coefficients of radiance, W/m^2/sr, at cell centres"));
    assert_eq!(v["exr"], "grid.exr");
    assert_eq!(v["layout"], output::LAYOUT);

    let st = v["stats"].as_object().unwrap();
    let mut skeys: Vec<&str> = st.keys().map(|k| k.as_str()).collect();
    skeys.sort();
    assert_eq!(skeys, ["flux_per_step", "injected_flux", "rsm_flux", "timings_ms", "vpl_count", "vpls_outside"]);
    assert_eq!(st["vpl_count"], 262_144);
    assert_eq!(st["vpls_outside"], 17);
    assert_eq!(st["rsm_flux"], serde_json::json!([1.5, 2.25, 3.125]));
    assert_eq!(st["injected_flux"], serde_json::json!([1.25, 2.0, 3.0]));
    assert_eq!(st["flux_per_step"], serde_json::json!([[1.0, 2.0, 3.0], [0.5, 0.75, 0.875]]));
    assert_eq!(st["timings_ms"], serde_json::json!({"rsm": 1.5, "inject": 0.25, "propagate": 3.0, "total": 5.5}));
    // Stage order in the file is pipeline order, `total` last.
    let pos = |k: &str| text.find(&format!("\"{k}\":")).unwrap();
    assert!(pos("rsm") < pos("inject") && pos("inject") < pos("propagate") && pos("propagate") < pos("total"));
}

#[test]
fn json_without_timings_has_total_only() {
    let mut grid = test_grid();
    grid.stats = Stats::default();
    let (_guard, path) = tmp_dir("json-empty.json");
    write_grid_json(&grid, &path).unwrap();
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(v["stats"]["timings_ms"], serde_json::json!({"total": 0.0}));
    assert_eq!(v["stats"]["flux_per_step"], serde_json::json!([]));
}

#[test]
fn write_below_a_file_is_an_error_naming_the_path() {
    let (_guard, dir) = tmp_dir("err");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("not-a-dir");
    std::fs::write(&file, b"x").unwrap();
    let grid = test_grid();

    let out = file.join("out");
    let e = write_grid(&grid, &out).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    assert!(e.to_string().contains(&*out.to_string_lossy()), "{e}");

    let exr = file.join("grid.exr");
    let e = write_grid_exr(&grid, &exr).unwrap_err();
    assert!(matches!(e, Error::Io { .. } | Error::Exr { .. }), "{e:?}");
    assert!(e.to_string().contains(&*exr.to_string_lossy()), "{e}");

    let json = file.join("grid.json");
    let e = write_grid_json(&grid, &json).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    assert!(e.to_string().contains(&*json.to_string_lossy()), "{e}");
}

#[test]
fn read_errors() {
    let (_guard, dir) = tmp_dir("read-err");
    let grid = test_grid();
    write_grid(&grid, &dir).unwrap();
    let exr = dir.join("grid.exr");

    let e = read_grid_exr(&exr, [3, 5, 4]).unwrap_err();
    assert!(matches!(e, Error::Exr { .. }), "{e:?}");
    assert!(e.to_string().contains(&*exr.to_string_lossy()) && e.to_string().contains("[3, 4, 5]"), "{e}");
    let e = read_grid_exr(&exr, [3, 4, 6]).unwrap_err();
    assert!(matches!(e, Error::Exr { .. }), "{e:?}");

    let missing = dir.join("missing.exr");
    let e = read_grid_exr(&missing, DIMS).unwrap_err();
    assert!(matches!(e, Error::Io { .. } | Error::Exr { .. }), "{e:?}");
    assert!(e.to_string().contains(&*missing.to_string_lossy()), "{e}");

    let json = dir.join("grid.json");
    let e = read_grid_exr(&json, DIMS).unwrap_err();
    assert!(matches!(e, Error::Exr { .. } | Error::Io { .. }), "{e:?}");
    assert!(e.to_string().contains(&*json.to_string_lossy()), "{e}");
}

#[test]
fn data_length_mismatch_is_an_error() {
    let mut grid = test_grid();
    grid.data.pop();
    let (_guard, path) = tmp_dir("short.exr");
    let e = write_grid_exr(&grid, &path).unwrap_err();
    assert!(matches!(e, Error::Exr { .. }), "{e:?}");
}

#[test]
fn a_3_band_grid_adds_layers_sh4_to_sh8_and_reads_back_exactly() {
    let mut grid = test_grid();
    grid.band2 = (0..grid.spec.cell_count() * 15).map(|j| (j as f32 * 0.37).sin() * 1e3).collect();
    let (_guard, dir) = tmp_dir("bands3");
    write_grid(&grid, &dir).unwrap();
    let back = lpv::output::read_grid(&dir).unwrap();
    assert_eq!(
        back.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        grid.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(
        back.band2.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        grid.band2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("grid.json")).unwrap()).unwrap();
    assert_eq!(json["bands"], 3);
    assert!(json["band2"].as_str().unwrap().contains("sh4..sh8"));
    // The 2-band reader still reads its twelve channels from the 3-band file.
    let data = read_grid_exr(&dir.join("grid.exr"), DIMS).unwrap();
    assert_eq!(data, grid.data);
    // A band 2 of the wrong length is refused, naming the file.
    grid.band2.pop();
    let e = write_grid(&grid, &dir).unwrap_err().to_string();
    assert!(e.contains("band-2") && e.contains("grid.exr"), "{e}");
}

#[test]
fn read_grid_refuses_a_non_finite_coefficient_naming_the_file_the_cell_and_the_coefficient() {
    // Bands 0–1: +∞ in coefficient 9 (sh1.B) of cell (2, 1, 3); read_grid_exr reads it as it
    // is (the file is lossless), read_grid refuses the grid.
    let mut grid = test_grid();
    let i = grid.spec.index(2, 1, 3) * 12 + 9;
    grid.data[i] = f32::INFINITY;
    let (_guard, dir) = tmp_dir("non-finite");
    write_grid(&grid, &dir).unwrap();
    assert_eq!(read_grid_exr(&dir.join("grid.exr"), DIMS).unwrap()[i], f32::INFINITY);
    let e = lpv::output::read_grid(&dir).unwrap_err();
    assert!(matches!(e, Error::Exr { .. }), "{e:?}");
    let m = e.to_string();
    assert!(
        m.contains(&*dir.join("grid.exr").to_string_lossy())
            && m.contains("non-finite value inf in the grid at cell (2, 1, 3), coefficient 9"),
        "{m}"
    );
    // Band 2: NaN in coefficient 7 of channel 2 (index 2·5 + 7 − 4 of the cell's 15) of
    // cell (0, 3, 4).
    let mut grid = test_grid();
    grid.band2 = vec![0.5; grid.spec.cell_count() * 15];
    grid.band2[grid.spec.index(0, 3, 4) * 15 + 2 * 5 + 3] = f32::NAN;
    write_grid(&grid, &dir).unwrap();
    let m = lpv::output::read_grid(&dir).unwrap_err().to_string();
    assert!(
        m.contains("grid.exr")
            && m.contains("non-finite value NaN in the grid's band 2 at cell (0, 3, 4), coefficient 7 of channel 2"),
        "{m}"
    );
}

#[test]
fn the_same_grid_writes_the_same_bytes_every_time() {
    // Determinism of the files, not only of the grids: the exr crate writes the custom
    // header attributes (lpvDims, lpvOrigin, lpvCellSize) in its HashMap's order, which
    // differs between maps; write_grid_exr sorts the header's attributes by name.
    let g = test_grid();
    let (_keep, dir) = tmp_dir("same_bytes");
    std::fs::create_dir_all(&dir).unwrap();
    let mut first: Option<Vec<u8>> = None;
    for k in 0..8 {
        let path = dir.join(format!("grid_{k}.exr"));
        write_grid_exr(&g, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        match &first {
            None => first = Some(bytes),
            Some(f) => assert!(f == &bytes, "write {k} differs from the first in its bytes"),
        }
        assert_eq!(read_grid_exr(&path, DIMS).unwrap(), g.data, "write {k} reads back");
    }
}
