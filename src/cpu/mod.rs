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

/// What the twin keeps between frames (the kernels keep the same in their buffers): the
/// probe hierarchy's state of the animated mode ([`gather::gather_frame`]) and its
/// bounces' feedback ([`crate::bounce::Feedback`]).
#[derive(Clone, Debug, Default)]
pub struct FrameState {
    /// The probe hierarchy's grid, settings and state.
    pub probes: Option<gather::ProbeFrames>,
    /// The animated mode's bounces: the read of the last frame's grid and the feedback
    /// gather's state ([`crate::bounce::feedback_params`]).
    pub feedback: (Option<crate::bounce::Feedback>, Option<gather::ProbeFrames>),
}

/// One frame on the CPU twin, stage by stage like [`crate::ClPipeline::frame`] (cascades
/// `specs`, finest first; the atomic injection's twin with `atomic`; `state`: what frames
/// keep, [`FrameState`]), with wall-clock milliseconds per stage.
#[allow(clippy::too_many_arguments)]
pub fn frame(
    tris: &[Triangle],
    views: &[View],
    res: usize,
    specs: &[GridSpec],
    p: &TransportParams,
    atomic: bool,
    state: &mut FrameState,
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
            let sides: Vec<crate::Sides> =
                specs.iter().zip(&scene_occ).map(|(s, o)| p.sides(specs.len(), s, o)).collect();
            let surf = match specs {
                [spec] if g.bounces.more_than_one() => {
                    let (offsets, merge) = (p.surfel_offsets(), crate::bounce::surfel_merge(g, spec));
                    Some(crate::bounce::surfels(tris, &scene_occ[0], views, spec, offsets, &sides[0], merge))
                }
                _ => None,
            };
            // The animated mode's feedback holds while the gather's sequence goes on.
            let goes_on =
                matches!((&state.probes, specs), (Some((s, p, st)), [spec]) if s == spec && p == g && st.frame > 0);
            stage("inject");
            let inputs: Vec<_> = inj
                .iter()
                .zip(&scene_occ)
                .map(|(i, o)| (i.cur.as_slice(), i.occ.as_slice(), Some(o.as_slice())))
                .collect();
            let (mut out, mut band2): (Vec<_>, Vec<_>) =
                gather::gather_frame(specs, &inputs, g, &mut state.probes)?.into_iter().unzip();
            stage("gather");
            let mut bounces = crate::bounce::BounceStats::default();
            if let Some(surf) = &surf {
                let ([spec], [(_, occ, Some(sop))]) = (specs, inputs.as_slice()) else {
                    return Err(crate::Error::Config(format!("bounces with {} cascades", specs.len())));
                };
                let first = inj[0].counts.totals().3;
                let total = (&mut out[0], &mut band2[0]);
                bounces = if crate::bounce::accumulates(g) {
                    let fp = crate::bounce::feedback_params(g, spec);
                    let f = crate::bounce::feedback_grid(tris, surf, (spec, &sides[0]), &fp, p.surfel_offsets().1);
                    accumulate_bounces(spec, (surf, &f), first, g, goes_on, &mut state.feedback, total)?
                } else {
                    bounce_frame(spec, (surf, None), (occ, *sop), first, g, total)?
                };
                stage("bounce");
            }
            let (counts, stats) = inj.into_iter().map(|i| (i.counts, i.stats)).unzip();
            Ok(FrameOutput { out, band2, sides, counts, stats, timings, bounces })
        }
        TransportParams::Propagate(pp) => {
            stage("inject");
            let ([spec], [inj]) = (specs, inj.as_slice()) else {
                return Err(crate::Error::Config(format!("{} cascades with propagation", specs.len())));
            };
            let prop = propagate::run(spec, inj, pp);
            // The twin's finalize is inside its propagation (OpenCL times it apart).
            stage("propagate");
            let mut out = prop.out;
            let mut bounces = crate::bounce::BounceStats::default();
            if pp.bounces.more_than_one() {
                let occ = crate::voxel::occluders(tris, spec);
                let surf =
                    crate::bounce::surfels(tris, &occ, views, spec, p.surfel_offsets(), &crate::Sides::default(), 1);
                bounces = propagated_bounces(spec, &surf, &inj.gv, inj.counts.totals().3, pp, &mut out)?;
                stage("bounce");
            }
            Ok(FrameOutput {
                out: vec![out],
                band2: vec![Vec::new()],
                sides: vec![crate::Sides::default()],
                counts: vec![inj.counts.clone()],
                stats: vec![prop.stats],
                timings,
                bounces,
            })
        }
    }
}

