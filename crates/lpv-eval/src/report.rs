//! `lpv report DIR`: turns what `scripts/report.sh` measured into the documentation's
//! figures — `docs/img/cornell_compare.png`, `docs/img/cornell_directional_compare.png` and
//! the tables between marker comments (`<!-- report:begin NAME -->` …
//! `<!-- report:end NAME -->`) in `README.md` and `docs/`.
//!
//! It measures nothing itself: it reads, under `DIR`, `bench.json` (`lpv bench --json`),
//! `stability/stability.json` (`lpv stability`), `sweep/sweep.csv` (`lpv sweep`) and, per
//! scene `S` ([`SCENES`]: `cornell`, `conference`, `sponza` in the accuracy tables;
//! [`SURFACE_SCENES`]: `cornell`, `cornell_point`, `cornell_directional` in the table of
//! surfaces by light type), `S/reference/reference.json` and one directory per
//! configuration `S/renders/NN-NAME/` holding `indirect.exr` and `render.json` (`lpv
//! render`), `compare.json` (`lpv compare --json`), `label.txt` (the table's row label) and
//! `grid/grid.json` (`lpv grid --repeat`: the median warm frame; absent for a grid read
//! with `--from-grid`, e.g. the oracle's, which has no frame time; `grid_2/`, `grid_3/`:
//! more runs of the same, timed alternately with the yardstick's, the row's frame being
//! its median run); the first row (`00-…`)
//! is the default configuration, the one the pictures and the README's caption show. A
//! `compare.json` without `blocks_off` (measured before that metric) shows "—" in its
//! column. A missing input leaves its tables as they are and says so; a missing marker is
//! an error naming the file. [`BLOCKS`] lists every block it writes.

