//! The pair interval chosen from the data (`pairs.interval_s = "auto"`, the default).
//!
//! Consecutive poses of a 10 Hz odometry turn by a degree or two: their motion pairs inform
//! the extrinsic's rotation about as much as their noise does, and the estimate is an order of
//! magnitude less precise than with pairs spanning a few seconds (measured on the demo's
//! tunnel: `x -0.5196 +- 0.0477` against `-0.4995 +- 0.0027` at 3 s). For scan-to-map
//! odometry a pair's error does not grow with its span, and its information about the
//! rotation grows with the angle it turns by; sliding pairs overlap, so the number of
//! independent ones is about the recording's length over twice the span (the HAC covariance
//! counts them so). But a trajectory whose error grows with time (visual-inertial or
//! scan-to-scan odometry, the Tango phones' poses) is best at consecutive poses. So the span is
//! chosen in two steps: [`candidates`] are consecutive poses, the shortest span over which the
//! reference turns by a median [`TARGET_ROTATION_DEG`] (at most [`MAX_INTERVAL_S`] and a
//! [`MIN_SPANS`]-th of the recording, enough independent pairs for the HAC covariance) and a
//! third of it; then the whole estimate runs at each and the span whose estimate is the most
//! certain wins ([`score`]; measured: the Tango phones, consecutive +-0.054 deg against 3 s
//! +-0.14 deg; the simulated tunnel, 3 s ten times better than consecutive).

use lidarcal_core::Trajectory;
use lidarcal_sync::PairInterval;

/// The median rotation of a pair the choice aims at [deg].
pub const TARGET_ROTATION_DEG: f64 = 20.0;
/// The longest interval chosen [s].
pub const MAX_INTERVAL_S: f64 = 5.0;
/// The recording holds at least this many intervals.
pub const MIN_SPANS: f64 = 20.0;
/// A given interval must fit this many times into the recording: overlapping pairs' covariance
/// (the HAC sandwich) rests on about a third of the recording's length over the span in
/// independent stretches, and with fewer than a handful it understates the error at random
/// (measured: 3 s pairs over 20 s, one seed in 20 at 4.7 sigma).
pub const MIN_GIVEN_SPANS: f64 = 15.0;
/// The spans tried [s] (0: consecutive poses).
const CANDIDATES_S: [f64; 12] = [0.0, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0];
/// A span shorter than this many of the reference's sample periods is consecutive poses (the
/// grid is in seconds; keyframes every half second make its first steps one period).
const MIN_PERIODS: f64 = 1.5;
/// Starting poses sampled per span.
const SAMPLES: usize = 400;

/// The interval the pairs span and how it was set.
#[derive(Clone, Debug, PartialEq)]
pub struct ChosenInterval {
    /// Seconds (0: consecutive poses).
    pub seconds: f64,
    /// How it was chosen, in words, when it was (`None`: given).
    pub reason: Option<String>,
}

/// Median rotation [rad] of the reference over spans of at least `span_s`, from sampled starts.
fn median_rotation(traj: &Trajectory, span_s: f64) -> Option<f64> {
    let p = &traj.poses;
    if p.len() < 3 {
        return None;
    }
    let step = (p.len() / SAMPLES).max(1);
    let mut angles = Vec::new();
    for i in (0..p.len() - 1).step_by(step) {
        let j = if span_s <= 0.0 {
            i + 1
        } else {
            i + p[i..].partition_point(|q| q.t_s - p[i].t_s < span_s - 1e-9)
        };
        if j >= p.len() {
            break;
        }
        let m = p[i].world_from_sensor.inverse() * p[j].world_from_sensor;
        angles.push(m.rotation.angle());
    }
    if angles.is_empty() {
        return None;
    }
    angles.sort_by(f64::total_cmp);
    Some(angles[angles.len() / 2])
}

/// Refuse a given interval too long for the recording `a` (see [`MIN_GIVEN_SPANS`]), naming
/// the longest that fits.
pub fn check_given(a: &Trajectory, configured: PairInterval) -> Result<(), String> {
    let (Some(s), Some(first), Some(last)) =
        (configured.seconds(), a.poses.first(), a.poses.last())
    else {
        return Ok(());
    };
    let length = last.t_s - first.t_s;
    if s > 0.0 && length < MIN_GIVEN_SPANS * s {
        return Err(format!(
            "pairs.interval_s (--pair-interval) = {s} s over a recording of {length:.1} s: \
             overlapping pairs that long leave too few independent stretches to state the \
             covariance honestly (it needs at least {MIN_GIVEN_SPANS} intervals in the \
             recording); use at most {:.2} s, or auto (the default)",
            length / MIN_GIVEN_SPANS
        ));
    }
    Ok(())
}

/// The spans to try for `configured` (one when given), shortest first, with the reference's
/// median turn over each [rad].
pub fn candidates(a: &Trajectory, configured: PairInterval) -> Vec<(f64, f64)> {
    if let Some(s) = configured.seconds() {
        return vec![(s, f64::NAN)];
    }
    let longest = by_rotation(a);
    let mut out = vec![(0.0, median_rotation(a, 0.0).unwrap_or(0.0))];
    let third = grid(a)
        .rev()
        .find(|&t| t > 0.0 && t <= longest.0 / 3.0 + 1e-9);
    for t in third.into_iter().chain([longest.0]) {
        if out.iter().all(|c| (c.0 - t).abs() > 1e-9) {
            out.push((t, median_rotation(a, t).unwrap_or(0.0)));
        }
    }
    out
}

