//! Monte Carlo ground truth of the compared quantity (`../shared/scenes/FORMAT.md`): the
//! one-bounce indirect outgoing radiance seen by the camera, light → surface → surface →
//! eye, with visibility and without the direct term.
//!
//! For every pixel the primary ray (pinhole, through the pixel centre, [`camera_ray`])
//! finds `x` (two-sided, geometric normal flipped toward the viewer). Each sample draws a
//! cosine-weighted direction around `n_x`, finds the nearest `y` (normal flipped toward
//! `x`) and evaluates `L(y→x) = albedo(y)/π · E_direct(y)`, `E_direct` summed over the
//! lights with a shadow ray each (spot: hard cone edge; point; directional). With the
//! cosine pdf `cos/π` the estimator of `E_ind(x) = ∫ L(y→x) cos θ dω` is `π·L(y→x)`, so a
//! sample of the outgoing radiance is `albedo(x)·albedo(y)/π · E_direct(y)` (W/m²/sr).
//!
//! **Bounces** ([`Bounces`], `lpv reference --bounces N|all`, issue 27): with more than one,
//! the sample continues from `y` as from `x`: `albedo(y)·(E_direct(y) + E_ind(y))` with
//! `E_ind(y)` sampled the same way, to `N` surfaces after `x` or, with `all`, until Russian
//! roulette ends the path (continuation probability the surface's largest albedo channel,
//! clamped to [`RR_MIN`]..=[`RR_MAX`], the throughput divided by it: unbiased). One bounce
//! is the estimator above, bit for bit.
//!
//! Determinism: sample `s` of pixel `p` uses random numbers hashed from `(seed, p, s)`
//! (and the depth) only, rows are computed in parallel with rayon and written in place, so the image does
//! not depend on the thread count. Accumulation is in f64.

use crate::bvh::Bvh;
use glam::Vec3;
use lpv::error::{Error, Result};
use lpv::scene::{Camera, Light, Scene};
use rayon::prelude::*;
use std::f32::consts::PI;
use std::path::Path;
use std::time::Instant;

/// Default seed of [`render_reference`] (`lpv reference`).
pub const DEFAULT_SEED: u64 = 0x5EED_1B0C;

/// How many surfaces after the shaded one a reference path visits: the light's bounces
/// in the indirect term (`lpv reference --bounces`); the library's own type, so that a
/// frame's and its reference's counts are one value.
pub use lpv::Bounces;

/// Smallest continuation probability of the Russian roulette of [`Bounces::All`] (a black
/// surface still continues sometimes, so the estimator stays unbiased for any albedo).
pub const RR_MIN: f32 = 0.05;
/// Largest continuation probability of [`Bounces::All`] (paths end even in white rooms).
pub const RR_MAX: f32 = 0.95;

/// Unit direction of the primary ray through the centre of pixel (`row`, `col`) of `cam`
/// (row 0 at the top, column 0 at the left). The ray starts at `cam.position`.
pub fn camera_ray(cam: &Camera, row: u32, col: u32) -> Vec3 {
    let (f, r, u) = camera_basis(cam);
    let ty = (0.5 * cam.fov_y_deg.to_radians()).tan();
    let tx = ty * cam.width as f32 / cam.height as f32;
    let sx = (2.0 * (col as f32 + 0.5) / cam.width as f32 - 1.0) * tx;
    let sy = (1.0 - 2.0 * (row as f32 + 0.5) / cam.height as f32) * ty;
    (f + r * sx + u * sy).normalize()
}

/// The camera's orthonormal `(forward, right, up)` (right = forward × up, image up).
pub fn camera_basis(cam: &Camera) -> (Vec3, Vec3, Vec3) {
    let f = (cam.look_at - cam.position).normalize();
    let r = f.cross(cam.up).normalize();
    (f, r, r.cross(f))
}

/// A surface point found by a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Position (scene units).
    pub p: Vec3,
    /// Unit geometric normal, flipped toward the ray's origin.
    pub n: Vec3,
    /// Lambertian albedo (linear RGB).
    pub albedo: Vec3,
    /// Triangle index in [`Scene::triangles`].
    pub tri: u32,
}

