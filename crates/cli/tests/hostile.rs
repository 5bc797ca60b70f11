//! Inputs a hostile (or careless) user chooses: names that are paths, folders that hold
//! earlier work, numbers without bounds, absurd values and damaged recordings. Nothing is
//! written outside an output folder, nothing earlier is replaced without `--force`, no value
//! hangs a run, no NaN reaches a printed ±, and damage is named where it hits.

mod common;

use common::{lidarcal, s, text};
use lidarcal_core::{StampedPose, Trajectory};
use lidarcal_io::covariance::{write_covariances, StampedCovariance};
use lidarcal_io::write_tum;
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, MotionProfile};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every file under `dir` with its bytes (folders by their files).
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p.clone());
                out.insert(p, b"<folder>".to_vec());
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Two trajectories of one smooth 6-DoF motion with their covariances: a.tum, b.tum, a.cov,
/// b.cov in `dir`.
fn pair(dir: &Path) -> [PathBuf; 4] {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 300, 10.0, 100.0);
    let case = make_case(&traj, &CaseParams::default());
    let paths = ["a.tum", "b.tum", "a.cov", "b.cov"].map(|f| dir.join(f));
    write_tum(&paths[0], &case.a).unwrap();
    write_tum(&paths[1], &case.b).unwrap();
    for (k, path) in paths[2..].iter().enumerate() {
        let rows: Vec<StampedCovariance> = case
            .pairs
            .iter()
            .map(|p| StampedCovariance {
                t_s: p.t1_s,
                covariance: if k == 0 {
                    p.a_covariance
                } else {
                    p.b_covariance
                }
                .unwrap(),
            })
            .collect();
        write_covariances(path, &rows).unwrap();
    }
    paths
}

