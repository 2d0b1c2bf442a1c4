//! Scene loading and validation: the Cornell box, malformed OBJ/MTL/JSON inputs, and a
//! seeded mutation ("fuzz-ish") test that no input makes the loaders panic.

mod common;

use approx::assert_abs_diff_eq;
use glam::Vec3;
use lpv::scene::DEFAULT_ALBEDO;
use lpv::{Error, Light, Scene, Triangle};
use std::path::{Path, PathBuf};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn cornell_obj() -> PathBuf {
    repo("scenes/cornell_box/CornellBox-Original.obj")
}

/// A fresh, empty temp directory, removed when the value drops.
fn tmp_dir(name: &str) -> common::Scratch {
    common::Scratch::new(&format!("scene-{name}"))
}

/// Writes `text` to `file` in a fresh temp directory `dir`; returns the directory (keep
/// it alive while the file is used) and the file's path.
fn write_tmp(dir: &str, file: &str, text: &str) -> (common::Scratch, PathBuf) {
    let d = tmp_dir(dir);
    let p = d.join(file);
    std::fs::write(&p, text).unwrap();
    (d, p)
}

fn spot(cutoff_deg: f32, intensity: Vec3) -> Light {
    Light::Spot { position: Vec3::new(0.0, 1.9, 0.0), direction: -Vec3::Y, cutoff_deg, intensity }
}

