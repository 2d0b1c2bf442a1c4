//! The CPU twin: every kernel mirrored function for function with rayon. Backs the tests
//! (CPU vs OpenCL per stage), `--device cpu`, and the fallback when no OpenCL device exists.

pub mod inject;
pub mod propagate;
pub mod rsm;
