//! Light leaking through a wall thinner than a cell: the two-room scene, the lookup and
//! geometry-volume mitigations, and the path-traced reference.

use super::*;

/// An axis-aligned room (interior box).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Room {
    /// Minimum corner of the interior.
    pub lo: Vec3,
    /// Maximum corner of the interior.
    pub hi: Vec3,
}

impl Room {
    /// `per_side²` points on each of the 6 interior faces with the inward normal.
    pub fn surface_samples(&self, per_side: usize) -> Vec<(Vec3, Vec3)> {
        let mut out = Vec::new();
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for (c, sign) in [(self.lo[axis], 1.0), (self.hi[axis], -1.0)] {
                for i in 0..per_side {
                    for j in 0..per_side {
                        let mut p = Vec3::ZERO;
                        p[axis] = c;
                        p[u] = self.lo[u] + (self.hi[u] - self.lo[u]) * (i as f32 + 0.5) / per_side as f32;
                        p[v] = self.lo[v] + (self.hi[v] - self.lo[v]) * (j as f32 + 0.5) / per_side as f32;
                        let mut n = Vec3::ZERO;
                        n[axis] = sign;
                        out.push((p, n));
                    }
                }
            }
        }
        out
    }
}

/// The leak scene: two closed 1×1×1 rooms side by side along x, separated by a wall of
/// thickness `wall` (two faces at `x = ±wall/2`), a spot light in the lit room (x < 0)
/// at `(−0.5, 0.95, 0.5)` aimed at the floor with a 45° cutoff, albedo 0.8 everywhere.
#[derive(Clone, Debug, PartialEq)]
pub struct LeakScene {
    /// The scene.
    pub scene: Scene,
    /// The lit room's interior.
    pub lit: Room,
    /// The dark room's interior.
    pub dark: Room,
    /// Wall thickness.
    pub wall: f32,
}

pub use lpv::scene::shapes::{closed_box, quad};

impl LeakScene {
    /// The two rooms with a wall `wall` thick and `extra` lights added after the spot.
    pub fn new(wall: f32, extra: &[Light]) -> Result<LeakScene> {
        let h = 0.5 * wall;
        let lit = Room { lo: Vec3::new(-1.0, 0.0, 0.0), hi: Vec3::new(-h, 1.0, 1.0) };
        let dark = Room { lo: Vec3::new(h, 0.0, 0.0), hi: Vec3::new(1.0, 1.0, 1.0) };
        let albedo = Vec3::splat(0.8);
        let mut tris = closed_box(lit.lo, lit.hi, albedo);
        tris.extend(closed_box(dark.lo, dark.hi, albedo));
        let mut lights = vec![Light::Spot {
            position: Vec3::new(-0.5, 0.95, 0.5),
            direction: Vec3::NEG_Y,
            cutoff_deg: 45.0,
            intensity: Vec3::splat(10.0),
        }];
        lights.extend_from_slice(extra);
        Ok(LeakScene { scene: Scene::new(tris, lights)?, lit, dark, wall })
    }
}

/// Cell size of the leak grid: 1/8 of a room; the 0.02 wall is 0.16 cell.
pub const LEAK_CELL: f32 = 0.125;
/// Wall thickness of the leak scene.
pub const LEAK_WALL: f32 = 0.02;

/// The leak grid: cells of [`LEAK_CELL`], one padding cell around both rooms; the wall
/// (x = 0) lies in the middle of a cell (`wall_mid_cell`) or on a cell face.
pub fn leak_grid(wall_mid_cell: bool) -> Result<GridSpec> {
    let s = LEAK_CELL;
    let shift = if wall_mid_cell { 0.5 * s } else { 0.0 };
    let dims = [if wall_mid_cell { 19 } else { 18 }, 10, 10];
    GridSpec::new(dims, Vec3::new(-1.0 - s - shift, -s, -s), s)
}

/// How [`irradiance_lookup`] reads the grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lookup {
    /// Offset of the lookup point along the normal, in cells.
    pub offset_cells: f32,
    /// Directional-derivative damping (after CRYENGINE 3's LPV): per channel, scale the
    /// irradiance by `clamp(I(q + h·n) / I(q − h·n), 0, 1)` where `I` is the
    /// interpolated intensity (SH band 0), `q` the lookup point and `h` half a cell. Light
    /// whose intensity grows *behind* the surface came through it and is damped.
    pub derivative_damping: bool,
}

