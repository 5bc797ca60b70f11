//! The calibrations a user compares: any JSON or YAML holding objects with `parent_frame`,
//! `child_frame`, a translation and `rotation_xyzw` (a `results.json`, a `result.json`, a
//! simulator's `truth.json`, an `extrinsics.yaml`, a hand-written file; `time_offset_s` used
//! where present), a URDF's fixed joints, or a recording's `/tf_static`. Each becomes a tree
//! of frames, looked up from the reference to every other lidar through any chain
//! (`base_link` to both, say), so that every lidar's pose is found, or the file and the
//! missing frame are named before any work.

use super::run::RunRecord;
use crate::error::PipelineError;
use crate::recording::StaticTransforms;
use lidarcal_core::{se3, Pose, Vec3};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use std::path::{Path, PathBuf};

/// The names `evaluate` gives its own candidates.
pub const BUILT_IN: [&str; 3] = ["final", "motion", "map"];

/// One candidate: every non-reference lidar's `reference_from_lidar` and, where the file
/// gives it, its clock offset [s] (the run's otherwise).
#[derive(Clone, Debug)]
pub struct Candidate {
    /// Its name (`final`, `motion`, or the user's).
    pub name: String,
    /// Where it came from (a file, a recording's topic, or the run).
    pub origin: String,
    /// By lidar, the reference first (`None` for the reference).
    pub lidars: Vec<Option<(Pose, Option<f64>)>>,
}

/// A `--candidate NAME=SPEC` as given.
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateSpec {
    /// The name.
    pub name: String,
    /// A file, or `RECORDING:/tf_static`.
    pub spec: String,
}

/// A transform a file gives: `(parent, child, parent_from_child, clock offset)`.
type PoseEdge = (String, String, Pose, Option<f64>);

/// Clock offsets a file gives: `(parent, child, offset)`.
type Offsets = Vec<(String, String, f64)>;

fn refuse(msg: String) -> PipelineError {
    PipelineError::Input(msg)
}

/// A JSON or YAML object's pose, when it has the fields of one.
fn object_pose(
    o: &serde_json::Map<String, serde_json::Value>,
) -> Option<(String, String, Pose, Option<f64>)> {
    let text = |k: &str| o.get(k)?.as_str().map(str::to_string);
    let numbers = |k: &str| -> Option<Vec<f64>> {
        o.get(k)?
            .as_array()?
            .iter()
            .map(serde_json::Value::as_f64)
            .collect()
    };
    let (parent, child) = (text("parent_frame")?, text("child_frame")?);
    let t = numbers("translation_m").or_else(|| numbers("translation"))?;
    let q = numbers("rotation_xyzw")?;
    if t.len() != 3 || q.len() != 4 || t.iter().chain(&q).any(|v| !v.is_finite()) {
        return None;
    }
    let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
    if !(quat.norm() > 0.5) {
        return None;
    }
    let pose = Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(quat),
    );
    let offset = o.get("time_offset_s").and_then(serde_json::Value::as_f64);
    Some((parent, child, pose, offset))
}