/// How certain an estimate is, in one number: the root of the translation variances [m] plus
/// the root of the rotation variances [rad] times 1 m, from the full covariance (an undetermined
/// direction counts with its "unknown" variance).
pub fn score(covariance: &lidarcal_core::Mat6) -> f64 {
    let t = (0..3).map(|k| covariance[(k, k)].max(0.0)).sum::<f64>();
    let r = (3..6).map(|k| covariance[(k, k)].max(0.0)).sum::<f64>();
    t.sqrt() + r.sqrt()
}

/// A longer span wins over a shorter one only when its score is lower by this many of its
/// own sampling errors: a span's stated covariance rests on about the recording's length over
/// twice the span in independent stretches, `K`, and its standard deviations are uncertain by
/// about `1 / sqrt(2 K)`; the least of a few noisy scores is the most understated one, not
/// the most certain estimate (measured on 100 random walks of real EuRoC motion at 5 Hz:
/// 0.5 s won over consecutive poses by 4-11% in half of them, and its estimates were 1.12x
/// the Cramer-Rao bound in rotation, 1.09x at consecutive poses, with 7-D NEES up to 31).
pub const SCORE_MARGIN_SIGMAS: f64 = 1.0;

/// The index of the winning span among `tried` (span [s], median turn, score), for a
/// recording `duration_s` long: the shortest span unless a longer one is more certain by more
/// than its score's sampling error ([`SCORE_MARGIN_SIGMAS`]); `None` when nothing was tried.
pub fn best(tried: &[(f64, f64, f64)], duration_s: f64) -> Option<usize> {
    let mut order: Vec<usize> = (0..tried.len()).collect();
    order.sort_by(|&i, &j| tried[i].0.total_cmp(&tried[j].0));
    let mut best = *order.first()?;
    for &k in &order[1..] {
        let (span, _, score) = tried[k];
        let independent = (duration_s / (2.0 * span.max(1e-9))).max(1.0);
        let margin = SCORE_MARGIN_SIGMAS / (2.0 * independent).sqrt();
        if score < tried[best].2 * (1.0 - margin).max(0.0) {
            best = k;
        }
    }
    Some(best)
}

/// The outcome for the chosen span among `tried` (span, median turn [rad], score).
pub fn chosen(tried: &[(f64, f64, f64)], best: usize) -> ChosenInterval {
    let (seconds, median, _) = tried[best];
    let list = tried
        .iter()
        .map(|(t, m, s)| {
            format!(
                "{t} s (median turn {:.1} deg, score {s:.4})",
                m.to_degrees()
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    ChosenInterval {
        seconds,
        reason: Some(format!("pairs span at least {seconds} s (median turn {:.1} deg), chosen from the data: of {list}, the span whose estimate is the most certain (score: root of the translation variances in m plus of the rotation variances in rad; a longer span must beat a shorter one by more than its score's sampling error); --pair-interval S sets it, 0 uses consecutive poses", median.to_degrees())),
    }
}

/// The spans of the grid longer than consecutive poses of `a` (its sample period).
fn grid(a: &Trajectory) -> impl DoubleEndedIterator<Item = f64> {
    let period = a.median_step_s().unwrap_or(0.0);
    CANDIDATES_S
        .into_iter()
        .filter(move |&t| t > 0.0 && t >= MIN_PERIODS * period)
}

/// The span over which the reference turns by the target (see the module), with its median
/// turn [rad].
fn by_rotation(a: &Trajectory) -> (f64, f64) {
    let duration = a.span_s().map_or(0.0, |(t0, t1)| t1 - t0);
    let cap = MAX_INTERVAL_S.min(duration / MIN_SPANS);
    let target = TARGET_ROTATION_DEG.to_radians();
    let mut chosen = (0.0, median_rotation(a, 0.0).unwrap_or(0.0));
    if chosen.1 >= target {
        return chosen;
    }
    for t in grid(a).filter(|&t| t <= cap) {
        let Some(m) = median_rotation(a, t) else {
            break;
        };
        chosen = (t, m);
        if m >= target {
            break;
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::trajectory::StampedPose;
    use lidarcal_core::{so3, Pose, Vec3};

    fn turning(rate_deg_s: f64, seconds: f64) -> Trajectory {
        Trajectory {
            poses: (0..(seconds * 10.0) as usize)
                .map(|k| {
                    let t = k as f64 * 0.1;
                    StampedPose {
                        t_s: t,
                        world_from_sensor: Pose::from_parts(
                            nalgebra::Translation3::new(t, 0.0, 0.0),
                            so3::exp(&Vec3::new(0.0, 0.0, (rate_deg_s * t).to_radians())),
                        ),
                    }
                })
                .collect(),
        }
    }

    #[test]
    fn the_candidates_reach_the_target_turn_within_their_caps() {
        let spans = |t: &Trajectory| -> Vec<f64> {
            candidates(t, PairInterval::Auto)
                .iter()
                .map(|c| c.0)
                .collect()
        };
        // 50 deg/s: 0.5 s turns by 25 deg (a third of it: none on the grid).
        assert_eq!(spans(&turning(50.0, 100.0)), vec![0.0, 0.5]);
        // 12 deg/s: 2 s, and a third of it.
        assert_eq!(spans(&turning(12.0, 100.0)), vec![0.0, 0.5, 2.0]);
        // 250 deg/s: consecutive poses already turn by 25 deg.
        assert_eq!(spans(&turning(250.0, 100.0)), vec![0.0]);
        // Straight: the longest allowed; a 41 s recording allows 2 s.
        assert_eq!(spans(&turning(0.0, 200.0)), vec![0.0, 1.5, 5.0]);
        assert_eq!(spans(&turning(0.0, 41.0)), vec![0.0, 0.5, 2.0]);
        // Given: as given.
        assert_eq!(spans(&Trajectory { poses: vec![] }).len(), 1);
        let g = candidates(&turning(40.0, 100.0), PairInterval::Seconds(3.0));
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].0, 3.0);
    }
}