impl Default for Lookup {
    /// Half a cell along the normal, no damping: the plain [`ShGrid::irradiance`] at `p + s/2·n`.
    fn default() -> Self {
        Lookup { offset_cells: 0.5, derivative_damping: false }
    }
}

/// Irradiance (W/m², RGB) at surface point `p` with normal `n`, read as `lookup` says.
pub fn irradiance_lookup(grid: &ShGrid, p: Vec3, n: Vec3, lookup: Lookup) -> Vec3 {
    let s = grid.spec.cell_size;
    let q = p + lookup.offset_cells * s * n;
    let mut e = grid.irradiance(q, n);
    if lookup.derivative_damping {
        let h = 0.5 * s;
        let ahead = grid.radiance_at(q + h * n);
        let behind = grid.radiance_at(q - h * n);
        for c in 0..3 {
            let (a, b) = (ahead[c][0], behind[c][0]);
            let f = if b > 0.0 { (a / b).clamp(0.0, 1.0) } else { 1.0 };
            e[c] *= f;
        }
    }
    e
}

/// A leak measurement: mean irradiance (mean of RGB) on each room's interior surfaces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leak {
    /// Mean irradiance on the lit room's surfaces, W/m².
    pub lit: f64,
    /// Mean irradiance on the dark room's surfaces, W/m².
    pub dark: f64,
}

impl Leak {
    /// `dark / lit`.
    pub fn ratio(&self) -> f64 {
        self.dark / self.lit
    }
}

/// Samples per side of each room face.
pub const LEAK_SAMPLES: usize = 8;

/// Measures the leak in a computed grid of a [`LeakScene`].
pub fn measure_leak(grid: &ShGrid, rooms: &LeakScene, lookup: Lookup) -> Leak {
    let mean = |room: &Room| {
        let pts = room.surface_samples(LEAK_SAMPLES);
        let sum: f64 = pts
            .iter()
            .map(|&(p, n)| {
                irradiance_lookup(grid, p, n, lookup).to_array().iter().map(|&v| v as f64).sum::<f64>() / 3.0
            })
            .sum();
        sum / pts.len() as f64
    };
    Leak { lit: mean(&rooms.lit), dark: mean(&rooms.dark) }
}

/// The leak experiment's frame settings: 256² RSM, 16 steps (two room widths; the gather
/// has no steps), the default transport ([`super::measured_transport`]), occlusion on or
/// off ([`Tuning::occlusion`]).
pub fn leak_config(device: Device, wall_mid_cell: bool, occlusion: bool) -> Result<(Config, Tuning)> {
    leak_config_with(device, wall_mid_cell, occlusion, super::measured_transport())
}

/// [`leak_config`] with the transport `transport`.
pub fn leak_config_with(
    device: Device,
    wall_mid_cell: bool,
    occlusion: bool,
    transport: lpv::Transport,
) -> Result<(Config, Tuning)> {
    let config = Config {
        grid: GridPlacement::Fixed(leak_grid(wall_mid_cell)?),
        rsm_resolution: 256,
        steps: 16,
        device,
        transport,
        ..Config::default()
    };
    Ok((config, Tuning { occlusion, ..Tuning::default() }))
}

impl Lookup {
    /// The plain lookup the renderer uses for a frame of `config` with `tuning`: its offset
    /// ([`lpv::Config::surface_offset_cells`]: 0.75 cells for a grid with two-sided cells,
    /// else 1 for the gather, 0.5 for propagation), no damping.
    pub fn for_config((config, tuning): (Config, Tuning)) -> Lookup {
        Lookup { offset_cells: config.surface_offset_cells(&tuning), derivative_damping: false }
    }
}

/// One leak variant: its JSON key, what it is, and the measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct LeakVariant {
    /// Key in `stability.json`.
    pub key: String,
    /// What was done.
    pub what: String,
    /// The measurement.
    pub leak: Leak,
    /// The transport of the grid it was read from.
    pub transport: lpv::Transport,
    /// How the grid was read.
    pub lookup: Lookup,
}

/// Zero-power lights that only add geometry-volume texels: a point light at the dark
/// room's centre (its 6 faces see every dark-room surface from inside).
pub fn gv_point_in_dark_room() -> Light {
    Light::Point { position: Vec3::new(0.5, 0.5, 0.5), intensity: Vec3::ZERO }
}

