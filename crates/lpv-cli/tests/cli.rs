//! `lpv grid` end to end, as a user runs it, plus determinism across runs, PoCL thread
//! counts and rayon thread counts (each in its own process: the thread counts are read
//! when the runtime starts).

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::path::PathBuf;
use std::process::Command;

fn scratch(name: &str) -> common::Scratch {
    common::Scratch::new(&format!("cli-{name}"))
}

fn scene() -> PathBuf {
    common::repo().join("scenes/cornell_spot.json")
}

/// Runs `lpv grid` with `args` and `env`, asserts success, returns the grid data.
fn grid(name: &str, args: &[&str], env: &[(&str, &str)]) -> (Vec<f32>, serde_json::Value) {
    let out = scratch(name);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lpv"));
    cmd.arg("grid").arg(scene()).arg("--out").arg(&out).args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd.output().expect("lpv runs");
    assert!(o.status.success(), "lpv grid {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("grid.json")).unwrap()).unwrap();
    let dims: Vec<u32> = json["dims"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as u32).collect();
    let data = lpv::output::read_grid_exr(&out.join("grid.exr"), [dims[0], dims[1], dims[2]]).unwrap();
    (data, json)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The `--device` value naming `device`.
fn device_arg(device: lpv::Device) -> &'static str {
    match device {
        lpv::Device::OpenCl => "opencl",
        lpv::Device::Cpu => "cpu",
        lpv::Device::Auto => "auto",
    }
}

on_each_device! {
    fn cornell_grid_injects_the_independently_estimated_flux(device: Device) {
        let (data, json) = grid("cornell", &["--device", device_arg(device), "--repeat", "1"], &[]);
        let st = &json["stats"];
        assert_eq!(json["dims"], serde_json::json!([32, 32, 32]));
        assert_eq!(st["vpls_outside"], 0);
        assert!(st["vpl_count"].as_u64().unwrap() > 100_000);
        // Without options: the balanced preset (grid 32) with the gather transport, which has
        // no propagation steps (with `--formulation directional` its 64 steps are listed).
        assert_eq!(st["flux_per_step"].as_array().unwrap().len(), 0);
        // The transport is timed under its own name: `gather` (propagation: `propagate` and
        // `finalize`).
        for k in ["rsm", "inject", "gather", "total"] {
            assert!(st["timings_ms"][k].as_f64().is_some(), "timings_ms.{k} missing: {}", st["timings_ms"]);
        }
        let s = lpv::Scene::from_json(&scene()).unwrap();
        let want = common::reference_flux::reflected_flux(&s.triangles, &s.lights[0], 400_000);
        for c in 0..3 {
            let got = st["injected_flux"][c].as_f64().unwrap();
            let rel = (got - want[c]).abs() / want[c];
            assert!(
                rel < 5e-3,
                "channel {c}: injected {got} W, independent ray-cast estimate {} W (rel {rel:.2e})",
                want[c]
            );
        }
        assert!(data.iter().all(|v| v.is_finite()) && data.iter().any(|&v| v > 0.0));
    }
}

/// The frame of the determinism tests: `--grid 16 --rsm 128 --steps 6`.
const SMALL: [&str; 6] = ["--grid", "16", "--rsm", "128", "--steps", "6"];

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn opencl_grids_are_bit_identical_across_runs_and_pocl_thread_counts() {
    let run = |name: &str, env: &[(&str, &str)]| grid(name, &[&SMALL[..], &["--device", "opencl"]].concat(), env).0;
    let a = run("cl-a", &[]);
    let b = run("cl-b", &[]);
    let one = run("cl-1", &[("POCL_MAX_PTHREAD_COUNT", "1")]);
    let two = run("cl-2", &[("POCL_MAX_PTHREAD_COUNT", "2")]);
    assert_eq!(bits(&a), bits(&b), "two OpenCL runs differ");
    assert_eq!(bits(&one), bits(&two), "POCL_MAX_PTHREAD_COUNT=1 vs 2 differ");
    assert_eq!(bits(&a), bits(&one), "default vs 1 PoCL thread differ");
}

#[test]
fn twin_grids_are_bit_identical_across_rayon_thread_counts() {
    let run = |name: &str, env: &[(&str, &str)]| grid(name, &[&SMALL[..], &["--device", "cpu"]].concat(), env).0;
    let one = run("cpu-1", &[("RAYON_NUM_THREADS", "1")]);
    let two = run("cpu-2", &[("RAYON_NUM_THREADS", "2")]);
    assert_eq!(bits(&one), bits(&two), "CPU twin: RAYON_NUM_THREADS=1 vs 2 differ");
}

#[test]
fn errors_go_to_stderr_with_a_nonzero_exit() {
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .args(["grid", "no/such/scene.json", "--out"])
        .arg(scratch("err").as_os_str())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("error:") && err.contains("no/such/scene.json"), "stderr: {err}");
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .args(["grid", "x.json", "--out", "d", "--grid", "zero"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "a usage error exits 2");
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("grid")
        .arg(scene())
        .arg("--out")
        .arg(scratch("g1").as_os_str())
        .args(["--grid", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("grid size 1"), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn rsm_blend_is_a_lab_setting_and_a_blended_frame_is_deterministic() {
    // The Cornell spot moved off the lattice, so that the blend renders it from 4 nodes.
    let dir = scratch("blend-scene");
    let mesh = common::repo().join("scenes/cornell_box/CornellBox-Original.obj");
    let json = format!(
        concat!(
            r#"{{"mesh": {:?}, "lights": [{{"type": "spot", "position": [0.0123, 1.9, 0.0371], "#,
            r#""direction": [0, -1, 0], "cutoff_deg": 40.0, "intensity": [10, 10, 10]}}]}}"#
        ),
        mesh.to_str().unwrap()
    );
    let scene = dir.join("moved_spot.json");
    std::fs::write(&scene, json).unwrap();
    let run = |name: &str, blend: &str, threads: &str| {
        let out = scratch(name);
        let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
            .arg("grid")
            .arg(&scene)
            .arg("--out")
            .arg(&out)
            .args(["--grid", "16", "--rsm", "128", "--device", "cpu", "--tuning", &format!("rsm-blend={blend}")])
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .expect("lpv runs");
        assert!(
            o.status.success(),
            "lpv grid --tuning rsm-blend={blend} failed:\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("grid.json")).unwrap()).unwrap();
        let data = lpv::output::read_grid_exr(&out.join("grid.exr"), [16, 16, 16]).unwrap();
        (data, json["stats"]["vpl_count"].as_u64().unwrap())
    };
    let (on1, n_on) = run("blend-on-1", "on", "1");
    let (on2, _) = run("blend-on-2", "on", "2");
    let (off, n_off) = run("blend-off", "off", "2");
    assert_eq!(bits(&on1), bits(&on2), "a blended frame differs between 1 and 2 rayon threads");
    assert!(n_on > 3 * n_off, "4 nodes render about 4× the VPLs: {n_on} against {n_off}");
    assert_ne!(bits(&on1), bits(&off), "rsm-blend=off must change the frame");
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("grid")
        .arg(&scene)
        .arg("--out")
        .arg(&*dir)
        .args(["--tuning", "rsm-blend=maybe"])
        .output()
        .unwrap();
    assert!(
        o.status.code() == Some(2) && String::from_utf8_lossy(&o.stderr).contains("rsm-blend=maybe"),
        "a bad value is a usage error naming the key"
    );
}

#[test]
#[cfg_attr(lpv_no_opencl, ignore = "no OpenCL platform found when this test was built")]
fn the_kernel_layout_changes_no_bit() {
    let run = |march: &str| {
        grid(
            &format!("march-{march}"),
            &["--grid", "12", "--rsm", "128", "--device", "opencl", "--tuning", &format!("kernel-layout={march}")],
            &[],
        )
        .0
    };
    let scalar = run("scalar");
    assert!(scalar.iter().any(|&v| v > 0.0), "the frame must hold light");
    for march in ["lanes16", "auto"] {
        assert_eq!(bits(&run(march)), bits(&scalar), "kernel-layout={march} changed the grid");
    }
}

#[test]
fn a_bad_kernel_layout_or_tuning_key_is_a_usage_error() {
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("grid")
        .arg(scene())
        .arg("--out")
        .arg(scratch("march-bad"))
        .args(["--tuning", "kernel-layout=simd"])
        .output()
        .unwrap();
    assert!(
        o.status.code() == Some(2) && String::from_utf8_lossy(&o.stderr).contains("kernel-layout=simd"),
        "a bad value is a usage error naming the key"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("grid")
        .arg(scene())
        .arg("--out")
        .arg(scratch("tuning-bad"))
        .args(["--tuning", "march=scalar"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(2) && err.contains("unknown key \"march\"") && err.contains("kernel-layout="),
        "an unknown key lists the keys: {err}"
    );
}

#[test]
fn rotated_directions_are_a_lab_setting_refused_with_cascades() {
    // The rotation is the full march's: probes=off (the probe hierarchy refuses it).
    let e = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("grid")
        .arg(scene())
        .arg("--out")
        .arg(scratch("rot-probes"))
        .args(["--grid", "8", "--rsm", "64", "--device", "cpu", "--tuning", "rotate-directions=on"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(e.status.code() == Some(1) && err.contains("rotated directions with the probe hierarchy"), "{err}");
    let base = ["--grid", "8", "--rsm", "64", "--directions", "16", "--device", "cpu"];
    let (plain, _) = grid("rot-default", &[&base[..], &["--tuning", "probes=off"]].concat(), &[]);
    let (off, _) = grid("rot-off", &[&base[..], &["--tuning", "probes=off,rotate-directions=off"]].concat(), &[]);
    assert_eq!(bits(&off), bits(&plain), "rotate-directions=off is the default");
    let (on, _) = grid("rot-on", &[&base[..], &["--tuning", "probes=off,rotate-directions=on"]].concat(), &[]);
    assert_ne!(bits(&on), bits(&plain), "rotate-directions=on changed no bit");
    assert!(on.iter().any(|&v| v > 0.0), "the rotated frame must hold light");
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("grid")
        .arg(scene())
        .arg("--out")
        .arg(scratch("rot-merged"))
        .args(base)
        .args(["--tuning", "rotate-directions=on", "--cascades", "2"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && err.contains("rotated directions with 2 cascades"), "{err}");
}

#[test]
fn render_from_a_sweep_takes_the_chosen_rows_directions_and_rotation() {
    let dir = scratch("render-sweep");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("sweep.csv");
    let row = |grid: u32, ms: f64, l2: f64, dirs: u32, rot: &str| {
        format!("lpv,gather,{grid},1,64,on,,{ms},{l2},1.0,0.1,0.2,0.3,true,,,1,{dirs},{rot},off,0.2,1\n")
    };
    std::fs::write(
        &csv,
        format!("{}\n{}{}", lpv_eval::sweep::CSV_HEADER, row(8, 5.0, 0.4, 16, "on"), row(6, 9.0, 0.5, 24, "off")),
    )
    .unwrap();
    let out = dir.join("render");
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("render")
        .arg(scene())
        .arg("--out")
        .arg(&out)
        .args(["--sweep", csv.to_str().unwrap(), "--quality", "accurate", "--device", "cpu"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("grid 8 cascades 1 directions 16 rotation true probes false bounces 1"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("render.json")).unwrap()).unwrap();
    let s = &json["settings"];
    assert_eq!(
        (s["grid"].as_u64(), s["directions"].as_u64(), s["rotate_directions"].as_bool(), s["cascades"].as_u64()),
        (Some(8), Some(16), Some(true), Some(1))
    );
}

#[test]
fn retired_flags_exit_2_naming_what_replaced_them() {
    let out = scratch("retired");
    let run = |cmd: &str, args: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_lpv"));
        c.arg(cmd).arg(scene()).arg("--out").arg(&out).args(args);
        c.output().unwrap()
    };
    for (args, names) in [
        (&["--no-occlusion"][..], "--tuning occlusion=off"),
        (&["--levels", "1"], "--tuning levels=L"),
        (&["--levels=1"], "--tuning levels=L"),
        (&["--rotate-directions", "on"], "--tuning rotate-directions=on"),
        (&["--rsm-blend", "off"], "--tuning rsm-blend"),
        (&["--kernel-layout", "scalar"], "--tuning kernel-layout"),
        (&["--cascades", "2", "--cascade-push", "0.25"], "half their extent ahead"),
        (&["--cascade-merge", "off"], "always merge"),
        (&["--cascade-planes", "off"], "always keeps its planes"),
        (&["--cascade-directions", "16,64"], "4× --directions"),
        (&["--formulation", "crytek2009"], "use corrected"),
    ] {
        for cmd in ["grid", "render"] {
            let o = run(cmd, args);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "lpv {cmd} {args:?}: {err}");
            assert!(err.contains("was retired") && err.contains(names), "lpv {cmd} {args:?}: {err}");
        }
    }
    let o = run("oracle", &["--cascade-push", "0.5"]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    // The sweep keeps its own --rotate-directions list; its crytek2009 transport is retired.
    let o = Command::new(env!("CARGO_BIN_EXE_lpv"))
        .arg("sweep")
        .arg(scene())
        .arg("--out")
        .arg(&out)
        .args(["--formulations", "gather,crytek2009"])
        .output()
        .unwrap();
    assert!(
        o.status.code() == Some(2) && String::from_utf8_lossy(&o.stderr).contains("decision 0009"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn grid_json_lists_each_cascades_directions() {
    let base = ["--grid", "8", "--cascades", "2", "--rsm", "64", "--directions", "16", "--device", "cpu"];
    let dirs = |json: &serde_json::Value| -> Vec<u64> {
        json["cascades"].as_array().unwrap().iter().map(|c| c["directions"].as_u64().unwrap()).collect()
    };
    // --directions for the inner cascade, 4× for the outermost (it feeds the merged far field).
    let (data, json) = grid("cdirs-auto", &base, &[]);
    assert_eq!(dirs(&json), [16, 64]);
    assert!(data.iter().any(|&v| v > 0.0), "the frame must hold light");
}
