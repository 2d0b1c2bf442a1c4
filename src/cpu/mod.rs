//! The CPU twin: every kernel mirrored function for function with rayon. Backs the tests
//! (CPU vs OpenCL per stage), `--device cpu`, and the fallback when no OpenCL device exists.

pub mod gather;
pub mod inject;
pub mod propagate;
pub mod rsm;

use crate::frame::FrameOutput;
use crate::grid::GridSpec;
use crate::propagate::{Padded, PropagateParams};
use crate::rsm::View;
use crate::scene::Triangle;
use std::time::Instant;

/// One frame on the CPU twin, stage by stage like `ClPipeline::frame`, with wall-clock
/// milliseconds per stage.
pub(crate) fn frame(tris: &[Triangle], views: &[View], res: usize, spec: &GridSpec, p: &PropagateParams) -> FrameOutput {
    let mut timings = Vec::new();
    let mut lap = Instant::now();
    let mut stage = |name: &str| {
        timings.push((name.to_string(), lap.elapsed().as_secs_f64() * 1e3));
        lap = Instant::now();
    };
    let texels = rsm::render(tris, views, res);
    stage("rsm");
    let inj = inject::inject(&texels, spec, &Padded::new(spec));
    stage("inject");
    if p.formulation == crate::Formulation::Gather {
        let out = gather::gather(spec, &inj.cur, &inj.occ, &p.gather);
        // The transport stage keeps grid.json's `propagate` timing key.
        stage("propagate");
        return FrameOutput { out, counts: inj.counts, stats: inj.stats, timings };
    }
    let prop = propagate::run(spec, &inj, p);
    stage("propagate");
    FrameOutput { out: prop.out, counts: inj.counts, stats: prop.stats, timings }
}
