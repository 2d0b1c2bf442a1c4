//! `lpv stability` through the binary.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::process::Command;

#[test]
fn lpv_stability_writes_the_figures() {
    let out = common::Scratch::new("stability");
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .current_dir(common::repo())
        .args(["stability", "--flicker-frames", "4", "--flicker-cells", "16", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}\n{}", stdout, String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("leak_ratio_gv_on") && stdout.contains("flux_gain_per_step"), "{stdout}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("stability.json")).unwrap()).unwrap();
    let g = &j["flux_gain_per_step"];
    assert!(g["max_abs_deviation"].as_f64().unwrap() <= 1e-6, "{g}");
    assert!(g["min"].as_f64().unwrap() <= g["max"].as_f64().unwrap());
    assert!(j["flux_gain_per_step_occluded_max"].as_f64().unwrap() <= 1.0 + 1e-6);
    assert_eq!(j["finite_after_1000_steps"], serde_json::json!(true));
    assert_eq!(j["deterministic"], serde_json::json!(true));
    let (off, on) = (j["leak_ratio_gv_off"].as_f64().unwrap(), j["leak_ratio_gv_on"].as_f64().unwrap());
    assert!(on < off, "{on} {off}");
    for k in ["leak_ratio_gv_on_extra_gv_point_view_dark_room", "leak_ratio_gv_on_combined"] {
        assert!(j[k].as_f64().unwrap() < on, "{k}: {} vs {on}", j[k]);
    }
    // Damping band 1 hardly changes the leak (with band 2 it no longer lowers it).
    let damped = j["leak_ratio_gv_on_derivative_damping"].as_f64().unwrap();
    assert!((damped / on - 1.0).abs() <= 0.05, "damping: {damped} vs {on}");
    // At a cell (the default of one-sided grids) the two-sided grid leaks about as much as at
    // its own default (measured 0.0332 against 0.0335).
    let one = j["leak_ratio_gv_on_lookup_offset_1_cell"].as_f64().unwrap();
    assert!((one / on - 1.0).abs() <= 0.1, "lookup at 1 cell: {one} vs {on}");
    // Which transport measured what: propagation-only figures on the directional one, the
    // rest on the default gather (the first-step occlusion against its own GV-on figure).
    let t = &j["transport"];
    assert_eq!(
        (t["default"].as_str(), t["leak"].as_str(), t["flicker"].as_str()),
        (Some("gather"), Some("gather"), Some("gather")),
        "{t}"
    );
    for k in ["flux_gain_per_step", "flux_gain_per_step_occluded_max", "finite_after_1000_steps"] {
        assert_eq!(t[k].as_str(), Some("directional"), "{k}: {t}");
    }
    assert_eq!(t["leak_variants"]["leak_ratio_gv_on"].as_str(), Some("gather"));
    assert_eq!(
        j["leak_detail"]["leak_ratio_gv_on"]["lookup_offset_cells"].as_f64(),
        Some(lpv::config::SIDED_READ_OFFSET_CELLS as f64)
    );
    for k in ["leak_ratio_gv_on_occlusion_first_step", "leak_ratio_gv_on_directional", "leak_ratio_gv_off_directional"]
    {
        assert_eq!(t["leak_variants"][k].as_str(), Some("directional"), "{k}: {t}");
        assert_eq!(j["leak_detail"][k]["transport"].as_str(), Some("directional"), "{k}");
    }
    let d_on = j["leak_ratio_gv_on_directional"].as_f64().unwrap();
    assert!(
        j["leak_ratio_gv_on_occlusion_first_step"].as_f64().unwrap() < d_on
            && d_on < j["leak_ratio_gv_off_directional"].as_f64().unwrap()
    );
    // Not measured here: they need the path tracer and the camera renderer.
    // The path-traced leak is exactly 0 (opaque wall, closed rooms).
    assert_eq!(j["leak_ratio_reference"].as_f64().unwrap(), 0.0);
    assert!(j["leak_reference_detail"]["lit_mean_irradiance"].as_f64().unwrap() > 0.1);
    assert_eq!(j["flicker_frames"], serde_json::json!(4));
    for k in common::FLICKER_KEYS {
        let d = &j["flicker_detail"][k];
        assert!(
            j[k].as_f64().unwrap().is_finite() && d["reference_mean_relative_change"].as_f64().unwrap() > 0.0,
            "{k}: {d}"
        );
        assert_eq!(d["transport"].as_str(), Some("gather"), "{k}");
        assert!(
            d["max_change_ratio"].as_f64().unwrap().is_finite() && d["distinct_lpv_frames"].as_u64().unwrap() >= 1,
            "{k}: {d}"
        );
    }
    let cam = &j["flicker_detail"]["flicker_ratio_camera_moving"];
    assert_eq!(cam["cascade_moves"].as_array().unwrap().len(), 3, "{cam}");
    assert_eq!(cam["distinct_lpv_frames"].as_u64().unwrap(), cam["grid_moves"].as_u64().unwrap() + 1, "{cam}");
    assert_eq!(j["flicker_detail"]["flicker_ratio_camera_moving_fitted_grid"]["grid_moves"], serde_json::json!(0));
    assert_eq!(j["flicker_settings"]["camera_cascades"], serde_json::json!(3));
    let fr = j["flicker_ratio"].as_f64().unwrap();
    assert_eq!(j["flicker_target_met"], serde_json::json!(fr <= 1.5), "{fr}");
    // Pop-aware: the largest frame change over the reference's largest, headline and per
    // variant (the detail's two maxima divided).
    let d = &j["flicker_detail"]["flicker_ratio"];
    let want = d["lpv_max_relative_change"].as_f64().unwrap() / d["reference_max_relative_change"].as_f64().unwrap();
    assert!(
        (j["flicker_max_change_ratio"].as_f64().unwrap() - want).abs() <= 1e-12 * want,
        "{}",
        j["flicker_max_change_ratio"]
    );
    assert_eq!(d["max_change_ratio"], j["flicker_max_change_ratio"]);
    assert!(want > 0.0);
}
