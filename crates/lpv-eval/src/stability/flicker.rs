//! Flicker of a slowly moving light: LPV frame-to-frame change against the path tracer's.

use super::*;
use crate::compare::compare_pixels;

/// Settings of the flicker measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlickerSettings {
    /// Frames (the light moves `1/100` cell between consecutive frames).
    pub frames: usize,
    /// Camera image side in pixels (square; the scene camera otherwise).
    pub image: u32,
    /// Fitted grid cells along the longest axis.
    pub cells: u32,
    /// RSM resolution.
    pub rsm: u32,
    /// Propagation steps.
    pub steps: u32,
    /// Path-traced samples per pixel of every reference frame (the same seed every frame).
    pub spp: u32,
    /// Camera motion per frame of the camera-moving sequences, in cells of the finest of
    /// [`CAMERA_CASCADES`] cascades.
    pub camera_step_cells: f32,
    /// Path-traced samples per pixel of the camera-moving sequences' reference frames: more
    /// than `spp`, since a moving camera decorrelates the paths (each frame's primary hits
    /// move), so the reference's frame-to-frame change carries Monte Carlo noise that only
    /// falls slowly with the samples.
    pub camera_spp: u32,
}

impl Default for FlickerSettings {
    /// 100 frames, 64² image, 32 cells, 256² RSM, 8 steps (unused by the gather), 32 spp,
    /// camera [`CAMERA_STEP_CELLS`] of the finest cascade's cell per frame, 512 spp for the
    /// camera-moving references.
    fn default() -> Self {
        FlickerSettings {
            frames: 100,
            image: 64,
            cells: 32,
            rsm: 256,
            steps: 8,
            spp: 32,
            camera_step_cells: CAMERA_STEP_CELLS,
            camera_spp: 512,
        }
    }
}

/// Cascades of the camera-moving flicker sequence.
pub const CAMERA_CASCADES: u32 = 3;

/// Default camera motion per frame, in cells of the finest cascade: 1/20, so that 100
/// frames move the camera by 5 finest cells and the hysteresis (a cascade moves after its
/// target moved more than one of its cells) has to move the cascades a few times (at 1/100
/// of a cell, 100 frames would move it less than one cell and never change the grid).
pub const CAMERA_STEP_CELLS: f32 = 0.05;

/// Direction the camera (and its look-at point) moves in the camera-moving sequences:
/// right and into the room.
pub fn flicker_camera_direction() -> Vec3 {
    Vec3::new(1.0, 0.0, -1.0).normalize()
}

/// The camera of the camera-moving sequences: inside the Cornell box (bounds `[lo, hi]`),
/// on the centre line 45 % of the depth in front of the centre, looking at the middle of
/// the back wall, with `like`'s field of view and up vector on an `image²` raster.
pub fn flicker_camera(lo: Vec3, hi: Vec3, like: Camera, image: u32) -> Camera {
    let c = 0.5 * (lo + hi);
    Camera {
        position: Vec3::new(c.x, c.y, c.z + 0.45 * (hi.z - lo.z)),
        look_at: Vec3::new(c.x, c.y, lo.z),
        width: image,
        height: image,
        ..like
    }
}

/// Fraction of a cell the light moves per frame.
pub const FLICKER_STEP_CELLS: f32 = 0.01;

/// Relative L1 change of each frame from the previous one:
/// `‖img_k − img_{k−1}‖₁ / ‖img_{k−1}‖₁` over all pixels and channels (`k ≥ 1`; 0 when the
/// previous frame is black).
pub fn relative_changes(frames: &[Vec<[f32; 3]>]) -> Vec<f64> {
    (1..frames.len())
        .map(|k| {
            let (mut d, mut n) = (0f64, 0f64);
            for (a, b) in frames[k].iter().zip(&frames[k - 1]) {
                for c in 0..3 {
                    d += (a[c] as f64 - b[c] as f64).abs();
                    n += (b[c] as f64).abs();
                }
            }
            if n > 0.0 {
                d / n
            } else {
                0.0
            }
        })
        .collect()
}

/// Mean of [`relative_changes`] (0 for fewer than 2 frames).
pub fn mean_relative_change(frames: &[Vec<[f32; 3]>]) -> f64 {
    let c = relative_changes(frames);
    c.iter().sum::<f64>() / c.len().max(1) as f64
}

/// Mean and largest relative change per frame.
fn change_stats(frames: &[Vec<[f32; 3]>]) -> (f64, f64) {
    let c = relative_changes(frames);
    (c.iter().sum::<f64>() / c.len().max(1) as f64, c.iter().cloned().fold(0.0, f64::max))
}

