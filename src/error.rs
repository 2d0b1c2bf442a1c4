//! The crate's one error type.

use std::path::PathBuf;

/// Every failure the library reports. Messages name what went wrong and where
/// (file and line, triangle or light index, the limit that was exceeded).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A text file (OBJ, MTL) has a malformed or invalid line.
    #[error("{path}:{line}: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The OBJ loader (`tobj`) rejected a file.
    #[error("{path}: OBJ load failed: {msg}")]
    Obj {
        /// The file.
        path: PathBuf,
        /// tobj's message.
        msg: String,
    },
    /// The scene JSON is malformed or has invalid values.
    #[error("{path}: invalid scene JSON: {msg}")]
    SceneJson {
        /// The file.
        path: PathBuf,
        /// What is wrong (serde's message carries line and column).
        msg: String,
    },
    /// A triangle given programmatically is invalid (non-finite vertex or albedo).
    #[error("triangle {index}: {msg}")]
    InvalidTriangle {
        /// 0-based triangle index in the input.
        index: usize,
        /// What is wrong.
        msg: String,
    },
    /// A light is invalid (bad cutoff, negative or non-finite intensity, zero direction).
    #[error("light {index}: {msg}")]
    InvalidLight {
        /// 0-based light index.
        index: usize,
        /// What is wrong.
        msg: String,
    },
    /// The scene has no usable triangles.
    #[error("empty scene: {0}")]
    EmptyScene(String),
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A frame would overflow f32: the lights' flux bound, or a computed value, is too large.
    #[error("f32 overflow: {0}")]
    Overflow(String),
    /// A frame needs more memory than the device (or, for the CPU twin, the host) has.
    #[error("out of memory: {0}")]
    OutOfMemory(String),
    /// No OpenCL platform or device was found.
    #[error("no OpenCL device found: {0}")]
    NoDevice(String),
    /// An OpenCL kernel program failed to build; carries the build log.
    #[error("OpenCL build of kernels/{kernel}.cl failed:\n{log}")]
    KernelBuild {
        /// The kernel file stem.
        kernel: String,
        /// The compiler's log (or the error text).
        log: String,
    },
    /// An OpenCL call failed (out of device memory, invalid operation, ...).
    #[error("OpenCL error during {during}: {msg}")]
    OpenCl {
        /// What the library was doing.
        during: String,
        /// The OpenCL error text.
        msg: String,
    },
    /// A `grid.json` (or another metadata file) could not be parsed or lacks a key.
    #[error("{path}: {msg}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What is wrong (serde's message carries line and column).
        msg: String,
    },
    /// An EXR file could not be written or read.
    #[error("{path}: EXR: {msg}")]
    Exr {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
}

/// Result alias with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Wraps an `ocl` error with a description of the operation.
    pub(crate) fn cl(during: impl Into<String>, e: impl std::fmt::Display) -> Self {
        Error::OpenCl { during: during.into(), msg: e.to_string() }
    }
}