fn tri(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Triangle {
    Triangle { v: [a.into(), b.into(), c.into()], albedo: Vec3::splat(0.5) }
}

const ONE_TRI: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
fn cornell_box_loads() {
    let s = Scene::from_obj(&cornell_obj(), vec![]).unwrap();
    assert_eq!(s.triangles.len(), 36);
    assert_eq!(s.report.degenerate_skipped, 0);
    assert!(s.report.warnings.is_empty(), "{:?}", s.report.warnings);
    assert!(s.camera.is_none());
    let (lo, hi) = s.bounds();
    assert_abs_diff_eq!(lo.to_array()[..], [-1.02, 0.0, -1.04][..], epsilon = 1e-6);
    assert_abs_diff_eq!(hi.to_array()[..], [1.0, 1.99, 0.99][..], epsilon = 1e-6);
    let left_wall = Vec3::new(0.63, 0.065, 0.05);
    let n_left = s.triangles.iter().filter(|t| t.albedo.abs_diff_eq(left_wall, 1e-6)).count();
    assert_eq!(n_left, 2, "leftWall is one quad");
    assert!(s.triangles.iter().all(|t| t.albedo != DEFAULT_ALBEDO), "every face has a material");
}

#[test]
fn cornell_json_loads_spot_and_camera() {
    let s = Scene::from_json(&repo("scenes/cornell_spot.json")).unwrap();
    assert_eq!(s.triangles.len(), 36);
    assert_eq!(s.lights.len(), 1);
    match s.lights[0] {
        Light::Spot { position, direction, cutoff_deg, intensity } => {
            assert_eq!(position, Vec3::new(0.0, 1.9, 0.0));
            assert_eq!(direction, -Vec3::Y);
            assert_eq!(cutoff_deg, 40.0);
            assert_eq!(intensity, Vec3::splat(10.0));
        }
        other => panic!("expected a spot light, got {other:?}"),
    }
    let cam = s.camera.expect("camera");
    assert_eq!((cam.width, cam.height, cam.fov_y_deg), (256, 256, 40.0));
    assert_eq!(cam.position, Vec3::new(0.0, 1.0, 3.9));
}

fn expect_parse(path: &Path, want_line: usize, want_text: &str) {
    match Scene::from_obj(path, vec![]) {
        Err(e @ Error::Parse { .. }) => {
            let Error::Parse { line, .. } = &e else { unreachable!() };
            assert_eq!(*line, want_line, "{e}");
            let msg = e.to_string();
            let file = path.file_name().unwrap().to_str().unwrap();
            assert!(msg.contains(file), "{msg}");
            assert!(msg.contains(&format!(":{want_line}:")), "{msg}");
            assert!(msg.contains(want_text), "{msg}");
        }
        other => panic!("expected a Parse error, got {other:?}"),
    }
}

#[test]
fn nan_vertex_is_parse_error_with_line() {
    let (_dir, p) = write_tmp("nan", "nan.obj", "# c\nv 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
    expect_parse(&p, 4, "'nan'");
}

#[test]
fn inf_vertex_is_parse_error_with_line() {
    let (_dir, p) = write_tmp("inf", "inf.obj", "v 0 0 0\nv 1 0 0\nv 0 1 -inf\nf 1 2 3\n");
    expect_parse(&p, 3, "'-inf'");
    // Overflows f32 to infinity.
    let (_dir, p) = write_tmp("inf2", "big.obj", "v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n");
    expect_parse(&p, 2, "'1e39'");
    // Not a number at all.
    let (_dir, p) = write_tmp("inf3", "junk.obj", "v 0 0 0\nv 1 0 0\nv 0 x1 0\nf 1 2 3\n");
    expect_parse(&p, 3, "'x1'");
}

#[test]
fn texcoord_and_normal_lines_are_not_vertex_lines() {
    let (_dir, p) = write_tmp("vtvn", "vtvn.obj", &format!("vt nan 0\nvn 0 0 1\n{ONE_TRI}"));
    let s = Scene::from_obj(&p, vec![]).unwrap();
    assert_eq!(s.triangles.len(), 1);
}

#[test]
fn degenerate_triangle_is_skipped_and_counted() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\nf 1 1 2\n";
    let (_dir, p) = write_tmp("degen", "degen.obj", text);
    let s = Scene::from_obj(&p, vec![]).unwrap();
    assert_eq!(s.triangles.len(), 1);
    assert_eq!(s.report.degenerate_skipped, 2);

    // Programmatic, and relative to the scene size: a 1e-7-high sliver in a scene of
    // size 1 has area 5e-8 > 1e-12 and is kept; exact collinearity is skipped.
    let s = Scene::new(
        vec![
            tri([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]),
            tri([0., 0., 0.], [1., 0., 0.], [0.5, 1e-7, 0.]),
            tri([0., 0., 0.], [0.5, 0.5, 0.], [1., 1., 0.]),
        ],
        vec![],
    )
    .unwrap();
    assert_eq!(s.triangles.len(), 2);
    assert_eq!(s.report.degenerate_skipped, 1);
}

#[test]
fn empty_obj_is_empty_scene() {
    let (_dir, p) = write_tmp("empty", "empty.obj", "");
    assert!(matches!(Scene::from_obj(&p, vec![]), Err(Error::EmptyScene(_))));
    let (_dir, p) = write_tmp("allflat", "flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 3 2 1\n");
    match Scene::from_obj(&p, vec![]) {
        Err(e @ Error::EmptyScene(_)) => assert!(e.to_string().contains("all 2 triangles"), "{e}"),
        other => panic!("expected EmptyScene, got {other:?}"),
    }
    assert!(matches!(Scene::new(vec![], vec![]), Err(Error::EmptyScene(_))));
}

#[test]
fn missing_mtl_warns_and_uses_default_albedo() {
    let text = format!("mtllib nothere.mtl\nusemtl red\n{ONE_TRI}");
    let (_dir, p) = write_tmp("nomtl", "nomtl.obj", &text);
    let s = Scene::from_obj(&p, vec![]).unwrap();
    assert_eq!(s.triangles[0].albedo, DEFAULT_ALBEDO);
    assert_eq!(s.report.warnings.len(), 1, "{:?}", s.report.warnings);
    assert!(s.report.warnings[0].contains("nothere.mtl"), "{:?}", s.report.warnings);
}

#[test]
fn obj_without_mtllib_uses_default_albedo() {
    let (_dir, p) = write_tmp("nomtllib", "plain.obj", ONE_TRI);
    let s = Scene::from_obj(&p, vec![]).unwrap();
    assert_eq!(s.triangles[0].albedo, Vec3::splat(0.5));
    assert!(s.report.warnings.is_empty());
}

#[test]
fn unknown_usemtl_warns() {
    let dir = tmp_dir("unknownmtl");
    std::fs::write(dir.join("m.mtl"), "newmtl red\nKd 1 0 0\n").unwrap();
    let text = format!("mtllib m.mtl\nusemtl blue\n{ONE_TRI}usemtl red\nf 3 2 1\n");
    std::fs::write(dir.join("u.obj"), text).unwrap();
    let s = Scene::from_obj(&dir.join("u.obj"), vec![]).unwrap();
    assert_eq!(s.triangles[0].albedo, DEFAULT_ALBEDO);
    assert_eq!(s.triangles[1].albedo, Vec3::X);
    assert_eq!(s.report.warnings.len(), 1);
    assert!(s.report.warnings[0].contains("'blue'"), "{:?}", s.report.warnings);
}

/// tobj 4.0.5 panics (`unwrap` on a short array) on `Kd` with fewer than 3 values.
#[test]
fn short_kd_line_does_not_panic() {
    let dir = tmp_dir("shortkd");
    let obj = format!("mtllib m.mtl\nusemtl a\n{ONE_TRI}");
    std::fs::write(dir.join("k.obj"), &obj).unwrap();
    // One value: the MTL spec's grey shorthand.
    std::fs::write(dir.join("m.mtl"), "newmtl a\nKd 0.25\n").unwrap();
    let s = Scene::from_obj(&dir.join("k.obj"), vec![]).unwrap();
    assert_eq!(s.triangles[0].albedo, Vec3::splat(0.25));
    assert!(s.report.warnings.is_empty());
    // Two values (and none): the MTL is rejected with a warning naming the line.
    for kd in ["Kd 0.25 0.5", "Kd"] {
        std::fs::write(dir.join("m.mtl"), format!("newmtl a\n{kd}\n")).unwrap();
        let s = Scene::from_obj(&dir.join("k.obj"), vec![]).unwrap();
        assert_eq!(s.triangles[0].albedo, DEFAULT_ALBEDO);
        assert!(s.report.warnings[0].contains("line 2"), "{:?}", s.report.warnings);
    }
}

#[test]
fn albedo_from_mtl_out_of_range_is_invalid_triangle() {
    let dir = tmp_dir("badkd");
    std::fs::write(dir.join("m.mtl"), "newmtl hot\nKd 1.5 0 0\n").unwrap();
    std::fs::write(dir.join("b.obj"), format!("mtllib m.mtl\n{ONE_TRI}usemtl hot\nf 3 2 1\n")).unwrap();
    match Scene::from_obj(&dir.join("b.obj"), vec![]) {
        Err(e @ Error::InvalidTriangle { index: 1, .. }) => {
            assert!(e.to_string().contains("'hot'"), "{e}")
        }
        other => panic!("expected InvalidTriangle 1, got {other:?}"),
    }
}

#[test]
fn malformed_json_is_scene_json_error_with_line() {
    let (_dir, p) = write_tmp("badjson", "bad.json", "{\n  \"mesh\": \"x.obj\",\n  \"lights\": [,]\n}\n");
    match Scene::from_json(&p) {
        Err(e @ Error::SceneJson { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("line 3"), "{msg}");
            assert!(msg.contains("bad.json"), "{msg}");
        }
        other => panic!("expected SceneJson, got {other:?}"),
    }
}

#[test]
fn unknown_light_type_is_error_listing_known_types() {
    let text = r#"{"mesh": "x.obj", "lights": [{"type": "area", "position": [0,0,0]}]}"#;
    let (_dir, p) = write_tmp("arealight", "area.json", text);
    match Scene::from_json(&p) {
        Err(e @ Error::SceneJson { .. }) => {
            let msg = e.to_string();
            for w in ["area", "spot", "point", "directional"] {
                assert!(msg.contains(w), "{msg}");
            }
        }
        other => panic!("expected SceneJson, got {other:?}"),
    }
}

#[test]
fn unknown_fields_are_rejected() {
    for text in [
        r#"{"mesh": "x.obj", "lights": [], "extra": 1}"#,
        r#"{"mesh": "x.obj", "lights": [{"type": "point", "position": [0,0,0], "intensity": [1,1,1], "radius": 2}]}"#,
    ] {
        let (_dir, p) = write_tmp("unknownfield", "u.json", text);
        assert!(matches!(Scene::from_json(&p), Err(Error::SceneJson { .. })), "{text}");
    }
}

#[test]
fn spot_cutoff_must_be_inside_0_90() {
    for c in [0.0, 90.0, -5.0, 120.0, f32::NAN] {
        let r = Scene::from_obj(&cornell_obj(), vec![spot(c, Vec3::ONE)]);
        match r {
            Err(e @ Error::InvalidLight { index: 0, .. }) => {
                assert!(e.to_string().contains("(0, 90)"), "{e}")
            }
            other => panic!("cutoff {c}: expected InvalidLight, got {other:?}"),
        }
    }
    assert!(spot(89.9, Vec3::ONE).validate(0).is_ok());
    // The same through JSON.
    let text = format!(
        r#"{{"mesh": {:?}, "lights": [{{"type": "spot", "position": [0,1.9,0],
            "direction": [0,-1,0], "cutoff_deg": 90.0, "intensity": [1,1,1]}}]}}"#,
        cornell_obj()
    );
    let (_dir, p) = write_tmp("cutoffjson", "c.json", &text);
    assert!(matches!(Scene::from_json(&p), Err(Error::InvalidLight { index: 0, .. })));
}