/// The largest of [`relative_changes`] at frames `ks` (each `k ≥ 1`; 0 when empty).
fn max_change_at(frames: &[Vec<[f32; 3]>], ks: &[usize]) -> f64 {
    let c = relative_changes(frames);
    ks.iter().map(|&k| c[k - 1]).fold(0.0, f64::max)
}

/// One flicker variant: the LPV sequence's mean relative change over the reference's.
#[derive(Clone, Debug, PartialEq)]
pub struct FlickerVariant {
    /// Key in `stability.json`.
    pub key: String,
    /// What was done.
    pub what: String,
    /// Mean relative change of the LPV image per frame.
    pub lpv_change: f64,
    /// Mean relative change of the path-traced image per frame (same light motion).
    pub reference_change: f64,
    /// Frames whose LPV grid was computed (the others repeat the previous frame exactly).
    pub distinct_lpv_frames: usize,
    /// Largest relative change of one LPV frame (a snapped sequence changes in jumps).
    pub lpv_max_change: f64,
    /// Largest relative change of one reference frame.
    pub reference_max_change: f64,
    /// Frames `k ≥ 1` whose grid placement differs from frame `k − 1`'s (any cascade).
    pub grid_moves: usize,
    /// With cascades: moves per cascade (finest first); empty otherwise.
    pub cascade_moves: Vec<usize>,
    /// Largest relative change of the LPV image over the frames whose grid moved (0 when
    /// none did): the pops of the grid placement itself.
    pub lpv_max_change_at_grid_moves: f64,
    /// The LPV image's relative change of every frame `k ≥ 1` ([`relative_changes`]).
    pub lpv_changes: Vec<f64>,
    /// The frames `k ≥ 1` whose grid placement differs from frame `k − 1`'s.
    pub grid_move_frames: Vec<usize>,
    /// The transport of the LPV frames.
    pub transport: lpv::Transport,
    /// The animated mode's variants ([`ANIMATED_TEMPORAL`]): every frame's image against
    /// the complete frame's of the same light (relative L2); empty for the others.
    pub vs_complete: Vec<f64>,
}

impl FlickerVariant {
    /// `lpv_change / reference_change`.
    pub fn ratio(&self) -> f64 {
        self.lpv_change / self.reference_change
    }
}

/// One measured LPV sequence of [`flicker`]: (mean, largest) relative change per frame,
/// frames computed, the frames where the grid moved, the largest change at those frames and
/// every frame's change.
struct LpvSeq {
    change: (f64, f64),
    distinct: usize,
    moved: Vec<usize>,
    at_moves: f64,
    changes: Vec<f64>,
    vs_complete: Vec<f64>,
}

/// Position of the point light of the point flicker sequence relative to the scene's spot
/// (on the Cornell box: `scenes/cornell_point.json`'s light).
pub const POINT_OFFSET: Vec3 = Vec3::new(0.3, -0.4, 0.2);

/// Radiant intensity of the point flicker sequence's light, W/sr (each channel).
pub const POINT_INTENSITY: f32 = 3.0;

/// Rotation of the rotating-spot flicker sequence, degrees per frame.
pub const SPOT_ROTATION_DEG: f32 = 0.05;

/// Target of the flicker ratio (issue 5).
pub const FLICKER_TARGET: f64 = 1.5;

/// Target of the largest per-frame change over the reference's largest (issue 12).
pub const FLICKER_MAX_CHANGE_TARGET: f64 = 3.0;

/// The frames the animated mode spreads the gather over in `lpv stability`'s sequences
/// ([`lpv::Config::temporal`]).
pub const ANIMATED_TEMPORAL: u32 = 8;

/// The frames of the fast preset's animated mode in `lpv stability`'s sequences (the
/// report's `--quality fast --temporal 4`).
pub const ANIMATED_FAST_TEMPORAL: u32 = 4;

/// Which animated mode a sequence measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Animated {
    /// The flicker settings' grid and RSM with [`ANIMATED_TEMPORAL`] frames.
    Balanced,
    /// The fast preset's grid, RSM, directions and bands ([`lpv::Quality::Fast`]) with
    /// [`ANIMATED_FAST_TEMPORAL`] frames.
    Fast,
}

impl Animated {
    /// The complete frame's configuration of this mode from the flicker settings' `cfg`,
    /// and the mode's frame count.
    pub fn config(self, cfg: Config) -> (Config, u32) {
        match self {
            Animated::Balanced => (cfg, ANIMATED_TEMPORAL),
            Animated::Fast => {
                let f = Config::preset(lpv::Quality::Fast);
                let c = Config {
                    grid: f.grid,
                    rsm_resolution: f.rsm_resolution,
                    directions: f.directions,
                    bands: f.bands,
                    ..cfg
                };
                (c, ANIMATED_FAST_TEMPORAL)
            }
        }
    }
}