/// The bounces after the first ([`crate::bounce`]) of a one-grid gather frame `g` on grid
/// `spec` (re-emitted from surfels `surf`, `first_flux` W injected) with occluders `occ`
/// and scene occluders `sop`, added into its grid `total`
/// (and band 2): the twin of `ClPipeline`'s bounce loop, step for step; with a feedback
/// grid the animated mode's seed on it ([`crate::bounce::series`]). The animated mode's
/// feedback ([`crate::bounce::Feedback`]) is [`accumulate_bounces`]'.
fn bounce_frame(
    spec: &GridSpec,
    (surf, seed): (&crate::bounce::Surfels, Option<&crate::bounce::FeedbackGrid>),
    (occ, sop): (&[f32], &[f32]),
    first_flux: [f64; 3],
    g: &crate::gather::GatherParams,
    total: (&mut Vec<f32>, &mut Vec<f32>),
) -> crate::Result<crate::bounce::BounceStats> {
    let (bg, gathers, tail) = crate::bounce::series(g, seed.is_some(), spec);
    let pad = Padded::new(spec);
    let mut transport = |phi: &[f32], scale: [f32; 3]| -> crate::Result<(Vec<f32>, Vec<f32>)> {
        match seed {
            Some(f) => Ok((feedback_gather(surf, f, (phi, scale), &bg, None, None)?, Vec::new())),
            None => {
                let light = bounce::emit(phi, scale, surf, &pad);
                Ok(gather::gather(std::slice::from_ref(spec), &[(&light, occ, Some(sop))], &bg)?.remove(0))
            }
        }
    };
    bounce_series(surf, first_flux, (gathers, tail), &mut transport, total)
}

/// The twin of `ClPipeline::feedback_gather`: fluxes `phi` × `scale` re-emitted into the
/// feedback grid `f` and gathered there with `fp` (the animated
/// mode's probe state `state`, or a complete gather), then read at every row of the frame's
/// grid: added into `acc` where given (returned), else a new grid.
fn feedback_gather(
    surf: &crate::bounce::Surfels,
    f: &crate::bounce::FeedbackGrid,
    (phi, scale): (&[f32], [f32; 3]),
    fp: &crate::gather::GatherParams,
    state: Option<&mut Option<gather::ProbeFrames>>,
    acc: Option<Vec<f32>>,
) -> crate::Result<Vec<f32>> {
    let light = bounce::emit_feedback(phi, scale, surf, f);
    let input = [(light.as_slice(), f.occ.as_slice(), Some(f.sop.as_slice()))];
    let fs = std::slice::from_ref(&f.spec);
    let (l, _) = match state {
        Some(st) => gather::gather_frame(fs, &input, fp, st)?.remove(0),
        None => gather::gather(fs, &input, fp)?.remove(0),
    };
    let adding = acc.is_some();
    let mut out = acc.unwrap_or_else(|| vec![0f32; f.rows.len() / 8 * 12]);
    bounce::upsample(&l, f, &mut out, adding);
    Ok(out)
}

/// The bounces of an animated frame `g` on grid `spec` (surfels `surf` and their feedback
/// grid `f`, `first_flux` W injected) after its gather into `total`: `feedback`, the
/// last frame's read (while the sequence `goes_on` and the surfels are these), else the
/// read of the seed's bounces on `total` ([`crate::bounce::series`]), re-emitted and
/// gathered by the animated feedback gather on `f` (its state in `feedback.1`), added;
/// then the read of the sum is kept.
/// The twin of `ClPipeline::accumulate_bounces`.
fn accumulate_bounces(
    spec: &GridSpec,
    (surf, f): (&crate::bounce::Surfels, &crate::bounce::FeedbackGrid),
    first_flux: [f64; 3],
    g: &crate::gather::GatherParams,
    goes_on: bool,
    feedback: &mut (Option<crate::bounce::Feedback>, Option<gather::ProbeFrames>),
    (total, total2): (&mut Vec<f32>, &mut Vec<f32>),
) -> crate::Result<crate::bounce::BounceStats> {
    let fb = feedback.0.take().filter(|x| goes_on && x.table == surf.table);
    let (phi, emitted, seed) = match &fb {
        Some(x) => (x.phi.clone(), x.emitted, None),
        None => {
            let (mut t, mut t2) = (total.clone(), total2.clone());
            let st = bounce_frame(spec, (surf, Some(f)), (&[], &[]), first_flux, g, (&mut t, &mut t2))?;
            (bounce::read(&t, &t2, surf), crate::bounce::emitted_by(first_flux, &st), Some(st))
        }
    };
    let (scale, flux) = crate::bounce::received_cap(&phi, surf, emitted);
    let fp = crate::bounce::feedback_params(g, spec);
    *total = feedback_gather(surf, f, (&phi, scale), &fp, Some(&mut feedback.1), Some(std::mem::take(total)))?;
    let phi = bounce::read(total, total2, surf);
    let emitted = std::array::from_fn(|ch| first_flux[ch] + flux[ch]);
    feedback.0 = Some(crate::bounce::Feedback { table: surf.table.clone(), phi, emitted });
    let mut st = seed.unwrap_or_else(|| crate::bounce::fed_stats(surf, flux));
    st.feedback_outside = f.outside;
    Ok(st)
}