#[test]
fn light_values_are_validated() {
    let bad = [
        spot(30.0, Vec3::new(1.0, -0.1, 1.0)),
        Light::Point { position: Vec3::ZERO, intensity: Vec3::new(-1.0, 0.0, 0.0) },
        Light::Directional { direction: Vec3::ZERO, irradiance: Vec3::ONE },
        Light::Directional { direction: -Vec3::Y, irradiance: Vec3::new(0.0, -2.0, 0.0) },
        Light::Point { position: Vec3::new(f32::INFINITY, 0.0, 0.0), intensity: Vec3::ONE },
        Light::Point { position: Vec3::ZERO, intensity: Vec3::splat(f32::NAN) },
        Light::Spot { position: Vec3::ZERO, direction: Vec3::ZERO, cutoff_deg: 30.0, intensity: Vec3::ONE },
    ];
    for (i, l) in bad.iter().enumerate() {
        let mut lights = vec![Light::Point { position: Vec3::ZERO, intensity: Vec3::ONE }];
        lights.push(*l);
        match Scene::from_obj(&cornell_obj(), lights) {
            Err(Error::InvalidLight { index: 1, .. }) => {}
            other => panic!("case {i} {l:?}: expected InvalidLight 1, got {other:?}"),
        }
    }
    // Zero intensity is allowed (a zero grid).
    let s = Scene::from_obj(&cornell_obj(), vec![spot(30.0, Vec3::ZERO)]).unwrap();
    assert_eq!(s.lights.len(), 1);
}