/// A zero-irradiance directional light from above (sees only the two roofs of the closed rooms).
pub fn gv_directional_from_above() -> Light {
    Light::Directional { direction: Vec3::new(0.1, -1.0, 0.05), irradiance: Vec3::ZERO }
}

/// Every leak variant on `device`: GV off/on for the wall mid-cell (the headline) and on a
/// cell face, and the mitigations, with the default transport (the gather) read at its own
/// default offset ([`Lookup::for_config`]); the first-step occlusion, which only
/// exists for propagation (the gather never occludes a ray's start cell anyway), on the
/// directional propagation ([`super::PROPAGATION_TRANSPORT`]) with its plain lookup,
/// next to the directional GV off/on for comparison (`…_directional`). The combined
/// variant is measured on the gather, where its first-step occlusion is a no-op.
pub fn leak_variants(device: Device) -> Result<Vec<LeakVariant>> {
    let base = LeakScene::new(LEAK_WALL, &[])?;
    let tr = super::measured_transport();
    let prop = super::PROPAGATION_TRANSPORT;
    let mut out = Vec::new();
    let mut push = |key: &str, what: &str, leak: Leak, transport: lpv::Transport, lookup: Lookup| {
        out.push(LeakVariant { key: key.into(), what: what.into(), leak, transport, lookup })
    };
    let plain = Lookup::for_config(leak_config(device, true, true)?);
    let frame = |scene: &Scene, (c, t): (Config, Tuning)| -> Result<ShGrid> { Lpv::with_tuning(c, t)?.compute(scene) };
    let first_step = |(c, t): (Config, Tuning)| (c, Tuning { occlusion_first_step: true, ..t });

    let off = frame(&base.scene, leak_config(device, true, false)?)?;
    push("leak_ratio_gv_off", "no occlusion, wall mid-cell", measure_leak(&off, &base, plain), tr, plain);
    let on = frame(&base.scene, leak_config(device, true, true)?)?;
    push(
        "leak_ratio_gv_on",
        "GV occlusion (default config), wall mid-cell",
        measure_leak(&on, &base, plain),
        tr,
        plain,
    );
    let (c, t) = leak_config(device, true, true)?;
    let bounced = frame(&base.scene, (Config { bounces: lpv::Bounces::All, ..c }, t))?;
    push(
        "leak_ratio_gv_on_bounces",
        "GV occlusion (default config), wall mid-cell, all bounces",
        measure_leak(&bounced, &base, plain),
        tr,
        plain,
    );
    let off_face = frame(&base.scene, leak_config(device, false, false)?)?;
    push(
        "leak_ratio_gv_off_wall_on_cell_face",
        "no occlusion, wall on a cell face",
        measure_leak(&off_face, &base, plain),
        tr,
        plain,
    );
    let on_face = frame(&base.scene, leak_config(device, false, true)?)?;
    push(
        "leak_ratio_gv_on_wall_on_cell_face",
        "GV occlusion, wall on a cell face",
        measure_leak(&on_face, &base, plain),
        tr,
        plain,
    );

    for (key, d) in [
        ("leak_ratio_gv_on_lookup_offset_0_25_cell", 0.25),
        ("leak_ratio_gv_on_lookup_offset_1_cell", 1.0),
        ("leak_ratio_gv_on_lookup_offset_1_5_cell", 1.5),
    ] {
        let l = Lookup { offset_cells: d, derivative_damping: false };
        push(key, &format!("GV on, lookup at p + {d}·s·n"), measure_leak(&on, &base, l), tr, l);
    }
    let damp = Lookup { derivative_damping: true, ..plain };
    push(
        "leak_ratio_gv_on_derivative_damping",
        "GV on, directional-derivative damping at lookup",
        measure_leak(&on, &base, damp),
        tr,
        damp,
    );
    push(
        "leak_ratio_gv_off_derivative_damping",
        "GV off, directional-derivative damping at lookup",
        measure_leak(&off, &base, damp),
        tr,
        damp,
    );

    // Propagation only: the directional transport, its own plain lookup (half a cell).
    let pplain = Lookup::for_config(leak_config_with(device, true, true, prop)?);
    let d_off = frame(&base.scene, leak_config_with(device, true, false, prop)?)?;
    push(
        "leak_ratio_gv_off_directional",
        "directional propagation, no occlusion, wall mid-cell",
        measure_leak(&d_off, &base, pplain),
        prop,
        pplain,
    );
    let d_on = frame(&base.scene, leak_config_with(device, true, true, prop)?)?;
    push(
        "leak_ratio_gv_on_directional",
        "directional propagation, GV occlusion, wall mid-cell",
        measure_leak(&d_on, &base, pplain),
        prop,
        pplain,
    );
    let first = frame(&base.scene, first_step(leak_config_with(device, true, true, prop)?))?;
    push(
        "leak_ratio_gv_on_occlusion_first_step",
        "directional propagation, GV on, occlusion on the first step too",
        measure_leak(&first, &base, pplain),
        prop,
        pplain,
    );

    let pt = LeakScene::new(LEAK_WALL, &[gv_point_in_dark_room()])?;
    let gv_pt = frame(&pt.scene, leak_config(device, true, true)?)?;
    push(
        "leak_ratio_gv_on_extra_gv_point_view_dark_room",
        "GV on, + zero-intensity point light in the dark room (GV from its 6 faces)",
        measure_leak(&gv_pt, &pt, plain),
        tr,
        plain,
    );
    let dir = LeakScene::new(LEAK_WALL, &[gv_directional_from_above()])?;
    let gv_dir = frame(&dir.scene, leak_config(device, true, true)?)?;
    push(
        "leak_ratio_gv_on_extra_gv_directional_view",
        "GV on, + zero-irradiance directional light from above (sees the roofs only)",
        measure_leak(&gv_dir, &dir, plain),
        tr,
        plain,
    );

    // First-step occlusion is a no-op for the gather; kept in the settings so that the
    // variant is the same set of settings on every transport.
    let both = frame(&pt.scene, first_step(leak_config(device, true, true)?))?;
    let comb = Lookup { offset_cells: 1.0, derivative_damping: true };
    push(
        "leak_ratio_gv_on_combined",
        "GV on + dark-room GV view + first-step occlusion (no-op for the gather) + derivative damping \
         + lookup at 1 cell",
        measure_leak(&both, &pt, comb),
        tr,
        comb,
    );
    Ok(out)
}

