//! `grid.exr` / `grid.json`: layout, lossless round trip, independent read with the exr
//! crate's generic reader, JSON keys and values, error paths; two-sided cells' channels.

mod common;

use glam::Vec3;
use lpv::output::{self, read_grid_exr, write_grid, write_grid_exr, write_grid_json};
use lpv::{Error, GridSpec, ShGrid, Sides, Stats};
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
    let image = read_generic(&dir.join("grid.exr"));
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

/// A grid of `bands` (2 or 3) with seven two-sided cells (two of them neighbours, so that a
/// read sees several): random unit normals and offsets, random side values; the sites of
/// cells 1, 4 (front) and 2, 5 (back) in order are `NONE` (the centre stands for them).
fn sided_grid(bands: u32, seed: u64) -> ShGrid {
    let spec = GridSpec::new([5, 4, 3], Vec3::new(-0.5, 1.0, 0.25), 0.5).unwrap();
    let cells = spec.cell_count();
    let mut g = common::random_grid(spec, seed);
    let mut r = common::Lcg(seed ^ 0x51de5);
    if bands == 3 {
        g.band2 = (0..cells * 15).map(|_| r.range(-0.3, 0.3)).collect();
    }
    let mut slot = vec![Sides::NONE; cells];
    let (mut planes, mut sites, mut next) = (Vec::new(), Vec::new(), 0u32);
    for (n, &i) in [3usize, 7, 8, 17, 30, 42, 59].iter().enumerate() {
        slot[i] = planes.len() as u32;
        let nrm = Vec3::new(r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0)).normalize();
        planes.push([nrm.x, nrm.y, nrm.z, r.range(-0.6, 0.6)]);
        let mut site = |centre: bool| {
            if centre {
                Sides::NONE
            } else {
                next += 1;
                next - 1
            }
        };
        sites.push([site(n % 3 == 1), site(n % 3 == 2)]);
    }
    let mut sides = Sides::new(slot, planes, sites);
    sides.data =
        (0..sides.site_count() * 12).map(|j| if j % 4 == 0 { r.range(0.5, 4.0) } else { r.range(-1.0, 1.0) }).collect();
    if bands == 3 {
        sides.band2 = (0..sides.site_count() * 15).map(|_| r.range(-0.5, 0.5)).collect();
    }
    g.sides = sides;
    g
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The EXR at `path` read with the exr crate's generic reader (every channel, layer and
/// attribute), independently of `read_grid_exr`.
fn read_generic(path: &std::path::Path) -> exr::prelude::FlatImage {
    use exr::prelude::*;
    read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .unwrap()
}

/// Rewrites the EXR at `path` with the exr crate's generic writer after `edit` changed its
/// channels (a file another tool might have written).
fn edit_exr(path: &std::path::Path, edit: impl FnOnce(&mut Vec<exr::prelude::AnyChannel<exr::prelude::FlatSamples>>)) {
    use exr::prelude::*;
    let mut image = read_generic(path);
    let list = &mut image.layer_data[0].channel_data.list;
    let mut v: Vec<_> = list.drain(..).collect();
    edit(&mut v);
    list.extend(v);
    image.write().to_file(path).unwrap();
}

