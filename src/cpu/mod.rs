//! The CPU twin: every kernel mirrored function for function with rayon. Backs the tests
//! (CPU vs OpenCL per stage), `--device cpu`, and the fallback when no OpenCL device exists.

pub mod gather;
pub mod inject;
pub mod probes;
pub mod propagate;
pub mod rsm;

use crate::frame::FrameOutput;
use crate::frame::TransportParams;
use crate::grid::GridSpec;
use crate::propagate::Padded;
use crate::rsm::View;
use crate::scene::Triangle;
use std::time::Instant;

/// One frame on the CPU twin, stage by stage like [`crate::ClPipeline::frame`] (cascades
/// `specs`, finest first; the atomic injection's twin with `atomic`; `state`: the probe
/// hierarchy's between frames, [`gather::gather_frame`]), with wall-clock milliseconds per
/// stage.
#[allow(clippy::too_many_arguments)]
pub fn frame(
    tris: &[Triangle],
    views: &[View],
    res: usize,
    specs: &[GridSpec],
    p: &TransportParams,
    atomic: bool,
    state: &mut Option<gather::ProbeFrames>,
) -> crate::Result<FrameOutput> {
    let mut timings = Vec::new();
    let mut lap = Instant::now();
    let mut stage = |name: &str| {
        timings.push((name.to_string(), lap.elapsed().as_secs_f64() * 1e3));
        lap = Instant::now();
    };
    let texels = rsm::render(tris, views, res);
    stage("rsm");
    let voff = p.vpl_offset();
    let inj: Vec<_> = specs
        .iter()
        .map(|spec| {
            if atomic {
                inject::inject_atomic(&texels, spec, &Padded::new(spec), voff)
            } else {
                inject::inject(&texels, spec, &Padded::new(spec), voff)
            }
        })
        .collect();
    match p {
        TransportParams::Gather(g) => {
            let scene_occ: Vec<Vec<f32>> = specs.iter().map(|s| crate::voxel::occluders(tris, s)).collect();
            stage("inject");
            let inputs: Vec<_> = inj
                .iter()
                .zip(&scene_occ)
                .map(|(i, o)| (i.cur.as_slice(), i.occ.as_slice(), Some(o.as_slice())))
                .collect();
            let (out, band2) = gather::gather_frame(specs, &inputs, g, state)?.into_iter().unzip();
            stage("gather");
            let (counts, stats) = inj.into_iter().map(|i| (i.counts, i.stats)).unzip();
            Ok(FrameOutput { out, band2, counts, stats, timings })
        }
        TransportParams::Propagate(pp) => {
            stage("inject");
            let ([spec], [inj]) = (specs, inj.as_slice()) else {
                return Err(crate::Error::Config(format!("{} cascades with propagation", specs.len())));
            };
            let prop = propagate::run(spec, inj, pp);
            // The twin's finalize is inside its propagation (OpenCL times it apart).
            stage("propagate");
            Ok(FrameOutput {
                out: vec![prop.out],
                band2: vec![Vec::new()],
                counts: vec![inj.counts.clone()],
                stats: vec![prop.stats],
                timings,
            })
        }
    }
}
