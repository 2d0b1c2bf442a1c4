//! `lpv report`: every block it writes has its markers in the repository's docs, and from a
//! measurement directory holding every input it writes every block.

#[path = "../../../tests/common/mod.rs"]
mod common;

use lpv_eval::report::{run, BLOCKS};
use serde_json::json;
use std::path::Path;

#[test]
fn every_block_has_its_markers_in_the_docs() {
    for (file, block) in BLOCKS {
        let text = std::fs::read_to_string(common::repo().join(file)).unwrap();
        for m in [format!("<!-- report:begin {block} -->"), format!("<!-- report:end {block} -->")] {
            assert_eq!(text.matches(&m).count(), 1, "{file}: {m}");
        }
    }
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

#[test]
fn a_full_measurement_directory_fills_every_block() {
    let repo = common::Scratch::new("report-repo");
    for (file, _) in BLOCKS {
        let text = std::fs::read_to_string(common::repo().join(file)).unwrap();
        write(&repo.join(file), &text);
    }
    let m = common::Scratch::new("report-measured");
    for (scene, spp) in [("cornell", 4096), ("conference", 1024), ("cornell_bounces", 4096)] {
        write(
            &m.join(scene).join("reference/reference.json"),
            &json!({"spp": spp, "std_error": {"relative_l2": 0.05}}).to_string(),
        );
        for (i, label) in ["default", "fast"].iter().enumerate() {
            let d = m.join(scene).join(format!("renders/{i:02}-{label}"));
            write(&d.join("label.txt"), label);
            let settings = json!({"formulation": "gather", "steps": 64});
            write(&d.join("render.json"), &json!({"settings": settings, "grid_dims": [32, 32, 32]}).to_string());
            let compare = json!({"relative_l2": 0.2, "energy_ratio": 0.95, "p50": 0.1, "p90": 0.4});
            write(&d.join("compare.json"), &compare.to_string());
            write(&d.join("grid/grid.json"), &json!({"stats": {"timings_ms": {"total": 12.5}}}).to_string());
        }
    }
    let row = |stage: &str| {
        json!({"scene": "cornell_spot", "triangles": 36, "stage": stage, "cl_ms": 1.0, "cpu_ms": 2.0,
               "cpu_over_cl": 2.0, "gbs": null, "pct_bandwidth": null, "gflops": null, "pct_flops": null})
    };
    let bench = json!({
        "device": "PoCL", "host_cpu": "cpu", "host_threads": 2, "date": "2026-12-23", "peak_gbs": 30.0,
        "peak_gflops": 400.0, "peak_gather_gfloats": 10.0, "config": {}, "cl_frames": 5, "cpu_frames": 2,
        "rows": [row("rsm"), row("gather"), row("frame")], "skipped": [],
        "rsm_scaling": [{"resolution": 256, "texels": 65536.0, "rsm_ms": 1.0, "inject_ms": 1.0, "ns_per_texel": 30.0}],
        "grid_scaling": [{"grid": 16, "cells": 4096.0, "ms_per_step": 1.0, "ns_per_cell_step": 244.0}],
        "triangle_scaling": [{"scene": "cornell_spot", "triangles": 36, "rsm_ms": 1.0, "ns_per_triangle": 2.0}],
        "scaling_scene": "cornell_spot"
    });
    write(&m.join("bench.json"), &bench.to_string());
    let stability = json!({"flux_gain_per_step": {"min": 1.0, "max": 1.0, "steps": 20}, "deterministic": true,
                           "leak_ratio_gv_on": 0.04, "flicker_ratio": 1.1});
    write(&m.join("stability/stability.json"), &stability.to_string());
    let csv = format!(
        "{}\nlpv,gather,16,1,256,on,,20.0,0.25,0.97,0.2,0.7,1.0,true,0.3,1.0,1,32,off,on,0.1,1\n",
        lpv_eval::sweep::CSV_HEADER
    );
    write(&m.join("sweep/sweep.csv"), &csv);
    measure_light_variants(&m);
    write(&m.join("cornell_bounces/share_all.json"), &json!({"energy_ratio": 0.5}).to_string());
    let log = run(&m, &repo).unwrap();
    for (file, block) in BLOCKS {
        assert!(log.contains(&format!("{file}: {block}")), "{file}: {block} not written: {log:?}");
        let inside = block_text(&repo, file, block);
        assert!(inside.trim().len() > 20, "{file}: {block} is empty: {inside:?}");
    }
    // The bounces' share: the one-bounce reference has half the all-bounce energy.
    let b = block_text(&repo, "docs/ACCURACY.md", "bounces");
    assert!(b.contains("| cornell | — | +100 % |"), "{b}");
}

fn block_text(repo: &Path, file: &str, block: &str) -> String {
    let text = std::fs::read_to_string(repo.join(file)).unwrap();
    let inside = text.split(&format!("<!-- report:begin {block} -->")).nth(1).unwrap();
    inside.split(&format!("<!-- report:end {block} -->")).next().unwrap().to_string()
}

/// One row directory of a measured scene: `frame_ms` None for a grid read with
/// `--from-grid` (no `grid/grid.json`).
fn render_row(dir: &Path, label: &str, compare: serde_json::Value, frame_ms: Option<f64>) {
    write(&dir.join("label.txt"), label);
    let from_grid = frame_ms.is_none();
    let render = json!({"settings": {"formulation": "gather", "steps": 64}, "grid_dims": [32, 32, 32],
                        "grid_source": if from_grid { "from_grid" } else { "computed" }});
    write(&dir.join("render.json"), &render.to_string());
    write(&dir.join("compare.json"), &compare.to_string());
    if let Some(ms) = frame_ms {
        write(&dir.join("grid/grid.json"), &json!({"stats": {"timings_ms": {"total": ms}}}).to_string());
    }
}

/// The Cornell box under a point and a directional light (default and yardstick) and the
/// oracle rows of all three lights, with the directional scene's images.
fn measure_light_variants(m: &Path) {
    for scene in ["cornell_point", "cornell_directional"] {
        write(&m.join(scene).join("reference/reference.json"), &json!({"spp": 4096}).to_string());
        let c = json!({"relative_l2": 0.3, "energy_ratio": 0.9, "blocks_off": 0.25, "blocks": 200});
        render_row(&m.join(scene).join("renders/00-default"), "default", c.clone(), Some(20.0));
        render_row(&m.join(scene).join("renders/01-yardstick"), "yardstick: classic", c, Some(10.0));
    }
    let i = std::fs::read_dir(m.join("cornell/renders")).unwrap().count();
    for scene in ["cornell", "cornell_point", "cornell_directional"] {
        let n = if scene == "cornell" { i } else { 2 };
        let c = json!({"relative_l2": 0.1, "energy_ratio": 1.0, "blocks_off": 0.125, "blocks": 200});
        render_row(&m.join(scene).join(format!("renders/{n:02}-oracle")), "exact grid read the same way", c, None);
    }
    let img = |v: f32| vec![[v, v, v]; 32 * 16];
    let d = m.join("cornell_directional");
    lpv_eval::image::write_rgb_exr(&d.join("reference/reference.exr"), 32, 16, &img(1.0)).unwrap();
    lpv_eval::image::write_rgb_exr(&d.join("renders/00-default/indirect.exr"), 32, 16, &img(0.5)).unwrap();
}

#[test]
fn oracle_rows_and_old_compare_files_keep_the_tables_whole() {
    let repo = common::Scratch::new("report-repo-surfaces");
    for (file, _) in BLOCKS {
        write(&repo.join(file), &std::fs::read_to_string(common::repo().join(file)).unwrap());
    }
    let m = common::Scratch::new("report-measured-surfaces");
    write(&m.join("cornell/reference/reference.json"), &json!({"spp": 4096}).to_string());
    // A compare.json of before the blocks metric, the yardstick, then the oracle's rows.
    let old = json!({"relative_l2": 0.2, "energy_ratio": 0.95, "p50": 0.1, "p90": 0.4});
    render_row(&m.join("cornell/renders/00-default"), "default", old, Some(12.0));
    let c = json!({"relative_l2": 0.4, "energy_ratio": 0.9, "blocks_off": 0.5, "blocks": 100});
    render_row(&m.join("cornell/renders/01-yardstick"), "yardstick: classic LPV", c, Some(6.0));
    // The default and the yardstick timed twice more, alternately: each row's frame is its
    // median run (default 12, 30, 14 → 14; yardstick 6, 7, 2 → 6).
    for (row, runs) in [("00-default", [30.0, 14.0]), ("01-yardstick", [7.0, 2.0])] {
        for (g, ms) in ["grid_2", "grid_3"].iter().zip(runs) {
            let path = m.join("cornell/renders").join(row).join(g).join("grid.json");
            write(&path, &json!({"stats": {"timings_ms": {"total": ms}}}).to_string());
        }
    }
    measure_light_variants(&m);
    let log = run(&m, &repo).unwrap();
    let table = block_text(&repo, "docs/ACCURACY.md", "accuracy-table");
    let line = |t: &str, start: &str| t.lines().find(|l| l.starts_with(start)).unwrap_or("").to_string();
    assert!(table.contains("| relative L2 | energy ratio | blocks off | p50 |"), "{table}");
    // The old compare.json: "—"; the frames over the yardstick's are still found.
    assert_eq!(
        line(&table, "| default |"),
        "| default | 32×32×32 | — | 0.200 | 0.950 | — | 0.10 | 0.40 | 14.0 | 2.3× |"
    );
    assert!(line(&table, "| yardstick").ends_with("| 50.0 % | — | — | 6.0 | 1.0× |"), "{table}");
    // The oracle's row: no steps, no frame time, no ratio.
    assert_eq!(
        line(&table, "| exact grid"),
        "| exact grid read the same way | 32×32×32 | — | 0.100 | 1.000 | 12.5 % | — | — | — | — |"
    );
    let surfaces = block_text(&repo, "docs/ACCURACY.md", "surfaces");
    assert!(surfaces.contains("| scene | light | configuration | relative L2 | energy ratio | blocks off |"));
    for scene in ["| cornell | spot |", "| cornell_point | point |", "| cornell_directional | directional |"] {
        // The default, the yardstick and the oracle per light.
        assert_eq!(surfaces.lines().filter(|l| l.starts_with(scene)).count(), 3, "{scene}: {surfaces}");
    }
    assert!(surfaces
        .contains("| cornell_directional | directional | exact grid read the same way | 0.100 | 1.000 | 12.5 % |"));
    assert!(surfaces.contains("*Measured "), "{surfaces}");
    // The directional light's picture: the two 32 × 16 images side by side.
    let png = repo.join("docs/img/cornell_directional_compare.png");
    assert!(log.iter().any(|l| l.ends_with("cornell_directional_compare.png")), "{log:?}");
    let (w, h) = png_size(&png);
    assert_eq!((w, h), (2 * 32 + 4, 16));
}

fn png_size(path: &Path) -> (u32, u32) {
    let d = png::Decoder::new(std::fs::File::open(path).unwrap());
    let r = d.read_info().unwrap();
    (r.info().width, r.info().height)
}