/// Every pose object in `v`, depth first in the file's order.
fn walk(v: &serde_json::Value, out: &mut Vec<PoseEdge>) {
    match v {
        serde_json::Value::Object(o) => {
            if let Some(p) = object_pose(o) {
                out.push(p);
            }
            for x in o.values() {
                walk(x, out);
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
        _ => {}
    }
}

/// The fixed joints of a URDF (a `<robot>`, or joints alone as lidarcal writes them).
fn urdf_edges(path: &Path, text: &str) -> Result<Vec<PoseEdge>, PipelineError> {
    let doc = roxmltree::Document::parse(text)
        .map_err(|e| refuse(format!("{}: not a URDF (XML: {e})", path.display())))?;
    let mut out = Vec::new();
    for joint in doc.descendants().filter(|n| n.has_tag_name("joint")) {
        let link = |tag: &str| {
            joint
                .children()
                .find(|c| c.has_tag_name(tag))
                .and_then(|c| c.attribute("link"))
                .map(str::to_string)
        };
        let (Some(parent), Some(child)) = (link("parent"), link("child")) else {
            continue;
        };
        let origin = joint.children().find(|c| c.has_tag_name("origin"));
        let triple = |attr: &str| -> Result<[f64; 3], PipelineError> {
            let Some(s) = origin.and_then(|o| o.attribute(attr)) else {
                return Ok([0.0; 3]);
            };
            let v: Vec<f64> = s
                .split_whitespace()
                .filter_map(|w| w.parse().ok())
                .collect();
            match v.as_slice() {
                [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok([*a, *b, *c]),
                _ => Err(refuse(format!(
                    "{}: joint {parent} -> {child}: origin {attr}=\"{s}\" is not three numbers",
                    path.display()
                ))),
            }
        };
        let (xyz, rpy) = (triple("xyz")?, triple("rpy")?);
        let pose = Pose::from_parts(
            Translation3::new(xyz[0], xyz[1], xyz[2]),
            UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
        );
        out.push((parent, child, pose, None));
    }
    Ok(out)
}

/// Read a candidate's transforms: `(tree, offsets by child frame where the parent is given
/// directly)`.
fn transforms(spec: &str) -> Result<(StaticTransforms, Offsets), PipelineError> {
    let (path, topic) = match spec.rsplit_once(':') {
        Some((p, t)) if t.trim_start_matches('/') == "tf_static" => (PathBuf::from(p), Some(t)),
        _ => (PathBuf::from(spec), None),
    };
    if !path.exists() {
        return Err(refuse(format!(
            "--candidate: {} does not exist",
            path.display()
        )));
    }
    if topic.is_some() {
        let tree = crate::recording::static_transforms(&path)?.ok_or_else(|| {
            refuse(format!(
                "{}: holds no /tf_static (tf2_msgs/TFMessage) topic",
                path.display()
            ))
        })?;
        return Ok((tree, Vec::new()));
    }
    let text = std::fs::read_to_string(&path)
        .map_err(|e| refuse(format!("{}: cannot be read as text ({e})", path.display())))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mut poses = Vec::new();
    match ext.as_str() {
        "urdf" | "xml" | "xacro" => poses = urdf_edges(&path, &text)?,
        "yaml" | "yml" => {
            let v: serde_json::Value = serde_norway::from_str(&text)
                .map_err(|e| refuse(format!("{}: not YAML ({e})", path.display())))?;
            walk(&v, &mut poses);
        }
        _ => {
            let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                refuse(format!(
                    "{}: not JSON ({e}); a candidate is a JSON or YAML file of extrinsics, a URDF (.urdf), or RECORDING:/tf_static",
                    path.display()
                ))
            })?;
            walk(&v, &mut poses);
        }
    }
    if poses.is_empty() {
        return Err(refuse(format!(
            "{}: holds no transform (objects with parent_frame, child_frame, translation_m and rotation_xyzw, or URDF joints)",
            path.display()
        )));
    }
    let mut tree = StaticTransforms {
        origin: path.display().to_string(),
        edges: Vec::new(),
    };
    let mut offsets = Vec::new();
    for (parent, child, pose, offset) in poses {
        // The first object naming each pair: a results.json lists its results before its
        // pairwise estimates.
        if tree
            .edges
            .iter()
            .any(|(p, c, _)| *p == parent && *c == child)
        {
            continue;
        }
        if let Some(d) = offset {
            offsets.push((parent.clone(), child.clone(), d));
        }
        tree.edges.push((parent, child, pose));
    }
    Ok((tree, offsets))
}

/// The candidate `spec` for the run's lidars: every non-reference lidar found from the
/// reference, else an error naming the file and the frame it lacks.
pub(crate) fn load(spec: &CandidateSpec, run: &RunRecord) -> Result<Candidate, PipelineError> {
    if BUILT_IN.contains(&spec.name.as_str()) {
        return Err(refuse(format!(
            "--candidate {}=...: '{}' is the name of a built-in candidate ({}); choose another",
            spec.name,
            spec.name,
            BUILT_IN.join(", ")
        )));
    }
    lidarcal_core::check_name(&spec.name)?;
    let (tree, offsets) = transforms(&spec.spec)?;
    let reference = &run.lidars[0];
    let mut lidars = vec![None];
    for l in &run.lidars[1..] {
        let found = reference.frames.iter().find_map(|rf| {
            l.frames
                .iter()
                .find_map(|lf| tree.lookup(rf, lf).map(|p| (rf, lf, p)))
        });
        let Some((rf, lf, pose)) = found else {
            let mut frames: Vec<String> = tree
                .edges
                .iter()
                .flat_map(|(p, c, _)| [p.clone(), c.clone()])
                .collect();
            frames.sort();
            frames.dedup();
            return Err(refuse(format!(
                "{}: connects no frame of lidar '{}' ({}) to the reference '{}' ({}); it names {}",
                tree.origin,
                l.name,
                l.frames.join(" or "),
                reference.name,
                reference.frames.join(" or "),
                frames.join(", ")
            )));
        };
        let strip = |f: &str| f.trim_start_matches('/').to_string();
        let offset = offsets
            .iter()
            .find(|(p, c, _)| strip(p) == strip(rf) && strip(c) == strip(lf))
            .map(|(_, _, d)| *d);
        lidars.push(Some((pose, offset)));
    }
    Ok(Candidate {
        name: spec.name.clone(),
        origin: tree.origin,
        lidars,
    })
}

/// A result's pose.
pub(crate) fn pose_of(t: &[f64; 3], q: &[f64; 4]) -> Pose {
    Pose::from_parts(
        Translation3::from(Vec3::new(t[0], t[1], t[2])),
        UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
    )
}

/// The run's own candidates: `final` (its result), `motion` (the motion's estimate before the
/// map refinement, where the run keeps one apart from the final one: the joint estimate of
/// three or more lidars) and `map` (the map refinement's own estimate).
pub(crate) fn built_in(run: &RunRecord) -> Vec<Candidate> {
    let rest = &run.lidars[1..];
    let mut out = Vec::new();
    let final_lidars: Option<Vec<_>> = rest
        .iter()
        .map(|l| {
            l.result.as_ref().map(|r| {
                Some((
                    pose_of(&r.translation_m, &r.rotation_xyzw),
                    Some(r.time_offset_s),
                ))
            })
        })
        .collect();
    if let Some(f) = final_lidars {
        out.push(Candidate {
            name: "final".into(),
            origin: format!("{} (the run's result)", run.dir.display()),
            lidars: std::iter::once(None).chain(f).collect(),
        });
    }
    let motion: Option<Vec<_>> = rest
        .iter()
        .map(|l| {
            l.motion.as_ref().map(|r| {
                Some((
                    pose_of(&r.translation_m, &r.rotation_xyzw),
                    Some(r.time_offset_s),
                ))
            })
        })
        .collect();
    // A pair's pairwise entry is its final result (the map refinement fused into it): the
    // motion's own estimate is then not on record, and the same numbers twice are no
    // candidate.
    let same = |a: &[Option<(Pose, Option<f64>)>]| {
        out.first().is_some_and(|f: &Candidate| {
            f.lidars[1..].iter().zip(a).all(|(x, y)| match (x, y) {
                (Some((p, _)), Some((q, _))) => se3::log(&(p.inverse() * q)).norm() < 1e-12,
                _ => false,
            })
        })
    };
    if let Some(m) = motion.filter(|m| !same(m)) {
        out.push(Candidate {
            name: "motion".into(),
            origin: "the motion's estimate before the map refinement".into(),
            lidars: std::iter::once(None).chain(m).collect(),
        });
    }
    let map: Option<Vec<_>> = rest
        .iter()
        .map(|l| {
            let m = l.result.as_ref()?.map_refinement.as_ref()?;
            Some(Some((
                pose_of(&m.translation_m, &m.rotation_xyzw),
                Some(m.time_offset_s),
            )))
        })
        .collect();
    if let Some(m) = map {
        out.push(Candidate {
            name: "map".into(),
            origin: "the map refinement's own estimate, before its fusion with the motion's".into(),
            lidars: std::iter::once(None).chain(m).collect(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_json_with_pose_objects_and_urdf_joints_are_read() {
        let json = r#"{"a": [{"parent_frame": "lidar_a", "child_frame": "lidar_b",
            "translation_m": [1, 2, 3], "rotation_xyzw": [0, 0, 0, 1], "time_offset_s": 0.02}]}"#;
        let v: serde_json::Value = serde_json::from_str(json).unwrap();
        let mut out = Vec::new();
        walk(&v, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].3, Some(0.02));
        let urdf = r#"<robot name="r"><joint name="j" type="fixed"><parent link="base_link"/>
            <child link="lidar_b"/><origin xyz="0.5 0 1" rpy="0 0 1.5707963"/></joint></robot>"#;
        let e = urdf_edges(Path::new("r.urdf"), urdf).unwrap();
        assert_eq!((e[0].0.as_str(), e[0].1.as_str()), ("base_link", "lidar_b"));
        let x = e[0].2.rotation * Vec3::x();
        assert!((x - Vec3::y()).norm() < 1e-6);
        let bad = r#"<robot><joint><parent link="a"/><child link="b"/><origin xyz="1 2"/></joint></robot>"#;
        assert!(urdf_edges(Path::new("r.urdf"), bad)
            .unwrap_err()
            .to_string()
            .contains("three numbers"));
    }
}
