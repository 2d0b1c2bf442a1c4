//! The OpenCL pipeline: programs built once, buffers kept between frames, one in-order
//! queue with every kernel of a frame enqueued back to back and results read once.
//! Also runs single stages on given inputs (for tools and the CPU-vs-OpenCL tests).

use crate::bounce::ClBounce;
use crate::cl::{kernel_args, launch, Cl, StageEvents};
use crate::error::{Error, Result};
use crate::gather::ClGather;
use crate::gather::GatherParams;
use crate::grid::GridSpec;
use crate::inject::{ClInject, InjectBuffers, Injected, INJECT_GRIDS};
use crate::propagate::{ClPropagate, Padded, PropagateBuffers, PropagateParams, Propagated};
use crate::rsm::{triangle_table, ClRsm, RsmBuffers, RsmTexels, View, VIEW_FLOATS};
use crate::scene::Triangle;
use ocl::Buffer;

kernel_args! {
    /// `peak_triad` (kernels/peak.cl): `c = a + s·b` over float16 arrays.
    struct TriadArgs<'a> { a: &'a Buffer<f32>, b: &'a Buffer<f32>, c: &'a Buffer<f32>, s: f32 }
}
kernel_args! {
    /// `peak_fma`: chains of float16 FMAs.
    struct FmaArgs<'a> { out: &'a Buffer<f32>, a: f32, b: f32, iters: i32 }
}
kernel_args! {
    /// `peak_gather` and `peak_rows`: float16 gathers or vload16s from a small table.
    struct GatherPeakArgs<'a> { t: &'a Buffer<f32>, mask: u32, out: &'a Buffer<f32>, iters: i32 }
}

/// This device's ceilings ([`ClPipeline::peaks`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Peaks {
    /// GB/s of a float16 triad over 3 × 12 MiB.
    pub triad_gbs: f64,
    /// GFLOP/s of float16 FMA chains.
    pub fma_gflops: f64,
    /// G floats/s of float16 gathers from an L1-resident table.
    pub gather_gfloats: f64,
    /// G floats/s of unaligned vload16s from the same table.
    pub row_gfloats: f64,
}

/// One cascade's (or the single grid's) injection and transport buffers.
struct CascadeBuffers {
    inject: InjectBuffers,
    prop: PropagateBuffers,
    /// The scene triangles' occluders ([`crate::voxel::occluders`]), and the placement
    /// they were computed for with the host's copy (none yet, or stale after new
    /// triangles; the bounces' surfels read the copy).
    scene_occ: Buffer<f32>,
    scene_occ_for: Option<(GridSpec, Vec<f32>)>,
    /// The two-sided cells of the grid ([`TransportParams::sides`]; planes only) and their
    /// sites in the lanes' frame ([`crate::gather::side_sites`]), computed with
    /// `scene_occ_for`.
    sides: crate::Sides,
    sites: Vec<f32>,
    /// The gather's band-2 output (15 per row, [`crate::gather::side_rows`]) when the frame
    /// has 3 bands.
    band2: Option<Buffer<f32>>,
    /// The bounce stage's surfels and buffers ([`crate::bounce`]) when a frame has more
    /// than one bounce (rebuilt for new triangles or another placement).
    bounce: Option<crate::bounce::BounceBuffers>,
}

/// The gather's buffers (records, march and direction tables, merged far field) for one
/// set of cascade placements and gather parameters (the key: every parameter that sizes
/// or fills a table).
struct GatherRecords {
    /// The grids and settings the buffers are for (the animated mode's state lives in
    /// them: new buffers start its sequence again).
    key: (Vec<GridSpec>, GatherParams),
    bufs: crate::gather::GatherBuffers,
    /// The animated mode's bounces, kept from the last frame of this sequence
    /// ([`crate::bounce::Feedback`]; new buffers start without).
    feedback: Option<crate::bounce::Feedback>,
}

/// Buffers sized for one (scene, grids, settings) shape; rebuilt when the shape changes.
struct FrameBuffers {
    shape: (usize, usize, usize, Vec<[u32; 3]>, u32, bool, u32, bool),
    tris: Buffer<f32>,
    /// The triangles now in `tris`: a frame of the same scene skips the upload.
    uploaded: Vec<Triangle>,
    views: Buffer<f32>,
    rsm: RsmBuffers,
    /// Per cascade, finest first (one for a single grid).
    cascades: Vec<CascadeBuffers>,
    /// The gather's records, allocated by the first gathering frame and rebuilt when the
    /// cascades move.
    gather_rec: Option<GatherRecords>,
    /// The bounces' gather records when their parameters differ from the frame's
    /// ([`crate::bounce::gather_params`]).
    bounce_rec: Option<GatherRecords>,
    /// The animated mode's feedback gather records ([`crate::bounce::feedback_params`]).
    feedback_rec: Option<GatherRecords>,
}

/// What a frame's transport stage runs: the gather or the propagation, with its settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TransportParams {
    /// [`crate::Transport::Gather`].
    Gather(GatherParams),
    /// [`crate::Transport::Directional`] or [`crate::Transport::Corrected`].
    Propagate(PropagateParams),
}

impl TransportParams {
    /// The transport of a frame of `config` with `tuning` whose outermost grid is `outer`.
    pub fn from_config(config: &crate::Config, tuning: &crate::Tuning, outer: &GridSpec) -> TransportParams {
        match PropagateParams::from_config(config, tuning) {
            Some(p) => TransportParams::Propagate(p),
            None => TransportParams::Gather(GatherParams::from_config(config, tuning, outer).expect("the gather")),
        }
    }

    /// Propagation steps (0 for the gather): the stats hold `steps + 1` grids' partials.
    pub fn steps(&self) -> u32 {
        match self {
            TransportParams::Gather(_) => 0,
            TransportParams::Propagate(p) => p.steps,
        }
    }

    /// Where VPLs are injected along their normals, in cells ([`crate::inject::vpl_offset`]).
    pub fn vpl_offset(&self) -> f32 {
        crate::inject::vpl_offset(matches!(self, TransportParams::Gather(_)))
    }

    /// The gather's settings, `None` for propagation.
    pub fn gather(&self) -> Option<&GatherParams> {
        match self {
            TransportParams::Gather(g) => Some(g),
            TransportParams::Propagate(_) => None,
        }
    }

    /// The bounce surfels' read and emission offsets, in cells along their normals
    /// ([`crate::bounce::surfels`]): the transport's read and VPL offsets.
    pub fn surfel_offsets(&self) -> (f32, f32) {
        // The surfels read a grid with two-sided cells at the one-sided offset, not at
        // SIDED_READ_OFFSET_CELLS: nearer, a surfel reads more of its own cell's emission,
        // and the bounces gained energy (decision 0030).
        let t = match self {
            TransportParams::Gather(_) => crate::Transport::Gather,
            TransportParams::Propagate(_) => crate::Transport::Directional,
        };
        (t.default_offset_cells(), self.vpl_offset())
    }