/// Relative L2 of an animated frame's image against the complete frame's within which the
/// animated mode counts as converged (issue 25).
pub const ANIMATED_TOLERANCE: f64 = 0.03;

/// The animated mode's jump sequence: frames before the spot jumps, frames after, and the
/// jump as a fraction of the scene's extent along x.
pub const ANIMATED_JUMP: (usize, usize, f32) = (4, 40, 0.25);

/// A spot light's position, direction, cutoff (degrees) and intensity.
type SpotParts = (Vec3, Vec3, f32, Vec3);

/// The spot sequences' set-up of `scene`: its first light, which must be a spot, its
/// camera at `s.image`² pixels, and the configuration of their frames on `device`.
fn spot_setup(scene: &Scene, device: Device, s: FlickerSettings) -> Result<(SpotParts, Camera, Config)> {
    let Some(&Light::Spot { position, direction, cutoff_deg, intensity }) = scene.lights.first() else {
        return Err(Error::Config("the flicker scene's first light must be a spot".into()));
    };
    let cam0 = scene.camera.ok_or_else(|| Error::Config("the flicker scene needs a camera".into()))?;
    let cam = Camera { width: s.image, height: s.image, ..cam0 };
    let cfg = Config {
        grid: GridPlacement::FitScene { cells: s.cells },
        rsm_resolution: s.rsm,
        steps: s.steps,
        device,
        transport: super::measured_transport(),
        ..Config::default()
    };
    Ok(((position, direction, cutoff_deg, intensity), cam, cfg))
}

/// `scene` seen by `cam`, its lights replaced by `light`.
fn with_light(scene: &Scene, cam: Camera, light: Light) -> Scene {
    Scene { lights: vec![light], camera: Some(cam), ..scene.clone() }
}

/// Rotation of `d` about +y by `a` radians.
fn yaw(d: Vec3, a: f32) -> Vec3 {
    let (s, c) = a.sin_cos();
    Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
}

/// Initial travel direction of the directional light of the flicker measurement: through
/// the Cornell box's open front (+z side), downward and toward +x.
pub fn flicker_directional() -> Vec3 {
    Vec3::new(0.5, -0.5, -1.0).normalize()
}