#[test]
fn a_grid_with_two_sided_cells_reads_back_exactly_and_reads_the_same_everywhere() {
    for bands in [2u32, 3] {
        let grid = sided_grid(bands, 11 + bands as u64);
        assert!(grid.sides.sites.iter().flatten().any(|&s| s == Sides::NONE), "some sides are the centre's");
        let (_guard, dir) = tmp_dir(&format!("sided-{bands}"));
        write_grid(&grid, &dir).unwrap();
        let back = output::read_grid(&dir).unwrap();
        assert_eq!(back.spec, grid.spec);
        assert_eq!(bits(&back.data), bits(&grid.data), "bands {bands}: data");
        assert_eq!(bits(&back.band2), bits(&grid.band2), "bands {bands}: band 2");
        assert_eq!(back.sides.slot, grid.sides.slot, "bands {bands}: slots");
        assert_eq!(back.sides.planes, grid.sides.planes, "bands {bands}: planes");
        // Every side is a site of the read grid, front 2j and back 2j + 1.
        let n = grid.sides.len() as u32;
        assert_eq!(back.sides.sites, (0..n).map(|j| [2 * j, 2 * j + 1]).collect::<Vec<_>>());
        assert_eq!(back.sides.site_count(), 2 * grid.sides.len());
        assert_eq!(back.sides.band2.len(), if bands == 3 { 30 * grid.sides.len() } else { 0 });
        // The read is the same bit for bit at points all over the grid (and a little outside).
        let one_sided = ShGrid { sides: Sides::default(), ..grid.clone() };
        let mut r = common::Lcg(bands as u64);
        let ext = grid.spec.max_corner() - grid.spec.origin;
        let mut sided_reads = 0;
        for _ in 0..4000 {
            let p = grid.spec.origin + ext * Vec3::new(r.range(-0.1, 1.1), r.range(-0.1, 1.1), r.range(-0.1, 1.1));
            let nrm = Vec3::new(r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0)).normalize();
            let (a, b) = (grid.irradiance(p, nrm), back.irradiance(p, nrm));
            assert_eq!(
                a.to_array().map(f32::to_bits),
                b.to_array().map(f32::to_bits),
                "bands {bands}: at {p}, n {nrm}"
            );
            let (a, b) = (grid.radiance_at(p), back.radiance_at(p));
            assert_eq!(a, b, "bands {bands}: radiance at {p}");
            let (a, b) = (
                grid.irradiance_at_surface(p, nrm, lpv::config::SIDED_READ_OFFSET_CELLS, lpv::Read::default()),
                back.irradiance_at_surface(p, nrm, lpv::config::SIDED_READ_OFFSET_CELLS, lpv::Read::default()),
            );
            assert_eq!(a.to_array().map(f32::to_bits), b.to_array().map(f32::to_bits), "bands {bands}: surface at {p}");
            sided_reads += usize::from(one_sided.irradiance(p, nrm) != grid.irradiance(p, nrm));
        }
        assert!(sided_reads > 100, "bands {bands}: only {sided_reads} reads met a two-sided cell's side");
        // Writing the same grid twice, and the read grid again, gives the same bytes.
        let exr = dir.join("grid.exr");
        let first = std::fs::read(&exr).unwrap();
        write_grid_exr(&grid, &exr).unwrap();
        assert!(std::fs::read(&exr).unwrap() == first, "bands {bands}: a second write differs");
        write_grid_exr(&back, &exr).unwrap();
        assert!(std::fs::read(&exr).unwrap() == first, "bands {bands}: the read grid writes other bytes");
    }
}

#[test]
fn the_side_channels_hold_the_planes_and_both_sides_per_cell() {
    use exr::prelude::*;
    let grid = sided_grid(2, 5);
    let (_guard, dir) = tmp_dir("side-channels");
    write_grid(&grid, &dir).unwrap();
    let image = read_generic(&dir.join("grid.exr"));
    let layer = &image.layer_data[0];
    let names: Vec<String> = layer.channel_data.list.iter().map(|c| c.name.to_string()).collect();
    let mut want: Vec<String> = output::SIDE_CHANNELS.iter().map(|s| s.to_string()).collect();
    for k in 0..4 {
        for c in 0..3 {
            want.extend([
                output::channel_name(k, c),
                output::side_channel_name(0, k, c),
                output::side_channel_name(1, k, c),
            ]);
        }
    }
    want.sort();
    assert_eq!(names, want, "the channels, sorted by name");
    let ch = |name: &str| {
        let c = layer.channel_data.list.iter().find(|c| c.name.to_string() == name).unwrap();
        let FlatSamples::F32(v) = &c.sample_data else { panic!("{name} is not f32") };
        v.clone()
    };
    let (nz, h) = (ch("side.Nz"), ch("side.h"));
    let (front, back) = (ch("front.sh0.G"), ch("back.sh2.B"));
    let s = &grid.sides;
    for i in 0..grid.spec.cell_count() {
        match s.of(i) {
            None => assert_eq!([nz[i], h[i], front[i], back[i]], [0.0; 4], "one-sided cell {i}"),
            Some(j) => {
                assert_eq!([nz[i], h[i]], [s.planes[j][2], s.planes[j][3]]);
                let value = |side: usize, at: usize| match s.sites[j][side] {
                    Sides::NONE => grid.data[12 * i + at],
                    site => s.data[12 * site as usize + at],
                };
                assert_eq!(front[i], value(0, 4), "cell {i} front sh0.G");
                assert_eq!(back[i], value(1, 4 * 2 + 2), "cell {i} back sh2.B");
            }
        }
    }
}

