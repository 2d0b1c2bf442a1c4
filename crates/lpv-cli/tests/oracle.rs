//! `lpv oracle` through the binary.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn scene_path() -> PathBuf {
    common::repo().join("scenes/cornell_spot.json")
}

fn run(args: &[&std::ffi::OsStr], env: &[(&str, &str)]) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lpv"));
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd.output().expect("lpv runs");
    assert!(o.status.success(), "lpv {args:?} failed:\n{}", String::from_utf8_lossy(&o.stderr));
}

fn json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("grid.json")).unwrap()).unwrap()
}

#[test]
fn the_oracle_cli_is_bit_identical_across_thread_counts_at_lpv_grid_placement() {
    let (one, two, lpv_grid) =
        (common::Scratch::new("oracle-1"), common::Scratch::new("oracle-2"), common::Scratch::new("oracle-g"));
    let s = scene_path();
    for (dir, threads) in [(&one, "1"), (&two, "2")] {
        let args = [
            "oracle".as_ref(),
            s.as_os_str(),
            "--out".as_ref(),
            dir.as_ref(),
            "--grid".as_ref(),
            "8".as_ref(),
            "--rays".as_ref(),
            "64".as_ref(),
        ];
        run(&args, &[("RAYON_NUM_THREADS", threads)]);
    }
    let dims = [8, 8, 8];
    let a = lpv::output::read_grid_exr(&one.join("grid.exr"), dims).unwrap();
    let b = lpv::output::read_grid_exr(&two.join("grid.exr"), dims).unwrap();
    assert!(a.iter().any(|&v| v > 0.0));
    assert_eq!(a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), b.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
    let j = json(&one);
    assert_eq!(j["source"], "oracle");
    assert_eq!(j["rays_per_cell"], 64);
    assert_eq!(j["seed"], lpv_eval::oracle::DEFAULT_SEED);
    assert!(j["seconds"].as_f64().unwrap() > 0.0);
    let noise = j["noise"]["relative_l2"].as_f64().unwrap();
    assert!(noise > 0.0 && noise < 1.0, "{noise}");
    assert!(j["noise"]["mean_se"].as_f64().unwrap() > 0.0);
    for k in ["units", "exr", "layout", "stats"] {
        assert!(!j[k].is_null(), "grid.json lacks {k}");
    }
    assert!(j.get("bounces").is_none(), "one bounce: the file of before");
    // More bounces: named in grid.json, brighter.
    let more = common::Scratch::new("oracle-b");
    let args = ["oracle", "--out", "--grid", "8", "--rays", "64", "--bounces", "2"].map(std::ffi::OsStr::new);
    run(&[args[0], s.as_os_str(), args[1], more.as_ref(), args[2], args[3], args[4], args[5], args[6], args[7]], &[]);
    assert_eq!(json(&more)["bounces"], 2);
    let m = lpv::output::read_grid_exr(&more.join("grid.exr"), dims).unwrap();
    let band0 = |v: &[f32]| v.chunks_exact(4).map(|c| c[0] as f64).sum::<f64>();
    assert!(band0(&m) > band0(&a), "a second bounce adds light");
    // The placement of `lpv grid --grid 8` exactly.
    let args = ["grid".as_ref(), s.as_os_str(), "--out".as_ref(), lpv_grid.as_ref()];
    let small = ["--grid", "8", "--rsm", "64", "--steps", "1", "--device", "cpu"].map(std::ffi::OsStr::new);
    run(&[&args[..], &small[..]].concat(), &[]);
    let g = json(&lpv_grid);
    for k in ["dims", "origin", "cell_size"] {
        assert_eq!(j[k], g[k], "{k}");
    }
}
