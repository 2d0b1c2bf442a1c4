//! Bad input through the `lpv` binary: a machine without an OpenCL platform. The library's
//! bad-input cases: tests/bad_input.rs at the workspace root.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::process::Command;

#[test]
fn without_an_opencl_platform_auto_falls_back_and_opencl_is_a_clear_error() {
    let scene = common::repo().join("scenes/cornell_spot.json");
    let out = common::Scratch::new("noocl");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_lpv"))
            .env("OCL_ICD_VENDORS", "/nonexistent")
            .env_remove("OPENCL_VENDOR_PATH")
            .arg("grid")
            .arg(&scene)
            .arg("--out")
            .arg(&out)
            .args(["--grid", "8", "--rsm", "32"])
            .args(extra)
            .output()
            .unwrap()
    };
    // How fast the fallback is (ocl's own platform listing retries for 10 s; lpv asks
    // clGetPlatformIDs itself) is a time, not a correctness property: not asserted here.
    let auto = run(&[]);
    let err = String::from_utf8_lossy(&auto.stderr);
    assert!(auto.status.success(), "{err}");
    assert!(err.contains("warning: no OpenCL device") && err.contains("CPU twin"), "{err}");
    assert!(String::from_utf8_lossy(&auto.stdout).contains("device: CPU twin"));
    let cl = run(&["--device", "opencl"]);
    let err = String::from_utf8_lossy(&cl.stderr);
    assert_eq!(cl.status.code(), Some(1), "{err}");
    assert!(err.starts_with("error: no OpenCL device found"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(run(&["--device", "cpu"]).status.success());
}