#[test]
fn read_grid_refuses_a_non_finite_side_value_naming_the_cell_and_the_side() {
    // Bands 0–1: NaN in coefficient 5 (sh1.G) of the site of two-sided cell 3's back
    // (cell 17 = (2, 3, 0) of 5 × 4 × 3; n = 3: both sides sites).
    let mut grid = sided_grid(2, 3);
    assert_eq!(grid.sides.of(17), Some(3));
    let site = grid.sides.sites[3][1] as usize;
    grid.sides.data[12 * site + 5] = f32::NAN;
    let (_guard, dir) = tmp_dir("side-nan");
    write_grid(&grid, &dir).unwrap();
    let e = output::read_grid(&dir).unwrap_err();
    assert!(matches!(e, Error::Exr { .. }), "{e:?}");
    let m = e.to_string();
    assert!(
        m.contains(&*dir.join("grid.exr").to_string_lossy())
            && m.contains("non-finite value NaN in the grid's back side at cell (2, 3, 0), coefficient 5 (back.sh1.G)"),
        "{m}"
    );
    // The low-level reader gives the value as it is.
    let (_, _, sides) = output::read_grid_exr_sides(&dir.join("grid.exr"), grid.spec.dims).unwrap();
    assert!(sides.data[12 * 7 + 5].is_nan());
    // Band 2: +∞ in coefficient 6 of channel 1 of cell 30 = (0, 2, 1)'s back (n = 4: its
    // front is the centre's).
    let mut grid = sided_grid(3, 3);
    assert_eq!(grid.sides.of(30), Some(4));
    let site = grid.sides.sites[4][1] as usize;
    assert_eq!(grid.sides.sites[4][0], Sides::NONE);
    grid.sides.band2[15 * site + 5 + 2] = f32::INFINITY;
    write_grid(&grid, &dir).unwrap();
    let m = output::read_grid(&dir).unwrap_err().to_string();
    assert!(
        m.contains(
            "non-finite value inf in the grid's back side at cell (0, 2, 1), coefficient 6 of channel 1 (back.sh6.G)"
        ),
        "{m}"
    );
    // A NaN in the centre's coefficients of a side without a site is the cell's own: named as the grid's.
    let mut grid = sided_grid(2, 3);
    grid.data[12 * 30 + 1] = f32::NAN;
    write_grid(&grid, &dir).unwrap();
    let m = output::read_grid(&dir).unwrap_err().to_string();
    assert!(m.contains("non-finite value NaN in the grid at cell (0, 2, 1), coefficient 1"), "{m}");
}

