//! Each lidar's result in the `result.json` schema: the pairwise one against the reference,
//! with the joint estimate's pose, offset and covariance, and what the map refinement did.

use super::inputs::Lidar;
use super::joint::{JointEstimate, Mat7};
use super::refine::MapRefinement;
use super::PairOutcome;
use crate::config::Config;
use crate::diagnostics::Kind;
use crate::error::PipelineError;
use crate::result::to_result;
use lidarcal_core::result::UnobservableDirection;
use lidarcal_core::{CalibrationResult, Mat6, Vec6};

/// Every lidar's result but the reference's; an estimate that is not finite is an error.
pub(crate) fn results(
    lidars: &[Lidar<'_>],
    pairwise: &[PairOutcome],
    joint: Option<&JointEstimate>,
    refinements: &[Option<MapRefinement>],
    config: &Config,
) -> Result<Vec<CalibrationResult>, PipelineError> {
    let results: Vec<CalibrationResult> = (1..lidars.len())
        .map(|k| {
            let mut res = result_of(k, pairwise, joint, config);
            if let Some(m) = &refinements[k] {
                with_map(&mut res, m);
            }
            res
        })
        .collect();
    for r in &results {
        check_finite(r, lidars)?;
    }
    Ok(results)
}

/// `res` with what the map refinement `m` did: its method, the directions it determined, and
/// the map's own estimate.
fn with_map(res: &mut CalibrationResult, m: &MapRefinement) {
    res.method = format!(
        "{} + map ({} of {} keyframes)",
        res.method, m.used, m.keyframes
    );
    if m.directions == 0 && m.motion_scale == 0.0 {
        undetermined_by_map(res);
    }
    if m.contradicted {
        contradicted(res, m);
    }
    if !m.contradicted {
        recovered_by_map(res, m);
    }
    res.observability.degenerate = !res.observability.unobservable.is_empty();
    let (pose, offset_s, offset_std_s) = m.map_estimate;
    let q = pose.rotation;
    let t = pose.translation.vector;
    res.map_refinement = Some(lidarcal_core::result::MapEstimateJson {
        keyframes: m.keyframes,
        used: m.used,
        outliers: m.outliers,
        translation_m: [t.x, t.y, t.z],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
        std: m.map_std.into(),
        time_offset_s: offset_s,
        time_offset_std_s: offset_std_s,
        disagreement: m.disagreement,
        directions: m.directions,
        motion_scale: m.motion_scale,
        overlap_share: m.overlap_share,
    });
}

/// A result that is not finite, as an error naming its inputs.
fn check_finite(r: &CalibrationResult, lidars: &[Lidar<'_>]) -> Result<(), PipelineError> {
    let Some(field) = r.non_finite_field() else {
        return Ok(());
    };
    let child = lidars.iter().find(|l| l.name == r.child_frame);
    let from: Vec<String> = child
        .map(|l| l.source.paths())
        .unwrap_or_default()
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    Err(PipelineError::Input(format!(
        "the estimate of {} in {} is not finite ({field}): its inputs ({}, and {}'s) hold values that swamp the solve; check them for absurd poses or covariances",
        r.child_frame,
        r.parent_frame,
        from.join(", "),
        r.parent_frame
    )))
}

/// The directions of `res` the motion could not determine and the map refinement `m` did:
/// no longer reported unobservable, and a warning says so, with the map's uncertainty.
fn recovered_by_map(res: &mut CalibrationResult, m: &MapRefinement) {
    let mut notes = Vec::new();
    let parent = res.parent_frame.clone();
    res.observability.unobservable.retain_mut(|d| {
        if d.label == crate::result::TIME_OFFSET_LABEL {
            if m.offset_std_s > MAP_OFFSET_DETERMINED_S {
                d.reason = offset_left_open(&d.reason, m, &parent);
                return true;
            }
            let kind = Kind::MapDetermined {
                label: d.label.clone(),
                reason: d.reason.clone(),
                std: format!("{:.2} ms", m.offset_std_s * 1e3),
            };
            notes.push(kind.text(1));
            return false;
        }
        let p = Vec6::from_column_slice(&d.perturbation);
        match m.recovered.iter().find(|(u, _)| p.dot(u).abs() > 0.99) {
            Some((u, std)) => {
                let rotation = u.fixed_rows::<3>(3).norm() > u.fixed_rows::<3>(0).norm();
                let std = if rotation {
                    format!("{:.3} deg", std.to_degrees())
                } else {
                    format!("{:.1} mm", std * 1e3)
                };
                let kind = Kind::MapDetermined {
                    label: d.label.clone(),
                    reason: d.reason.clone(),
                    std,
                };
                notes.push(kind.text(1));
                false
            }
            None => true,
        }
    });
    if let Some(tied) = tied_to_offset(res, m) {
        res.observability.unobservable.push(tied);
    }
    res.observability.degenerate = !res.observability.unobservable.is_empty();
    res.warnings.extend(notes);
}

/// A result that is the map's alone (the motion's answer set aside, see
/// `RigState::replace`): the motion's undetermined directions were of another basin, so they
/// give way to the parent's axes along which the map's own std exceeds the limits the map is
/// judged by ([`super::refine::map_determines`]'s), each named NOT determined with that std.
fn undetermined_by_map(res: &mut CalibrationResult) {
    res.observability
        .unobservable
        .retain(|d| d.label == crate::result::TIME_OFFSET_LABEL);
    let c = res.covariance_ros;
    let parent = res.parent_frame.clone();
    let child_from_parent = res.parent_from_child().map(|p| p.rotation.inverse());
    for i in 0..6 {
        let std = c[i][i].max(0.0).sqrt();
        let rotation = i >= 3;
        let (limit, text) = if rotation {
            (
                super::refine::MAP_DETERMINES_RAD,
                format!("{:.2} deg", std.to_degrees()),
            )
        } else {
            (
                super::refine::MAP_DETERMINES_M,
                format!("{:.1} mm", std * 1e3),
            )
        };
        if std <= limit {
            continue;
        }
        let axis = ["x", "y", "z"][i % 3];
        let mut direction = [0.0; 6];
        direction[i] = 1.0;
        let unit = lidarcal_core::Vec3::from_fn(|r, _| if r == i % 3 { 1.0 } else { 0.0 });
        let child = child_from_parent.map_or(unit, |q| q * unit);
        let mut perturbation = [0.0; 6];
        for r in 0..3 {
            perturbation[r + if rotation { 3 } else { 0 }] = child[r];
        }
        res.observability.unobservable.push(UnobservableDirection {
            direction,
            frame: parent.clone(),
            perturbation,
            label: if rotation {
                format!("rotation about {axis} of {parent}")
            } else {
                format!("translation along {axis} of {parent}")
            },
            reason: format!(
                "the motion does not determine it, and the lidars' overlap gives it a std of {text} (more than a tenth of the motion's limits): a longer recording, or one where the lidars see more in common, would"
            ),
        });
    }
}

/// A result whose motion and map contradict each other (see `MapRefinement::contradicted`):
/// every part of it NOT determined, the clock offset too.
fn contradicted(res: &mut CalibrationResult, m: &MapRefinement) {
    let reason = format!(
        "the motion's estimate and the map's contradict each other (squared Mahalanobis distance {:.0} over {} directions) and only {} of {} keyframes registered: one of them is of another basin (a repeated motion, whose clock offset may be a repeat away, in a repeated scene); neither is trusted",
        m.disagreement, m.directions, m.used, m.keyframes
    );
    let parent = res.parent_frame.clone();
    let child_from_parent = res.parent_from_child().map(|p| p.rotation.inverse());
    res.observability.unobservable.clear();
    for i in 0..6 {
        let rotation = i >= 3;
        let axis = ["x", "y", "z"][i % 3];
        let mut direction = [0.0; 6];
        direction[i] = 1.0;
        let unit = lidarcal_core::Vec3::from_fn(|r, _| if r == i % 3 { 1.0 } else { 0.0 });
        let child = child_from_parent.map_or(unit, |q| q * unit);
        let mut perturbation = [0.0; 6];
        for r in 0..3 {
            perturbation[r + if rotation { 3 } else { 0 }] = child[r];
        }
        res.observability.unobservable.push(UnobservableDirection {
            direction,
            frame: parent.clone(),
            perturbation,
            label: if rotation {
                format!("rotation about {axis} of {parent}")
            } else {
                format!("translation along {axis} of {parent}")
            },
            reason: reason.clone(),
        });
    }
    res.observability.unobservable.push(UnobservableDirection {
        direction: [0.0; 6],
        frame: res.child_frame.clone(),
        perturbation: [0.0; 6],
        label: crate::result::TIME_OFFSET_LABEL.into(),
        reason,
    });
}

/// Where the clock offset stays NOT determined and its std moves the translation along the
/// travel by more than [`TIED_TRANSLATION_M`], that translation as NOT determined too: at
/// nearly constant velocity the two are one direction, and the translation's ± is only as good
/// as the offset's.
fn tied_to_offset(res: &CalibrationResult, m: &MapRefinement) -> Option<UnobservableDirection> {
    let open = res
        .observability
        .unobservable
        .iter()
        .any(|d| d.label == crate::result::TIME_OFFSET_LABEL);
    let lever = m.offset_lever_m_per_s;
    if !open || !(lever.norm() * m.offset_std_s > TIED_TRANSLATION_M) {
        return None;
    }
    let along = lever.normalize();
    let axis = ["x", "y", "z"][along.iamax()];
    let label = format!("translation along {axis} of {}", res.parent_frame);
    if res
        .observability
        .unobservable
        .iter()
        .any(|d| d.label == label)
    {
        return None;
    }
    let child = m.map_estimate.0.rotation.inverse() * along;
    Some(UnobservableDirection {
        direction: [along.x, along.y, along.z, 0.0, 0.0, 0.0],
        frame: res.parent_frame.clone(),
        perturbation: [child.x, child.y, child.z, 0.0, 0.0, 0.0],
        label,
        reason: format!(
            "tied to the clock offset, which is NOT determined: at nearly constant velocity an offset error and a shift along the travel are one direction, so this translation is known only as well as the offset ({:.1} mm of it per 10 ms; the value shown is at the offset shown); give --time-offset S if you know it, or record a change of speed",
            lever.norm() * 10.0
        ),
    })
}

/// See [`tied_to_offset`] [m].
const TIED_TRANSLATION_M: f64 = 0.005;

/// Why a clock offset neither the motion nor the map determines stays open: the motion's
/// `reason`, and what the keyframes saw of it, with the translation it is tied to.
fn offset_left_open(reason: &str, m: &MapRefinement, parent: &str) -> String {
    let lever = m.offset_lever_m_per_s;
    let axis = lever.iamax();
    let per_10ms = lever.norm() * 0.01 * 1e3;
    let map = format!(
        "the map's keyframes put it at {:+.1} ms, to {:.1} ms (1 sigma), beyond the {:.0} ms that would determine it",
        m.map_estimate.1 * 1e3,
        m.offset_std_s * 1e3,
        MAP_OFFSET_DETERMINED_S * 1e3
    );
    let tie = if per_10ms >= 1.0 {
        format!(
            "; at nearly constant velocity the offset and the translation along {} of {parent} are one direction (10 ms of offset is {per_10ms:.1} mm along it), so that translation is as uncertain: a change of speed or of turn rate separates them",
            ["x", "y", "z"][axis]
        )
    } else {
        String::new()
    };
    format!("{reason}; {map}{tie}")
}

/// A clock offset the motion could not determine is the map's when its fused std is below
/// this [s] (at a walking or driving speed of 1-2 m/s, 5-10 mm along the travel). On 10 s
/// straight drives (simulated tunnel, seeds never tuned on) the map stated 7-10 ms where it
/// erred by up to 60 ms: beyond 5 ms it is left NOT determined, with the translation tied to it.
const MAP_OFFSET_DETERMINED_S: f64 = 0.005;

/// Lidar `k`'s result: the pairwise one against the reference, with the joint estimate's
/// pose, offset and covariance when there is one.
fn result_of(
    k: usize,
    pairwise: &[PairOutcome],
    joint: Option<&JointEstimate>,
    config: &Config,
) -> CalibrationResult {
    let p = pairwise
        .iter()
        .find(|p| p.i == 0 && p.j == k)
        .expect("every lidar is calibrated against the reference");
    let c = &p.calibration;
    let method = config.handeye.method.name();
    let Some(e) = joint else {
        let mut res = to_result(&c.solution, &c.time, method, &c.diagnostics);
        res.pair_interval_s = Some(c.pair_interval.seconds);
        return res;
    };
    let block: Mat7 = e.block(k);
    let mut solution = c.solution.clone();
    solution.a_from_b = e.ref_from[k];
    solution.covariance = Mat6::from_fn(|r, s| block[(r, s)]);
    let mut time = c.time.clone();
    time.set_offset_from(e.offsets_s[k], &block);
    let mut res = to_result(&solution, &time, "joint", &c.diagnostics);
    res.method = format!("joint ({method} pairwise)");
    res.pair_interval_s = Some(c.pair_interval.seconds);
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A height the map determined leaves the unobservable list, with a warning that says so;
    /// a direction it did not stays.
    #[test]
    fn a_height_the_map_recovered_is_no_longer_reported_unobservable() {
        let mut res = CalibrationResult::new(
            "lidar_a",
            "lidar_b",
            &lidarcal_core::Pose::identity(),
            "mle",
        );
        let direction = |u: [f64; 6], label: &str| UnobservableDirection {
            direction: u,
            frame: "lidar_a".into(),
            perturbation: u,
            label: label.into(),
            reason: "planar motion".into(),
        };
        res.observability.unobservable = vec![
            direction(
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                "translation along z of lidar_a",
            ),
            direction(
                [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
                "rotation about x of lidar_b",
            ),
        ];
        res.observability.degenerate = true;
        let m = MapRefinement {
            keyframes: 60,
            used: 59,
            outliers: 0,
            correction: Vec6::zeros(),
            map_std: Vec6::zeros(),
            map_estimate: (lidarcal_core::Pose::identity(), 0.0, 1.0),
            recovered: vec![(Vec6::new(0.0, 0.0, -1.0, 0.0, 0.0, 0.0), 0.0021)],
            offset_std_s: f64::INFINITY,
            overlap_share: [0.0; 7],
            contradicted: false,
            offset_lever_m_per_s: lidarcal_core::Vec3::new(1.0, 0.0, 0.0),
            disagreement: 3.0,
            directions: 6,
            motion_scale: 1.0,
            measurements: Vec::new(),
        };
        recovered_by_map(&mut res, &m);
        assert_eq!(res.observability.unobservable.len(), 1);
        assert_eq!(
            res.observability.unobservable[0].label,
            "rotation about x of lidar_b"
        );
        assert!(res.observability.degenerate);
        assert_eq!(res.warnings.len(), 1);
        assert!(
            res.warnings[0].starts_with("translation along z of lidar_a: the motion could not")
                && res.warnings[0].contains("2.1 mm"),
            "{}",
            res.warnings[0]
        );
        // A clock offset the motion could not tell: the map's when it pins it to 5 ms; left
        // open (20 ms at 1 m/s along x), with the translation along the travel tied to it.
        let offset = UnobservableDirection {
            direction: [0.0; 6],
            frame: "lidar_b".into(),
            perturbation: [0.0; 6],
            label: crate::result::TIME_OFFSET_LABEL.into(),
            reason: "the motion repeats itself".into(),
        };
        for (std_s, kept) in [(0.02, 3), (0.0004, 1)] {
            let mut res = res.clone();
            res.observability.unobservable.push(offset.clone());
            recovered_by_map(
                &mut res,
                &MapRefinement {
                    offset_std_s: std_s,
                    ..m.clone()
                },
            );
            assert_eq!(res.observability.unobservable.len(), kept, "{std_s}");
            if kept == 3 {
                let tied = &res.observability.unobservable[2];
                assert!(
                    tied.label == "translation along x of lidar_a" && tied.reason.contains("tied"),
                    "{tied:?}"
                );
            }
        }
    }
}
