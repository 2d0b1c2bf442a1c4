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

/// One frame on the CPU twin, stage by stage like `ClPipeline::frame` (cascades `specs`,
/// finest first; the atomic injection's twin with `atomic`), with wall-clock milliseconds
/// per stage.
pub(crate) fn frame(tris: &[Triangle], views: &[View], res: usize, specs: &[GridSpec], p: &PropagateParams, atomic: bool) -> crate::Result<FrameOutput> {
    let mut timings = Vec::new();
    let mut lap = Instant::now();
    let mut stage = |name: &str| {
        timings.push((name.to_string(), lap.elapsed().as_secs_f64() * 1e3));
        lap = Instant::now();
    };
    let texels = rsm::render(tris, views, res);
    stage("rsm");
    let inj: Vec<_> = specs
        .iter()
        .map(|spec| {
            let voff = crate::inject::vpl_offset(p.formulation);
            if atomic {
                inject::inject_atomic(&texels, spec, &Padded::new(spec), voff)
            } else {
                inject::inject(&texels, spec, &Padded::new(spec), voff)
            }
        })
        .collect();
    let scene_occ: Vec<Vec<f32>> =
        if p.formulation == crate::Formulation::Gather && p.gather.scene_occluders { specs.iter().map(|s| crate::voxel::occluders(tris, s)).collect() } else { Vec::new() };
    stage("inject");
    if p.formulation == crate::Formulation::Gather {
        let inputs: Vec<_> = inj.iter().enumerate().map(|(k, i)| (i.cur.as_slice(), i.occ.as_slice(), scene_occ.get(k).map(Vec::as_slice))).collect();
        let (out, band2) = gather::gather(specs, &inputs, &p.gather)?.into_iter().unzip();
        // The transport stage keeps grid.json's `propagate` timing key.
        stage("propagate");
        let (counts, stats) = inj.into_iter().map(|i| (i.counts, i.stats)).unzip();
        return Ok(FrameOutput { out, band2, counts, stats, timings });
    }
    let ([spec], [inj]) = (specs, inj.as_slice()) else {
        return Err(crate::Error::Config(format!("{} cascades with a propagating formulation", specs.len())));
    };
    let prop = propagate::run(spec, inj, p);
    stage("propagate");
    Ok(FrameOutput { out: vec![prop.out], band2: vec![Vec::new()], counts: vec![inj.counts.clone()], stats: vec![prop.stats], timings })
}