#[test]
fn a_file_with_some_side_channels_or_a_non_unit_normal_is_refused() {
    let grid = sided_grid(3, 9);
    let (_guard, dir) = tmp_dir("side-missing");
    write_grid(&grid, &dir).unwrap();
    let exr = dir.join("grid.exr");
    // A 3-band grid's sides hold band 2 too.
    edit_exr(&exr, |chs| chs.retain(|c| c.name.to_string() != "back.sh7.G"));
    let m = output::read_grid(&dir).unwrap_err().to_string();
    assert!(m.contains("grid.exr") && m.contains("channel back.sh7.G missing"), "{m}");
    // The readers of one-sided grids read the cells as before, whatever the side channels.
    assert_eq!(bits(&read_grid_exr(&exr, grid.spec.dims).unwrap()), bits(&grid.data));
    let (_, band2) = output::read_grid_exr_bands(&exr, grid.spec.dims).unwrap();
    assert_eq!(bits(&band2), bits(&grid.band2));
    write_grid(&grid, &dir).unwrap();
    edit_exr(&exr, |chs| chs.retain(|c| c.name.to_string() != "side.h"));
    let m = output::read_grid(&dir).unwrap_err().to_string();
    assert!(m.contains("grid.exr") && m.contains("channel side.h missing"), "{m}");
    // Without any side channel the grid is one-sided, as before.
    edit_exr(&exr, |chs| {
        chs.retain(|c| {
            !c.name.to_string().starts_with("side.")
                && !c.name.to_string().starts_with("front.")
                && !c.name.to_string().starts_with("back.")
        })
    });
    let back = output::read_grid(&dir).unwrap();
    assert!(back.sides.is_empty());
    assert_eq!(bits(&back.data), bits(&grid.data));
    // A normal of length 2 at cell 42 = (2, 0, 2).
    write_grid(&grid, &dir).unwrap();
    edit_exr(&exr, |chs| {
        for c in chs.iter_mut().filter(|c| c.name.to_string().starts_with("side.N")) {
            if let exr::prelude::FlatSamples::F32(v) = &mut c.sample_data {
                v[42] *= 2.0;
            }
        }
    });
    let m = output::read_grid(&dir).unwrap_err().to_string();
    assert!(m.contains("grid.exr") && m.contains("cell (2, 0, 2)") && m.contains("not unit"), "{m}");
}

#[test]
fn write_refuses_inconsistent_sides() {
    let (_guard, path) = tmp_dir("side-bad.exr");
    let check = |g: &ShGrid, what: &str| {
        let e = write_grid_exr(g, &path).unwrap_err();
        assert!(matches!(e, Error::Exr { .. }), "{e:?}");
        let m = e.to_string();
        assert!(m.contains("side-bad.exr") && m.contains("inconsistent two-sided cells") && m.contains(what), "{m}");
    };
    let grid = sided_grid(3, 2);
    let mut g = grid.clone();
    g.sides.data.pop();
    check(&g, "values, expected 12 ×");
    let mut g = grid.clone();
    g.sides.band2.truncate(15);
    check(&g, "band-2 values");
    let mut g = grid.clone();
    g.sides.slot.pop();
    check(&g, "cell slots");
    let mut g = grid.clone();
    g.sides.planes[2][0] += 0.5;
    check(&g, "unit normal");
    let mut g = sided_grid(2, 2);
    g.sides.band2 = vec![0.0; 15 * g.sides.site_count()];
    check(&g, "band-2 values");
}

#[test]
fn grid_json_counts_the_two_sided_cells_and_sites() {
    let grid = sided_grid(2, 4);
    let v: Value = serde_json::from_str(&output::grid_json(&grid)).unwrap();
    let sides = v["sides"].as_object().expect("a sided grid's grid.json has sides");
    let mut keys: Vec<&str> = sides.keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(keys, ["cells", "layout", "probe_offset_cells", "read_offset_cells", "sites"]);
    assert_eq!(v["sides"]["cells"], 7);
    // Cells 1, 4 have no front site, 2, 5 no back site: 14 − 4.
    assert_eq!(v["sides"]["sites"], 10);
    assert_eq!(v["sides"]["sites"], grid.sides.site_count());
    assert_eq!(v["sides"]["probe_offset_cells"], lpv::config::SIDE_PROBE_OFFSET);
    assert_eq!(v["sides"]["read_offset_cells"], lpv::config::SIDED_READ_OFFSET_CELLS);
    assert_eq!(v["sides"]["layout"], output::SIDES);
    assert!(output::SIDES.contains("side.Nx") && output::SIDES.contains("front.sh0"));
    // Every other key as for a one-sided grid; the one-sided grid has no `sides`.
    let one = ShGrid { sides: Sides::default(), ..grid };
    let w: Value = serde_json::from_str(&output::grid_json(&one)).unwrap();
    assert!(w.get("sides").is_none());
    let mut without = v.as_object().unwrap().clone();
    without.remove("sides");
    assert_eq!(Value::Object(without), w);
}
