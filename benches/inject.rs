//! VPL + geometry-volume injection: OpenCL vs the CPU twin, same RSM texels.
mod common;
use criterion::{criterion_group, criterion_main, Criterion};
use lpv::Stage;

fn inject(c: &mut Criterion) {
    let mut cl = common::opencl();
    for (name, path) in [common::SCENES[0], common::SCENES[2]] {
        let Some(scene) = common::load(name, path) else { continue };
        for res in [256u32, 512, 1024] {
            let (spec, views, params, pad) = common::setup(&scene, 32, res, lpv::Transport::Gather);
            let texels = lpv::cpu::rsm::render(&scene.triangles, &views, res as usize);
            let mut g = c.benchmark_group(format!("inject/{name}/{res}"));
            if let Some(cl) = cl.as_mut() {
                cl.prepare(&scene.triangles, &views, res as usize, &spec, &params).unwrap();
                g.bench_function("opencl", |b| b.iter(|| cl.run_stage(Stage::Inject).unwrap()));
            }
            g.bench_function("cpu", |b| b.iter(|| lpv::cpu::inject::inject(&texels, &spec, &pad, params.vpl_offset())));
            g.finish();
        }
    }
}

criterion_group! { name = benches; config = common::criterion(); targets = inject }
criterion_main!(benches);