/// The surface point of a sample `(p, n)` of a [`Room`] as the tracer sees it (triangle,
/// albedo, normal facing into the room): a ray from `p + 1e-3·n` back along `−n`.
fn surface_at(tracer: &Tracer, p: Vec3, n: Vec3) -> Option<SurfacePoint> {
    tracer.hit(p + 1e-3 * n, -n, u32::MAX).map(|s| SurfacePoint { p, ..s })
}

/// Seed of the path-traced measurements here (leak and flicker).
pub const REFERENCE_SEED: u64 = crate::reference::DEFAULT_SEED;

/// The leak ratio of [`measure_leak`] with the path tracer: the one-bounce indirect
/// irradiance ([`Tracer::indirect_irradiance`], `spp` cosine samples, each with a shadow
/// ray to the light at the bounce point) at the same `per_side²` samples per face
/// (position, inward normal), mean of RGB, averaged per room. Sample `i` of the lit room
/// is stream `i`, of the dark room stream `2³² + i` under `seed`: deterministic.
pub fn measure_leak_reference(rooms: &LeakScene, per_side: usize, spp: u32, seed: u64) -> Leak {
    let tracer = Tracer::new(&rooms.scene);
    let mean = |room: &Room, stream0: u64| {
        let pts = room.surface_samples(per_side);
        let per: Vec<f64> = pts
            .par_iter()
            .enumerate()
            .map(|(i, &(p, n))| match surface_at(&tracer, p, n) {
                Some(s) => {
                    let (e, _) = tracer.indirect_irradiance(&s, spp, seed, stream0 + i as u64);
                    (e.x as f64 + e.y as f64 + e.z as f64) / 3.0
                }
                None => 0.0,
            })
            .collect();
        per.iter().sum::<f64>() / pts.len() as f64
    };
    Leak { lit: mean(&rooms.lit, 0), dark: mean(&rooms.dark, 1 << 32) }
}

/// Samples per reference leak sample point in `lpv stability`.
pub const LEAK_REFERENCE_SPP: u32 = 256;