#[test]
fn camera_is_validated() {
    let cam = |fields: &str| format!(r#"{{"mesh": {:?}, "lights": [], "camera": {{{fields}}}}}"#, cornell_obj());
    let good =
        r#""position": [0,1,3.9], "look_at": [0,1,0], "up": [0,1,0], "fov_y_deg": 40.0, "width": 64, "height": 32"#;
    let (_dir, p) = write_tmp("camgood", "c.json", &cam(good));
    assert_eq!(Scene::from_json(&p).unwrap().camera.unwrap().height, 32);
    for (bad, word) in [
        (good.replace("40.0", "180.0"), "fov_y_deg"),
        (good.replace("40.0", "0"), "fov_y_deg"),
        (good.replace("\"width\": 64", "\"width\": 0"), "width"),
        (good.replace("\"height\": 32", "\"height\": 20000"), "height"),
        (good.replace("[0,1,3.9]", "[0,1,0]"), "look_at"),
        (good.replace("\"up\": [0,1,0]", "\"up\": [0,0,2]"), "parallel"),
    ] {
        let (_dir, p) = write_tmp("cambad", "c.json", &cam(&bad));
        match Scene::from_json(&p) {
            Err(e @ Error::SceneJson { .. }) => assert!(e.to_string().contains(word), "{e}"),
            other => panic!("{bad}: expected SceneJson, got {other:?}"),
        }
    }
}

#[test]
fn missing_mesh_is_io_error_naming_path() {
    let text = r#"{"mesh": "no_such_dir/missing.obj", "lights": []}"#;
    let (_dir, p) = write_tmp("nomesh", "m.json", text);
    match Scene::from_json(&p) {
        Err(e @ Error::Io { .. }) => {
            let Error::Io { path, .. } = &e else { unreachable!() };
            assert!(path.ends_with("no_such_dir/missing.obj"), "{e}");
            assert!(path.starts_with(p.parent().unwrap()), "relative to the JSON: {e}");
            assert!(e.to_string().contains("missing.obj"), "{e}");
        }
        other => panic!("expected Io, got {other:?}"),
    }
    // An unreadable JSON or OBJ is an Io error too.
    assert!(matches!(Scene::from_json(Path::new("/nonexistent/s.json")), Err(Error::Io { .. })));
    assert!(matches!(Scene::from_obj(Path::new("/nonexistent/s.obj"), vec![]), Err(Error::Io { .. })));
}

#[test]
fn out_of_range_face_index_is_error_not_panic() {
    // Each of these is a Parse error at line 5 (the face).
    let cases = [
        "f 1 2 4",                   // past the last vertex
        "f 1 2 0",                   // 0 is not an OBJ index
        "f -1 -2 -4",                // relative, before the first vertex
        "f 1/1 2/1 3/-5",            // relative texcoord out of range: tobj overflow panic
        "f 1/99999999999999999 2 3", // huge texcoord: tobj `vt * 2` overflow
        "f 1//7 2//1 3//1",          // normal out of range
        "f 1/1/1/1 2 3",             // too many components
        "f 1/a 2 3",                 // not an integer
        "f /1 2 3",                  // no vertex index
    ];
    for f in cases {
        let text = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n{f}\nvn 0 0 1\n");
        let (_dir, p) = write_tmp("faceidx", "f.obj", &text);
        let r = std::panic::catch_unwind(|| Scene::from_obj(&p, vec![]));
        match r {
            Ok(Err(Error::Parse { line: 5, .. })) => {}
            Ok(other) => panic!("{f}: expected a Parse error at line 5, got {other:?}"),
            Err(_) => panic!("{f}: panicked"),
        }
    }
}

#[test]
fn programmatic_nan_is_invalid_triangle_with_index() {
    let mut tris = vec![tri([0., 0., 0.], [1., 0., 0.], [0., 1., 0.]); 3];
    tris[1].v[2].y = f32::NAN;
    match Scene::new(tris.clone(), vec![]) {
        Err(e @ Error::InvalidTriangle { index: 1, .. }) => {
            assert!(e.to_string().contains("vertex 2"), "{e}")
        }
        other => panic!("expected InvalidTriangle 1, got {other:?}"),
    }
    tris[1].v[2].y = 1.0;
    tris[2].albedo = Vec3::new(0.5, f32::INFINITY, 0.5);
    assert!(matches!(Scene::new(tris.clone(), vec![]), Err(Error::InvalidTriangle { index: 2, .. })));
    for a in [Vec3::new(-0.1, 0.5, 0.5), Vec3::new(0.5, 1.01, 0.5)] {
        tris[2].albedo = a;
        assert!(matches!(Scene::new(tris.clone(), vec![]), Err(Error::InvalidTriangle { index: 2, .. })));
    }
    tris[2].albedo = Vec3::ONE;
    let s = Scene::new(tris, vec![]).unwrap();
    assert!(s.camera.is_none());
    assert_eq!(s.triangles.len(), 3);
}

/// Tiny deterministic LCG (Knuth's MMIX constants).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Applies 1..=3 random mutations: byte replacements, truncation, line duplication or
/// deletion, token insertion.
fn mutate(rng: &mut Lcg, input: &[u8]) -> Vec<u8> {
    const BYTES: &[u8] = b"0123456789-+./ \n\t#nafiexvtKdf\xff\x00";
    const TOKENS: &[&str] = &[
        "nan",
        "inf",
        "-1e39",
        "0",
        "-99999999999999999999",
        "99999999999",
        "/",
        "//",
        "-",
        "f ",
        "v ",
        "vt ",
        "vn ",
        "l ",
        "Kd ",
        "usemtl ",
        "mtllib ",
        "g ",
        "\n",
        "\"",
        "{",
        "}",
        "[",
        "]",
        ",",
        ":",
        "null",
        "1e400",
        "\"type\": \"spot\"",
    ];
    let mut b = input.to_vec();
    for _ in 0..1 + rng.below(3) {
        match rng.below(6) {
            0 | 1 => {
                if !b.is_empty() {
                    let i = rng.below(b.len());
                    b[i] = if rng.below(4) == 0 { rng.next() as u8 } else { BYTES[rng.below(BYTES.len())] };
                }
            }
            2 => {
                let n = rng.below(b.len() + 1);
                b.truncate(n);
            }
            3 | 4 => {
                let lines: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
                let i = rng.below(lines.len());
                let mut out: Vec<u8> = Vec::new();
                for (k, l) in lines.iter().enumerate() {
                    let times = if k != i {
                        1
                    } else if rng.below(2) == 0 {
                        0
                    } else {
                        2
                    };
                    for _ in 0..times {
                        out.extend_from_slice(l);
                        out.push(b'\n');
                    }
                }
                b = out;
            }
            _ => {
                let i = rng.below(b.len() + 1);
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                b.splice(i..i, t.iter().copied());
            }
        }
    }
    b
}

/// Runs `load` on `cases` mutations of `base` written to `dir/file`, asserting that none
/// panics (and that the loader's own last-resort `catch_unwind` never fired).
fn fuzz(
    seed: u64,
    dir: &Path,
    file: &str,
    base: &[u8],
    cases: usize,
    load: &dyn Fn(&Path) -> lpv::Result<Scene>,
) -> (usize, usize) {
    let mut rng = Lcg(seed);
    let (mut ok, mut err) = (0, 0);
    let path = dir.join(file);
    for case in 0..cases {
        let input = mutate(&mut rng, base);
        std::fs::write(&path, &input).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| load(&path)));
        match r {
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                assert!(
                    !e.to_string().contains("tobj panicked"),
                    "case {case}: tobj panicked on:\n{}\n{e}",
                    String::from_utf8_lossy(&input)
                );
                err += 1
            }
            Err(_) => {
                panic!("case {case}: loader panicked on:\n{}", String::from_utf8_lossy(&input))
            }
        }
    }
    (ok, err)
}