fn calibrate(a: &Path, b: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let (la, lb) = (format!("a={}", s(a)), format!("b={}", s(b)));
    let mut args = vec![
        "calibrate",
        "--lidar",
        &la,
        "--lidar",
        &lb,
        "--out",
        s(out),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    lidarcal(&args)
}

/// A short parked run of the simulator (three lidars, a few scans each) in `out`.
fn parked(out: &Path) {
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(out),
        "--duration",
        "0.3",
        "--profile",
        "parked",
        "--seed",
        "3",
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

/// A simulator config with every field (the default rig), with `edit` applied to its TOML.
fn sim_config(dir: &Path, edit: impl Fn(&mut toml::Table)) -> PathBuf {
    let mut table: toml::Table = toml::from_str(
        &toml::to_string(&lidarcal_pipeline::simulate::SimConfig::default()).unwrap(),
    )
    .unwrap();
    table.insert("duration_s".into(), toml::Value::Float(0.3));
    table.insert("profile".into(), toml::Value::String("parked".into()));
    edit(&mut table);
    let path = dir.join("sim.toml");
    std::fs::write(&path, toml::to_string(&table).unwrap()).unwrap();
    path
}

fn lidar_names(table: &mut toml::Table) -> Vec<&mut toml::Value> {
    table["lidar"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .map(|l| l.as_table_mut().unwrap().get_mut("name").unwrap())
        .collect()
}

#[test]
fn names_that_are_paths_are_refused_and_nothing_is_written_outside() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let work = root.join("work");
    std::fs::create_dir_all(work.join("deep")).unwrap();
    let [a, b, ..] = pair(&work);
    std::fs::write(root.join("victim.tum"), "mine").unwrap();
    let sim = root.join("sim");
    parked(&sim);
    let before = tree(root);
    let hostile = [
        "../../victim",
        "/tmp/lidarcal-hostile-x",
        "..",
        ".",
        "a/b",
        "x.y",
        "-rf",
        "",
    ];
    let out = work.join("deep").join("out");
    for name in hostile {
        // calibrate: the second lidar's name is hostile.
        let lb = format!("{name}={}", s(&b));
        let la = format!("a={}", s(&a));
        let o = lidarcal(&[
            "calibrate",
            "--lidar",
            &la,
            "--lidar",
            &lb,
            "--out",
            s(&out),
        ]);
        assert!(!o.status.success(), "calibrate took '{name}'");
        assert!(
            text(&o).contains("lidar name")
                || text(&o).contains("NAME=PATH")
                || text(&o).contains("unexpected argument"),
            "{name}: {}",
            text(&o)
        );
        // snapshot: one scene given file by file.
        let sa = format!("lidar_a={}", s(&sim.join("lidar_a/000000.pcd")));
        let sb = format!("{name}={}", s(&sim.join("lidar_b/000000.pcd")));
        let o = lidarcal(&["snapshot", "--lidar", &sa, "--lidar", &sb, "--out", s(&out)]);
        assert!(!o.status.success(), "snapshot took '{name}'");
        // simulate: a [[lidar]] named so.
        let cfg = sim_config(&work, |t| {
            *lidar_names(t).pop().unwrap() = toml::Value::String(name.into());
        });
        let o = lidarcal(&["simulate", "--config", s(&cfg), "--out", s(&out)]);
        assert!(!o.status.success(), "simulate took '{name}'");
        assert!(text(&o).contains("lidar name"), "{name}: {}", text(&o));
        std::fs::remove_file(&cfg).unwrap();
        // handeye: a frame named so.
        let o = lidarcal(&[
            "handeye",
            "--a",
            s(&a),
            "--b",
            s(&b),
            "--child-frame",
            name,
            "--out",
            s(&work.join("r.json")),
        ]);
        assert!(!o.status.success(), "handeye took '{name}'");
    }
    assert_eq!(tree(root), before, "a refused run wrote or changed a file");
    assert!(!Path::new("/tmp/lidarcal-hostile-x.tum").exists());
}

#[test]
fn every_command_writes_inside_its_output_folder_only() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let inputs = root.join("inputs");
    std::fs::create_dir(&inputs).unwrap();
    let [a, b, ca, cb] = pair(&inputs);
    let sim_out = root.join("runs").join("sim");
    std::fs::create_dir(root.join("runs")).unwrap();
    let before = tree(&inputs);
    parked(&sim_out);
    let runs = root.join("runs");
    let outputs_of = |name: &str| {
        let p = runs.join(name);
        move |path: &PathBuf| path.starts_with(&p)
    };
    // calibrate, snapshot and handeye beside the simulated run.
    let cal = runs.join("cal");
    let o = calibrate(
        &a,
        &b,
        &cal,
        &[
            "--cov",
            &format!("a={}", s(&ca)),
            "--cov",
            &format!("b={}", s(&cb)),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let snap = runs.join("snap");
    let o = lidarcal(&[
        "snapshot",
        "--lidar",
        &format!("lidar_a={}", s(&sim_out.join("lidar_a/000000.pcd"))),
        "--lidar",
        &format!("lidar_b={}", s(&sim_out.join("lidar_b/000000.pcd"))),
        "--out",
        s(&snap),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let he = runs.join("he");
    std::fs::create_dir(&he).unwrap();
    let o = lidarcal(&[
        "handeye",
        "--a",
        s(&a),
        "--b",
        s(&b),
        "--out",
        s(&he.join("r.json")),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let odo = runs.join("odo");
    std::fs::create_dir(&odo).unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(&sim_out.join("lidar_a")),
        "--out",
        s(&odo.join("a.tum")),
        "--cov-out",
        s(&odo.join("a.cov")),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(tree(&inputs), before, "an input changed");
    for (path, _) in tree(&runs) {
        let inside = ["sim", "cal", "snap", "he", "odo"]
            .iter()
            .any(|n| outputs_of(n)(&path) || path == runs.join(n));
        assert!(inside, "{} is outside every output folder", path.display());
    }
    // Each folder command left a manifest naming what it wrote.
    for dir in [&sim_out, &cal, &snap] {
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("lidarcal-manifest.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(m["complete"], true, "{}", dir.display());
        let listed: Vec<&str> = m["entries"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["path"].as_str().unwrap())
            .collect();
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            assert!(
                name == "lidarcal-manifest.json" || listed.contains(&name.as_str()),
                "{name} not in {}'s manifest",
                dir.display()
            );
        }
    }
}

#[test]
fn a_second_run_into_a_used_folder_leaves_the_first_byte_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let [a, b, ..] = pair(tmp.path());
    let out = tmp.path().join("out");
    let o = calibrate(&a, &b, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let first = tree(&out);
    // calibrate again, snapshot and simulate into it: refused, every byte kept.
    let o = calibrate(&a, &b, &out, &[]);
    assert!(
        !o.status.success() && text(&o).contains("--force"),
        "{}",
        text(&o)
    );
    let sim = tmp.path().join("sim");
    parked(&sim);
    let o = lidarcal(&[
        "snapshot",
        "--lidar",
        &format!("lidar_a={}", s(&sim.join("lidar_a/000000.pcd"))),
        "--lidar",
        &format!("lidar_b={}", s(&sim.join("lidar_b/000000.pcd"))),
        "--out",
        s(&out),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("earlier"),
        "{}",
        text(&o)
    );
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&out),
        "--duration",
        "0.3",
        "--profile",
        "parked",
    ]);
    assert!(!o.status.success(), "{}", text(&o));
    assert_eq!(tree(&out), first);
    // --force over an earlier simulated run replaces it, scan folders and all.
    let again = lidarcal(&[
        "simulate",
        "--out",
        s(&sim),
        "--duration",
        "0.3",
        "--profile",
        "parked",
        "--seed",
        "3",
        "--force",
    ]);
    assert!(again.status.success(), "{}", text(&again));
    assert!(sim.join("lidar_a/000000.pcd").is_file());
    // A folder of the user's own files (a truth.json there) is refused even with --force.
    let theirs = tmp.path().join("theirs");
    std::fs::create_dir(&theirs).unwrap();
    std::fs::write(theirs.join("truth.json"), "{}").unwrap();
    for force in [&[][..], &["--force"][..]] {
        let mut args = vec![
            "simulate",
            "--out",
            s(&theirs),
            "--duration",
            "0.3",
            "--profile",
            "parked",
        ];
        args.extend_from_slice(force);
        let o = lidarcal(&args);
        assert!(
            !o.status.success() && text(&o).contains("did not write"),
            "{}",
            text(&o)
        );
    }
    assert_eq!(
        std::fs::read_to_string(theirs.join("truth.json")).unwrap(),
        "{}"
    );
    // --force replaces the earlier run's files and keeps a file of the user's beside them.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let o = calibrate(&a, &b, &out, &["--force"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    assert!(out.join("results.json").is_file());
    // The odometry's output is never one of its inputs, and not replaced without --force.
    let stamps = sim.join("lidar_a/timestamps.txt");
    let kept = std::fs::read(&stamps).unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(&sim.join("lidar_a")),
        "--out",
        s(&stamps),
        "--force",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("input"),
        "{}",
        text(&o)
    );
    assert_eq!(std::fs::read(&stamps).unwrap(), kept);
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(&sim.join("lidar_a")),
        "--out",
        s(&out.join("a.tum")),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("exists"),
        "{}",
        text(&o)
    );
    // Two simulated lidars with one name would share a scan folder: refused.
    let cfg = sim_config(tmp.path(), |t| {
        let mut names = lidar_names(t);
        *names[1] = toml::Value::String("lidar_a".into());
    });
    let o = lidarcal(&[
        "simulate",
        "--config",
        s(&cfg),
        "--out",
        s(&tmp.path().join("dup")),
    ]);
    assert!(
        !o.status.success() && text(&o).contains("two lidars are named"),
        "{}",
        text(&o)
    );
}

#[test]
fn no_config_value_can_hang_a_run() {
    let tmp = tempfile::tempdir().unwrap();
    let [a, b, ..] = pair(tmp.path());
    for (section, key, value) in [
        ("handeye.consensus", "hypotheses", "1000000000000"),
        ("handeye.consensus", "score_subset", "100000000"),
        ("handeye.lm", "max_iterations", "1000000000"),
        ("handeye", "reweighting_rounds", "100000"),
        ("time", "max_iterations", "1000000"),
        ("odometry", "max_iterations", "1000000"),
        ("odometry", "scan_voxel_m", "0.0001"),
        ("odometry", "max_points_per_voxel", "100000"),
        ("refine", "max_keyframes", "1000000"),
        ("refine", "window_s", "1000"),
    ] {
        let cfg = tmp.path().join("c.toml");
        std::fs::write(&cfg, format!("[{section}]\n{key} = {value}\n")).unwrap();
        let start = std::time::Instant::now();
        let o = calibrate(&a, &b, &tmp.path().join("never"), &["--config", s(&cfg)]);
        assert!(!o.status.success(), "{section}.{key} = {value} was taken");
        assert!(
            text(&o).contains(&format!("{key}: must be within")),
            "{}",
            text(&o)
        );
        // Refused before any work: no folder made (the time is a sanity bound, not a benchmark).
        assert!(!tmp.path().join("never").exists());
        assert!(start.elapsed().as_secs() < 60);
    }
    // The ranges are stated where the defaults are.
    let o = lidarcal(&["calibrate", "--print-config"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("hypotheses = 64  # 1 ..= 4096"));
}

#[test]
fn absurd_values_are_skipped_with_a_count_or_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let [a, b, ca, cb] = pair(tmp.path());
    // One pose at tx = 1e300 among the covariances: skipped with its line, no NaN anywhere.
    let text_a = std::fs::read_to_string(&a).unwrap();
    let mut lines: Vec<String> = text_a.lines().map(String::from).collect();
    let mut f: Vec<String> = lines[100].split(' ').map(String::from).collect();
    f[1] = "1e300".into();
    lines[100] = f.join(" ");
    std::fs::write(&a, lines.join("\n") + "\n").unwrap();
    let out = tmp.path().join("out");
    let o = calibrate(
        &a,
        &b,
        &out,
        &[
            "--cov",
            &format!("a={}", s(&ca)),
            "--cov",
            &format!("b={}", s(&cb)),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("1 lines with NaN, infinite or absurd values"),
        "{t}"
    );
    assert!(
        t.lines()
            .filter(|l| l.contains('±'))
            .all(|l| !l.to_lowercase().contains("nan") && !l.contains("± 0.0000 0.0000 0.0000")),
        "{t}"
    );
    // No number is NaN (written as null); the warnings' words may name NaN.
    let mut results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    results.as_object_mut().unwrap().remove("warnings");
    let results = results.to_string();
    assert!(
        !results.contains("null") && !results.contains("NaN"),
        "{results}"
    );
    // A covariance that is symmetric but not positive semidefinite: refused by line.
    let cov = std::fs::read_to_string(&cb).unwrap();
    let mut rows: Vec<String> = cov.lines().map(String::from).collect();
    let k = rows.iter().position(|l| !l.starts_with('#')).unwrap() + 5;
    let mut f: Vec<String> = rows[k].split(' ').map(String::from).collect();
    // Entry (0,1) and (1,0) far above the diagonal: an eigenvalue below zero.
    f[2] = "1.0".into();
    f[7] = "1.0".into();
    rows[k] = f.join(" ");
    std::fs::write(&cb, rows.join("\n") + "\n").unwrap();
    let o = calibrate(
        &b,
        &a,
        &tmp.path().join("o2"),
        &["--cov", &format!("a={}", s(&cb))],
    );
    assert!(
        !o.status.success()
            && text(&o).contains("not positive semidefinite")
            && text(&o).contains(&format!(":{}", k + 1)),
        "{}",
        text(&o)
    );
    // Scan stamps: one of 1e300 is refused by its line; more lines than scans are counted.
    let sim = tmp.path().join("sim");
    parked(&sim);
    let stamps = sim.join("lidar_a/timestamps.txt");
    let good = std::fs::read_to_string(&stamps).unwrap();
    let mut bad: Vec<&str> = good.lines().collect();
    bad[1] = "1e300";
    std::fs::write(&stamps, bad.join("\n") + "\n").unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(&sim.join("lidar_a")),
        "--out",
        s(&tmp.path().join("x.tum")),
        "--quiet",
    ]);
    assert!(
        !o.status.success() && text(&o).contains("timestamps.txt:2"),
        "{}",
        text(&o)
    );
    std::fs::write(&stamps, format!("{good}1000.0\n1000.1\n")).unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(&sim.join("lidar_a")),
        "--out",
        s(&tmp.path().join("y.tum")),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("2 lines of timestamps.txt name no scan"),
        "{}",
        text(&o)
    );
}

/// The bytes of a little-endian u32.
fn u32_le(v: u32) -> [u8; 4] {
    v.to_le_bytes()
}

#[test]
fn damage_is_named_where_it_hits() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("run.bag");
    let o = lidarcal(&[
        "simulate",
        "--out",
        s(&tmp.path().join("sim")),
        "--duration",
        "1",
        "--seed",
        "4",
        "--bag",
        s(&bag),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let clean = std::fs::read(&bag).unwrap();
    let odometry = |path: &Path, out: &str| {
        let o = lidarcal(&[
            "odometry",
            "--scans",
            &format!("{}:/lidar_a/points", s(path)),
            "--out",
            s(&tmp.path().join(out)),
            "--quiet",
        ]);
        (
            o.status.success(),
            text(&o),
            std::fs::read_to_string(tmp.path().join(out)).ok(),
        )
    };
    let (ok, _, reference) = odometry(&bag, "clean.tum");
    assert!(ok);
    // Bytes appended after the index, and the index itself damaged: every message kept,
    // the same trajectory, and a warning that says where.
    let appended = tmp.path().join("appended.bag");
    let mut bytes = clean.clone();
    bytes.extend(std::iter::repeat_n(0xA5u8, 3000));
    std::fs::write(&appended, &bytes).unwrap();
    let index_hit = tmp.path().join("index.bag");
    let mut bytes = clean.clone();
    let n = bytes.len();
    bytes[n - 40..].iter_mut().for_each(|b| *b = 0xFF);
    std::fs::write(&index_hit, &bytes).unwrap();
    for (k, path) in [&appended, &index_hit].into_iter().enumerate() {
        let (ok, t, poses) = odometry(path, &format!("d{k}.tum"));
        assert!(ok, "{t}");
        assert!(
            t.contains("past the last message") && t.contains("byte"),
            "{t}"
        );
        assert_eq!(poses, reference, "{}: a message was lost", path.display());
        let o = lidarcal(&["info", s(path)]);
        assert!(
            o.status.success() && text(&o).contains("past the last message"),
            "{}",
            text(&o)
        );
    }
    // A bag cut inside its first chunk: the topic's emptiness is blamed on the damage, by byte.
    let cut = tmp.path().join("cut.bag");
    std::fs::write(&cut, &clean[..clean.len().min(200_000)]).unwrap();
    let (ok, t, _) = odometry(&cut, "cut.tum");
    assert!(!ok && t.contains("byte") && !t.contains("0 scans"), "{t}");
    // A topic whose declaration the cut lost: "no topic", and the damage that may be why.
    let o = lidarcal(&[
        "odometry",
        "--scans",
        &format!("{}:/lidar_c/points", s(&cut)),
        "--out",
        s(&tmp.path().join("c.tum")),
        "--quiet",
    ]);
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("damaged") && t.contains("byte"),
        "{t}"
    );
    // binary_compressed PCD whose uncompressed-size word is absurd: blamed on the word.
    let pcd = tmp.path().join("c.pcd");
    let mut body = b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA binary_compressed\n".to_vec();
    body.extend(u32_le(13));
    body.extend(u32_le(0x7fff_fff0));
    body.push(11);
    body.extend([0u8; 12]);
    std::fs::write(&pcd, &body).unwrap();
    let dir = tmp.path().join("one");
    std::fs::create_dir(&dir).unwrap();
    std::fs::copy(&pcd, dir.join("0.5.pcd")).unwrap();
    std::fs::copy(&pcd, dir.join("0.6.pcd")).unwrap();
    let o = lidarcal(&[
        "odometry",
        "--scans",
        s(&dir),
        "--out",
        s(&tmp.path().join("p.tum")),
        "--quiet",
    ]);
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("size word is damaged") && !t.contains("POINTS is wrong"),
        "{t}"
    );
}

