//! `lidarcal demo`, the README's first command: the whole pipeline on a simulated two-lidar
//! tunnel run, ending with the calibration error against the truth (acceptance: below 0.2 deg
//! and 2 cm), each lidar's odometry drift (below 1% per 100 m) and both lidars' median motion
//! covariances (the partly occluded one's larger).

mod common;

use common::{lidarcal, s, text};

/// The number after `key` in `line`.
fn number_after(line: &str, key: &str) -> f64 {
    let rest = &line[line.find(key).unwrap_or_else(|| panic!("{key} in {line}")) + key.len()..];
    rest.trim_start()
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("a number after {key} in {line}"))
}

#[test]
fn demo_calibrates_the_simulated_pair_to_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let o = lidarcal(&["demo", "--out", s(dir.path()), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    let line = |key: &str| {
        t.lines()
            .find(|l| l.contains(key))
            .unwrap_or_else(|| panic!("no line with {key} in\n{t}"))
    };
    let weighted = line("weighted by the covariances");
    let (rot, trans) = (
        number_after(weighted, "rotation"),
        number_after(weighted, "translation"),
    );
    assert!(rot < 0.2 && trans < 2.0, "{rot} deg, {trans} cm\n{t}");
    let unweighted = line("unweighted  ");
    assert!(number_after(unweighted, "translation") >= trans, "{t}");
    for name in ["  lidar_a ", "  lidar_b "] {
        let drift = number_after(line(name), "drift");
        assert!(drift < 1.0, "{name}: {drift}% per 100 m\n{t}");
    }
    let medians = line("median motion std:");
    assert!(
        number_after(medians, "lidar_b") > number_after(medians, "lidar_a"),
        "the occluded lidar's motions are less certain: {medians}"
    );
    for f in ["result.json", "sim/truth.json", "odometry_lidar_b.cov"] {
        assert!(dir.path().join(f).is_file(), "{f}");
    }
}
