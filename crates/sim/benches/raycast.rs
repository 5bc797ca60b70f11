//! Ray-casting speed: one VLP-16 scan (28,800 rays) of the default 200 m tunnel, one core.
//!
//! `taskset -c 0 cargo bench -p lidarcal-sim --bench raycast`

use criterion::{criterion_group, criterion_main, Criterion};
use lidarcal_core::Pose;
use lidarcal_sim::lidar::{scan, LidarModel};
use lidarcal_sim::raycast::Caster;
use lidarcal_sim::world::{TunnelParams, World};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let (world, shape) = World::tunnel(&TunnelParams::default(), 1);
    let st = shape.station(100.0);
    let p = st.floor_centre;
    let pose = Pose::from_parts(
        nalgebra::Translation3::new(p.x as f64, p.y as f64, p.z as f64 + 1.0),
        nalgebra::UnitQuaternion::identity(),
    );
    let caster = Caster::new(world);
    eprintln!("{} triangles", caster.triangles());
    let model = LidarModel::vlp16();
    let mut g = c.benchmark_group("raycast");
    g.sample_size(20);
    g.bench_function("vlp16_scan_tunnel", |b| {
        b.iter(|| black_box(scan(&caster, &model, 0.0, |_| pose, 1)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
