//! The tools that evaluate the pipeline, apart from it: nothing in the pipeline imports
//! this module.
//!
//! - [`reference`](mod@reference): the seeded path tracer of the compared quantity (one-bounce indirect
//!   radiance seen by the camera, W/m²/sr) on its own [`bvh`];
//! - [`render`]: shading the camera's view from a grid (`lpv render`), [`image`]: RGB f32
//!   images (EXR and PNG preview);
//! - [`oracle`]: the exact 2-band projection of the incident one-bounce radiance at every
//!   cell centre (`lpv oracle`), the grid a perfect transport would hold;
//! - [`compare`]: image metrics (relative L2, energy ratio, percentiles), [`grid_compare`]:
//!   grid-space metrics against the oracle (`lpv compare-grids`);
//! - [`sweep`]: speed against accuracy over configurations, the Pareto front and presets;
//! - [`stability`]: energy gain, leaking, flicker and determinism (`lpv stability`);
//! - [`report`]: the documentation's figures from what `scripts/report.sh` measured;
//! - [`bench`](mod@bench): per-stage timings against this machine's measured peaks (`lpv bench`).

pub mod bench;
pub mod bvh;
pub mod compare;
pub mod grid_compare;
pub mod image;
pub mod oracle;
pub mod reference;
pub mod render;
pub mod report;
pub mod stability;
pub mod sweep;