/// Ray caster over one scene: BVH, lights, and the self-intersection offset.
pub struct Tracer<'a> {
    scene: &'a Scene,
    bvh: Bvh,
    normals: Vec<Vec3>,
    /// Offset of secondary ray origins along the normal (scene units): 1e-5 × the
    /// scene's bounding-box diagonal.
    pub eps: f32,
}

/// splitmix64 finaliser.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Two uniforms in [0, 1) for sample `s` of stream `p` under `seed`.
pub fn uniforms(seed: u64, p: u64, s: u64) -> (f32, f32) {
    let h = mix(mix(seed ^ mix(p)) ^ s);
    let a = (h >> 40) as f32 / (1u64 << 24) as f32;
    let b = ((h >> 8) & 0xFF_FFFF) as f32 / (1u64 << 24) as f32;
    (a, b)
}

/// Cosine-weighted direction around unit `n` from uniforms `(u1, u2)`.
pub fn cosine_direction(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    // Duff et al. 2017 branchless orthonormal basis.
    let sign = 1f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
    let bt = Vec3::new(b, sign + n.y * n.y * a, -n.y);
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    (t * (r * phi.cos()) + bt * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

impl<'a> Tracer<'a> {
    /// Builds the BVH over `scene`'s triangles.
    pub fn new(scene: &'a Scene) -> Tracer<'a> {
        let (lo, hi) = scene.bounds();
        let normals =
            scene.triangles.iter().map(|t| (t.v[1] - t.v[0]).cross(t.v[2] - t.v[0]).normalize_or_zero()).collect();
        Tracer { scene, bvh: Bvh::new(&scene.triangles), normals, eps: 1e-5 * (hi - lo).length() }
    }

    /// Nearest surface along `o + t·d` (`d` unit), ignoring triangle `skip`.
    pub fn hit(&self, o: Vec3, d: Vec3, skip: u32) -> Option<SurfacePoint> {
        let h = self.bvh.closest(o, d, 0.0, f32::INFINITY, skip)?;
        let mut n = self.normals[h.tri as usize];
        if n.dot(d) > 0.0 {
            n = -n;
        }
        Some(SurfacePoint { p: o + d * h.t, n, albedo: self.scene.triangles[h.tri as usize].albedo, tri: h.tri })
    }

    /// Direct irradiance (W/m², RGB) at surface point `s` on the side its normal faces,
    /// from every light with a shadow ray.
    pub fn direct_irradiance(&self, s: &SurfacePoint) -> Vec3 {
        let o = s.p + s.n * self.eps;
        let mut e = Vec3::ZERO;
        for light in &self.scene.lights {
            match *light {
                Light::Point { position, intensity } => e += self.point_light(s, o, position, intensity, None),
                Light::Spot { position, direction, cutoff_deg, intensity } => {
                    let cone = (direction.normalize(), cutoff_deg.to_radians().cos());
                    e += self.point_light(s, o, position, intensity, Some(cone));
                }
                Light::Directional { direction, irradiance } => {
                    let l = -direction.normalize();
                    let c = s.n.dot(l);
                    if c > 0.0 && !self.bvh.occluded(o, l, 0.0, f32::INFINITY, s.tri) {
                        e += irradiance * c;
                    }
                }
            }
        }
        e
    }

    fn point_light(&self, s: &SurfacePoint, o: Vec3, pos: Vec3, i: Vec3, cone: Option<(Vec3, f32)>) -> Vec3 {
        let d = pos - s.p;
        let r2 = d.length_squared();
        let l = d / r2.sqrt();
        let c = s.n.dot(l);
        if c <= 0.0 {
            return Vec3::ZERO;
        }
        if let Some((axis, cos_cut)) = cone {
            if (-l).dot(axis) < cos_cut {
                return Vec3::ZERO;
            }
        }
        let to_light = pos - o;
        let dist = to_light.length();
        if self.bvh.occluded(o, to_light / dist, 0.0, dist * (1.0 - 1e-6), s.tri) {
            return Vec3::ZERO;
        }
        i * (c / r2)
    }

    /// One sample of the one-bounce indirect irradiance `E_ind` (W/m², RGB) at `s` from
    /// uniforms `(u1, u2)`: `π · albedo(y)/π · E_direct(y)` for the cosine-sampled `y`.
    pub fn indirect_sample(&self, s: &SurfacePoint, u1: f32, u2: f32) -> Vec3 {
        let d = cosine_direction(s.n, u1, u2);
        match self.hit(s.p + s.n * self.eps, d, s.tri) {
            Some(y) => y.albedo * self.direct_irradiance(&y),
            None => Vec3::ZERO,
        }
    }

    /// Sample `k` of stream `p` of the indirect irradiance at `s` with `bounces`: the first
    /// surface `y` as [`Tracer::indirect_sample`] from [`uniforms`]`(seed, p, k)` (with one
    /// bounce the same bits), then each further one from uniforms hashed with its depth
    /// (module docs).
    pub fn indirect_sample_bounces(&self, s: &SurfacePoint, seed: u64, p: u64, k: u64, bounces: Bounces) -> Vec3 {
        let (u1, u2) = uniforms(seed, p, k);
        let d = cosine_direction(s.n, u1, u2);
        let Some(mut cur) = self.hit(s.p + s.n * self.eps, d, s.tri) else {
            return Vec3::ZERO;
        };
        let mut weight = cur.albedo;
        let mut total = weight * self.direct_irradiance(&cur);
        for depth in 1u64.. {
            if let Bounces::N(n) = bounces {
                if depth >= n as u64 {
                    break;
                }
            }
            let stream = seed ^ mix(depth);
            if bounces == Bounces::All {
                let q = cur.albedo.max_element().clamp(RR_MIN, RR_MAX);
                if uniforms(stream ^ 0x52_52, p, k).0 >= q {
                    break;
                }
                weight /= q;
            }
            let (v1, v2) = uniforms(stream, p, k);
            let Some(next) = self.hit(cur.p + cur.n * self.eps, cosine_direction(cur.n, v1, v2), cur.tri) else {
                break;
            };
            weight *= next.albedo;
            total += weight * self.direct_irradiance(&next);
            cur = next;
        }
        total
    }

    /// Mean and standard error (W/m², RGB) of `spp` samples of `E_ind` at `s`, stream `p`.
    pub fn indirect_irradiance(&self, s: &SurfacePoint, spp: u32, seed: u64, p: u64) -> (Vec3, Vec3) {
        self.indirect_irradiance_bounces(s, spp, seed, p, Bounces::N(1))
    }

    /// [`Tracer::indirect_irradiance`] with `bounces`.
    pub fn indirect_irradiance_bounces(
        &self,
        s: &SurfacePoint,
        spp: u32,
        seed: u64,
        p: u64,
        bounces: Bounces,
    ) -> (Vec3, Vec3) {
        let (m, v) = self.moments(s, spp, seed, p, bounces);
        (m, (v / spp as f64).map(f64::sqrt).as_vec3())
    }

    /// Mean (f32) and unbiased per-sample variance (f64) of `E_ind` samples.
    fn moments(&self, s: &SurfacePoint, spp: u32, seed: u64, p: u64, bounces: Bounces) -> (Vec3, glam::DVec3) {
        let mut sum = glam::DVec3::ZERO;
        let mut sq = glam::DVec3::ZERO;
        for k in 0..spp {
            let e = self.indirect_sample_bounces(s, seed, p, k as u64, bounces).as_dvec3();
            sum += e;
            sq += e * e;
        }
        let n = spp as f64;
        let mean = sum / n;
        let var = if spp > 1 { ((sq - sum * mean) / (n - 1.0)).max(glam::DVec3::ZERO) } else { glam::DVec3::ZERO };
        (mean.as_vec3(), var)
    }
}

/// Noise statistics of a reference image, all from the per-pixel sample variance.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StdError {
    /// Mean over pixels and channels of the per-pixel standard error (W/m²/sr).
    pub mean_pixel: f64,
    /// Standard error of the image mean over all pixels and channels (W/m²/sr).
    pub image_mean: f64,
    /// Expected relative L2 distance of the image from the exact one,
    /// `√(Σ se²)/‖image‖₂` (dimensionless): the noise floor of [`crate::compare`] against it.
    pub relative_l2: f64,
    /// Image mean over all pixels and channels (W/m²/sr), for scale.
    pub mean_value: f64,
}

/// A reference image: linear RGB outgoing indirect radiance, W/m²/sr.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// Row-major RGB, row 0 at the top.
    pub rgb: Vec<[f32; 3]>,
    /// Samples per pixel.
    pub spp: u32,
    /// Wall-clock seconds (BVH build included).
    pub seconds: f64,
    /// Noise statistics.
    pub std_error: StdError,
    /// The light's bounces in the indirect term.
    pub bounces: Bounces,
}

/// Renders the one-bounce reference of `scene` through its camera at `spp` samples per
/// pixel. Errors: no camera ([`Error::SceneJson`]-like [`Error::Config`]), `spp == 0`.
pub fn render_reference(scene: &Scene, spp: u32, seed: u64) -> Result<Reference> {
    render_reference_bounces(scene, spp, seed, Bounces::N(1))
}

/// [`render_reference`] with the light's `bounces` in the indirect term (module docs).
pub fn render_reference_bounces(scene: &Scene, spp: u32, seed: u64, bounces: Bounces) -> Result<Reference> {
    let cam =
        scene.camera.ok_or_else(|| Error::Config("the scene has no camera: the reference renders its view".into()))?;
    if spp == 0 {
        return Err(Error::Config("spp must be at least 1".into()));
    }
    let t0 = Instant::now();
    let tracer = Tracer::new(scene);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let rows: Vec<Vec<([f32; 3], [f64; 3])>> = (0..h)
        .into_par_iter()
        .map(|row| {
            (0..w)
                .map(|col| {
                    let d = camera_ray(&cam, row as u32, col as u32);
                    let Some(x) = tracer.hit(cam.position, d, u32::MAX) else {
                        return ([0.0; 3], [0.0; 3]);
                    };
                    let (e, var) = tracer.moments(&x, spp, seed, (row * w + col) as u64, bounces);
                    let a = x.albedo / PI;
                    let ad = a.as_dvec3();
                    ((a * e).to_array(), (var * ad * ad / spp as f64).to_array())
                })
                .collect()
        })
        .collect();
    let mut rgb = Vec::with_capacity(w * h);
    let (mut se_sum, mut var_sum, mut sq, mut sum) = (0f64, 0f64, 0f64, 0f64);
    for (v, var) in rows.into_iter().flatten() {
        rgb.push(v);
        for c in 0..3 {
            se_sum += var[c].sqrt();
            var_sum += var[c];
            sq += (v[c] as f64).powi(2);
            sum += v[c] as f64;
        }
    }
    let n = (3 * w * h) as f64;
    let std_error = StdError {
        mean_pixel: se_sum / n,
        image_mean: var_sum.sqrt() / n,
        relative_l2: if sq > 0.0 { (var_sum / sq).sqrt() } else { 0.0 },
        mean_value: sum / n,
    };
    let seconds = t0.elapsed().as_secs_f64();
    Ok(Reference { width: cam.width, height: cam.height, rgb, spp, seconds, std_error, bounces })
}

/// File name of the reference image in an output directory.
pub const EXR_FILE: &str = "reference.exr";
/// File name of the reference's tonemapped preview ([`crate::image`] exposure).
pub const PNG_FILE: &str = "reference.png";
/// The `bounces` value of `reference.json` and the oracle's `grid.json`: `N` or `"all"`;
/// `None` for one bounce (the files of before have no key).
pub fn bounces_json(bounces: Bounces) -> Option<serde_json::Value> {
    match bounces {
        Bounces::N(1) => None,
        Bounces::N(n) => Some(serde_json::json!(n)),
        Bounces::All => Some(serde_json::json!("all")),
    }
}

/// The `units` string of `reference.json` and `render.json` for an image of `bounces`.
pub fn units_of(bounces: Bounces) -> String {
    match bounces {
        Bounces::N(1) => "one-bounce indirect outgoing radiance, W/m^2/sr, linear RGB".to_string(),
        b => format!("indirect outgoing radiance of {} bounces, W/m^2/sr, linear RGB", b.name()),
    }
}

/// File name of the reference metadata in an output directory.
pub const JSON_FILE: &str = "reference.json";

/// Writes `DIR/reference.exr` (RGB f32, W/m²/sr), `DIR/reference.png` (preview) and `DIR/reference.json` (`spp`,
/// `seconds`, `std_error`, `width`, `height`, `seed`, `units`, and `bounces` where more than one).
pub fn write_reference(r: &Reference, seed: u64, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Io { path: dir.to_owned(), source })?;
    crate::image::write_rgb_exr(&dir.join(EXR_FILE), r.width, r.height, &r.rgb)?;
    crate::image::write_preview_png(&dir.join(PNG_FILE), r.width, r.height, &r.rgb)?;
    let units = units_of(r.bounces);
    let mut json = serde_json::json!({
        "spp": r.spp,
        "seconds": r.seconds,
        "std_error": r.std_error,
        "width": r.width,
        "height": r.height,
        "seed": seed,
        "threads": rayon::current_num_threads(),
        "units": units,
        "exr": EXR_FILE,
    });
    if let Some(b) = bounces_json(r.bounces) {
        json["bounces"] = b;
    }
    let path = dir.join(JSON_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&json).expect("JSON"))
        .map_err(|source| Error::Io { path, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lpv::scene::Triangle;

    #[test]
    fn camera_rows_and_columns() {
        let cam = Camera { position: Vec3::ZERO, look_at: -Vec3::Z, up: Vec3::Y, fov_y_deg: 90.0, width: 4, height: 2 };
        let top_left = camera_ray(&cam, 0, 0);
        assert!(top_left.y > 0.0 && top_left.x < 0.0 && top_left.z < 0.0);
        let bottom_right = camera_ray(&cam, 1, 3);
        assert!(bottom_right.y < 0.0 && bottom_right.x > 0.0);
        // Pixel centres: the top row's centre is half a pixel below the edge (tan 45° = 1).
        let d = camera_ray(&cam, 0, 1);
        assert!((d.y / -d.z - 0.5).abs() < 1e-6, "{d}");
        assert!((d.x / -d.z + 0.5).abs() < 1e-6, "{d}");
    }

    #[test]
    fn cosine_directions_have_the_cosine_mean() {
        let n = Vec3::new(0.3, -0.8, 0.52).normalize();
        let m = 20000;
        let mut mean_cos = 0.0;
        for k in 0..m {
            let (a, b) = uniforms(1, 2, k);
            let d = cosine_direction(n, a, b);
            assert!((d.length() - 1.0).abs() < 1e-5 && d.dot(n) >= -1e-6);
            mean_cos += d.dot(n) as f64 / m as f64;
        }
        // E[cos] under the pdf cos/π is 2/3.
        assert!((mean_cos - 2.0 / 3.0).abs() < 0.01, "{mean_cos}");
    }

    #[test]
    fn direct_irradiance_of_a_point_light_and_its_shadow() {
        let quad = |y: f32, s: f32| {
            let a = Vec3::splat(0.5);
            vec![
                Triangle { v: [Vec3::new(-s, y, -s), Vec3::new(s, y, -s), Vec3::new(s, y, s)], albedo: a },
                Triangle { v: [Vec3::new(-s, y, -s), Vec3::new(s, y, s), Vec3::new(-s, y, s)], albedo: a },
            ]
        };
        let light = Light::Point { position: Vec3::new(0.0, 2.0, 0.0), intensity: Vec3::splat(4.0) };
        let scene = Scene::new(quad(0.0, 5.0), vec![light]).unwrap();
        let t = Tracer::new(&scene);
        let s = t.hit(Vec3::new(1.0, 1.0, 0.0), -Vec3::Y, u32::MAX).unwrap();
        let e = t.direct_irradiance(&s);
        // I cos / r² with r² = 5, cos = 2/√5.
        let want = 4.0 * (2.0 / 5f32.sqrt()) / 5.0;
        assert!((e.x - want).abs() < 1e-5 * want, "{e} vs {want}");
        let mut tris = quad(0.0, 5.0);
        tris.extend(quad(1.0, 0.2));
        let scene = Scene::new(tris, vec![light]).unwrap();
        let t = Tracer::new(&scene);
        let s = t.hit(Vec3::new(0.0, 0.5, 0.0), -Vec3::Y, u32::MAX).unwrap();
        assert_eq!(t.direct_irradiance(&s), Vec3::ZERO);
        // The back of the floor is not lit.
        let s = t.hit(Vec3::new(1.0, -1.0, 0.0), Vec3::Y, u32::MAX).unwrap();
        assert_eq!(t.direct_irradiance(&s), Vec3::ZERO);
    }
}
