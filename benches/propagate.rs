//! Propagation (the directional transport, 8 steps, occlusion, finalize): OpenCL vs the
//! CPU twin at 16/32/64 cells.
mod common;
use criterion::{criterion_group, criterion_main, Criterion};
use lpv::{Stage, Transport, TransportParams};

fn propagate(c: &mut Criterion) {
    let mut cl = common::opencl();
    let (name, path) = common::SCENES[0];
    let Some(scene) = common::load(name, path) else { return };
    for cells in [16u32, 32, 64] {
        let (spec, views, params, pad) = common::setup(&scene, cells, 512, Transport::Directional);
        let TransportParams::Propagate(p) = params else { unreachable!("a propagating transport") };
        let texels = lpv::cpu::rsm::render(&scene.triangles, &views, 512);
        let inj = lpv::cpu::inject::inject(&texels, &spec, &pad, params.vpl_offset());
        let mut g = c.benchmark_group(format!("propagate/{name}/{cells}"));
        if let Some(cl) = cl.as_mut() {
            cl.prepare(&scene.triangles, &views, 512, &spec, &params).unwrap();
            g.bench_function("opencl", |b| b.iter(|| cl.run_stage(Stage::Propagate).unwrap()));
        }
        g.bench_function("cpu", |b| b.iter(|| lpv::cpu::propagate::run(&spec, &inj, &p)));
        g.finish();
    }
}

criterion_group! { name = benches; config = common::criterion(); targets = propagate }
criterion_main!(benches);
