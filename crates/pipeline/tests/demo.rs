//! The demo, the README's first command, end to end through the library: the whole pipeline
//! on a simulated two-lidar tunnel run, ending with the calibration error against the truth
//! (acceptance: below 0.2 deg and 2 cm), each lidar's odometry drift (below 1% per 100 m) and
//! both lidars' median motion covariances (the partly occluded one's larger).

use lidarcal_pipeline::demo::{demo_config, run, DEFAULT_PAIR_INTERVAL_S};
use lidarcal_pipeline::simulate::SimConfig;
use lidarcal_pipeline::Silent;

#[test]
fn demo_calibrates_the_simulated_pair_to_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let f = run(
        &SimConfig::default(),
        &demo_config(DEFAULT_PAIR_INTERVAL_S),
        dir.path(),
        &mut Silent,
    )
    .unwrap();
    let (w, u) = f.errors;
    eprintln!(
        "weighted {:.3} deg / {:.2} cm, unweighted {:.3} deg / {:.2} cm",
        w.rotation_rad.to_degrees(),
        w.translation_m * 100.0,
        u.rotation_rad.to_degrees(),
        u.translation_m * 100.0
    );
    assert!(
        f.weighted.solution.observability.unobservable.is_empty(),
        "the legged robot's motion determines every direction"
    );
    assert!(w.rotation_rad.to_degrees() < 0.2 && w.translation_m < 0.02);
    assert!(u.translation_m >= w.translation_m);
    for l in &f.lidars {
        assert!(
            l.drift.translation_percent < 1.0,
            "{}: {}% per 100 m",
            l.name,
            l.drift.translation_percent
        );
    }
    let (a, b) = (&f.lidars[0], &f.lidars[1]);
    assert_eq!((a.name.as_str(), b.name.as_str()), ("lidar_a", "lidar_b"));
    assert!(
        b.median_translation_std_m > a.median_translation_std_m,
        "the occluded lidar's motions are less certain: {} against {} m",
        b.median_translation_std_m,
        a.median_translation_std_m
    );
    // The weighted estimate is within its stated uncertainty of the truth (3 sigma per axis).
    let e = lidarcal_core::se3::log(&(f.truth.inverse() * f.weighted.solution.a_from_b));
    let cov = f.weighted.solution.covariance;
    for k in 0..6 {
        assert!(
            e[k].abs() < 3.0 * cov[(k, k)].sqrt(),
            "axis {k}: error {:.2e} against std {:.2e}",
            e[k],
            cov[(k, k)].sqrt()
        );
    }
    for file in [
        "sim/truth.json",
        "odometry_lidar_b.cov",
        "odometry_lidar_a.tum",
    ] {
        assert!(dir.path().join(file).is_file(), "{file}");
    }
}
