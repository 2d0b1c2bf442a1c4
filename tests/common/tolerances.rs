//! Every CPU-vs-OpenCL tolerance, in one place, with the reason for each.
//!
//! The kernels compile with `#pragma OPENCL FP_CONTRACT OFF` and
//! `-cl-fp32-correctly-rounded-divide-sqrt`, and the twin uses the same operation order,
//! so +, −, ×, /, sqrt, floor and round agree bit for bit. What remains:

/// RSM positions, normals and areas are +−×/√ only: bit-exact. Flux uses `atan` (texel
/// solid angle), whose OpenCL implementation may differ from Rust's libm by a few ulp;
/// 4 ulp is the budget the issue allows. Coverage (which triangle wins a texel) uses
/// integer edge functions and must match exactly.
pub const RSM_ULPS: u32 = 4;

/// Injection: same private grids, same texel ranges, same order, same operations
/// (Kahan sums included): bit-exact.
pub const INJECT_ULPS: u32 = 0;

/// Propagation: the same per-lane operations, and on PoCL 3.1 the result is in fact
/// bit-identical (the test prints the worst ratio to this tolerance). The tolerance is
/// the one the issue fixes, |cl − cpu| ≤ abs + rel·|cpu|, for devices that flush
/// denormals to zero or evaluate `fmax`/`clamp` on signed zeros differently, where
/// single-ulp differences compound over 64 steps.
pub const PROPAGATE_ABS: f32 = 1e-5;
/// See [`PROPAGATE_ABS`].
pub const PROPAGATE_REL: f32 = 1e-4;

/// Distance in ulps between two finite f32 (same sign assumed near each other).
pub fn ulps(a: f32, b: f32) -> u32 {
    if a == b {
        return 0;
    }
    let key = |x: f32| {
        let i = x.to_bits() as i32;
        if i < 0 {
            i32::MIN.wrapping_sub(i)
        } else {
            i
        }
    };
    (key(a) as i64 - key(b) as i64).unsigned_abs().min(u32::MAX as u64) as u32
}

/// Gather: the same records, direction table, march and operation order in the kernel
/// and the twin (+ − × / √ only): bit-exact.
pub const GATHER_ULPS: u32 = 0;

/// Atomic injection against its twin: the same contributions as int64 fixed point at the
/// same scales, integer sums (associative), the same conversions to float: bit-exact.
pub const INJECT_ATOMIC_ULPS: u32 = 0;

/// Atomic against privatised injection (different sums of the same contributions): the
/// privatised float sums round each addition (relative ≤ 2⁻²⁴ of the running sum; a
/// geometry-volume cell of the test scenes sums thousands of surfels, so their error
/// reaches ~10⁻⁵ of the largest value: measured 4.1·10⁻⁶ on the Cornell box at 20³), the
/// fixed point rounds each contribution to its scale (≤ n/2⁶³ of the largest, negligible)
/// and the float result once. Bound per value: |atomic − privatised| ≤ 2⁻¹⁴·max|value|
/// over the quantity.
pub const INJECT_ATOMIC_REL_OF_MAX: f32 = 1.0 / (1u32 << 14) as f32;
