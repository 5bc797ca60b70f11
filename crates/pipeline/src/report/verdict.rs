//! A verdict in words for each component of a result: well determined, weak (and which turn
//! would help), not determined by the motion but recovered from the map, or not determined
//! and held. Read from the result alone (its covariance in the parent's axes, the directions
//! it holds) and the motion's own estimate beside it (what the motion alone left open).

use lidarcal_core::CalibrationResult;

/// The components, in the order of `covariance_ros` and the windows' `std`.
pub const COMPONENTS: [&str; 7] = ["x", "y", "z", "roll", "pitch", "yaw", "clock offset"];

/// A translation std at or under this is well determined [m] (the windows' own test).
pub const TRANSLATION_LIMIT_M: f64 = 0.01;
/// A rotation std at or under this is well determined [deg].
pub const ROTATION_LIMIT_DEG: f64 = 0.1;
/// An offset std at or under this is well determined [s].
pub const OFFSET_LIMIT_S: f64 = 0.001;

/// An offset std this large [s] is the marker of an offset nothing measured (a snapshot's).
const UNKNOWN_OFFSET_STD_S: f64 = 1.0;

/// How well one component is known.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grade {
    /// Its std is under its limit.
    Well,
    /// Determined, but its std is over its limit.
    Weak,
    /// The motion left it open; the map's overlap determined it.
    FromMap,
    /// Not determined: held.
    Held,
    /// Given, not estimated (the clock offset with `time.estimate = false`, or a snapshot's).
    Given,
    /// Estimated, but with no uncertainty stated (a snapshot of fewer than three scenes).
    Unstated,
}

/// One component's verdict.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// Which (an index into [`COMPONENTS`]).
    pub component: usize,
    /// Its grade.
    pub grade: Grade,
    /// Its std (m, deg or s).
    pub std: f64,
    /// Its std over its limit.
    pub ratio: f64,
    /// In words.
    pub words: String,
}

/// The limit of component `c` in its unit (m, deg, s).
pub fn limit(c: usize) -> f64 {
    match c {
        0..=2 => TRANSLATION_LIMIT_M,
        3..=5 => ROTATION_LIMIT_DEG,
        _ => OFFSET_LIMIT_S,
    }
}

/// Component `c`'s std from a result (parent's axes; m, deg, s).
pub fn std_of(r: &CalibrationResult, c: usize) -> f64 {
    match c {
        0..=2 => r.covariance_ros[c][c].max(0.0).sqrt(),
        3..=5 => r.covariance_ros[c][c].max(0.0).sqrt().to_degrees(),
        _ => r.time_offset_std_s,
    }
}

/// Whether a held direction of `r` moves component `c` (its part along the component's axis
/// is most of its translation or rotation part).
fn holds(r: &CalibrationResult, c: usize) -> Option<&str> {
    if c >= 6 {
        return None;
    }
    r.observability.unobservable.iter().find_map(|d| {
        let part = if c < 3 {
            &d.direction[0..3]
        } else {
            &d.direction[3..6]
        };
        let norm = part.iter().map(|v| v * v).sum::<f64>().sqrt();
        (norm > 1e-9 && (part[c % 3] / norm).abs() > 0.5).then_some(d.reason.as_str())
    })
}

/// What would determine component `c` of a parked rig's snapshot better, in words: it does
/// not move, so more scenes, not more turns.
pub fn snapshot_help(c: usize) -> String {
    if c == 6 {
        return "a snapshot cannot measure the clocks: calibrate from a recording in motion".into();
    }
    "add scenes (the rig parked in other places, its lidars seeing common surfaces in other directions): the stated uncertainty is the scenes' spread".into()
}

/// The turn that determines component `c` better, in words.
pub fn help(c: usize) -> String {
    let axes = ["x", "y", "z"];
    match c {
        0..=5 => {
            let a = c % 3;
            let others: Vec<&str> = (0..3).filter(|k| *k != a).map(|k| axes[k]).collect();
            let turn = ["roll", "pitch", "yaw"];
            let names: Vec<&str> = (0..3).filter(|k| *k != a).map(|k| turn[k]).collect();
            format!(
                "turn more about {} and {} of the reference ({} and {}): {} is learnt from turns about the other axes",
                others[0],
                others[1],
                names[0],
                names[1],
                if c < 3 {
                    format!("the translation along {}", axes[a])
                } else {
                    format!("the rotation about {}", axes[a])
                }
            )
        }
        _ => "vary the turning speed more (turn, stop, turn the other way): the clock offset is learnt from changes of angular speed".into(),
    }
}

fn show(c: usize, v: f64) -> String {
    match c {
        0..=2 => format!("{:.1} mm", 1e3 * v),
        3..=5 => format!("{v:.3} deg"),
        _ => format!("{:.2} ms", 1e3 * v),
    }
}

