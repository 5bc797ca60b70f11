//! A model check for pairs that span several steps: their residuals against what the
//! consecutive motions' noise could add up to.
//!
//! With one rigid extrinsic and the two trajectories in the frames assumed, a pair spanning `n`
//! steps errs by at most about `sqrt(n)` times a step's error (a random walk; scan-to-map
//! odometry errs less). Residuals many times that say that the two trajectories do not differ
//! by a fixed extrinsic at all: one drifts against the other (its rotation grows relative to the
//! other's), they are in other frames than assumed (`sensor_from_world` poses instead of
//! `world_from_sensor`), or in other units. Consecutive pairs hide it (a step's drift is
//! within its noise); long pairs accumulate it into a confident wrong answer. Such a run is
//! refused with the causes.
//!
//! And for any pairs: when the extrinsic leaves a large part of the pairs' rotation
//! unexplained (the residual a quarter of the rotation or more, on pairs that turn by several
//! degrees), no extrinsic fits, and the estimate is noise.

use super::rounds::pairs_at;
use super::Track;
use crate::config::Config;
use crate::diagnostics::Diagnostics;
use crate::error::PipelineError;
use lidarcal_core::{MotionPair, Pose};
use lidarcal_handeye::residual::{residual, PairData, XData};
use lidarcal_sync::PairParams;

/// Residuals of long pairs beyond this many times the random-walk bound of the consecutive
/// pairs' residuals refuse the run.
const MAX_RATIO: f64 = 5.0;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Pairs turning by at least this much are judged for the unexplained share [rad] (5 deg).
const TURNING_RAD: f64 = 0.087;
/// So many of them at least.
const MIN_TURNING: usize = 10;
/// The median share of a turning pair's rotation the extrinsic leaves unexplained, beyond
/// which the run is refused.
const MAX_UNEXPLAINED: f64 = 0.25;

/// Pairs whose both motions translate by at least this much are judged for the unexplained
/// share of their translation [m].
const MOVING_M: f64 = 0.3;

/// Refuse when the extrinsic `x` leaves much of the turning pairs' rotation, or of the moving
/// pairs' translation, unexplained. The translation catches what the rotation cannot: a
/// planar robot turns alike one period of its motion apart, and its pairs misassociated by a
/// clock offset 33 s off left 3.5 m of translation residual on 3.6 m motions (0.65 deg of
/// rotation, as at the true offset); the offset was stated to 0.8 ms.
pub(crate) fn check_explained(pairs: &[MotionPair], x: &Pose) -> Result<(), PipelineError> {
    check_rotation_explained(pairs, x)?;
    let xd = XData::new(x);
    let moving: Vec<PairData> = pairs
        .iter()
        .map(PairData::new)
        .filter(|p| p.ta.norm().min(p.tb.norm()) >= MOVING_M)
        .collect();
    if moving.len() < MIN_TURNING {
        return Ok(());
    }
    let n = moving.len();
    let share = median(
        moving
            .iter()
            .map(|p| residual(p, &xd).fixed_rows::<3>(0).norm() / p.ta.norm())
            .collect(),
    );
    if share > MAX_UNEXPLAINED {
        let left = if share > 2.0 {
            format!("residuals {share:.0} times the translation")
        } else {
            format!("{:.0}% of the translation", share * 100.0)
        };
        // b moving many times as far as a (or a fraction): other units, most likely.
        let ratio = median(moving.iter().map(|p| p.tb.norm() / p.ta.norm()).collect());
        let units = if !(1.0 / 3.0..=3.0).contains(&ratio) {
            format!(" b's pairs move {ratio:.3} times as far as a's: are b's poses in other units (millimetres, feet)?")
        } else {
            String::new()
        };
        return Err(PipelineError::Input(format!("the model does not fit: the extrinsic found leaves {left} of the {n} pairs that move by more than {MOVING_M} m unexplained (median): no fixed extrinsic relates these two trajectories at this clock offset.{units} Likely causes: a clock offset off by a period of a repeating motion (give --time-offset or narrow --max-offset), one trajectory in other frames or units than assumed (sensor_from_world poses, millimetres), the files of different runs or sensors, or one sensor's odometry failed")));
    }
    Ok(())
}

