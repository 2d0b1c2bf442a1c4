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
    for (scene, spp) in [("cornell", 4096), ("conference", 1024)] {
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
        "{}\nlpv,gather,16,1,256,on,,20.0,0.25,0.97,0.2,0.7,1.0,true,0.3,1.0,1,32,off,on,0.1\n",
        lpv_eval::sweep::CSV_HEADER
    );
    write(&m.join("sweep/sweep.csv"), &csv);
    let log = run(&m, &repo).unwrap();
    for (file, block) in BLOCKS {
        assert!(log.contains(&format!("{file}: {block}")), "{file}: {block} not written: {log:?}");
        let text = std::fs::read_to_string(repo.join(file)).unwrap();
        let inside = text.split(&format!("<!-- report:begin {block} -->")).nth(1).unwrap();
        let inside = inside.split(&format!("<!-- report:end {block} -->")).next().unwrap();
        assert!(inside.trim().len() > 20, "{file}: {block} is empty: {inside:?}");
    }
}