#[test]
fn fuzz_obj_mtl_and_json_never_panic() {
    let dir = tmp_dir("fuzz");
    let obj = std::fs::read(cornell_obj()).unwrap();
    let mtl = std::fs::read(repo("scenes/cornell_box/CornellBox-Original.mtl")).unwrap();
    std::fs::write(dir.join("CornellBox-Original.mtl"), &mtl).unwrap();
    std::fs::write(dir.join("CornellBox-Original.obj"), &obj).unwrap();

    let from_obj = |p: &Path| Scene::from_obj(p, vec![]);
    let (ok, err) = fuzz(0x05ee_d0b1, &dir, "m.obj", &obj, 300, &from_obj);
    assert!(ok > 0 && err > 0, "OBJ mutations: {ok} ok, {err} err");

    // MTL mutations, loaded through the pristine OBJ next to it.
    let obj_path = dir.join("CornellBox-Original.obj");
    let via_obj = |_: &Path| Scene::from_obj(&obj_path, vec![]);
    let (ok, _) = fuzz(0x05ee_d3d1, &dir, "CornellBox-Original.mtl", &mtl, 300, &via_obj);
    assert!(ok > 0, "MTL mutations never loaded");
    std::fs::write(dir.join("CornellBox-Original.mtl"), &mtl).unwrap();

    // JSON mutations; the mesh is the pristine copy in the same directory.
    let json = std::fs::read_to_string(repo("scenes/cornell_spot.json"))
        .unwrap()
        .replace("cornell_box/CornellBox-Original.obj", "CornellBox-Original.obj");
    let from_json = |p: &Path| Scene::from_json(p);
    let (ok, err) = fuzz(0x05ee_d150, &dir, "s.json", json.as_bytes(), 300, &from_json);
    assert!(ok > 0 && err > 0, "JSON mutations: {ok} ok, {err} err");
}

#[test]
fn small_well_shaped_triangles_in_a_large_scene_are_kept() {
    // The degenerate test is per triangle: a 1e-3-unit triangle next to a 3000-unit one
    // (the conference room's scale) is real geometry.
    let big = Triangle {
        v: [Vec3::ZERO, Vec3::new(3000.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 3000.0)],
        albedo: Vec3::splat(0.5),
    };
    let p = Vec3::new(1619.0, 0.5, -1000.0);
    let small =
        Triangle { v: [p, p + Vec3::new(1e-3, 0.0, 0.0), p + Vec3::new(0.0, 1e-3, 0.0)], albedo: Vec3::splat(0.5) };
    let sliver =
        Triangle { v: [p, p + Vec3::new(1.0, 0.0, 0.0), p + Vec3::new(2.0, 0.0, 0.0)], albedo: Vec3::splat(0.5) };
    let s = Scene::new(vec![big, small, sliver], vec![]).unwrap();
    assert_eq!(s.triangles.len(), 2, "the small triangle is kept, the collinear one skipped");
    assert_eq!(s.report.degenerate_skipped, 1);
}