    /// The two-sided cells ([`crate::Sides`], planes only) of grid `spec`, one of
    /// `cascades`, from its scene occluders `scene_occ`: a one-grid gather's where
    /// [`GatherParams::two_sided`], else none.
    pub fn sides(&self, cascades: usize, spec: &GridSpec, scene_occ: &[f32]) -> crate::Sides {
        match self {
            TransportParams::Gather(g) if g.two_sided() && cascades == 1 => crate::gather::side_planes(spec, scene_occ),
            _ => crate::Sides::default(),
        }
    }

    /// The light's bounces ([`crate::Config::bounces`]).
    pub fn bounces(&self) -> crate::Bounces {
        match self {
            TransportParams::Gather(g) => g.bounces,
            TransportParams::Propagate(p) => p.bounces,
        }
    }

    /// SH bands of the output.
    pub fn bands(&self) -> u32 {
        self.gather().map_or(2, |g| g.bands)
    }

    /// The transport stage's key in the frame timings ([`crate::Stats::timings_ms`]) and
    /// [`ClPipeline::run_stage`]'s per-kernel times: `gather` or `propagate` (propagation's
    /// last pass is timed as `finalize`).
    pub fn stage_name(&self) -> &'static str {
        match self {
            TransportParams::Gather(_) => "gather",
            TransportParams::Propagate(_) => "propagate",
        }
    }
}

/// A stage [`ClPipeline::run_stage`] re-runs on the buffers [`ClPipeline::prepare`] filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// RSM rasterization of every view.
    Rsm,
    /// VPL and geometry-volume injection.
    Inject,
    /// The gather (a frame prepared with [`TransportParams::Gather`]).
    Gather,
    /// All propagation steps and the finalize pass (a frame prepared with
    /// [`TransportParams::Propagate`]).
    Propagate,
    /// The whole frame.
    Frame,
}

/// What [`ClPipeline::prepare`] set up.
struct Prepared {
    /// The injected grid (15 planes) and accumulation (12 planes), restored before each
    /// propagation run so every run starts from the same light.
    injected: (Buffer<f32>, Buffer<f32>),
    tris: usize,
    views: Vec<View>,
    res: usize,
    spec: GridSpec,
    params: TransportParams,
}

/// Runs the pipeline's kernels on one OpenCL device.
pub struct ClPipeline {
    cl: Cl,
    rsm: ClRsm,
    inject: ClInject,
    prop: ClPropagate,
    gather: ClGather,
    bounce: ClBounce,
    bufs: Option<FrameBuffers>,
    /// Bin-list capacity learned from earlier frames (grown when a frame overflows it).
    bin_capacity: usize,
    prepared: Option<Prepared>,
    /// What the frame buffers hold a complete result of (set by [`ClPipeline::frame`],
    /// cleared whenever anything else writes them): what a frame with
    /// [`crate::Config::reuse`] may skip.
    held: Option<Held>,
    /// The injection scatters atomically ([`crate::Injection::Atomic`]).
    atomic: bool,
    /// The bounce statistics of the frame `held` describes (a reused frame repeats them).
    held_bounces: crate::bounce::BounceStats,
}

/// The inputs of the frame the buffers hold.
#[derive(Clone, Debug, PartialEq)]
struct Held {
    views: Vec<View>,
    res: usize,
    specs: Vec<GridSpec>,
    params: TransportParams,
}

/// The raw results of one frame, before they become an [`crate::ShGrid`]: per cascade
/// (finest first; one for a single grid) the radiance SH, the injection counters and the
/// per-work-item flux partials; the stage timings of the whole frame.
pub struct FrameOutput {
    /// Radiance SH per cascade (12 floats per row: per cell in [`crate::ShGrid::data`]'s
    /// layout, then per site of the two-sided cells, `sides`).
    pub out: Vec<Vec<f32>>,
    /// Band 2 per cascade (15 per row) with `bands` 3, else empty vectors.
    pub band2: Vec<Vec<f32>>,
    /// Per cascade its two-sided cells (planes only; [`crate::Sides`]): `out` and `band2`
    /// hold their rows after the cells ([`crate::gather::side_rows`]).
    pub sides: Vec<crate::Sides>,
    /// The injection's counters per cascade.
    pub counts: Vec<crate::inject::InjectCounts>,
    /// Flux partials per cascade, `(steps + 1) × work_items × 3` ([`crate::propagate::flux_per_grid`]).
    pub stats: Vec<Vec<f32>>,
    /// Milliseconds per stage.
    pub timings: Vec<(String, f64)>,
    /// What the bounces after the first did (default: none ran).
    pub bounces: crate::bounce::BounceStats,
}

impl ClPipeline {
    /// Opens the first OpenCL device and builds the four stage programs.
    pub fn new() -> Result<ClPipeline> {
        let cl = Cl::new()?;
        let mut p = ClPipeline {
            rsm: ClRsm::new(&cl)?,
            inject: ClInject::new(&cl)?,
            prop: ClPropagate::new(&cl)?,
            gather: ClGather::new(&cl)?,
            bounce: ClBounce::new(&cl)?,
            cl,
            bufs: None,
            bin_capacity: 0,
            prepared: None,
            held: None,
            atomic: false,
            held_bounces: Default::default(),
        };
        p.set_kernel_layout(crate::KernelLayout::Auto);
        Ok(p)
    }

    /// Chooses the injection scatter: `Atomic`, `Privatised`, or by device type for `Auto`
    /// (privatised on CPU devices). Errors: `Atomic` on a device without
    /// `cl_khr_int64_base_atomics`.
    pub fn set_injection(&mut self, injection: crate::Injection) -> Result<()> {
        let atomic = match injection {
            crate::Injection::Atomic => true,
            crate::Injection::Privatised => false,
            crate::Injection::Auto => !self.cl.is_cpu(),
        };
        if atomic && !self.cl.has_extension("cl_khr_int64_base_atomics") {
            return Err(Error::Config(format!(
                "the atomic injection needs cl_khr_int64_base_atomics, which {} lacks (use Injection::Privatised)",
                self.cl.name
            )));
        }
        if atomic != self.atomic {
            self.atomic = atomic;
            self.bufs = None;
        }
        Ok(())
    }

    /// Chooses the work-item layout of the gather's march and the RSM binning: `Scalar`,
    /// `Lanes16`, or by device type for `Auto` (`Lanes16` on CPU devices). Every choice
    /// gives the same grid.
    pub fn set_kernel_layout(&mut self, layout: crate::KernelLayout) {
        let lanes = match layout {
            crate::KernelLayout::Scalar => false,
            crate::KernelLayout::Lanes16 => true,
            crate::KernelLayout::Auto => self.cl.is_cpu(),
        };
        self.gather.lanes = lanes;
        self.rsm.lanes = lanes;
    }

    /// Whether the kernels run 16 items per work-item ([`crate::KernelLayout::Lanes16`]).
    pub fn is_lanes16(&self) -> bool {
        self.gather.lanes && self.rsm.lanes
    }

    /// Whether frames inject atomically.
    pub fn injection_is_atomic(&self) -> bool {
        self.atomic
    }

    /// The device's name.
    pub fn device_name(&self) -> &str {
        &self.cl.name
    }

