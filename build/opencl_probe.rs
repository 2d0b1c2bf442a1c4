// The build scripts' OpenCL probe, shared by every package of the workspace (each
// `build.rs` includes this file): whether the ICD loader finds an OpenCL platform on the
// machine that builds the tests. Without one, the build sets `cfg(lpv_no_opencl)` and the
// tests that need a device are declared ignored (`#[cfg_attr(lpv_no_opencl, ignore)]`), so
// the test summary reports them as ignored instead of counting them as passed; `.ci/run`
// refuses to run at all without a device.

use std::ffi::{c_char, c_int, c_void, CString};

extern "C" {
    fn dlopen(filename: *const c_char, flag: c_int) -> *mut c_void;
    fn dlsym(handle: *mut c_void, symbol: *const c_char) -> *mut c_void;
}

/// The number of OpenCL platforms the ICD loader reports, or why there is none.
fn opencl_platforms() -> Result<u32, String> {
    const RTLD_NOW: c_int = 2;
    let mut handle = std::ptr::null_mut();
    for name in ["libOpenCL.so.1", "libOpenCL.so"] {
        let n = CString::new(name).expect("no NUL");
        // SAFETY: dlopen of a library name; a null result is handled.
        handle = unsafe { dlopen(n.as_ptr(), RTLD_NOW) };
        if !handle.is_null() {
            break;
        }
    }
    if handle.is_null() {
        return Err("no OpenCL ICD loader (libOpenCL.so.1)".into());
    }
    let sym = CString::new("clGetPlatformIDs").expect("no NUL");
    // SAFETY: dlsym on the handle just opened; a null result is handled.
    let f = unsafe { dlsym(handle, sym.as_ptr()) };
    if f.is_null() {
        return Err("the ICD loader has no clGetPlatformIDs".into());
    }
    type GetPlatformIds = unsafe extern "C" fn(u32, *mut c_void, *mut u32) -> i32;
    // SAFETY: clGetPlatformIDs has this C signature (cl_uint, cl_platform_id*, cl_uint*).
    let get: GetPlatformIds = unsafe { std::mem::transmute::<*mut c_void, GetPlatformIds>(f) };
    let mut n = 0u32;
    // SAFETY: the count-only call: no output array, one valid out-pointer.
    let err = unsafe { get(0, std::ptr::null_mut(), &mut n) };
    match (err, n) {
        (0, n) if n > 0 => Ok(n),
        (0, _) | (-1001, _) => Err("the OpenCL ICD loader found no platform".into()),
        (e, _) => Err(format!("clGetPlatformIDs failed with {e}")),
    }
}

/// Declares `cfg(lpv_no_opencl)` and sets it when this machine has no OpenCL platform.
fn probe_opencl() {
    println!("cargo::rustc-check-cfg=cfg(lpv_no_opencl)");
    println!("cargo::rerun-if-changed=/etc/OpenCL/vendors");
    println!("cargo::rerun-if-env-changed=OCL_ICD_VENDORS");
    println!("cargo::rerun-if-env-changed=OPENCL_VENDOR_PATH");
    if let Err(why) = opencl_platforms() {
        println!(
            "cargo::warning={why}: the tests that need an OpenCL device are ignored \
             (scripts/setup.sh installs PoCL)"
        );
        println!("cargo::rustc-cfg=lpv_no_opencl");
    }
}