/// b moving more than this many times as far as a (or less than its inverse), median over the
/// pairs that both move, is no rigid mount: a lever arm adds at most its length times the
/// turn, and a pair moving 0.3 m would need metres of it.
const MAX_UNITS_RATIO: f64 = 10.0;

/// Refuse when b's pairs move many times as far as a's, whatever the extrinsic: the two
/// trajectories are in other units (b in millimetres moved 1,000 times as far). Judged
/// apart from the fit, since a fit that holds b's translation as undetermined explains
/// nothing about it (b in millimetres left consecutive pairs' translations NOT DETERMINED,
/// with no word of the cause).
pub(crate) fn check_units(pairs: &[MotionPair]) -> Result<(), PipelineError> {
    let ratios: Vec<f64> = pairs
        .iter()
        .map(|p| {
            (
                p.a_motion.translation.vector.norm(),
                p.b_motion.translation.vector.norm(),
            )
        })
        .filter(|(a, b)| a.min(*b) >= MOVING_M)
        .map(|(a, b)| b / a)
        .collect();
    if ratios.len() < MIN_TURNING {
        return Ok(());
    }
    let n = ratios.len();
    let ratio = median(ratios);
    if !(1.0 / MAX_UNITS_RATIO..=MAX_UNITS_RATIO).contains(&ratio) {
        return Err(PipelineError::Input(format!("b's motion pairs move {ratio:.3} times as far as a's (median of the {n} pairs that both move by more than {MOVING_M} m): no rigid mount does that; are the two trajectories in different units (millimetres, feet)? Convert one, or check that both files are of the same run")));
    }
    Ok(())
}

/// The rotation half of [`check_explained`].
fn check_rotation_explained(pairs: &[MotionPair], x: &Pose) -> Result<(), PipelineError> {
    let xd = XData::new(x);
    let shares: Vec<f64> = pairs
        .iter()
        .map(PairData::new)
        .filter(|p| p.angle_a().min(p.angle_b()) >= TURNING_RAD)
        .map(|p| residual(&p, &xd).fixed_rows::<3>(3).norm() / p.angle_a())
        .collect();
    if shares.len() < MIN_TURNING {
        return Ok(());
    }
    let n = shares.len();
    let share = median(shares);
    if share > MAX_UNEXPLAINED {
        return Err(PipelineError::Input(format!("the model does not fit: the extrinsic found leaves {:.0}% of the rotation of the {n} pairs that turn by more than {:.0} deg unexplained (median): no fixed extrinsic relates these two trajectories. Likely causes: one trajectory is in other frames than assumed (sensor_from_world poses instead of world_from_sensor), the files are of different runs or sensors, a clock offset beyond the search (time.max_offset_s), or one sensor's odometry failed", share * 100.0, TURNING_RAD.to_degrees())));
    }
    Ok(())
}

/// Median rotation [rad] and translation [m] residual norms and median span [s] of `pairs` at
/// `x`.
fn scale(pairs: &[MotionPair], x: &Pose) -> (f64, f64, f64) {
    let xd = XData::new(x);
    let r: Vec<_> = pairs
        .iter()
        .map(|p| residual(&PairData::new(p), &xd))
        .collect();
    (
        median(r.iter().map(|r| r.fixed_rows::<3>(3).norm()).collect()),
        median(r.iter().map(|r| r.fixed_rows::<3>(0).norm()).collect()),
        median(pairs.iter().map(|p| p.t1_s - p.t0_s).collect()),
    )
}