/// The verdict of every component of `r`, `motion` the motion's own estimate of the same
/// lidar (where the run had one), `tf_static` whether held directions were held at the
/// recording's `/tf_static`, `snapshot` whether it is a parked rig's (whose help is more
/// scenes, not more turns).
pub fn verdicts(
    r: &CalibrationResult,
    motion: Option<&CalibrationResult>,
    (tf_static, snapshot): (bool, bool),
) -> Vec<Verdict> {
    let help = if snapshot { snapshot_help } else { help };
    (0..7)
        .map(|c| {
            let std = std_of(r, c);
            let ratio = std / limit(c);
            let (grade, words) = if c == 6 && r.time_offset_std_s == 0.0 {
                (Grade::Given, "given, not estimated".to_string())
            } else if c == 6 && r.time_offset_std_s >= UNKNOWN_OFFSET_STD_S {
                (
                    Grade::Unstated,
                    "not measured: the data say nothing of the clocks (one scan per lidar, or no common motion)".to_string(),
                )
            } else if let Some(reason) = holds(r, c) {
                let at = if tf_static {
                    "held at the /tf_static value"
                } else {
                    "held at the initial guess"
                };
                (
                    Grade::Held,
                    format!("not determined by the motion: {at} ({reason}); {}", help(c)),
                )
            } else if c < 6 && r.covariance_ros[c][c] >= 0.5 * lidarcal_core::UNKNOWN_VARIANCE {
                (
                    Grade::Unstated,
                    "no uncertainty stated: the data give none (a snapshot needs three scenes or more for one)".to_string(),
                )
            } else if motion.and_then(|m| holds(m, c)).is_some() {
                (
                    Grade::FromMap,
                    format!(
                        "not determined by the motion, recovered from the map (std {})",
                        show(c, std)
                    ),
                )
            } else if ratio > 1.0 {
                (
                    Grade::Weak,
                    format!(
                        "weak (std {}, over {}): {}",
                        show(c, std),
                        show(c, limit(c)),
                        help(c)
                    ),
                )
            } else {
                (
                    Grade::Well,
                    format!("well determined (std {})", show(c, std)),
                )
            };
            Verdict {
                component: c,
                grade,
                std,
                ratio,
                words,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::result::UnobservableDirection;
    use lidarcal_core::{se3, Vec6};

    fn result() -> CalibrationResult {
        let mut r = CalibrationResult::new(
            "lidar_a",
            "lidar_b",
            &se3::exp(&Vec6::new(0.1, 0.2, 0.3, 0.0, 0.0, 0.1)),
            "mle",
        );
        for i in 0..6 {
            r.covariance_ros[i][i] = if i < 3 { 1e-6 } else { 1e-8 };
        }
        r.time_offset_std_s = 2e-4;
        r
    }

    fn held_z() -> UnobservableDirection {
        UnobservableDirection {
            direction: [0.0, 0.1, 0.99, 0.0, 0.0, 0.0],
            frame: "lidar_a".into(),
            perturbation: [0.0; 6],
            label: "translation along z of lidar_a".into(),
            reason: "every rotation is about z".into(),
        }
    }

    #[test]
    fn small_stds_are_well_determined() {
        let v = verdicts(&result(), None, (false, false));
        assert!(v.iter().all(|v| v.grade == Grade::Well), "{v:?}");
    }

    #[test]
    fn a_held_height_is_named_not_determined_by_the_motion() {
        let mut r = result();
        r.observability.unobservable.push(held_z());
        let v = verdicts(&r, None, (false, false));
        assert_eq!(v[2].grade, Grade::Held);
        assert!(
            v[2].words.contains("not determined by the motion"),
            "{}",
            v[2].words
        );
        assert!(
            v[2].words.contains("turn more about x and y"),
            "{}",
            v[2].words
        );
        assert_eq!(v[1].grade, Grade::Well);
        let v = verdicts(&r, None, (true, false));
        assert!(v[2].words.contains("/tf_static"));
    }

    #[test]
    fn a_height_the_map_recovered_says_so() {
        let mut motion = result();
        motion.observability.unobservable.push(held_z());
        let v = verdicts(&result(), Some(&motion), (false, false));
        assert_eq!(v[2].grade, Grade::FromMap);
        assert!(v[2].words.contains("recovered from the map"));
    }

    #[test]
    fn an_unknown_variance_is_no_stated_uncertainty_not_a_weak_one() {
        let mut r = result();
        for i in 0..6 {
            r.covariance_ros[i][i] = lidarcal_core::UNKNOWN_VARIANCE;
        }
        r.time_offset_std_s = 0.0;
        let v = verdicts(&r, None, (false, false));
        assert!(v[..6].iter().all(|v| v.grade == Grade::Unstated), "{v:?}");
        assert_eq!(v[6].grade, Grade::Given);
        r.time_offset_std_s = 10.0;
        assert_eq!(verdicts(&r, None, (false, false))[6].grade, Grade::Unstated);
    }

    #[test]
    fn a_large_std_is_weak_with_the_turn_that_helps() {
        let mut r = result();
        r.covariance_ros[5][5] = (0.3f64.to_radians()).powi(2);
        let v = verdicts(&r, None, (false, false));
        assert_eq!(v[5].grade, Grade::Weak);
        assert!(
            v[5].words.contains("turn more about x and y"),
            "{}",
            v[5].words
        );
    }
}