use crate::image::{preview_exposure, read_rgb_exr, srgb, write_png_rgb8, RgbImage};
use lpv::error::{Error, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Width in pixels of the gap between the two images of the comparison picture.
const GAP: u32 = 4;

/// The scenes of the accuracy tables (and the README's headline), the directory names under
/// `DIR`: the Cornell box with its spot light, the conference room, Dabrovic Sponza.
pub const SCENES: [&str; 3] = ["cornell", "conference", "sponza"];

/// The scenes of the table of surfaces by light type (issue 26), with their light: the
/// Cornell box lit by its spot (`scenes/cornell_spot.json`), a point light
/// (`cornell_point.json`) and a directional light (`cornell_directional.json`).
pub const SURFACE_SCENES: [(&str, &str); 3] =
    [("cornell", "spot"), ("cornell_point", "point"), ("cornell_directional", "directional")];

/// The scenes of the bounces table (issue 27): the directories `DIR/{name}_bounces`, each
/// measured against its all-bounce reference (`lpv reference --bounces all`), with the
/// shares `share_2.json` / `share_all.json` (`lpv compare` of the scene's one-bounce
/// reference against its two- / all-bounce one).
pub const BOUNCE_SCENES: [&str; 5] = ["cornell", "cornell_point", "cornell_directional", "conference", "sponza"];

/// Every marker block `lpv report` writes, as `(file, block)`.
pub const BLOCKS: [(&str, &str); 12] = [
    ("README.md", "picture-caption"),
    ("README.md", "headline"),
    ("docs/ACCURACY.md", "accuracy-table"),
    ("docs/ACCURACY.md", "sweep-front"),
    ("docs/ACCURACY.md", "surfaces"),
    ("docs/ACCURACY.md", "bounces"),
    ("docs/PERFORMANCE.md", "bench-device"),
    ("docs/PERFORMANCE.md", "bench-table"),
    ("docs/PERFORMANCE.md", "bench-scaling"),
    ("docs/STABILITY.md", "stability-energy"),
    ("docs/STABILITY.md", "stability-leak"),
    ("docs/STABILITY.md", "stability-flicker"),
];

fn read_json(path: &Path) -> Option<Value> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Replaces the lines between `<!-- report:begin NAME -->` and `<!-- report:end NAME -->`
/// of `text` by `content` (the marker lines stay).
pub fn replace_block(text: &str, name: &str, content: &str) -> std::result::Result<String, String> {
    let (begin, end) = (format!("<!-- report:begin {name} -->"), format!("<!-- report:end {name} -->"));
    let b = text.find(&begin).ok_or_else(|| format!("marker '{begin}' missing"))?;
    let e = text[b..].find(&end).map(|e| b + e).ok_or_else(|| format!("marker '{end}' missing after its begin"))?;
    let mut out = String::with_capacity(text.len() + content.len());
    out.push_str(&text[..b + begin.len()]);
    out.push('\n');
    out.push_str(content.trim_end_matches('\n'));
    out.push('\n');
    out.push_str(&text[e..]);
    Ok(out)
}

/// One rendered configuration of one scene.
struct Row {
    dir: PathBuf,
    label: String,
    render: Value,
    compare: Value,
    /// `grid.json` of `lpv grid --repeat` with the same options, when measured.
    frame: Option<Value>,
}

impl Row {
    /// The median warm frame (ms, `lpv grid --repeat`'s total), where measured.
    fn total_ms(&self) -> Option<f64> {
        self.frame.as_ref().and_then(total_ms)
    }

    /// [`Row::total_ms`] as the tables print it.
    fn frame_ms(&self) -> String {
        self.total_ms().map_or("—".into(), |ms| format!("{ms:.1}"))
    }

    /// Whether the grid was read from a directory (`lpv render --from-grid`, e.g. the
    /// oracle's) rather than computed: no frame time, no steps.
    fn grid_read(&self) -> bool {
        self.render["grid_source"] == "from_grid"
    }

    /// The frame over the yardstick's `y` (ms, [`yardstick_ms`]) of the same run.
    fn over(&self, y: Option<f64>) -> String {
        match (self.total_ms(), y) {
            (Some(ms), Some(y)) if y > 0.0 => format!("{:.1}×", ms / y),
            _ => "—".into(),
        }
    }
}

/// The yardstick's median warm frame among a scene's rows (the row labelled "yardstick":
/// classic LPV, the directional propagation at 16 cells and 16 steps, sharing the RSM and
/// injection of the other rows).
fn yardstick_ms(rows: &[Row]) -> Option<f64> {
    rows.iter().find(|r| r.label.contains("yardstick")).and_then(Row::total_ms)
}

fn rows(scene_dir: &Path) -> Vec<Row> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(scene_dir.join("renders"))
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir()).collect())
        .unwrap_or_default();
    dirs.sort();
    dirs.iter()
        .filter_map(|d| {
            let label = std::fs::read_to_string(d.join("label.txt")).ok()?.trim().to_string();
            Some(Row {
                dir: d.clone(),
                label,
                render: read_json(&d.join("render.json"))?,
                compare: read_json(&d.join("compare.json"))?,
                frame: median_run(d),
            })
        })
        .collect()
}

/// A `grid.json`'s frame (ms, `lpv grid --repeat`'s total).
fn total_ms(grid: &Value) -> Option<f64> {
    grid["stats"]["timings_ms"]["total"].as_f64()
}

/// The `grid.json` of a row's median run: `grid/`, and `grid_2/`, `grid_3/` where measured
/// (the runs' totals sorted, the middle one; of two, the first).
fn median_run(row: &Path) -> Option<Value> {
    let mut runs: Vec<(f64, Value)> = ["grid", "grid_2", "grid_3"]
        .iter()
        .filter_map(|g| read_json(&row.join(g).join("grid.json")))
        .filter_map(|v| Some((total_ms(&v)?, v)))
        .collect();
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mid = runs.len().saturating_sub(1) / 2;
    (!runs.is_empty()).then(|| runs.swap_remove(mid).1)
}

fn num(v: &Value, digits: usize) -> String {
    v.as_f64().map_or("—".into(), |x| format!("{x:.digits$}"))
}