    #[allow(clippy::too_many_arguments)]
    fn buffers(
        &mut self,
        ntri: usize,
        nviews: usize,
        res: usize,
        specs: &[GridSpec],
        steps: u32,
        bands: u32,
        sided: bool,
    ) -> Result<&FrameBuffers> {
        let shape =
            (ntri, nviews, res, specs.iter().map(|s| s.dims).collect::<Vec<_>>(), steps, self.atomic, bands, sided);
        let atomic = self.atomic;
        let capacity = self.bin_capacity.max(RsmBuffers::initial_capacity(ntri, res));
        if self.bufs.as_ref().map(|b| (&b.shape, b.rsm.capacity)) != Some((&shape, capacity)) {
            // The gather's records keep their own key (and the animated mode's state): a
            // new RSM view count or bin capacity does not start its sequence again.
            let (gather_rec, bounce_rec, feedback_rec) =
                self.bufs.take().map_or((None, None, None), |b| (b.gather_rec, b.bounce_rec, b.feedback_rec));
            let cl = &self.cl;
            let cascades = specs
                .iter()
                .map(|spec| {
                    // Two-sided cells add up to two rows per cell to the output.
                    let rows = if sided { 3 * spec.cell_count() } else { spec.cell_count() };
                    Ok(CascadeBuffers {
                        inject: InjectBuffers::new(cl, spec, atomic)?,
                        prop: PropagateBuffers::new(cl, spec, steps, rows)?,
                        scene_occ: cl.buffer(spec.cell_count() * crate::sh::OCC_FLOATS)?,
                        scene_occ_for: None,
                        sides: crate::Sides::default(),
                        sites: Vec::new(),
                        band2: if bands == 3 { Some(cl.buffer(rows * 15)?) } else { None },
                        bounce: None,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            self.bufs = Some(FrameBuffers {
                shape,
                tris: cl.buffer(ntri.max(1) * crate::rsm::TRI_FLOATS)?,
                uploaded: Vec::new(),
                views: cl.buffer(nviews * VIEW_FLOATS)?,
                rsm: RsmBuffers::new(cl, nviews * res * res, res, ntri, capacity)?,
                cascades,
                gather_rec,
                bounce_rec,
                feedback_rec,
            });
        }
        Ok(self.bufs.as_ref().expect("buffers were just created"))
    }

    /// One frame: RSM → inject (into every cascade) → transport → finalize, then one read
    /// of the results. `specs` are the cascades, finest first (one for a single grid);
    /// `reuse` as [`crate::Config::reuse`]. [`crate::Lpv::compute`] calls it with the
    /// parameters its configuration gives; tests and the lab call it with others
    /// ([`crate::cpu::frame`] is its twin).
    pub fn frame(
        &mut self,
        tris: &[Triangle],
        views: &[View],
        res: usize,
        specs: &[GridSpec],
        p: &TransportParams,
        reuse: bool,
    ) -> Result<FrameOutput> {
        for spec in specs {
            check_sizes(tris.len(), views.len(), res, spec)?;
        }
        let sided = p.gather().is_some_and(|g| g.two_sided()) && specs.len() == 1;
        self.buffers(tris.len(), views.len(), res, specs, p.steps(), p.bands(), sided)?;
        let new_triangles = self.upload_triangles(tris)?;
        // What the buffers already hold of this frame (with `reuse`): the RSM when neither
        // the triangles nor the views changed; a cascade's injection when, besides, its
        // placement did not (the gather does not write the injected grids; propagation
        // does); the gathered grids when nothing changed.
        let held = self.held.take().filter(|h| reuse && !new_triangles && h.views == views && h.res == res);
        // The animated mode's bounces change every frame: it keeps the injection only.
        let accumulate = p.gather().is_some_and(crate::bounce::accumulates);
        let gather = p.gather().is_some();
        let keep_inject: Vec<bool> = (0..specs.len())
            .map(|k| gather && held.as_ref().is_some_and(|h| h.specs.get(k) == Some(&specs[k])))
            .collect();
        let keep_all = gather && !accumulate && held.as_ref().is_some_and(|h| h.specs == specs && h.params == *p);
        let bouncing = p.bounces().more_than_one();
        if p.gather().is_some() || bouncing {
            let b = self.bufs.as_mut().expect("allocated above");
            for (spec, c) in specs.iter().zip(b.cascades.iter_mut()) {
                if new_triangles || c.scene_occ_for.as_ref().map(|o| o.0) != Some(*spec) {
                    let occ = crate::voxel::occluders(tris, spec);
                    self.cl.upload(&c.scene_occ, &occ)?;
                    c.sides = p.sides(specs.len(), spec, &occ);
                    let axis = crate::gather::row_axis(spec.dims.map(|d| d as i32));
                    c.sites = crate::gather::side_sites(spec, &c.sides, axis);
                    c.scene_occ_for = Some((*spec, occ));
                }
            }
        }
        if bouncing {
            let b = self.bufs.as_mut().expect("allocated above");
            let ([spec], [c]) = (specs, b.cascades.as_mut_slice()) else {
                return Err(Error::Config(format!("bounces with {} cascades", specs.len())));
            };
            let acc = p.gather().filter(|g| crate::bounce::accumulates(g));
            let key = (*spec, crate::bounce::seed_cells(views, spec), acc.is_some());
            if new_triangles || c.bounce.as_ref().map(|x| &x.key) != Some(&key) {
                let occ = c.scene_occ_for.as_ref().map_or(&[][..], |o| &o.1);
                let merge = p.gather().map_or(1, |g| crate::bounce::surfel_merge(g, spec));
                let surf = crate::bounce::surfels(tris, occ, views, spec, p.surfel_offsets(), &c.sides, merge);
                if let Some(r) = b.gather_rec.as_mut() {
                    // The animated mode's feedback belongs to the surfels it was read at.
                    r.feedback = r.feedback.take().filter(|f| f.table == surf.table);
                }
                let stats = (p.steps() as usize + 1) * Padded::new(spec).work_items() * 3;
                let rows = crate::gather::side_rows(spec, &c.sides);
                let fg = acc.map(|g| {
                    let fp = crate::bounce::feedback_params(g, spec);
                    crate::bounce::feedback_grid(tris, &surf, (spec, &c.sides), &fp, p.surfel_offsets().1)
                });
                c.bounce = Some(ClBounce::buffers(&self.cl, key, &surf, (p.bands(), stats, rows), fg)?);
            }
        }
        if let Some(g) = p.gather() {
            let key = (specs.to_vec(), *g);
            let b = self.bufs.as_mut().expect("allocated above");
            // The animated mode gathers its seed and its feedback on the feedback grid.
            let fspecs = match crate::bounce::accumulates(g) {
                true => vec![crate::bounce::feedback_spec(&specs[0])],
                false => specs.to_vec(),
            };
            if g.bounces.more_than_one() {
                // The animated mode gathers its seed's bounces, a complete frame its own.
                let (bg, _, _) = crate::bounce::series(g, crate::bounce::accumulates(g), &specs[0]);
                let bkey = (fspecs.clone(), bg);
                if bg != *g && b.bounce_rec.as_ref().map(|r| &r.key) != Some(&bkey) {
                    b.bounce_rec = Some(GatherRecords {
                        key: bkey,
                        bufs: ClGather::buffers(&self.cl, &fspecs, &bg)?,
                        feedback: None,
                    });
                }
            }
            if crate::bounce::accumulates(g) {
                let fkey = (fspecs.clone(), crate::bounce::feedback_params(g, &specs[0]));
                if b.feedback_rec.as_ref().map(|r| &r.key) != Some(&fkey) {
                    let bufs = ClGather::buffers(&self.cl, &fspecs, &fkey.1)?;
                    b.feedback_rec = Some(GatherRecords { key: fkey, bufs, feedback: None });
                }
            }
            if b.gather_rec.as_ref().map(|r| &r.key) != Some(&key) {
                b.gather_rec =
                    Some(GatherRecords { key, bufs: ClGather::buffers(&self.cl, specs, g)?, feedback: None });
            }
            // Every gather of the frame computes the two-sided cells' sites after its cells.
            let sites = match b.cascades.as_slice() {
                [c] => &c.sites[..],
                _ => &[],
            };
            for r in [&mut b.gather_rec, &mut b.bounce_rec, &mut b.feedback_rec].into_iter().flatten() {
                if r.key.0 == specs {
                    r.bufs.set_sites(&self.cl, sites)?;
                }
            }
            // The feedback grid's gathers, its own.
            if let Some(f) = b.cascades.first().and_then(|c| c.bounce.as_ref()).and_then(|bb| bb.feedback.as_ref()) {
                for r in [&mut b.bounce_rec, &mut b.feedback_rec].into_iter().flatten() {
                    if r.key.0 == [f.grid.spec] {
                        r.bufs.set_sites(&self.cl, &f.sites)?;
                    }
                }
            }
        }
        let (cl, b) = (&self.cl, self.bufs.as_ref().expect("allocated above"));
        cl.upload(&b.views, &views.iter().flat_map(|v| v.to_floats()).collect::<Vec<_>>())?;
        let mut ev = StageEvents::default();
        if held.is_none() {
            self.rsm.enqueue(cl, &b.tris, tris.len(), &b.views, views, res, &b.rsm, &mut ev)?;
        }
        for ((spec, c), keep) in specs.iter().zip(&b.cascades).zip(&keep_inject) {
            if !keep {
                self.inject_into(spec, c, &b.rsm, p.vpl_offset(), &mut ev)?;
            }
        }
        let mut bounces = self.held_bounces.clone();
        if !keep_all {
            // The animated mode's feedback holds while the gather's sequence goes on.
            let goes_on =
                self.bufs.as_ref().and_then(|b| b.gather_rec.as_ref()).is_some_and(|r| r.bufs.sequence_frame() > 0);
            self.transport(specs, p, &mut ev)?;
            bounces = match p.gather() {
                Some(g) if accumulate => self.accumulate_bounces(specs, g, goes_on, &mut ev)?,
                _ if bouncing => self.bounces(specs, p, false, &mut ev)?,
                _ => Default::default(),
            };
        }
        self.cl.finish()?;
        if self.grow_bins()? {
            return self.frame(tris, views, res, specs, p, reuse);
        }
        let b = self.bufs.as_ref().expect("allocated above");
        let cl = &self.cl;
        if std::env::var_os("LPV_PROFILE").is_some() {
            let per_launch = std::env::var("LPV_PROFILE").is_ok_and(|v| v == "launches");
            for (k, ms) in if per_launch { ev.millis_by_launch()? } else { ev.millis_by_kernel()? } {
                eprintln!("profile: {k:<14} {ms:8.3} ms");
            }
        }
        // Stages skipped by reuse report 0 ms, so every frame has the same timing keys.
        let mut timings = ev.millis()?;
        let stages = ["rsm", "inject", p.stage_name(), "bounce"];
        for (i, stage) in stages.into_iter().enumerate().take(if bouncing { 4 } else { 3 }) {
            if !timings.iter().any(|(k, _)| k == stage) {
                timings.insert(i.min(timings.len()), (stage.to_string(), 0.0));
            }
        }
        self.held_bounces = bounces.clone();
        let mut out = FrameOutput {
            out: Vec::new(),
            band2: Vec::new(),
            sides: Vec::new(),
            counts: Vec::new(),
            stats: Vec::new(),
            timings,
            bounces,
        };
        for (spec, c) in specs.iter().zip(&b.cascades) {
            let sides = if gather { c.sides.clone() } else { crate::Sides::default() };
            let rows = crate::gather::side_rows(spec, &sides);
            out.out.push(cl.download(&c.prop.out, rows * 12)?);
            out.band2.push(match &c.band2 {
                Some(b2) => cl.download(b2, rows * 15)?,
                None => Vec::new(),
            });
            out.sides.push(sides);
            out.counts.push(c.inject.download_counts(cl)?);
            out.stats.push(cl.download(&c.prop.stats, (p.steps() as usize + 1) * Padded::new(spec).work_items() * 3)?);
        }
        self.held = Some(Held { views: views.to_vec(), res, specs: specs.to_vec(), params: *p });
        Ok(out)
    }

    /// Enqueues the injection (privatised or atomic, [`ClPipeline::set_injection`]) of the
    /// RSM texels into cascade buffers `c` of grid `spec`.
    fn inject_into(
        &self,
        spec: &GridSpec,
        c: &CascadeBuffers,
        rsm: &RsmBuffers,
        voff: f32,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let pad = Padded::new(spec);
        if self.atomic {
            self.inject.enqueue_atomic(
                &self.cl,
                rsm,
                spec,
                &pad,
                voff,
                &c.inject,
                &c.prop.grids[0],
                &c.prop.acc,
                &c.prop.stats,
                ev,
            )
        } else {
            self.inject.enqueue(
                &self.cl,
                rsm,
                spec,
                &pad,
                voff,
                &c.inject,
                &c.prop.grids[0],
                &c.prop.acc,
                &c.prop.stats,
                ev,
            )
        }
    }

    /// Enqueues the transport `p` on the frame buffers of cascades `specs`: the gather
    /// (all cascades, coarser ones feeding the finer ones' far field), or the propagation
    /// steps and finalize (one grid: `Config::validate` refuses cascades for propagation).
    fn transport(&self, specs: &[GridSpec], p: &TransportParams, ev: &mut StageEvents) -> Result<()> {
        let b = self.bufs.as_ref().ok_or_else(|| Error::Config("transport: no frame buffers".into()))?;
        match p {
            TransportParams::Gather(g) => {
                let r = b.gather_rec.as_ref().ok_or_else(|| Error::Config("gather: no record buffer".into()))?;
                let inputs: Vec<_> =
                    b.cascades.iter().map(|c| (&c.prop.grids[0], &c.inject.occ, Some(&c.scene_occ))).collect();
                let outs: Vec<_> = b.cascades.iter().map(|c| (&c.prop.out, c.band2.as_ref())).collect();
                self.gather.enqueue(&self.cl, specs, &inputs, &r.bufs, g, &outs, ev)
            }
            TransportParams::Propagate(pp) => {
                let [spec] = specs else {
                    return Err(Error::Config(format!("{} cascades with propagation", specs.len())));
                };
                let c = &b.cascades[0];
                self.prop.enqueue(&self.cl, spec, &c.inject.gv, &c.prop, pp, ev)
            }
        }
    }

    /// Enqueues the bounces after the first ([`crate::bounce`]) of a one-grid gather frame
    /// `g` on the frame buffers, after its transport: each re-emits the last bounce's grid
    /// (the frame's own first) from the surfels, gathers it with the first bounce's
    /// occluders and adds it into the frame's grid; the host reads each bounce's re-emitted
    /// flux (a wait per bounce). Every kernel of it, its gathers too, is timed as the
    /// stage `bounce`. With `seed` (a gather frame) the animated mode's seed of its
    /// feedback ([`crate::bounce::series`]). The twin: `cpu::bounce_frame`.
    fn bounces(
        &self,
        specs: &[GridSpec],
        p: &TransportParams,
        seed: bool,
        ev: &mut StageEvents,
    ) -> Result<crate::bounce::BounceStats> {
        let b = self.bufs.as_ref().ok_or_else(|| Error::Config("bounces: no frame buffers".into()))?;
        let (c, spec) = (&b.cascades[0], &specs[0]);
        let bb = c.bounce.as_ref().ok_or_else(|| Error::Config("bounces: no surfel buffers".into()))?;
        // The rows of the grid: its cells, then its two-sided cells' sites.
        let (cl, n) = (&self.cl, crate::gather::side_rows(spec, &c.sides));
        let (bg, gathers, tail) = match p {
            TransportParams::Gather(g) => {
                let (bg, gathers, tail) = crate::bounce::series(g, seed, spec);
                (Some(bg), gathers, tail)
            }
            TransportParams::Propagate(_) => {
                let (gathers, tail) = crate::bounce::plan(p.bounces());
                (None, gathers, tail)
            }
        };
        let mut st = bb.surf.stats();
        let first = ev.len();
        // Propagation writes the frame's grid and step fluxes: the sum is kept apart.
        let total = match p {
            TransportParams::Gather(_) => (&c.prop.out, c.band2.as_ref()),
            TransportParams::Propagate(_) => {
                copy(&c.prop.out, &bb.total)?;
                copy(&c.prop.stats, &bb.stats)?;
                (&bb.total, None)
            }
        };
        // A bounce gathered in 2 bands leaves the bounce grid's band 2 unwritten.
        let bout = (&bb.out.0, bb.out.1.as_ref().filter(|_| bg.is_some_and(|g| g.bands == 3)));
        let mut emitted = c.inject.download_counts(cl)?.totals().3;
        for i in 0..gathers {
            self.bounce.enqueue_read(cl, bb, if i == 0 { total } else { bout }, ev)?;
            let (scale, flux) = self.bounce.cap(cl, bb, emitted)?;
            st.flux.push(flux);
            emitted = flux;
            self.bounce.enqueue_emit(cl, bb, scale, seed, ev)?;
            self.bounce_transport(spec, p, bg.as_ref(), seed, ev)?;
            st.gathered += 1;
            if !(tail && i + 1 == gathers) {
                self.add_bounce(total, bout, n, [1.0; 3], ev)?;
            }
        }
        if tail && gathers > 0 {
            self.bounce.enqueue_read(cl, bb, bout, ev)?;
            let (_, next) = self.bounce.cap(cl, bb, emitted)?;
            let scale = crate::bounce::tail_factor(*st.flux.last().expect("one bounce gathered"), next);
            st.flux.push(next);
            self.add_bounce(total, bout, n, scale, ev)?;
            st.tail = Some(scale);
        }
        if let TransportParams::Propagate(_) = p {
            copy(&bb.total, &c.prop.out)?;
            copy(&bb.stats, &c.prop.stats)?;
        }
        ev.relabel_from(first, "bounce");
        Ok(st)
    }

    /// Enqueues the transport of one bounce: the surfels' re-emitted light (`bb.light`) to
    /// its grid (`bb.out`), gathered with `bg` ([`crate::bounce::series`]) and the first
    /// bounce's occluders (with `seed`, the animated mode's, on its feedback grid: from its
    /// light, [`ClPipeline::feedback_gather`]), or propagated with `p` (from the frame's
    /// injected grid and accumulation buffers, which it overwrites, through the frame's
    /// geometry volume).
    fn bounce_transport(
        &self,
        spec: &GridSpec,
        p: &TransportParams,
        bg: Option<&GatherParams>,
        seed: bool,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let b = self.bufs.as_ref().ok_or_else(|| Error::Config("bounces: no frame buffers".into()))?;
        let c = &b.cascades[0];
        let bb = c.bounce.as_ref().ok_or_else(|| Error::Config("bounces: no surfel buffers".into()))?;
        match p {
            TransportParams::Gather(_) if seed => {
                let r = b.bounce_rec.as_ref().ok_or_else(|| Error::Config("bounces: no seed records".into()))?;
                self.feedback_gather(bb, r, &bb.out.0, false, ev)
            }
            TransportParams::Gather(g) => {
                let bg = bg.ok_or_else(|| Error::Config("bounces: no gather parameters".into()))?;
                let r = if bg == g { &b.gather_rec } else { &b.bounce_rec };
                let r = r.as_ref().filter(|r| r.key.1 == *bg);
                let r = r.ok_or_else(|| Error::Config("bounces: no record buffer".into()))?;
                let inputs = [(&bb.light, &c.inject.occ, Some(&c.scene_occ))];
                let out = [(&bb.out.0, bb.out.1.as_ref().filter(|_| bg.bands == 3))];
                self.gather.enqueue(&self.cl, std::slice::from_ref(spec), &inputs, &r.bufs, bg, &out, ev)
            }
            TransportParams::Propagate(pp) => {
                // Planes 0..11 of the injected grid (rescale_init rewrites 12..14) and the
                // accumulation start from the re-emitted light.
                copy(&bb.light, &c.prop.grids[0])?;
                copy(&bb.light, &c.prop.acc)?;
                self.prop.enqueue(&self.cl, spec, &c.inject.gv, &c.prop, pp, ev)?;
                copy(&c.prop.out, &bb.out.0)
            }
        }
    }

    /// Enqueues the gather of the feedback grid's re-emitted light with records `r` (the
    /// seed's or the feedback's) and its read at every row of the frame's grid into `out`
    /// (12 floats a row: added with `acc`, else written).
    fn feedback_gather(
        &self,
        bb: &crate::bounce::BounceBuffers,
        r: &GatherRecords,
        out: &Buffer<f32>,
        acc: bool,
        ev: &mut StageEvents,
    ) -> Result<()> {
        let f = bb.feedback.as_ref().ok_or_else(|| Error::Config("bounces: no feedback grid".into()))?;
        if r.key.0 != [f.grid.spec] {
            return Err(Error::Config("bounces: records of another grid than the feedback's".into()));
        }
        let inputs = [(&f.light, &f.occ, Some(&f.sop))];
        let spec = std::slice::from_ref(&f.grid.spec);
        self.gather.enqueue(&self.cl, spec, &inputs, &r.bufs, &r.key.1, &[(&f.out, None)], ev)?;
        self.bounce.enqueue_upsample(&self.cl, f, out, acc, ev)
    }

    /// The bounces of an animated frame ([`crate::bounce::Feedback`]), after its gather:
    /// the surfels' read of the last frame's grid (while the gather's sequence `goes_on`
    /// and its surfels are these), capped by what that grid was gathered from, re-emitted
    /// and gathered by the animated feedback gather ([`crate::bounce::feedback_params`],
    /// a part of its rays a frame), added into the frame's grid; then the surfels' read of
    /// the sum, kept for the next frame. Without feedback the read is of the seed's
    /// bounces ([`crate::bounce::series`]) on this frame's first bounce (the sequence's
    /// first frame, complete), computed in the frame's grid and put back. The twin:
    /// `cpu::frame`'s.
    fn accumulate_bounces(
        &mut self,
        specs: &[GridSpec],
        g: &GatherParams,
        goes_on: bool,
        ev: &mut StageEvents,
    ) -> Result<crate::bounce::BounceStats> {
        let (cl, b) = (&self.cl, self.bufs.as_ref().ok_or_else(|| Error::Config("bounces: no frame buffers".into()))?);
        let (c, spec) = (&b.cascades[0], &specs[0]);
        let bb = c.bounce.as_ref().ok_or_else(|| Error::Config("bounces: no surfel buffers".into()))?;
        let fr = b.feedback_rec.as_ref().ok_or_else(|| Error::Config("bounces: no feedback records".into()))?;
        let n = crate::gather::side_rows(spec, &c.sides);
        let total = (&c.prop.out, c.band2.as_ref());
        let injected = c.inject.download_counts(cl)?.totals().3;
        let fb = b.gather_rec.as_ref().filter(|_| goes_on).and_then(|r| r.feedback.as_ref());
        let (scale, flux, seed) = match fb {
            Some(fb) => {
                if !bb.surf.is_empty() {
                    cl.upload(&bb.phi, &fb.phi)?;
                }
                let (scale, flux) = crate::bounce::received_cap(&fb.phi, &bb.surf, fb.emitted);
                (scale, flux, None)
            }
            None => {
                let saved = (&bb.total, bb.total2.as_ref());
                copy_grid(total, saved, n)?;
                let st = self.bounces(specs, &TransportParams::Gather(*g), true, ev)?;
                self.bounce.enqueue_read(cl, bb, total, ev)?;
                let (scale, flux) = self.bounce.cap(cl, bb, crate::bounce::emitted_by(injected, &st))?;
                copy_grid(saved, total, n)?;
                (scale, flux, Some(st))
            }
        };
        let first = ev.len();
        self.bounce.enqueue_emit(cl, bb, scale, true, ev)?;
        self.feedback_gather(bb, fr, total.0, true, ev)?;
        self.bounce.enqueue_read(cl, bb, total, ev)?;
        ev.relabel_from(first, "bounce");
        let phi = if bb.surf.is_empty() { Vec::new() } else { cl.download(&bb.phi, bb.surf.len() * 3)? };
        let emitted = std::array::from_fn(|ch| injected[ch] + flux[ch]);
        let mut st = seed.unwrap_or_else(|| crate::bounce::fed_stats(&bb.surf, flux));
        st.feedback_outside = bb.feedback.as_ref().map_or(0, |f| f.grid.outside);
        let r = b.gather_rec.as_ref().ok_or_else(|| Error::Config("bounces: no record buffer".into()))?;
        // The surfels' table, copied only where the feedback starts (bb borrows the buffers).
        let table = r.feedback.is_none().then(|| bb.surf.table.clone());
        let r = self.bufs.as_mut().and_then(|b| b.gather_rec.as_mut()).expect("checked above");
        match &mut r.feedback {
            Some(f) => (f.phi, f.emitted) = (phi, emitted),
            None => r.feedback = table.map(|table| crate::bounce::Feedback { table, phi, emitted }),
        }
        Ok(st)
    }

    /// Enqueues `total += add·scale` for a grid of `n` rows and its band 2 (if any).
    fn add_bounce(
        &self,
        (t, t2): (&Buffer<f32>, Option<&Buffer<f32>>),
        (a, a2): (&Buffer<f32>, Option<&Buffer<f32>>),
        n: usize,
        scale: [f32; 3],
        ev: &mut StageEvents,
    ) -> Result<()> {
        self.bounce.enqueue_add(&self.cl, t, a, n * 12, 4, scale, ev)?;
        if let (Some(t2), Some(a2)) = (t2, a2) {
            self.bounce.enqueue_add(&self.cl, t2, a2, n * 15, 5, scale, ev)?;
        }
        Ok(())
    }

    /// Uploads the triangle table unless the device already holds these triangles (a
    /// comparison of the host copy costs far less than rebuilding and copying the table,
    /// decision 0016). Whether they were uploaded (new or changed triangles).
    fn upload_triangles(&mut self, tris: &[Triangle]) -> Result<bool> {
        let b = self.bufs.as_mut().expect("buffers allocated");
        if b.uploaded.as_slice() != tris {
            self.cl.upload(&b.tris, &triangle_table(tris))?;
            b.uploaded = tris.to_vec();
            return Ok(true);
        }
        Ok(false)
    }

    /// After a frame: whether the RSM bin lists overflowed (then their capacity has grown,
    /// the buffers are dropped and the frame must be computed again). Rare: the capacity
    /// is kept for later frames.
    fn grow_bins(&mut self) -> Result<bool> {
        let b = self.bufs.as_ref().expect("a frame ran");
        let needed = self.cl.download(&b.rsm.overflow, 1)?[0] as usize;
        if needed <= b.rsm.capacity {
            return Ok(false);
        }
        self.bin_capacity = needed + needed / 4;
        self.bufs = None;
        Ok(true)
    }

    /// Uploads a scene and computes one frame, keeping every intermediate buffer, so that
    /// [`ClPipeline::run_stage`] can time one stage on realistic inputs (benchmarks).
    pub fn prepare(
        &mut self,
        tris: &[Triangle],
        views: &[View],
        res: usize,
        spec: &GridSpec,
        p: &TransportParams,
    ) -> Result<()> {
        self.frame(tris, views, res, std::slice::from_ref(spec), p, false)?;
        let pad = Padded::new(spec);
        let (cl, b) = (&self.cl, self.bufs.as_ref().expect("a frame ran"));
        let c = &b.cascades[0];
        let injected = (cl.buffer::<f32>(pad.pc * 15)?, cl.buffer::<f32>(pad.pc * 12)?);
        // Re-run injection so grids[0] and acc hold the injected grid, then keep a copy.
        let mut ev = StageEvents::default();
        self.inject_into(spec, c, &b.rsm, p.vpl_offset(), &mut ev)?;
        copy(&c.prop.grids[0], &injected.0)?;
        copy(&c.prop.acc, &injected.1)?;
        cl.finish()?;
        self.prepared =
            Some(Prepared { injected, tris: tris.len(), views: views.to_vec(), res, spec: *spec, params: *p });
        self.held = None;
        Ok(())
    }

    /// Enqueues one stage on the prepared buffers and waits for it; returns device
    /// milliseconds per kernel. [`Stage::Gather`] and [`Stage::Propagate`] must be the
    /// prepared frame's transport. Re-running propagation keeps adding to the accumulation
    /// buffer (the values grow, the work does not change).
    pub fn run_stage(&mut self, stage: Stage) -> Result<Vec<(String, f64)>> {
        self.held = None;
        let pr = self.prepared.as_ref().ok_or_else(|| Error::Config("run_stage before prepare".into()))?;
        let b = self.bufs.as_ref().ok_or_else(|| Error::Config("run_stage: buffers were dropped".into()))?;
        let cl = &self.cl;
        let c = &b.cascades[0];
        let mut ev = StageEvents::default();
        if matches!(stage, Stage::Rsm | Stage::Frame) {
            self.rsm.enqueue(cl, &b.tris, pr.tris, &b.views, &pr.views, pr.res, &b.rsm, &mut ev)?;
        }
        if matches!(stage, Stage::Inject | Stage::Frame) {
            self.inject_into(&pr.spec, c, &b.rsm, pr.params.vpl_offset(), &mut ev)?;
        }
        let transport = match (stage, &pr.params) {
            (Stage::Gather, TransportParams::Gather(_)) | (Stage::Propagate, TransportParams::Propagate(_)) => true,
            (Stage::Gather | Stage::Propagate, p) => {
                return Err(Error::Config(format!("run_stage({stage:?}) on a frame prepared to {}", p.stage_name())));
            }
            (Stage::Frame, _) => true,
            _ => false,
        };
        if stage == Stage::Propagate {
            // Start from the injected grid, not from where the last run stopped (which,
            // run after run, decays into slow denormals).
            copy(&pr.injected.0, &c.prop.grids[0])?;
            copy(&pr.injected.1, &c.prop.acc)?;
        }
        if transport {
            let (spec, params) = (pr.spec, pr.params);
            self.transport(&[spec], &params, &mut ev)?;
        }
        cl.finish()?;
        ev.millis_by_kernel()
    }

    /// This device's ceilings: `(GB/s of a float16 triad over 3 × 12 MiB, GFLOP/s of
    /// float16 FMA chains)`, each the best of 6 runs.
    pub fn peak(&mut self) -> Result<(f64, f64)> {
        let p = self.peaks()?;
        Ok((p.triad_gbs, p.fma_gflops))
    }

    /// [`ClPipeline::peak`] and two load ceilings, G floats per second read from an
    /// L1-resident 16 KiB table, best of 6: by float16 gathers (16 scalar-indexed loads
    /// each) — the bound of per-lane record loads (the full march, the probes' per-lane
    /// paths) — and by unaligned vload16s, the bound of the probe rays' row loads.
    pub fn peaks(&mut self) -> Result<Peaks> {
        let cl = &self.cl;
        let p = cl.program("peak", include_str!("../kernels/peak.cl"))?;
        let (triad, fma, gather, rows) = (
            cl.kernel::<TriadArgs>(&p, "peak_triad")?,
            cl.kernel::<FmaArgs>(&p, "peak_fma")?,
            cl.kernel::<GatherPeakArgs>(&p, "peak_gather")?,
            cl.kernel::<GatherPeakArgs>(&p, "peak_rows")?,
        );
        let n16 = 12 * 1024 * 1024 / 64; // float16 elements per 12 MiB array
        let (a, bb, c) = (cl.buffer::<f32>(n16 * 16)?, cl.buffer::<f32>(n16 * 16)?, cl.buffer::<f32>(n16 * 16)?);
        let lanes = 8192usize;
        let iters = 4000i32;
        let out = cl.buffer::<f32>(lanes * 16)?;
        // 16 floats past the mask: a row load at the last offset reads that far.
        let table = cl.buffer::<f32>(4096 + 16)?;
        let (glanes, giters) = (256usize, 2000i32);
        let (mut gbs, mut gflops, mut gfloats, mut rfloats) = (0f64, 0f64, 0f64, 0f64);
        for _ in 0..6 {
            let mut ev = StageEvents::default();
            launch(cl, &triad, &[n16], Some(&[64]), &TriadArgs { a: &a, b: &bb, c: &c, s: 1.5 }, "triad", &mut ev)?;
            launch(cl, &fma, &[lanes], Some(&[4]), &FmaArgs { out: &out, a: 0.999, b: 1e-3, iters }, "fma", &mut ev)?;
            launch(
                cl,
                &gather,
                &[glanes],
                Some(&[4]),
                &GatherPeakArgs { t: &table, mask: 4095, out: &out, iters: giters },
                "gather",
                &mut ev,
            )?;
            let args = GatherPeakArgs { t: &table, mask: 4095, out: &out, iters: giters };
            launch(cl, &rows, &[glanes], Some(&[4]), &args, "rows", &mut ev)?;
            cl.finish()?;
            let ms = ev.millis()?;
            let t = |k: &str| ms.iter().find(|(n, _)| n == k).map(|(_, v)| *v).unwrap_or(f64::NAN);
            gbs = gbs.max(3.0 * (n16 * 64) as f64 / (t("triad") * 1e-3) / 1e9);
            gflops = gflops.max(2.0 * 16.0 * 8.0 * iters as f64 * lanes as f64 / (t("fma") * 1e-3) / 1e9);
            gfloats = gfloats.max(4.0 * 16.0 * giters as f64 * glanes as f64 / (t("gather") * 1e-3) / 1e9);
            rfloats = rfloats.max(4.0 * 16.0 * giters as f64 * glanes as f64 / (t("rows") * 1e-3) / 1e9);
        }
        Ok(Peaks { triad_gbs: gbs, fma_gflops: gflops, gather_gfloats: gfloats, row_gfloats: rfloats })
    }

    /// Runs only the RSM stage and reads its texels back.
    pub fn rsm(&mut self, tris: &[Triangle], views: &[View], res: usize) -> Result<RsmTexels> {
        // It writes the frame buffers' RSM: a reusing frame must not trust them afterwards.
        self.held = None;
        let spec = GridSpec::new([1, 1, 1], glam::Vec3::ZERO, 1.0)?;
        check_sizes(tris.len(), views.len(), res, &spec)?;
        self.buffers(tris.len(), views.len(), res, &[spec], 0, 2, false)?;
        self.upload_triangles(tris)?;
        let (cl, b) = (&self.cl, self.bufs.as_ref().expect("allocated above"));
        cl.upload(&b.views, &views.iter().flat_map(|v| v.to_floats()).collect::<Vec<_>>())?;
        let mut ev = StageEvents::default();
        self.rsm.enqueue(cl, &b.tris, tris.len(), &b.views, views, res, &b.rsm, &mut ev)?;
        cl.finish()?;
        if self.grow_bins()? {
            return self.rsm(tris, views, res);
        }
        let b = self.bufs.as_ref().expect("allocated above");
        b.rsm.download(&self.cl)
    }

    /// Runs only the injection stage on given texels, VPLs `voff` cells along their normals
    /// ([`crate::inject::vpl_offset`]).
    pub fn inject(&mut self, rsm: &RsmTexels, spec: &GridSpec, voff: f32) -> Result<Injected> {
        let texels = rsm.nrm_flag.len();
        self.bufs = None;
        let cl = &self.cl;
        let pad = Padded::new(spec);
        let rb = RsmBuffers::new(cl, texels, 1, 0, 1)?;
        let flat = |v: &[[f32; 4]]| v.iter().flatten().copied().collect::<Vec<f32>>();
        cl.upload(&rb.pos_area, &flat(&rsm.pos_area))?;
        cl.upload(&rb.nrm_flag, &flat(&rsm.nrm_flag))?;
        cl.upload(&rb.flux, &flat(&rsm.flux))?;
        let c = CascadeBuffers {
            inject: InjectBuffers::new(cl, spec, self.atomic)?,
            prop: PropagateBuffers::new(cl, spec, 0, spec.cell_count())?,
            scene_occ: cl.buffer(1)?,
            scene_occ_for: None,
            sides: crate::Sides::default(),
            sites: Vec::new(),
            band2: None,
            bounce: None,
        };
        let mut ev = StageEvents::default();
        self.inject_into(spec, &c, &rb, voff, &mut ev)?;
        cl.finish()?;
        let (ib, pb) = (&c.inject, &c.prop);
        Ok(Injected {
            cur: cl.download(&pb.grids[0], pad.pc * 15)?,
            acc: cl.download(&pb.acc, pad.pc * 12)?,
            gv: cl.download(&ib.gv, crate::inject::gv_cells(spec) * 4)?,
            occ: cl.download(&ib.occ, spec.cell_count() * crate::sh::OCC_FLOATS)?,
            stats: cl.download(&pb.stats, pad.work_items() * 3)?,
            counts: ib.download_counts(cl)?,
        })
    }

    /// Runs only the propagation stage (and finalize) on a given injected grid.
    pub fn propagate(&mut self, spec: &GridSpec, inj: &Injected, p: &PropagateParams) -> Result<Propagated> {
        self.bufs = None;
        let cl = &self.cl;
        let pad = Padded::new(spec);
        let pb = PropagateBuffers::new(cl, spec, p.steps, spec.cell_count())?;
        let gv = cl.buffer::<f32>(inj.gv.len())?;
        cl.upload(&gv, &inj.gv)?;
        cl.upload(&pb.grids[0], &inj.cur)?;
        cl.upload(&pb.acc, &inj.acc)?;
        let mut ev = StageEvents::default();
        self.prop.enqueue(cl, spec, &gv, &pb, p, &mut ev)?;
        cl.finish()?;
        let mut stats = cl.download(&pb.stats, (p.steps as usize + 1) * pad.work_items() * 3)?;
        stats[..inj.stats.len()].copy_from_slice(&inj.stats);
        Ok(Propagated {
            last: cl.download(&pb.grids[p.steps as usize % 2], pad.pc * 15)?,
            acc: cl.download(&pb.acc, pad.pc * 12)?,
            out: cl.download(&pb.out, spec.cell_count() * 12)?,
            stats,
        })
    }

    /// Runs only the gather stage on a given injected grid (and, with
    /// a non-empty `scene_occ`, the scene occluders, [`crate::voxel::occluders`])
    /// with settings `g`; returns the radiance SH (12 per row) and, with `g.bands` 3, band 2
    /// (15 per row; else empty): a row per cell, then, with the scene occluders and
    /// [`GatherParams::two_sided`], per site of the two-sided cells
    /// ([`crate::gather::side_rows`]), as the twin's `cpu::gather::gather`.
    pub fn gather(
        &mut self,
        spec: &GridSpec,
        inj: &Injected,
        scene_occ: &[f32],
        g: &crate::gather::GatherParams,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        self.bufs = None;
        let cl = &self.cl;
        let pad = Padded::new(spec);
        let cur = cl.buffer::<f32>(pad.pc * 15)?;
        cl.upload(&cur, &inj.cur)?;
        let occ = cl.buffer::<f32>(inj.occ.len().max(1))?;
        cl.upload(&occ, &inj.occ)?;
        let sop = cl.buffer::<f32>(scene_occ.len().max(1))?;
        if !scene_occ.is_empty() {
            cl.upload(&sop, scene_occ)?;
        }
        let tp = TransportParams::Gather(*g);
        let sides = if scene_occ.is_empty() { crate::Sides::default() } else { tp.sides(1, spec, scene_occ) };
        let rows = crate::gather::side_rows(spec, &sides);
        let out = cl.buffer::<f32>(rows * 12)?;
        let specs = std::slice::from_ref(spec);
        let mut gb = ClGather::buffers(cl, specs, g)?;
        if g.two_sided() {
            gb.set_sites(
                cl,
                &crate::gather::side_sites(spec, &sides, crate::gather::row_axis(spec.dims.map(|d| d as i32))),
            )?;
        }
        let mut ev = StageEvents::default();
        let sop = (!scene_occ.is_empty()).then_some(&sop);
        let out2 = if g.bands == 3 { Some(cl.buffer::<f32>(rows * 15)?) } else { None };
        self.gather.enqueue(cl, specs, &[(&cur, &occ, sop)], &gb, g, &[(&out, out2.as_ref())], &mut ev)?;
        cl.finish()?;
        let band2 = match &out2 {
            Some(b) => cl.download(b, rows * 15)?,
            None => Vec::new(),
        };
        Ok((cl.download(&out, rows * 12)?, band2))
    }
}

/// Enqueues a device-side copy of all of `src` into `dst`.
/// Enqueues a copy of a grid of `n` cells (and its band 2, where both have one).
fn copy_grid(
    (a, a2): (&Buffer<f32>, Option<&Buffer<f32>>),
    (b, b2): (&Buffer<f32>, Option<&Buffer<f32>>),
    n: usize,
) -> Result<()> {
    a.copy(b, None, Some(n * 12)).enq().map_err(|e| Error::cl("copying a grid", e))?;
    if let (Some(a2), Some(b2)) = (a2, b2) {
        a2.copy(b2, None, Some(n * 15)).enq().map_err(|e| Error::cl("copying a grid's band 2", e))?;
    }
    Ok(())
}

fn copy(src: &Buffer<f32>, dst: &Buffer<f32>) -> Result<()> {
    src.copy(dst, None, None).enq().map_err(|e| Error::cl("copying a buffer", e))
}

/// Device limits the kernels' 32-bit indices imply.
fn check_sizes(ntri: usize, nviews: usize, res: usize, spec: &GridSpec) -> Result<()> {
    let texels = nviews * res * res;
    if ntri >= u32::MAX as usize {
        return Err(Error::Config(format!(
            "{ntri} triangles: at most {} fit the RSM's 32-bit triangle ids",
            u32::MAX - 1
        )));
    }
    if texels * 4 >= u32::MAX as usize {
        return Err(Error::Config(format!("{texels} RSM texels ({nviews} views of {res}²): too many for one frame")));
    }
    let pad = Padded::new(spec);
    if pad.pc * 15 >= u32::MAX as usize || INJECT_GRIDS * spec.cell_count() * 12 >= u32::MAX as usize {
        return Err(Error::Config(format!("grid {:?} is too large for 32-bit plane offsets", spec.dims)));
    }
    Ok(())
}