/// The bounces after the first of a propagated frame `pp` on grid `spec` (re-emitted from
/// surfels `surf`, `first_flux` W injected, geometry volume `gv`), added into its grid
/// `total`: the twin of `ClPipeline`'s bounce loop with each bounce propagated.
fn propagated_bounces(
    spec: &GridSpec,
    surf: &crate::bounce::Surfels,
    gv: &[f32],
    first_flux: [f64; 3],
    pp: &crate::propagate::PropagateParams,
    total: &mut Vec<f32>,
) -> crate::Result<crate::bounce::BounceStats> {
    let pad = Padded::new(spec);
    let pc = pad.pc;
    let mut transport = |phi: &[f32], scale: [f32; 3]| -> crate::Result<(Vec<f32>, Vec<f32>)> {
        let light = bounce::emit(phi, scale, surf, &pad);
        let mut cur = light.to_vec();
        cur.resize(15 * pc, 0.0);
        let counts = Default::default();
        let inj =
            inject::Injected { cur, acc: light.to_vec(), gv: gv.to_vec(), occ: Vec::new(), stats: Vec::new(), counts };
        Ok((propagate::run(spec, &inj, pp).out, Vec::new()))
    };
    bounce_series(surf, first_flux, crate::bounce::plan(pp.bounces), &mut transport, (total, &mut Vec::new()))
}

/// One bounce's transport in the twin: the surfels' fluxes and their cap's scale,
/// re-emitted, to a grid and band 2.
type BounceTransport<'a> = dyn FnMut(&[f32], [f32; 3]) -> crate::Result<(Vec<f32>, Vec<f32>)> + 'a;

/// The bounce series of [`bounce_frame`] and [`propagated_bounces`], each bounce's fluxes
/// taken to a grid (and band 2) by `transport`.
fn bounce_series(
    surf: &crate::bounce::Surfels,
    first_flux: [f64; 3],
    (gathers, tail): (u32, bool),
    transport: &mut BounceTransport,
    (total, total2): (&mut Vec<f32>, &mut Vec<f32>),
) -> crate::Result<crate::bounce::BounceStats> {
    let mut st = surf.stats();
    let mut last: Option<(Vec<f32>, Vec<f32>)> = None;
    let mut emitted = first_flux;
    for i in 0..gathers {
        let phi = match &last {
            None => bounce::read(total, total2, surf),
            Some((l, l2)) => bounce::read(l, l2, surf),
        };
        let (scale, flux) = crate::bounce::received_cap(&phi, surf, emitted);
        st.flux.push(flux);
        emitted = flux;
        let (l, l2) = transport(&phi, scale)?;
        st.gathered += 1;
        if !(tail && i + 1 == gathers) {
            bounce::add_grid(total, total2, (&l, &l2), [1.0; 3]);
        }
        last = Some((l, l2));
    }
    if let (true, Some((l, l2))) = (tail, &last) {
        let (_, next) = crate::bounce::received_cap(&bounce::read(l, l2, surf), surf, emitted);
        let scale = crate::bounce::tail_factor(*st.flux.last().expect("one bounce gathered"), next);
        st.flux.push(next);
        bounce::add_grid(total, total2, (l, l2), scale);
        st.tail = Some(scale);
    }
    Ok(st)
}
