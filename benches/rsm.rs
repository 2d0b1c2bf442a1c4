//! RSM rasterization: OpenCL (`rsm` kernels, queue finished inside) vs the CPU twin.
mod common;
use criterion::{criterion_group, criterion_main, Criterion};
use lpv::Stage;

fn rsm(c: &mut Criterion) {
    let mut cl = common::opencl();
    for (name, path) in common::SCENES {
        let Some(scene) = common::load(name, path) else { continue };
        for res in [256u32, 512, 1024] {
            let (spec, views, params, _) = common::setup(&scene, 32, res, lpv::Transport::Gather);
            let mut g = c.benchmark_group(format!("rsm/{name}/{res}"));
            if let Some(cl) = cl.as_mut() {
                cl.prepare(&scene.triangles, &views, res as usize, &spec, &params).unwrap();
                g.bench_function("opencl", |b| b.iter(|| cl.run_stage(Stage::Rsm).unwrap()));
            }
            g.bench_function("cpu", |b| b.iter(|| lpv::cpu::rsm::render(&scene.triangles, &views, res as usize)));
            g.finish();
        }
    }
}

criterion_group! { name = benches; config = common::criterion(); targets = rsm }
criterion_main!(benches);
