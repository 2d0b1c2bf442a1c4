//! Shared set-up of the benchmarks: scenes (the large ones from `../shared`, skipped aloud
//! when absent), configurations and criterion settings for this 2-core machine.
#![allow(dead_code)]

use criterion::Criterion;
use lpv::propagate::Padded;
use lpv::rsm::{views_for_lights, View};
use lpv::{ClPipeline, Config, GridSpec, Scene, Transport, TransportParams, Tuning};
use std::time::Duration;

/// `(name, path)` of every benchmark scene, relative to the crate root.
pub const SCENES: [(&str, &str); 4] = [
    ("cornell", "scenes/cornell_spot.json"),
    ("bunny", "scenes/bunny_spot.json"),
    ("sponza", "../shared/scenes/dabrovic_sponza_spot.json"),
    ("conference", "../shared/scenes/conference_spot.json"),
];

/// Loads a scene, or says why it is skipped.
pub fn load(name: &str, path: &str) -> Option<Scene> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    match Scene::from_json(&p) {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("SKIPPED benchmark scene {name}: {e}");
            None
        }
    }
}

/// The OpenCL pipeline, or `None` with a note.
pub fn opencl() -> Option<ClPipeline> {
    match ClPipeline::new() {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!("SKIPPED OpenCL benchmarks: {e}");
            None
        }
    }
}

/// Short, few-sample settings: the machine has 2 cores and is shared, so benchmarks
/// compare OpenCL and the CPU twin within one process rather than chase absolute times.
pub fn criterion() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
}

/// Grid, views and the transport's parameters of `scene` for `cells`, `res` and
/// `transport` (the default preset otherwise; 8 steps when propagating).
pub fn setup(
    scene: &Scene,
    cells: u32,
    res: u32,
    transport: Transport,
) -> (GridSpec, Vec<View>, TransportParams, Padded) {
    let (lo, hi) = scene.bounds();
    let spec = GridSpec::fit(lo, hi, cells).unwrap();
    let views = views_for_lights(&scene.lights, (lo, hi));
    let cfg = Config {
        grid: lpv::GridPlacement::FitScene { cells },
        rsm_resolution: res,
        steps: 8,
        transport,
        ..Config::default()
    };
    (spec, views, TransportParams::from_config(&cfg, &Tuning::default(), &spec), Padded::new(&spec))
}
