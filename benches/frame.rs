//! A whole frame through `Lpv::compute` (grid 32, RSM 512², 8 steps, occlusion):
//! OpenCL vs the CPU twin.
mod common;
use criterion::{criterion_group, criterion_main, Criterion};
use lpv::{Config, Device, Lpv};

fn frame(c: &mut Criterion) {
    for (name, path) in common::SCENES {
        let Some(scene) = common::load(name, path) else { continue };
        let mut g = c.benchmark_group(format!("frame/{name}"));
        for (label, device) in [("opencl", Device::OpenCl), ("cpu", Device::Cpu)] {
            match Lpv::new(Config { device, ..Config::default() }) {
                Ok(mut lpv) => {
                    lpv.compute(&scene).unwrap();
                    g.bench_function(label, |b| b.iter(|| lpv.compute(&scene).unwrap()));
                }
                Err(e) => eprintln!("SKIPPED frame/{name}/{label}: {e}"),
            }
        }
        g.finish();
    }
}

criterion_group! { name = benches; config = common::criterion(); targets = frame }
criterion_main!(benches);
