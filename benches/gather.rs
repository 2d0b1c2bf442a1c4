//! The gather (the default transport: the balanced preset's directions and levels, with
//! the scene's occluders): OpenCL vs the CPU twin at 16/32/64 cells.
mod common;
use criterion::{criterion_group, criterion_main, Criterion};
use lpv::{Stage, Transport, TransportParams};

fn gather(c: &mut Criterion) {
    let mut cl = common::opencl();
    let (name, path) = common::SCENES[0];
    let Some(scene) = common::load(name, path) else { return };
    for cells in [16u32, 32, 64] {
        let (spec, views, params, pad) = common::setup(&scene, cells, 512, Transport::Gather);
        let TransportParams::Gather(g) = params else { unreachable!("the gather") };
        let texels = lpv::cpu::rsm::render(&scene.triangles, &views, 512);
        let inj = lpv::cpu::inject::inject(&texels, &spec, &pad, params.vpl_offset());
        let occ = lpv::voxel::occluders(&scene.triangles, &spec);
        let mut group = c.benchmark_group(format!("gather/{name}/{cells}"));
        if let Some(cl) = cl.as_mut() {
            cl.prepare(&scene.triangles, &views, 512, &spec, &params).unwrap();
            group.bench_function("opencl", |b| b.iter(|| cl.run_stage(Stage::Gather).unwrap()));
        }
        group.bench_function("cpu", |b| {
            b.iter(|| lpv::cpu::gather::gather(&[spec], &[(&inj.cur, &inj.occ, Some(&occ))], &g).unwrap())
        });
        group.finish();
    }
}

criterion_group! { name = benches; config = common::criterion(); targets = gather }
criterion_main!(benches);