/// `compare.json`'s share of blocks off as a percentage; "—" where absent (measured before
/// the metric) or not a number.
fn blocks_off(compare: &Value) -> String {
    compare["blocks_off"].as_f64().filter(|x| x.is_finite()).map_or("—".into(), |x| format!("{:.1} %", 100.0 * x))
}

/// "Measured on … by scripts/report.sh" line of every generated table.
fn provenance(bench: Option<&Value>) -> String {
    let (cpu, threads) = bench.map_or(("this machine".to_string(), String::new()), |b| {
        (b["host_cpu"].as_str().unwrap_or("?").to_string(), format!(", {} threads", b["host_threads"]))
    });
    format!(
        "*Measured {} on {cpu}{threads} (OpenCL: PoCL CPU device) by `scripts/report.sh`.*",
        super::bench::utc_date()
    )
}

fn accuracy_table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| configuration | grid dims | steps | relative L2 | energy ratio | blocks off | p50 | p90 | frame ms | × yardstick \
         |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    let y = yardstick_ms(rows);
    for r in rows {
        let (c, st) = (&r.compare, &r.render["settings"]);
        let dims = r.render["grid_dims"]
            .as_array()
            .map_or("—".into(), |d| d.iter().map(|v| v.to_string()).collect::<Vec<_>>().join("×"));
        s += &format!(
            "| {} | {dims} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.label,
            if st["formulation"] == "gather" || r.grid_read() { "—".to_string() } else { st["steps"].to_string() },
            num(&c["relative_l2"], 3),
            num(&c["energy_ratio"], 3),
            blocks_off(c),
            num(&c["p50"], 2),
            num(&c["p90"], 2),
            r.frame_ms(),
            r.over(y)
        );
    }
    s
}

/// The README's one table: the default and the fast preset of every scene, with their
/// frames over the scene's yardstick.
fn headline(scenes: &[(&str, Vec<Row>, Option<Value>)]) -> String {
    let mut s = String::from(
        "| scene | configuration | relative L2 | energy ratio | frame ms | × yardstick |\n|---|---|---|---|---|---|\n",
    );
    for (name, rows, _) in scenes {
        let y = yardstick_ms(rows);
        for r in rows.iter().take(2) {
            s += &format!(
                "| {name} | {} | {} | {} | {} | {} |\n",
                r.label,
                num(&r.compare["relative_l2"], 3),
                num(&r.compare["energy_ratio"], 3),
                r.frame_ms(),
                r.over(y)
            );
        }
    }
    s
}

/// The table of surfaces by light type (issue 26): per scene of [`SURFACE_SCENES`] with
/// rows, its default (the first row), the yardstick and the grids read from a directory
/// (the oracle's).
fn surfaces(scenes: &[(&str, Vec<Row>, Option<Value>)]) -> String {
    let mut s = String::from(
        "| scene | light | configuration | relative L2 | energy ratio | blocks off |\n|---|---|---|---|---|---|\n",
    );
    for (name, rows, _) in scenes {
        let light = SURFACE_SCENES.iter().find(|(n, _)| n == name).map_or("?", |(_, l)| l);
        for (i, r) in rows.iter().enumerate() {
            if i == 0 || r.label.contains("yardstick") || r.grid_read() {
                s += &format!(
                    "| {name} | {light} | {} | {} | {} | {} |\n",
                    r.label,
                    num(&r.compare["relative_l2"], 3),
                    num(&r.compare["energy_ratio"], 3),
                    blocks_off(&r.compare)
                );
            }
        }
    }
    s
}

/// The share of the light that `b` bounces add to one (`"2"` or `"all"`): from
/// `DIR/{name}_bounces/share_{b}.json`, whose energy ratio `r` is the one-bounce reference's
/// over the `b`-bounce one's: `1/r − 1`; "—" where not measured.
fn bounce_share(dir: &Path, name: &str, b: &str) -> String {
    read_json(&dir.join(format!("{name}_bounces/share_{b}.json")))
        .and_then(|v| v["energy_ratio"].as_f64())
        .filter(|r| *r > 0.0)
        .map_or("—".into(), |r| format!("+{:.0} %", 100.0 * (1.0 / r - 1.0)))
}

