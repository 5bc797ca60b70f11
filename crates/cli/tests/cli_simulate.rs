//! `lidarcal simulate`: deterministic output, different worlds for different seeds, the files
//! the other commands read, and bad configs that name the field.

mod common;

use common::{lidarcal, s, text};
use std::path::Path;

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_gives_byte_identical_output_and_another_seed_another_world() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    for (dir, seed) in [(&a, "3"), (&b, "3"), (&c, "4")] {
        let o = lidarcal(&[
            "simulate",
            "--out",
            s(dir.path()),
            "--seed",
            seed,
            "--duration",
            "0.5",
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let (fa, fb, fc) = (files(a.path()), files(b.path()), files(c.path()));
    assert_eq!(
        fa.len(),
        2 * 5 + 2 + 2 + 1,
        "5 scans and a timestamps.txt per lidar, 2 trajectories, truth.json"
    );
    assert!(fa == fb, "same seed, same bytes");
    let scans_differ = fa
        .iter()
        .zip(&fc)
        .any(|(x, y)| x.0.ends_with(".pcd") && x.1 != y.1);
    assert!(scans_differ, "another seed, another world");
    // The scans carry per-point time and ring, and read back as a scan folder.
    let folder =
        lidarcal_io::pointcloud::folder::open_scan_folder(&a.path().join("lidar_b"), None).unwrap();
    let (cloud, _) = lidarcal_io::pointcloud::read_scan(&folder.files[0]).unwrap();
    assert!(cloud.len() > 10_000 && cloud.time_s.is_some() && cloud.ring.is_some());
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.path().join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth["lidars"][1]["extrinsic"]["parent_frame"], "lidar_a");
    assert_eq!(truth["lidars"][1]["extrinsic"]["child_frame"], "lidar_b");
}

#[test]
fn bad_configs_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("sim.toml");
    let base = "seed = 1\nduration_s = 1.0\nprofile = \"legged\"\nspeed_mps = 1.0\ntunnel_length_m = 50.0\n";
    let lidar = |model: &str, rate: &str, q: &str| {
        format!("[[lidar]]\nname = \"a\"\nmodel = \"{model}\"\nrate_hz = {rate}\ntranslation_m = [0.0, 0.0, 0.4]\nrotation_xyzw = {q}\n")
    };
    for (body, expected) in [
        (
            format!("{base}{}", lidar("vlp16", "-10.0", "[0.0, 0.0, 0.0, 1.0]")),
            "lidar[0] (a).rate_hz",
        ),
        (
            format!("{base}{}", lidar("hdl-999", "10.0", "[0.0, 0.0, 0.0, 1.0]")),
            "lidar[0] (a).model: unknown 'hdl-999'",
        ),
        (
            format!("{base}{}", lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 2.0]")),
            "lidar[0] (a).rotation_xyzw: norm 2.0000",
        ),
        (
            base.replace("tunnel_length_m = 50.0", "tunnel_length_m = 0.0")
                + &lidar("vlp16", "10.0", "[0.0, 0.0, 0.0, 1.0]"),
            "tunnel_length_m must be at least 10 m",
        ),
        (base.to_string() + "lidar = []\n", "at least one lidar"),
        (format!("{base}colour = \"red\"\n"), "unknown field"),
    ] {
        std::fs::write(&cfg, body).unwrap();
        let o = lidarcal(&[
            "simulate",
            "--out",
            s(&dir.path().join("out")),
            "--config",
            s(&cfg),
        ]);
        assert!(
            !o.status.success() && text(&o).contains(expected),
            "expected '{expected}' in: {}",
            text(&o)
        );
    }
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&dir.path().join("out")),
        "--profile",
        "flying",
        "--duration",
        "0.2",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("profile: unknown 'flying'"),
        "{}",
        text(&o)
    );
}