/// A pose file whose stamps were written in nanoseconds but read as seconds is refused as a
/// whole (every line beyond 1e12), not taken as a trajectory thousands of years long.
#[test]
fn nanosecond_stamps_in_a_seconds_file_are_not_a_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 50, 10.0, 0.0);
    let ns = Trajectory {
        poses: traj
            .poses
            .iter()
            .map(|p| StampedPose {
                t_s: 1.7e18 + p.t_s * 1e9,
                ..*p
            })
            .collect(),
    };
    let a = tmp.path().join("a.tum");
    write_tum(&a, &ns).unwrap();
    let o = calibrate(&a, &a, &tmp.path().join("o"), &[]);
    assert!(
        !o.status.success() && text(&o).contains("no usable poses"),
        "{}",
        text(&o)
    );
}

/// A run folder damaged after the run: `lidarcal report` names the file and what to do, and
/// leaves the page it cannot rewrite as it was; a page of trajectories alone (no scans) still
/// holds every section.
#[test]
fn a_damaged_run_folder_is_named_by_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let [a, b, ..] = pair(dir.path());
    let out = dir.path().join("out");
    let o = calibrate(&a, &b, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    for id in [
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
    ] {
        assert!(page.contains(&format!("<section id=\"{id}\">")), "{id}");
    }
    assert!(
        page.contains("No pictures of the merged map"),
        "trajectories have no scans to draw"
    );
    let results = out.join("results.json");
    let full = std::fs::read(&results).unwrap();
    for cut in [0, 1, full.len() / 3, full.len() - 2] {
        std::fs::write(&results, &full[..cut]).unwrap();
        let o = lidarcal(&["report", s(&out)]);
        let t = text(&o);
        assert!(!o.status.success(), "cut at {cut}: {t}");
        assert!(
            t.contains("results.json") && t.contains("not a file lidarcal wrote"),
            "cut at {cut}: {t}"
        );
        assert!(!t.contains("panicked"), "{t}");
        assert_eq!(
            std::fs::read_to_string(out.join("report.html")).unwrap(),
            page
        );
    }
    std::fs::write(&results, &full).unwrap();
    let o = lidarcal(&["report", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    let o = lidarcal(&["report", s(&dir.path().join("nowhere"))]);
    assert!(
        !o.status.success() && text(&o).contains("holds no results.json"),
        "{}",
        text(&o)
    );
}