/// Refuse the run when the pairs' residuals at `x` exceed what the consecutive motions' noise
/// could add up to (see the module); nothing to check for consecutive pairs.
pub(crate) fn check_long_pairs(
    a: &Track,
    b: &Track,
    offset_s: f64,
    pairs: &[MotionPair],
    x: &Pose,
    config: &Config,
) -> Result<(), PipelineError> {
    if config.pairs.interval_s.seconds().unwrap_or(0.0) <= 0.0 || pairs.is_empty() {
        return Ok(());
    }
    let consecutive_config = Config {
        pairs: PairParams {
            interval_s: lidarcal_sync::PairInterval::Seconds(0.0),
            ..config.pairs.clone()
        },
        ..config.clone()
    };
    let Ok(steps) = pairs_at(
        a,
        b,
        offset_s,
        &consecutive_config,
        &mut Diagnostics::default(),
    ) else {
        return Ok(());
    };
    if steps.len() < 10 {
        return Ok(());
    }
    let (rot1, trans1, span1) = scale(&steps, x);
    let (rot, trans, span) = scale(pairs, x);
    let n = (span / span1.max(1e-9)).max(1.0);
    let bound = |step: f64| MAX_RATIO * n.sqrt() * step.max(1e-12);
    let (over_rot, over_trans) = (rot / bound(rot1), trans / bound(trans1));
    if over_rot > 1.0 || over_trans > 1.0 {
        return Err(PipelineError::Input(format!("the model does not fit: pairs spanning {span:.2} s leave residuals of {:.3} deg / {:.1} mm (medians), {:.0} times what the consecutive motions' residuals ({:.4} deg / {:.2} mm) could add up to over {n:.0} steps; the trajectories do not differ by one fixed extrinsic: one drifts against the other, or one is in other frames than assumed (sensor_from_world poses instead of world_from_sensor) or other units, or the mount moved. Check the two files; --pair-interval 0 (consecutive motions) sees less of the drift but cannot remove it", rot.to_degrees(), trans * 1e3, (over_rot.max(over_trans)) * MAX_RATIO, rot1.to_degrees(), trans1 * 1e3)));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::{se3, Vec6};

    /// Pairs of a rig with extrinsic `x`: a's motions turn and move, b's are `x^-1 A x`; with
    /// `swap`, b's translations are another motion's (a misassociation).
    fn pairs(x: &Pose, swap: bool) -> Vec<MotionPair> {
        (0..40)
            .map(|k| {
                let f = k as f64;
                let a = se3::exp(&Vec6::new(
                    1.0 + 0.3 * (0.7 * f).sin(),
                    0.5 * (0.3 * f).cos(),
                    0.1 * (0.5 * f).sin(),
                    0.2 * (0.4 * f).sin(),
                    0.15 * (0.9 * f).cos(),
                    0.3 * (0.2 * f).sin() + 0.1,
                ));
                let mut b = x.inverse() * a * x;
                if swap {
                    // Another pair's translation: the rotation still fits, the translation not.
                    let other =
                        se3::exp(&Vec6::new(-0.9, 1.1 * (0.2 * f).cos(), 0.3, 0.0, 0.0, 0.0));
                    b.translation = other.translation;
                }
                MotionPair {
                    t0_s: f,
                    t1_s: f + 1.0,
                    a_motion: a,
                    b_motion: b,
                    a_covariance: None,
                    b_covariance: None,
                    a_drift_covariance: None,
                    b_drift_covariance: None,
                    b_rate: None,
                    b_rate_noise_gain: None,
                }
            })
            .collect()
    }

    #[test]
    fn unexplained_translation_is_refused_and_explained_motion_passes() {
        let x = se3::exp(&Vec6::new(0.4, -0.2, 0.1, 0.05, -0.1, 0.8));
        assert!(check_explained(&pairs(&x, false), &x).is_ok());
        let e = check_explained(&pairs(&x, true), &x)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("the translation of the 40 pairs") && e.contains("unexplained"),
            "{e}"
        );
    }
}
