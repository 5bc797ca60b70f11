//! Association of two trajectories in time: b's pose at each of a's stamps, interpolated on
//! SE(3) (the default) or, as an explicit choice, the nearest pose of b.

pub use crate::params::{AssociationParams, Matching, Tolerances};
use lidarcal_core::{Pose, Trajectory};

/// One instant seen by both sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Matched {
    /// Time on a's clock [s].
    pub t_s: f64,
    /// Index of the pose of a.
    pub a_index: usize,
    /// `world_a_from_a` at `t_s`.
    pub world_from_a: Pose,
    /// `world_b_from_b` at `t_s` (nearest or interpolated).
    pub world_from_b: Pose,
    /// The b pose was interpolated.
    pub interpolated: bool,
    /// Time on b's clock [s].
    pub t_b_s: f64,
}

/// The matched instants and what could not be matched.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Association {
    /// Matched instants in time order.
    pub matched: Vec<Matched>,
    /// Poses of a with no b pose near enough (outside b's span or in a gap).
    pub unmatched: usize,
    /// How many b poses were interpolated.
    pub interpolated: usize,
    /// Nearest-stamp matching: how many matches reused a pose of b that an earlier pose of a
    /// had already taken (their motions are then not independent).
    pub reused: usize,
    /// The tolerances used (`auto` resolved for b's sample period).
    pub tolerances: Tolerances,
}

/// Why two trajectories cannot be associated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SyncError {
    /// The two trajectories do not overlap in time (after the clock offset).
    #[error("no time overlap: a spans [{a0:.3}, {a1:.3}] s, b spans [{b0:.3}, {b1:.3}] s on a's clock; check that both files are from the same recording, or give the clock offset")]
    NoOverlap {
        /// a's first stamp.
        a0: f64,
        /// a's last stamp.
        a1: f64,
        /// b's first stamp on a's clock.
        b0: f64,
        /// b's last stamp on a's clock.
        b1: f64,
    },
    /// A trajectory has no poses.
    #[error("trajectory {0} is empty")]
    Empty(&'static str),
    /// The overlap holds fewer than two matched poses.
    #[error("only {matched} poses could be matched in time (nearest-stamp tolerance {max_dt_s} s, interpolation gap {max_gap_s} s); the stamps may be on different clocks or the rates too different")]
    TooFewMatches {
        /// Matched count.
        matched: usize,
        /// Tolerance used.
        max_dt_s: f64,
        /// Gap used.
        max_gap_s: f64,
    },
}

/// Associate `a` and `b` in time (both sorted, as the readers return them).
pub fn associate(
    a: &Trajectory,
    b: &Trajectory,
    params: &AssociationParams,
) -> Result<Association, SyncError> {
    let (a0, a1) = a.span_s().ok_or(SyncError::Empty("a"))?;
    let (b0, b1) = b.span_s().ok_or(SyncError::Empty("b"))?;
    let d = params.time_offset_s;
    if a1 < b0 - d || b1 - d < a0 {
        return Err(SyncError::NoOverlap {
            a0,
            a1,
            b0: b0 - d,
            b1: b1 - d,
        });
    }
    let bt: Vec<f64> = b.poses.iter().map(|p| p.t_s - d).collect();
    let tol = params.tolerances(b.median_step_s().unwrap_or(0.0));
    let mut out = Association {
        tolerances: tol,
        ..Association::default()
    };
    let mut last_nearest: Option<usize> = None;
    for (i, pa) in a.poses.iter().enumerate() {
        let t = pa.t_s;
        let k = bt.partition_point(|&x| x < t); // first b at or after t
        let matched = match params.matching {
            Matching::Interpolate => {
                if k < bt.len() && bt[k] == t {
                    Some((b.poses[k].world_from_sensor, false))
                } else if k > 0 && k < bt.len() && bt[k] - bt[k - 1] <= tol.max_gap_s {
                    b.pose_at(t + d).map(|pose| (pose, true))
                } else {
                    None
                }
            }
            Matching::Nearest => {
                let nearest = [k.checked_sub(1), (k < bt.len()).then_some(k)]
                    .into_iter()
                    .flatten()
                    .min_by(|&x, &y| (bt[x] - t).abs().total_cmp(&(bt[y] - t).abs()))
                    .filter(|&j| (bt[j] - t).abs() <= tol.max_dt_s);
                nearest.map(|j| {
                    if last_nearest == Some(j) {
                        out.reused += 1;
                    }
                    last_nearest = Some(j);
                    (b.poses[j].world_from_sensor, false)
                })
            }
        };
        match matched {
            Some((world_from_b, interpolated)) => {
                out.interpolated += usize::from(interpolated);
                out.matched.push(Matched {
                    t_s: t,
                    a_index: i,
                    world_from_a: pa.world_from_sensor,
                    world_from_b,
                    interpolated,
                    t_b_s: t + d,
                });
            }
            None => out.unmatched += 1,
        }
    }
    if out.matched.len() < 2 {
        return Err(SyncError::TooFewMatches {
            matched: out.matched.len(),
            max_dt_s: tol.max_dt_s,
            max_gap_s: tol.max_gap_s,
        });
    }
    Ok(out)
}

/// Keep the first matched instant and then each one at least `min_interval_s` after the last
/// kept, so that consecutive motion pairs span at least that long (high-rate odometry gives
/// motions too small to inform hand-eye; a longer interval gives larger rotations for the same
/// per-motion error). 0 keeps everything.
pub fn thin(assoc: &mut Association, min_interval_s: f64) {
    if !(min_interval_s > 0.0) {
        return;
    }
    let mut last = f64::NEG_INFINITY;
    assoc.matched.retain(|m| {
        let keep = m.t_s - last >= min_interval_s - 1e-9;
        if keep {
            last = m.t_s;
        }
        keep
    });
}