/// The bounces table (issue 27): per scene of [`BOUNCE_SCENES`] with rows, every row
/// against the all-bounce reference, its frame over the first row's (one bounce); then the
/// share of the light the second and all bounces add, by scene.
fn bounces(dir: &Path, scenes: &[(&str, Vec<Row>, Option<Value>)]) -> String {
    let mut s = String::from(
        "| scene | configuration | relative L2 | energy ratio | blocks off | frame ms | × its one-bounce frame |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for (name, rows, _) in scenes {
        // Each row's one-bounce frame: the first row's, or the animated one-bounce row's
        // for an animated row.
        let one =
            |animated: bool| rows.iter().find(|r| r.label.contains("--temporal") == animated).and_then(Row::total_ms);
        for r in rows {
            let animated = r.label.contains("--temporal");
            let over = match (r.total_ms(), one(animated)) {
                (Some(a), Some(b)) if b > 0.0 => format!("{:.2}×", a / b),
                _ => "—".into(),
            };
            s += &format!(
                "| {name} | {} | {} | {} | {} | {} | {over} |\n",
                r.label,
                num(&r.compare["relative_l2"], 3),
                num(&r.compare["energy_ratio"], 3),
                blocks_off(&r.compare),
                r.frame_ms(),
            );
        }
    }
    s += "\nThe share of the light the bounces add (the path tracer's energy, all bounces or two, over one \
          bounce's):\n\n| scene | the second bounce adds | all bounces add |\n|---|---|---|\n";
    for (name, _, _) in scenes {
        s += &format!("| {name} | {} | {} |\n", bounce_share(dir, name, "2"), bounce_share(dir, name, "all"));
    }
    s
}

/// Every reference's samples and stated noise (its relative L2 standard error).
fn references(scenes: &[(&str, Vec<Row>, Option<Value>)]) -> String {
    let parts: Vec<String> = scenes
        .iter()
        .filter_map(|(name, _, r)| {
            let r = r.as_ref()?;
            Some(format!("{name} {} spp (noise {})", r["spp"], num(&r["std_error"]["relative_l2"], 3)))
        })
        .collect();
    format!("References: {}.", parts.join(", "))
}

