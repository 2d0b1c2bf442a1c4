//! `lpv render`, `lpv reference` and `lpv compare` through the binary.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::ffi::OsStr;
use std::process::Command;

fn lpv(args: &[&OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_lpv")).args(args).output().unwrap()
}

fn s(x: &str) -> &OsStr {
    OsStr::new(x)
}

#[test]
fn render_reference_and_compare_clis() {
    let scene = common::repo().join("scenes/cornell_spot.json");
    let out = common::Scratch::new("render-cli");
    let (r, f) = (out.join("render"), out.join("ref"));
    let o = lpv(&[
        s("render"),
        scene.as_os_str(),
        s("--out"),
        r.as_os_str(),
        s("--device"),
        s("cpu"),
        s("--rsm"),
        s("128"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for file in ["indirect.exr", "indirect.png", "render.json"] {
        assert!(r.join(file).is_file(), "{file} missing");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.join("render.json")).unwrap()).unwrap();
    assert_eq!(json["gbuffer"], "rsm_cpu_twin");
    assert_eq!(json["settings"]["rsm"], 128);
    // Unset options come from the balanced preset.
    assert_eq!((json["settings"]["grid"].clone(), json["settings"]["steps"].clone()), (32.into(), 64.into()), "{json}");
    assert_eq!(json["settings"]["formulation"], "gather");
    // The measured best lookup offset of a grid with two-sided cells is the default.
    assert_eq!(json["settings"]["offset_cells"], lpv::config::SIDED_READ_OFFSET_CELLS as f64);
    assert_eq!(json["settings"]["tuning"]["levels"], 0, "the product's tuning: automatic levels");
    for k in ["rsm", "gather", "gbuffer", "shade", "total"] {
        assert!(json["timings_ms"][k].is_number(), "timings_ms.{k}: {json}");
    }
    let o = lpv(&[s("reference"), scene.as_os_str(), s("--spp"), s("2"), s("--out"), f.as_os_str()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f.join("reference.json")).unwrap()).unwrap();
    assert_eq!(
        (json["spp"].as_u64(), json["width"].as_u64(), json["height"].as_u64()),
        (Some(2), Some(256), Some(256))
    );
    assert!(json["std_error"]["mean_pixel"].as_f64().unwrap() > 0.0 && json["seconds"].is_number());
    assert!(json.get("bounces").is_none(), "one bounce: the file of before");
    // More bounces: named in reference.json; 0 is refused (a usage error).
    let fb = out.join("ref_bounces");
    for (b, want) in [("2", serde_json::json!(2)), ("all", serde_json::json!("all"))] {
        let o = lpv(&[
            s("reference"),
            scene.as_os_str(),
            s("--spp"),
            s("1"),
            s("--bounces"),
            s(b),
            s("--out"),
            fb.as_os_str(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(fb.join("reference.json")).unwrap()).unwrap();
        assert_eq!(j["bounces"], want, "{j}");
        assert!(j["units"].as_str().unwrap().contains(&format!("of {b} bounces")), "{j}");
    }
    let o = lpv(&[s("reference"), scene.as_os_str(), s("--bounces"), s("0"), s("--out"), fb.as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("at least 1, or all"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (ea, eb) = (r.join("indirect.exr"), f.join("reference.exr"));
    let o = lpv(&[s("compare"), ea.as_os_str(), eb.as_os_str(), s("--json")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(m["relative_l2"].as_f64().unwrap() > 0.0 && m["energy_ratio"].as_f64().unwrap() > 0.0);
    // `bounces`: each image's, from the render.json / reference.json beside it (one each).
    assert_eq!(m["bounces"], serde_json::json!({"a": "1", "b": "1"}), "{m}");
    let keys = [
        "relative_l2",
        "energy_ratio",
        "p50",
        "p90",
        "p99",
        "masked_pixels",
        "pixels",
        "blocks_off",
        "blocks",
        "bounces",
    ];
    let mut got: Vec<&str> = m.as_object().unwrap().keys().map(String::as_str).collect();
    got.sort_unstable();
    let mut want = keys.to_vec();
    want.sort_unstable();
    assert_eq!(got, want, "{m}");
    // 256 × 256 pixels: 16 × 16 blocks, some too dim to count; a 2-spp reference is off in some.
    let blocks = m["blocks"].as_u64().unwrap();
    assert!((1..=256).contains(&blocks) && (0.0..=1.0).contains(&m["blocks_off"].as_f64().unwrap()), "{m}");
    let o = lpv(&[s("compare"), ea.as_os_str(), ea.as_os_str()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("relative L2    0.00000"), "{text}");
    assert!(text.contains("blocks off by > 30 % 0.0000 (0 of "), "{text}");
    // Bad input: a missing file is a clear error naming it; so is a bad spp.
    let o = lpv(&[s("compare"), out.join("nope.exr").as_os_str(), eb.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.exr"));
    let o = lpv(&[s("reference"), scene.as_os_str(), s("--spp"), s("0"), s("--out"), f.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("spp"));
}
