//! The demo, the README's first command, end to end through the library: `calibrate` on a
//! simulated three-lidar tunnel run with clock offsets of +37 ms and -120 ms, ending with
//! every extrinsic and offset against the truth (below 0.2 deg and 2 cm, offsets within 3 ms),
//! each lidar's odometry drift (below 1% per 100 m) and the occluded lidar's motion
//! covariances larger than its twin's.

#[path = "common/browser.rs"]
mod browser;

use lidarcal_pipeline::demo::{demo_config, run};
use lidarcal_pipeline::simulate::SimConfig;
use lidarcal_pipeline::Silent;

#[test]
fn demo_calibrates_the_simulated_rig_to_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let f = run(
        &SimConfig::default(),
        &demo_config(None),
        dir.path(),
        false,
        &mut Silent,
    )
    .unwrap();
    assert_eq!(f.rig.names, ["lidar_a", "lidar_b", "lidar_c"]);
    assert!(f.rig.joint.is_some());
    for (c, r) in f.checks.iter().zip(&f.rig.results) {
        eprintln!(
            "{}: {:.3} deg / {:.2} cm, offset error {:+.2} ms, NEES {:.1}",
            c.name,
            c.error.rotation_rad.to_degrees(),
            c.error.translation_m * 100.0,
            c.offset_error_s * 1e3,
            c.nees
        );
        assert!(
            r.observability.unobservable.is_empty(),
            "the legged robot's motion determines every direction and the offset: {:?}",
            r.observability.unobservable
        );
        assert!(c.error.rotation_rad.to_degrees() < 0.2 && c.error.translation_m < 0.02);
        assert!(c.offset_error_s.abs() < 3e-3, "{}", c.offset_error_s);
        assert!(r.time_offset_std_s > 0.0 && r.time_offset_std_s < 3e-3);
    }
    for l in &f.lidars {
        assert!(
            l.drift.translation_percent < 1.0,
            "{}: {}% per 100 m",
            l.name,
            l.drift.translation_percent
        );
    }
    let (a, b) = (&f.lidars[0], &f.lidars[1]);
    assert!(
        b.median_translation_std_m > a.median_translation_std_m,
        "the occluded lidar's motions are less certain: {} against {} m",
        b.median_translation_std_m,
        a.median_translation_std_m
    );
    let (rot, trans) = f.pairwise_loop.unwrap();
    assert!(
        rot.to_degrees() < 0.2 && trans < 0.02,
        "{rot} rad, {trans} m"
    );
    for file in [
        "sim/truth.json",
        "results.json",
        "extrinsics.yaml",
        "lidar_b.urdf.xml",
        "static_transforms.sh",
        "lidar_b.cov",
        "lidar_a.tum",
    ] {
        assert!(dir.path().join(file).is_file(), "{file}");
    }
    the_report_reads_in_a_browser(&f.report);
}

/// The demo's report: every section, its words for the legged rig (every component well
/// determined), its size, and the page in a real browser (no console message, no request).
fn the_report_reads_in_a_browser(report: &std::path::Path) {
    let html = std::fs::read_to_string(report).unwrap();
    assert!(html.len() < 10_000_000, "{} bytes", html.len());
    assert!(html.contains("Every component is well determined."));
    assert_eq!(
        html.matches("well determined (std").count(),
        14,
        "7 components of 2 lidars"
    );
    for picture in [
        "map_top",
        "map_side",
        "close_top final",
        "close_top truth",
        "close_side motion",
    ] {
        assert!(
            html.contains(&format!("alt=\"{picture}\"")),
            "the picture {picture}"
        );
    }
    let screenshot = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("demo-report.png");
    browser::check_in_browser(
        report,
        &[
            "answer",
            "map",
            "evaluate",
            "over-time",
            "clock",
            "residuals",
            "loop",
            "help",
            "warnings",
            "inputs",
        ],
        &screenshot,
    );
}