/// The sweep's Pareto front, fastest first.
fn sweep_front(rows: &[crate::sweep::SweepRow]) -> String {
    let mut s = String::from(
        "| transport | grid | cascades | directions | steps | RSM | occlusion | frame ms | relative L2 | energy ratio \
         | grid L2 |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut front: Vec<_> = rows.iter().filter(|r| r.pareto).collect();
    front.sort_by(|a, b| a.ms.total_cmp(&b.ms));
    for r in front {
        let dirs = if r.directions > 0 {
            let kind = if r.probes {
                " probes"
            } else if r.rotation {
                " rotated"
            } else {
                " full march"
            };
            format!("{}{kind}", r.directions)
        } else {
            "—".into()
        };
        let steps = if r.transport == lpv::Transport::Gather { "—".to_string() } else { r.steps.to_string() };
        s += &format!(
            "| {} | {} | {} | {dirs} | {steps} | {} | {} | {:.1} | {:.3} | {:.3} | {} |\n",
            r.transport.name(),
            r.grid,
            r.cascades,
            r.rsm,
            if r.occlusion { "on" } else { "off" },
            r.ms,
            r.metrics.relative_l2,
            r.metrics.energy_ratio,
            r.grid_relative_l2.map_or("—".into(), |g| format!("{g:.3}"))
        );
    }
    s
}

/// The benchmark's device, host, configuration and this machine's ceilings.
fn bench_device(b: &super::bench::BenchReport) -> String {
    format!(
        "| device | host | OpenCL frames | CPU-twin frames | triad GB/s | FMA GFLOP/s | gathered G floats/s \
         | row-loaded G floats/s |\n\
         |---|---|---|---|---|---|---|---|\n\
         | {} | {} ({} threads) | median of {} | median of {} | {:.1} | {:.0} | {:.1} | {:.1} |\n",
        b.device,
        b.host_cpu,
        b.host_threads,
        b.cl_frames,
        b.cpu_frames,
        b.peak_gbs,
        b.peak_gflops,
        b.peak_gather_gfloats,
        b.peak_row_gfloats
    )
}

/// How the OpenCL cost grows with texels, cells and triangles.
fn bench_scaling(b: &super::bench::BenchReport) -> String {
    let mut s = String::new();
    if let Some(scene) = &b.scaling_scene {
        s += &format!(
            "**RSM resolution** ({scene}):\n\n| RSM | texels | rsm ms | inject ms | ns per texel |\n\
             |---|---|---|---|---|\n"
        );
        for r in &b.rsm_scaling {
            s += &format!(
                "| {} | {:.0} | {:.2} | {:.2} | {:.2} |\n",
                r.resolution, r.texels, r.rsm_ms, r.inject_ms, r.ns_per_texel
            );
        }
        s += &format!(
            "\n**Grid size** ({scene}; the transport's ms per step, one step for the gather):\n\n\
             | grid | cells | ms | ns per cell |\n|---|---|---|---|\n"
        );
        for g in &b.grid_scaling {
            s += &format!("| {} | {:.0} | {:.2} | {:.1} |\n", g.grid, g.cells, g.ms_per_step, g.ns_per_cell_step);
        }
    }
    if !b.triangle_scaling.is_empty() {
        s += "\n**Triangles** (RSM at 512²):\n\n| scene | triangles | rsm ms | ns per triangle |\n|---|---|---|---|\n";
        for t in &b.triangle_scaling {
            s += &format!("| {} | {} | {:.2} | {:.1} |\n", t.scene, t.triangles, t.rsm_ms, t.ns_per_triangle);
        }
    }
    if !b.read.is_empty() {
        s += &format!(
            "\n**The read** (`ShGrid::irradiance_at_surface` on the default grid, one thread, {} points uniform \
             in the grid with random normals; 2 bands: the same grid without its band 2):\n\n\
             | scene | bands | ns per shaded point |\n|---|---|---|\n",
            super::bench::READ_POINTS
        );
        for r in &b.read {
            s += &format!("| {} | {} | {:.1} |\n", r.scene, r.bands, r.ns_per_point);
        }
    }
    s
}

/// The scalar figures of `stability.json` whose keys `keep` selects, with their
/// explanation where the file has one.
fn stability_rows(st: &Value, keep: impl Fn(&str) -> bool) -> String {
    let mut s = String::from("| `stability.json` key | value | what |\n|---|---|---|\n");
    let what = |k: &str| {
        ["leak_detail", "flicker_detail"].iter().find_map(|d| st[d][k]["what"].as_str()).unwrap_or("").to_string()
    };
    if keep("flux_gain_per_step") {
        if let Some(g) = st.get("flux_gain_per_step") {
            s += &format!(
                "| `flux_gain_per_step` | [{}, {}] over {} steps | one VPL in an empty grid, no occlusion |\n",
                num(&g["min"], 9),
                num(&g["max"], 9),
                g["steps"]
            );
        }
    }
    for (k, v) in st.as_object().into_iter().flatten() {
        if keep(k) && (v.is_number() || v.is_boolean()) && k != "flicker_frames" {
            let val = if v.is_boolean() { v.to_string() } else { num(v, 4) };
            s += &format!("| `{k}` | {val} | {} |\n", what(k));
        }
    }
    s
}

/// Reference (left) | gap | LPV (right), both at the reference's preview exposure.
fn side_by_side(a: &RgbImage, b: &RgbImage, path: &Path) -> Result<()> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(Error::Config(format!(
            "comparison picture: images differ in size ({}×{} vs {}×{})",
            a.width, a.height, b.width, b.height
        )));
    }
    let k = preview_exposure(&a.rgb);
    let w = 2 * a.width + GAP;
    let mut bytes = vec![255u8; (w * a.height * 3) as usize];
    for y in 0..a.height {
        for x in 0..a.width {
            let i = (y * a.width + x) as usize;
            for (img, x0) in [(a, 0), (b, a.width + GAP)] {
                let o = ((y * w + x0 + x) * 3) as usize;
                for c in 0..3 {
                    bytes[o + c] = srgb(img.rgb[i][c] * k);
                }
            }
        }
    }
    write_png_rgb8(path, w, a.height, &bytes)
}

