//! Speed of the default solver: 10,000 consecutive motion pairs, one core.
//!
//! `cargo bench -p lidarcal-handeye --bench solve`

use criterion::{criterion_group, criterion_main, Criterion};
use lidarcal_core::FramePair;
use lidarcal_handeye::{calibrate, HandEyeParams};
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, MotionProfile};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 10_001, 5.0, 0.0);
    let case = make_case(
        &traj,
        &CaseParams {
            outlier_fraction: 0.05,
            ..Default::default()
        },
    );
    let stripped: Vec<_> = case
        .pairs
        .iter()
        .map(|p| lidarcal_core::MotionPair {
            a_covariance: None,
            b_covariance: None,
            a_drift_covariance: None,
            b_drift_covariance: None,
            b_rate: None,
            b_rate_noise_gain: None,
            ..p.clone()
        })
        .collect();
    let mut group = c.benchmark_group("handeye");
    group.sample_size(20);
    group.bench_function("mle_10k_pairs_with_covariance", |b| {
        b.iter(|| {
            calibrate(
                black_box(&case.pairs),
                &FramePair::default(),
                None,
                &HandEyeParams::default(),
            )
            .unwrap()
        })
    });
    group.bench_function("mle_10k_pairs_estimated_noise", |b| {
        b.iter(|| {
            calibrate(
                black_box(&stripped),
                &FramePair::default(),
                None,
                &HandEyeParams::default(),
            )
            .unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
