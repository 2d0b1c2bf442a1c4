//! The CPU twin: every kernel mirrored function for function with rayon. Backs the tests
//! (CPU vs OpenCL per stage), `--device cpu`, and the fallback when no OpenCL device exists.

pub mod bounce;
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
            let (mut out, mut band2): (Vec<_>, Vec<_>) =
                gather::gather_frame(specs, &inputs, g, state)?.into_iter().unzip();
            stage("gather");
            let mut bounces = crate::bounce::BounceStats::default();
            if g.bounces.more_than_one() {
                let ([spec], [(_, occ, Some(sop))]) = (specs, inputs.as_slice()) else {
                    return Err(crate::Error::Config(format!("bounces with {} cascades", specs.len())));
                };
                let first = inj[0].counts.totals().3;
                bounces = bounce_frame(spec, (tris, views), (occ, *sop), first, g, (&mut out[0], &mut band2[0]))?;
                stage("bounce");
            }
            let (counts, stats) = inj.into_iter().map(|i| (i.counts, i.stats)).unzip();
            Ok(FrameOutput { out, band2, counts, stats, timings, bounces })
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
                bounces: Default::default(),
            })
        }
    }
}

/// The bounces after the first ([`crate::bounce`]) of a one-grid gather frame `g` on grid
/// `spec` (scene `tris` lit by `views`, `first_flux` W injected) with occluders `occ`
/// and scene occluders `sop`, added into its grid `total`
/// (and band 2): the twin of `ClPipeline`'s bounce loop, step for step.
fn bounce_frame(
    spec: &GridSpec,
    (tris, views): (&[Triangle], &[View]),
    (occ, sop): (&[f32], &[f32]),
    first_flux: [f64; 3],
    g: &crate::gather::GatherParams,
    (total, total2): (&mut Vec<f32>, &mut Vec<f32>),
) -> crate::Result<crate::bounce::BounceStats> {
    let surf = crate::bounce::surfels(tris, sop, views, spec, crate::Transport::Gather.default_offset_cells());
    let pad = Padded::new(spec);
    let (gathers, tail) = crate::bounce::plan(g.bounces);
    let bg = crate::bounce::gather_params(g);
    let mut st = surf.stats();
    let mut last: Option<(Vec<f32>, Vec<f32>)> = None;
    let mut emitted = first_flux;
    for i in 0..gathers {
        let phi = match &last {
            None => bounce::read(total, total2, &surf),
            Some((l, l2)) => bounce::read(l, l2, &surf),
        };
        let (scale, flux) = crate::bounce::received_cap(&phi, &surf, emitted);
        st.flux.push(flux);
        emitted = flux;
        let light = bounce::emit(&phi, scale, &surf, &pad);
        let (l, l2) = gather::gather(std::slice::from_ref(spec), &[(light.as_slice(), occ, Some(sop))], &bg)?.remove(0);
        st.gathered += 1;
        if !(tail && i + 1 == gathers) {
            bounce::add(total, &l, 4, [1.0; 3]);
            bounce::add(total2, &l2, 5, [1.0; 3]);
        }
        last = Some((l, l2));
    }
    if let (true, Some((l, l2))) = (tail, &last) {
        let (_, next) = crate::bounce::received_cap(&bounce::read(l, l2, &surf), &surf, emitted);
        let scale = crate::bounce::tail_factor(*st.flux.last().expect("one bounce gathered"), next);
        st.flux.push(next);
        bounce::add(total, l, 4, scale);
        bounce::add(total2, l2, 5, scale);
        st.tail = Some(scale);
    }
    Ok(st)
}