/// The flicker measurement on `scene` (the Cornell box, whose first light must be a spot):
/// the light moves by [`FLICKER_STEP_CELLS`] of the fitted grid's cell per frame.
///
/// * Spot: its position moves along +x by `0.01·s` per frame (`s` the fitted cell).
/// * Directional ([`flicker_directional`], irradiance 5 W/m²): its direction rotates about
///   +y by `0.01·s/D` rad per frame, `D` the scene's depth along z, so the lit pattern on
///   the back wall moves by about `0.01·s` per frame.
///
/// Per frame the LPV image is [`crate::render::shade`] of the scene camera's G-buffer
/// (`image²` pixels, the camera does not move) with the transport's default offset; the reference is
/// [`crate::reference::render_reference`] with [`REFERENCE_SEED`] every frame (correlated
/// sampling: the sample directions are the same every frame, so the differences are those
/// of the light, not of Monte Carlo noise). Variants (keys `flicker_ratio_…`):
/// fitted grid (static, so already snapped: the headline `flicker_ratio` is the spot's);
/// a grid that follows the spot (the fitted grid translated by the spot's displacement),
/// unsnapped and snapped to whole cells; the light quantised to RSM texels (spot position
/// to the RSM texel footprint on the floor, directional yaw to one RSM texel over `D`: a
/// comparison that holds the image and then jumps, where the lattice blend interpolates); a spot
/// rotating by [`SPOT_ROTATION_DEG`] per frame; a point light ([`POINT_OFFSET`] from the
/// spot, [`POINT_INTENSITY`]) moving along +x as the spot does, with and without the
/// blend; the spot, directional and rotating
/// sequences again with the RSM lattice blend off (`…_rsm_blend_off`,
/// [`lpv::Tuning::rsm_blend`]); then the camera-moving sequences
/// ([`flicker_camera_moving`]). Every LPV frame uses the default transport
/// ([`super::measured_transport`], the gather) read at its default offset, and, but for
/// the `…_rsm_blend_off` variants, the default RSM lattice blend (also for the quantised
/// lights, which the blend then places between their nodes).
/// Grids are computed on `device` (the twin is bit-identical to OpenCL, see [`determinism`]).
pub fn flicker(scene: &Scene, device: Device, s: FlickerSettings) -> Result<Vec<FlickerVariant>> {
    let ((position, direction, cutoff_deg, intensity), cam, cfg) = spot_setup(scene, device, s)?;
    let (lo, hi) = scene.bounds();
    let cell = cfg.grid_spec(lo, hi)?.cell_size;
    // The default's RSM lattice blend; the `…_rsm_blend_off` variants measure without it.
    let on = Tuning::default().rsm_blend;
    let dx = FLICKER_STEP_CELLS * cell;
    let depth = hi.z - lo.z;
    let g = crate::render::gbuffer(&with_light(scene, cam, scene.lights[0]), None)?;
    let spot =
        |x: f32| Light::Spot { position: Vec3::new(x, position.y, position.z), direction, cutoff_deg, intensity };
    let dir = |a: f32| Light::Directional { direction: yaw(flicker_directional(), a), irradiance: Vec3::splat(5.0) };
    // One pipeline per grid placement, blend and bounces in use (OpenCL programs are built
    // once per pipeline).
    let mut pipes: Vec<((GridPlacement, bool, Bounces), Lpv)> = Vec::new();
    let mut lpv_frame = |light: Light, grid: GridPlacement, blend: bool, bounces: Bounces| -> Result<Vec<[f32; 3]>> {
        let sc = with_light(scene, cam, light);
        let i = match pipes.iter().position(|(k, _)| *k == (grid, blend, bounces)) {
            Some(i) => i,
            None => {
                if pipes.len() >= 4 {
                    pipes.remove(0);
                }
                pipes.push((
                    (grid, blend, bounces),
                    Lpv::with_tuning(
                        Config { grid, bounces, ..cfg },
                        Tuning { rsm_blend: blend, ..Tuning::default() },
                    )?,
                ));
                pipes.len() - 1
            }
        };
        let grid = pipes[i].1.compute(&sc)?;
        Ok(crate::render::shade(&g, &grid, cfg.surface_offset_cells(&Tuning::default())))
    };
    // A sequence of (light, grid) per frame (`blend`: Tuning::rsm_blend; `bounces`:
    // Config::bounces); an unchanged pair repeats the previous image.
    let mut lpv_seq = |pairs: Vec<(Light, GridPlacement)>, blend: bool, bounces: Bounces| -> Result<LpvSeq> {
        let mut imgs: Vec<Vec<[f32; 3]>> = Vec::with_capacity(pairs.len());
        let mut distinct = 0;
        let moved: Vec<usize> = (1..pairs.len()).filter(|&k| pairs[k].1 != pairs[k - 1].1).collect();
        for (k, &(l, gp)) in pairs.iter().enumerate() {
            if k > 0 && pairs[k - 1] == (l, gp) {
                let prev = imgs[k - 1].clone();
                imgs.push(prev);
            } else {
                imgs.push(lpv_frame(l, gp, blend, bounces)?);
                distinct += 1;
            }
        }
        let at_moves = max_change_at(&imgs, &moved);
        Ok(LpvSeq {
            change: change_stats(&imgs),
            distinct,
            moved,
            at_moves,
            changes: relative_changes(&imgs),
            vs_complete: Vec::new(),
        })
    };
    // The animated mode `mode` (its own pipeline from the first frame) on a sequence of
    // lights with `bounces`: its images, and each against the complete frame's of the same
    // light (the mode's configuration).
    let animated_seq = |lights: &[Light], bounces: Bounces, mode: Animated| -> Result<LpvSeq> {
        let imgs = animated_images(scene, cam, &g, mode.config(Config { bounces, ..cfg }), lights)?;
        let (a, full): (Vec<_>, Vec<_>) = imgs.into_iter().unzip();
        let vs_complete = a
            .iter()
            .zip(&full)
            .map(|(x, y)| Ok(compare_pixels(x, y, cam.width)?.relative_l2))
            .collect::<Result<_>>()?;
        Ok(LpvSeq {
            change: change_stats(&a),
            distinct: a.len(),
            moved: Vec::new(),
            at_moves: 0.0,
            changes: relative_changes(&a),
            vs_complete,
        })
    };
    let ref_seq = |lights: Vec<Light>, bounces: Bounces| -> Result<(f64, f64)> {
        let imgs = lights
            .into_iter()
            .map(|l| {
                let sc = with_light(scene, cam, l);
                crate::reference::render_reference_bounces(&sc, s.spp, REFERENCE_SEED, bounces).map(|r| r.rgb)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(change_stats(&imgs))
    };
    let ks: Vec<usize> = (0..s.frames).collect();
    let one = Bounces::N(1);
    let fitted = cfg.grid;
    let mut out = Vec::new();
    let transport = cfg.transport;
    let mut push = |key: &str, what: String, q: LpvSeq, (reference_change, reference_max_change): (f64, f64)| {
        out.push(FlickerVariant {
            key: key.into(),
            what,
            lpv_change: q.change.0,
            reference_change,
            distinct_lpv_frames: q.distinct,
            lpv_max_change: q.change.1,
            reference_max_change,
            grid_moves: q.moved.len(),
            cascade_moves: Vec::new(),
            lpv_max_change_at_grid_moves: q.at_moves,
            lpv_changes: q.changes,
            grid_move_frames: q.moved,
            transport,
            vs_complete: q.vs_complete,
        })
    };

    // Spot.
    let xs: Vec<f32> = ks.iter().map(|&k| position.x + k as f32 * dx).collect();
    let spot_ref = ref_seq(xs.iter().map(|&x| spot(x)).collect(), one)?;
    push(
        "flicker_ratio",
        "spot moving along x, fitted (static) grid".into(),
        lpv_seq(xs.iter().map(|&x| (spot(x), fitted)).collect(), on, one)?,
        spot_ref,
    );
    let follow =
        |shift: f32| GridPlacement::FitBounds { min: lo + Vec3::X * shift, max: hi + Vec3::X * shift, cells: s.cells };
    push(
        "flicker_ratio_spot_grid_follows_light_unsnapped",
        "spot; grid translated with the spot (unsnapped)".into(),
        lpv_seq(xs.iter().map(|&x| (spot(x), follow(x - position.x))).collect(), on, one)?,
        spot_ref,
    );
    push(
        "flicker_ratio_spot_grid_follows_light_snapped",
        "spot; grid translated with the spot, snapped to whole cells".into(),
        lpv_seq(xs.iter().map(|&x| (spot(x), follow(((x - position.x) / cell).round() * cell))).collect(), on, one)?,
        spot_ref,
    );
    // Texel footprint on the floor (y = lo.y) of the spot's RSM.
    let texel = 2.0 * cutoff_deg.to_radians().tan() * (position.y - lo.y) / s.rsm as f32;
    push(
        "flicker_ratio_spot_rsm_texel_snapped",
        format!("spot; fitted grid; light x quantised to the RSM texel footprint on the floor ({texel:.5})"),
        lpv_seq(
            xs.iter().map(|&x| (spot(position.x + ((x - position.x) / texel).round() * texel), fitted)).collect(),
            on,
            one,
        )?,
        spot_ref,
    );

    // Directional.
    let da = dx / depth;
    let angles: Vec<f32> = ks.iter().map(|&k| k as f32 * da).collect();
    let dir_ref = ref_seq(angles.iter().map(|&a| dir(a)).collect(), one)?;
    push(
        "flicker_ratio_directional",
        "directional light rotating about y, fitted grid".into(),
        lpv_seq(angles.iter().map(|&a| (dir(a), fitted)).collect(), on, one)?,
        dir_ref,
    );
    let view = lpv::rsm::views_for_lights(&[dir(0.0)], (lo, hi))[0];
    let tex_a = 2.0 * view.sx / s.rsm as f32 / depth;
    push(
        "flicker_ratio_directional_rsm_texel_snapped",
        format!("directional; fitted grid; yaw quantised to one RSM texel over the depth ({tex_a:.6} rad)"),
        lpv_seq(angles.iter().map(|&a| (dir((a / tex_a).round() * tex_a), fitted)).collect(), on, one)?,
        dir_ref,
    );

    // Rotating spot: its axis tilts toward +x by SPOT_ROTATION_DEG per frame (about z).
    let tilts: Vec<f32> = ks.iter().map(|&k| (k as f32 * SPOT_ROTATION_DEG).to_radians()).collect();
    let tilt = |a: f32| {
        let (sn, cs) = a.sin_cos();
        let d = Vec3::new(cs * direction.x - sn * direction.y, sn * direction.x + cs * direction.y, direction.z);
        Light::Spot { position, direction: d, cutoff_deg, intensity }
    };
    let rot_ref = ref_seq(tilts.iter().map(|&a| tilt(a)).collect(), one)?;
    push(
        "flicker_ratio_spot_rotating",
        format!("spot rotating by {SPOT_ROTATION_DEG}° per frame about z, fitted grid"),
        lpv_seq(tilts.iter().map(|&a| (tilt(a), fitted)).collect(), on, one)?,
        rot_ref,
    );
    // The animated mode on the three sequences the flicker targets name; then the fast
    // preset's animated mode on the same sequences, against the fast preset's complete
    // frames.
    let animated_what = format!("the animated mode (temporal {ANIMATED_TEMPORAL})");
    let fast_what = format!("the fast preset's animated mode (temporal {ANIMATED_FAST_TEMPORAL})");
    let rotating = format!("spot rotating by {SPOT_ROTATION_DEG}° per frame about z");
    // The three target sequences: the animated keys' suffix, the bounce keys' name, what
    // moves, the lights, the one-bounce reference's changes.
    let sequences = [
        ("", "spot", "spot moving along x", xs.iter().map(|&x| spot(x)).collect::<Vec<_>>(), spot_ref),
        (
            "_directional",
            "directional",
            "directional light rotating about y",
            angles.iter().map(|&a| dir(a)).collect(),
            dir_ref,
        ),
        ("_spot_rotating", "spot_rotating", rotating.as_str(), tilts.iter().map(|&a| tilt(a)).collect(), rot_ref),
    ];
    for (mode, name, what) in [(Animated::Balanced, "", &animated_what), (Animated::Fast, "_fast", &fast_what)] {
        for (key, _, desc, seq, r) in &sequences {
            push(
                &format!("flicker_ratio_animated{name}{key}"),
                format!("{desc}, fitted grid, {what}"),
                animated_seq(seq, one, mode)?,
                *r,
            );
        }
    }
    // All bounces (issue 27) on the three target sequences, complete frames and the
    // animated mode, against the path tracer's all-bounce frames.
    let all = Bounces::All;
    for (_, key, what, seq, _) in &sequences {
        let r = ref_seq(seq.clone(), all)?;
        let pairs = seq.iter().map(|&l| (l, fitted)).collect();
        let complete = lpv_seq(pairs, on, all)?;
        push(&format!("flicker_ratio_bounces_{key}"), format!("{what}, fitted grid, all bounces"), complete, r);
        push(
            &format!("flicker_ratio_animated_bounces_{key}"),
            format!("{what}, fitted grid, {animated_what}, all bounces"),
            animated_seq(seq, all, Animated::Balanced)?,
            r,
        );
    }
    // Point light (the Cornell point scene's: the spot's position + (0.3, −0.4, 0.2), 3 W/sr)
    // moving along +x like the spot, with and without the blend.
    let pnt = |x: f32| Light::Point {
        position: Vec3::new(x + POINT_OFFSET.x, position.y + POINT_OFFSET.y, position.z + POINT_OFFSET.z),
        intensity: Vec3::splat(POINT_INTENSITY),
    };
    let point_ref = ref_seq(xs.iter().map(|&x| pnt(x)).collect(), one)?;
    push(
        "flicker_ratio_point",
        "point light moving along x, fitted grid".into(),
        lpv_seq(xs.iter().map(|&x| (pnt(x), fitted)).collect(), on, one)?,
        point_ref,
    );
    push(
        "flicker_ratio_point_rsm_blend_off",
        "point light moving along x, fitted grid, RSM lattice blend off".into(),
        lpv_seq(xs.iter().map(|&x| (pnt(x), fitted)).collect(), false, one)?,
        point_ref,
    );
    // The three headline sequences without the RSM lattice blend (the default before it).
    push(
        "flicker_ratio_rsm_blend_off",
        "spot moving along x, fitted grid, RSM lattice blend off".into(),
        lpv_seq(xs.iter().map(|&x| (spot(x), fitted)).collect(), false, one)?,
        spot_ref,
    );
    push(
        "flicker_ratio_directional_rsm_blend_off",
        "directional light rotating about y, fitted grid, RSM lattice blend off".into(),
        lpv_seq(angles.iter().map(|&a| (dir(a), fitted)).collect(), false, one)?,
        dir_ref,
    );
    push(
        "flicker_ratio_spot_rotating_rsm_blend_off",
        format!("spot rotating by {SPOT_ROTATION_DEG}° per frame about z, fitted grid, RSM lattice blend off"),
        lpv_seq(tilts.iter().map(|&a| (tilt(a), fitted)).collect(), false, one)?,
        rot_ref,
    );
    out.extend(flicker_camera_moving(scene, cfg, s)?);
    Ok(out)
}

/// A shaded camera image (one RGB per pixel).
type Image = Vec<[f32; 3]>;

/// The animated mode's images of `scene` seen by `cam` (G-buffer `g`) with each light of
/// `lights` in turn (configuration `cfg` with `temporal` frames, one pipeline from the
/// first frame), each beside the complete frame's of the same light (`cfg`, its own
/// pipeline).
fn animated_images(
    scene: &Scene,
    cam: Camera,
    g: &crate::render::Gbuffer,
    (cfg, temporal): (Config, u32),
    lights: &[Light],
) -> Result<Vec<(Image, Image)>> {
    let animated = Config { temporal, ..cfg };
    let mut a = Lpv::with_tuning(animated, Tuning::default())?;
    let mut full = Lpv::with_tuning(cfg, Tuning::default())?;
    let off = cfg.surface_offset_cells(&Tuning::default());
    lights
        .iter()
        .map(|&l| {
            let sc = with_light(scene, cam, l);
            Ok((crate::render::shade(g, &a.compute(&sc)?, off), crate::render::shade(g, &full.compute(&sc)?, off)))
        })
        .collect()
}

/// The animated mode after a jump of the light: the scene's spot held for
/// [`ANIMATED_JUMP`]`.0` frames, then moved by `ANIMATED_JUMP.2` of the scene's extent along
/// x and held for `ANIMATED_JUMP.1` frames; each frame's image against the complete frame's
/// (relative L2), from the first frame after the jump; both with `bounces`, in the animated
/// mode `mode`.
pub fn animated_jump(
    scene: &Scene,
    device: Device,
    s: FlickerSettings,
    bounces: Bounces,
    mode: Animated,
) -> Result<Vec<f64>> {
    let ((position, direction, cutoff_deg, intensity), cam, cfg) = spot_setup(scene, device, s)?;
    let cfg = Config { bounces, ..cfg };
    let (lo, hi) = scene.bounds();
    let (before, after, jump) = ANIMATED_JUMP;
    let spot =
        |x: f32| Light::Spot { position: Vec3::new(x, position.y, position.z), direction, cutoff_deg, intensity };
    let x1 = position.x + jump * (hi.x - lo.x);
    let lights: Vec<Light> = (0..before + after).map(|k| spot(if k < before { position.x } else { x1 })).collect();
    let g = crate::render::gbuffer(&with_light(scene, cam, lights[0]), None)?;
    animated_images(scene, cam, &g, mode.config(cfg), &lights)?
        .iter()
        .skip(before)
        .map(|(a, f)| Ok(compare_pixels(a, f, cam.width)?.relative_l2))
        .collect()
}

/// The frames after a jump until the animated mode's image stays within
/// [`ANIMATED_TOLERANCE`] of the complete frame's (`errors`: [`animated_jump`]'s; the
/// first frame after the jump is 1), `None` if it never does.
pub fn frames_to_converge(errors: &[f64]) -> Option<usize> {
    let last_bad = errors.iter().rposition(|&e| e > ANIMATED_TOLERANCE);
    match last_bad {
        None => Some(1),
        Some(i) if i + 1 < errors.len() => Some(i + 2),
        Some(_) => None,
    }
}

/// The largest of `errors` ([`FlickerVariant::vs_complete`]) once the animated mode has had
/// `2·`[`ANIMATED_TEMPORAL`] frames.
pub fn converged_error(errors: &[f64]) -> f64 {
    errors.iter().skip(2 * ANIMATED_TEMPORAL as usize).copied().fold(0.0, f64::max)
}

/// The pops of a grid that moves against one that does not, over the same frames: the
/// largest `moving.lpv_changes[k] / still.lpv_changes[k]` over the frames `k` where
/// `moving`'s grid moved (0 when it never moved). 1 = a move changes the image no more
/// than the frame's own motion does.
pub fn pop_over(moving: &FlickerVariant, still: &FlickerVariant) -> f64 {
    moving
        .grid_move_frames
        .iter()
        .map(|&k| {
            let b = still.lpv_changes[k - 1];
            if b > 0.0 {
                moving.lpv_changes[k - 1] / b
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max)
}

/// The camera-moving flicker sequences on `scene` (the Cornell box, its first light fixed):
/// [`flicker_camera`] and its look-at point move along [`flicker_camera_direction`] by
/// `s.camera_step_cells` of the finest cascade's cell per frame (the finest of
/// [`CAMERA_CASCADES`] around `cfg`'s fitted grid, whose cell is `1/2^(K−1)` of it). Per
/// frame the LPV image is [`crate::render::shade`] of that frame's G-buffer (a new
/// one per frame, from the moving camera) and the reference
/// [`crate::reference::render_reference`] from the same camera with [`REFERENCE_SEED`]
/// at `s.camera_spp` samples per pixel.
/// Variants: `flicker_ratio_camera_moving` (`K` cascades around the camera, with the
/// library's hysteresis) and `flicker_ratio_camera_moving_fitted_grid` (the single fitted
/// grid, which depends only on the scene and never moves). Nothing but the cascade
/// placement depends on the camera, so a grid is computed only when the placement changes
/// (predicted with [`lpv::cascade::place`] and the same hysteresis, and checked against
/// the computed grid's cascades); the other frames reuse it, with a new G-buffer.
pub fn flicker_camera_moving(scene: &Scene, cfg: Config, s: FlickerSettings) -> Result<Vec<FlickerVariant>> {
    let cam0 = scene.camera.ok_or_else(|| Error::Config("the flicker scene needs a camera".into()))?;
    let light = *scene.lights.first().ok_or_else(|| Error::Config("the flicker scene needs a light".into()))?;
    let (lo, hi) = scene.bounds();
    let outer = cfg.grid_spec(lo, hi)?;
    let finest = outer.cell_size / (1u32 << (CAMERA_CASCADES - 1)) as f32;
    let step = flicker_camera_direction() * (s.camera_step_cells * finest);
    let c0 = flicker_camera(lo, hi, cam0, s.image);
    let scenes: Vec<Scene> = (0..s.frames)
        .map(|k| {
            let d = step * k as f32;
            with_light(scene, Camera { position: c0.position + d, look_at: c0.look_at + d, ..c0 }, light)
        })
        .collect();
    let gbufs = scenes.iter().map(|sc| crate::render::gbuffer(sc, None)).collect::<Result<Vec<_>>>()?;
    let refs = scenes
        .iter()
        .map(|sc| crate::reference::render_reference(sc, s.camera_spp, REFERENCE_SEED).map(|r| r.rgb))
        .collect::<Result<Vec<_>>>()?;
    let (reference_change, reference_max_change) = change_stats(&refs);
    let offset = cfg.surface_offset_cells(&Tuning::default());
    let mut out = Vec::new();
    for (key, what, cascades) in [
        (
            "flicker_ratio_camera_moving",
            format!(
                "camera moving {} finest cell per frame, light fixed, {CAMERA_CASCADES} cascades around the camera \
                 (hysteresis)",
                s.camera_step_cells
            ),
            CAMERA_CASCADES,
        ),
        (
            "flicker_ratio_camera_moving_fitted_grid",
            format!("camera moving {} finest cell per frame, light fixed, the single fitted grid", s.camera_step_cells),
            1,
        ),
    ] {
        let c = Config { cascades, ..cfg };
        let mut lpv = Lpv::new(c)?;
        let mut anchors = lpv::cascade::Anchors::default();
        let (mut imgs, mut distinct, mut moved) = (Vec::with_capacity(s.frames), 0, Vec::new());
        let mut per = vec![0usize; if cascades > 1 { cascades as usize } else { 0 }];
        let mut prev: Option<(Vec<GridSpec>, ShGrid)> = None;
        for (sc, g) in scenes.iter().zip(&gbufs) {
            let specs = lpv::cascade::specs(&c, (lo, hi), sc.camera.as_ref(), &mut anchors)?;
            let changed = match &prev {
                None => true,
                Some((p, _)) => {
                    for (k, (a, b)) in p.iter().zip(&specs).enumerate() {
                        if a != b && k < per.len() {
                            per[k] += 1;
                        }
                    }
                    let ch = *p != specs;
                    if ch {
                        moved.push(imgs.len());
                    }
                    ch
                }
            };
            if changed {
                let grid = lpv.compute(sc)?;
                let got: Vec<GridSpec> = grid.cascades().iter().map(|g| g.spec).collect();
                if got != specs {
                    return Err(Error::Config(format!(
                        "camera-moving flicker: the frame's cascades {got:?} differ from the predicted \
                         placement {specs:?}"
                    )));
                }
                distinct += 1;
                prev = Some((specs, grid));
            }
            let grid = &prev.as_ref().expect("computed on the first frame").1;
            imgs.push(crate::render::shade(g, grid, offset));
        }
        let (lpv_change, lpv_max_change) = change_stats(&imgs);
        out.push(FlickerVariant {
            key: key.into(),
            what,
            lpv_change,
            reference_change,
            distinct_lpv_frames: distinct,
            lpv_max_change,
            reference_max_change,
            grid_moves: moved.len(),
            cascade_moves: per,
            lpv_max_change_at_grid_moves: max_change_at(&imgs, &moved),
            lpv_changes: relative_changes(&imgs),
            grid_move_frames: moved,
            transport: c.transport,
            vs_complete: Vec::new(),
        });
    }
    Ok(out)
}