/// Regenerates the figures under `repo` (the repository root) from the measurements in
/// `dir`; returns what it did, one line per item.
pub fn run(dir: &Path, repo: &Path) -> Result<Vec<String>> {
    let mut log = Vec::new();
    let bench = read_json(&dir.join("bench.json"));
    let stability = read_json(&dir.join("stability/stability.json"));
    let measured = |s: &'static str| (s, rows(&dir.join(s)), read_json(&dir.join(s).join("reference/reference.json")));
    let scenes: Vec<(&str, Vec<Row>, Option<Value>)> = SCENES.iter().map(|&s| measured(s)).collect();
    let surface_scenes: Vec<(&str, Vec<Row>, Option<Value>)> =
        SURFACE_SCENES.iter().map(|&(s, _)| measured(s)).filter(|(_, r, _)| !r.is_empty()).collect();
    let bounce_scenes: Vec<(&str, Vec<Row>, Option<Value>)> = BOUNCE_SCENES
        .iter()
        .map(|&s| {
            let d = dir.join(format!("{s}_bounces"));
            (s, rows(&d), read_json(&d.join("reference/reference.json")))
        })
        .filter(|(_, r, _)| !r.is_empty())
        .collect();
    let prov = provenance(bench.as_ref());
    let mut blocks: Vec<(&str, &str, String)> = Vec::new();
    let with_prov = |t: String| format!("{t}\n{prov}");
    if scenes.iter().any(|(_, r, _)| !r.is_empty()) {
        blocks.push(("README.md", "headline", with_prov(format!("{}\n{}", headline(&scenes), references(&scenes)))));
        let mut t = String::new();
        for (name, rows, reference) in &scenes {
            if !rows.is_empty() {
                let spp = reference.as_ref().map_or("?".into(), |r| r["spp"].to_string());
                t += &format!("**{name}** (against a {spp}-spp `lpv reference`):\n\n{}\n", accuracy_table(rows));
            }
        }
        blocks.push(("docs/ACCURACY.md", "accuracy-table", with_prov(format!("{t}{}", references(&scenes)))));
        if let Some(first) = scenes[0].1.first() {
            let caption = format!(
                "*Cornell box (`scenes/cornell_spot.json`), one-bounce indirect radiance: path tracer (`lpv \
                 reference`, left) beside `lpv render` with the defaults (right), same exposure; relative L2 {}, \
                 energy ratio {}.*",
                num(&first.compare["relative_l2"], 3),
                num(&first.compare["energy_ratio"], 3)
            );
            blocks.push(("README.md", "picture-caption", caption));
        }
    } else {
        log.push(format!("no renders under {}: accuracy tables left as they are", dir.display()));
    }
    if surface_scenes.is_empty() {
        log.push(format!("no Cornell renders under {}: the surfaces table left as it is", dir.display()));
    } else {
        let t = format!("{}\n{}", surfaces(&surface_scenes), references(&surface_scenes));
        blocks.push(("docs/ACCURACY.md", "surfaces", with_prov(t)));
    }
    if bounce_scenes.is_empty() {
        log.push(format!("no bounce renders under {}: the bounces table left as it is", dir.display()));
    } else {
        let t = format!("{}\n{}", bounces(dir, &bounce_scenes), references(&bounce_scenes));
        blocks.push(("docs/ACCURACY.md", "bounces", with_prov(t.replace("References:", "All-bounce references:"))));
    }
    match crate::sweep::read_csv(&dir.join("sweep").join(crate::sweep::CSV_FILE)) {
        Ok(rows) if !rows.is_empty() => blocks.push(("docs/ACCURACY.md", "sweep-front", with_prov(sweep_front(&rows)))),
        Ok(_) => log.push("sweep/sweep.csv has no LPV rows: the sweep's front left as it is".into()),
        Err(e) => log.push(format!("sweep/sweep.csv not read ({e}): the sweep's front left as it is")),
    }
    if let Some(b) = &bench {
        let report: super::bench::BenchReport = serde_json::from_value(b.clone())
            .map_err(|e| Error::Json { path: dir.join("bench.json"), msg: e.to_string() })?;
        blocks.push(("docs/PERFORMANCE.md", "bench-device", with_prov(bench_device(&report))));
        blocks.push(("docs/PERFORMANCE.md", "bench-table", with_prov(report.stage_table_markdown())));
        blocks.push(("docs/PERFORMANCE.md", "bench-scaling", with_prov(bench_scaling(&report))));
    } else {
        log.push("no bench.json: speed tables left as they are".into());
    }
    if let Some(st) = &stability {
        let energy = |k: &str| k.starts_with("flux_gain") || k.starts_with("finite") || k == "deterministic";
        blocks.push(("docs/STABILITY.md", "stability-energy", with_prov(stability_rows(st, energy))));
        blocks.push(("docs/STABILITY.md", "stability-leak", with_prov(stability_rows(st, |k| k.starts_with("leak")))));
        blocks.push((
            "docs/STABILITY.md",
            "stability-flicker",
            with_prov(stability_rows(st, |k| k.starts_with("flicker") || k.starts_with("animated"))),
        ));
    } else {
        log.push("no stability/stability.json: stability tables left as they are".into());
    }
    for (file, name, content) in blocks {
        let path = repo.join(file);
        let text = std::fs::read_to_string(&path).map_err(|source| Error::Io { path: path.clone(), source })?;
        let new =
            replace_block(&text, name, &content).map_err(|m| Error::Config(format!("{}: {m}", path.display())))?;
        std::fs::write(&path, new).map_err(|source| Error::Io { path: path.clone(), source })?;
        log.push(format!("{file}: {name}"));
    }
    // The pictures: each scene's path tracer beside its default render.
    let directional = surface_scenes.iter().find(|(n, _, _)| *n == "cornell_directional");
    for (name, rows) in [("cornell", Some(&scenes[0].1)), ("cornell_directional", directional.map(|s| &s.1))] {
        let ref_exr = dir.join(name).join("reference/reference.exr");
        if let (true, Some(first)) = (ref_exr.exists(), rows.and_then(|r| r.first())) {
            let img = repo.join(format!("docs/img/{name}_compare.png"));
            std::fs::create_dir_all(img.parent().unwrap()).map_err(|source| Error::Io { path: img.clone(), source })?;
            side_by_side(&read_rgb_exr(&ref_exr)?, &read_rgb_exr(&first.dir.join("indirect.exr"))?, &img)?;
            log.push(format!("{}", img.display()));
        }
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_only_between_the_markers() {
        let t = "a\n<!-- report:begin x -->\nold\nold\n<!-- report:end x -->\nb\n";
        assert_eq!(
            replace_block(t, "x", "new\n").unwrap(),
            "a\n<!-- report:begin x -->\nnew\n<!-- report:end x -->\nb\n"
        );
        assert!(replace_block(t, "y", "new").unwrap_err().contains("report:begin y"));
        assert!(replace_block("<!-- report:begin x -->\n", "x", "new").unwrap_err().contains("report:end x"));
    }
}
