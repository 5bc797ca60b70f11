//! The rule of the offset's rounds: after each, go on (by the secant of the last two steps),
//! stop at the estimate, or hold an offset the motion does not determine.

use super::{Anchor, ClockModel, TimeStatus};
use crate::config::Config;
use lidarcal_core::Vec6;
use lidarcal_handeye::time_offset::OffsetStep;
use lidarcal_sync::OffsetEstimate;

/// A step is limited to this many coarse grid steps (a linearisation is trusted that far).
const MAX_STEP_GRID: f64 = 2.0;
/// What a round's joint step says: the next offset, or the end of the rounds.
pub enum Round {
    /// Go on from this offset.
    Next(f64),
    /// Done: the estimate (at the offset of this round).
    Done(ClockModel),
    /// The offset is not determined: solve once more at the estimate's offset, and stop.
    Hold(ClockModel),
}

/// The largest multiple of a Gauss-Newton step the secant may take.
const MAX_SECANT_GAIN: f64 = 10.0;

/// How far to go along the step `delta` at `d`, given the previous round's `(d, delta)`: the
/// secant through the two steps (the step as a function of the offset crosses zero at the
/// estimate). Gauss-Newton alone takes the whole step, which on short pairs of noisy poses
/// undershoots: the residuals respond to a shift of interpolated poses more weakly than the
/// smoothed velocities predict (seen: 8 rounds from 0 to 34.8 ms towards 37 ms on consecutive
/// pairs at 10 Hz). Between 1 and [`MAX_SECANT_GAIN`].
fn secant_gain(d: f64, delta: f64, previous: Option<(f64, f64)>) -> f64 {
    let Some((d0, delta0)) = previous else {
        return 1.0;
    };
    let gain = (d - d0) / (delta0 - delta);
    if gain.is_finite() && gain > 1.0 {
        gain.min(MAX_SECANT_GAIN)
    } else {
        1.0
    }
}

/// Decide after a round at offset `d` (`round` counted from 1) with the joint step `step` (and
/// the previous round's offset and step); a step is limited to `step_limit_s`.
///
/// The rounds go on until the step is below `time.tolerance_s` whatever the offset's
/// uncertainty along the way (at a wrong offset the residuals are large and the offset looks
/// poorly determined); only at the end is it judged: an offset the motion determines worse
/// than `time.max_std_s` is held at `anchor`.
pub fn after_round(
    d: f64,
    round: usize,
    step: Option<&OffsetStep>,
    previous: Option<(f64, f64)>,
    (anchor, step_limit_s): (&Anchor, f64),
    coarse: Option<&OffsetEstimate>,
    config: &Config,
) -> Round {
    let t = &config.time;
    let held = |why: String| {
        Round::Hold(ClockModel::offset_only(
            anchor.offset_s,
            anchor.variance_s2,
            Vec6::zeros(),
            TimeStatus::Unobservable {
                reason: format!("{why}; {}", anchor.place),
            },
            coarse.copied(),
        ))
    };
    let Some(s) = step else {
        return held("the motion does not determine the clock offset: b's velocity changes over a motion pair no more than its noise does (constant velocity, no motion, or pairs too short to see it change: a longer pairs.interval_s, --pair-interval, may help)".into());
    };
    let converged = s.delta_s.abs() < t.tolerance_s;
    if !(converged || round >= t.max_iterations) {
        return Round::Next(
            d + (secant_gain(d, s.delta_s, previous) * s.delta_s)
                .clamp(-step_limit_s, step_limit_s),
        );
    }
    if s.std_s() > t.max_std_s {
        return held(format!("the motion determines the clock offset only to {:.1} ms (above time.max_std_s = {} ms): its speed hardly varies", s.std_s() * 1e3, t.max_std_s * 1e3));
    }
    Round::Done(ClockModel::offset_only(
        d,
        s.variance_s2,
        s.cross,
        TimeStatus::Estimated {
            rounds: round,
            converged,
        },
        coarse.copied(),
    ))
}

/// The step limit of the rounds: two grid steps of the coarse search (a linearisation is
/// trusted that far), 50 ms without one.
pub fn step_limit(coarse: Option<&OffsetEstimate>) -> f64 {
    coarse.map_or(0.05, |c| MAX_STEP_GRID * c.step_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::UNKNOWN_VARIANCE;

    fn step(delta_s: f64, std_s: f64) -> OffsetStep {
        OffsetStep {
            delta_s,
            variance_s2: std_s * std_s,
            cross: Vec6::zeros(),
            pairs_with_rate: 10,
        }
    }

    #[test]
    fn the_secant_takes_the_whole_way_when_steps_undershoot() {
        // Steps that close a third of the gap each time: the secant through two of them
        // lands on the root.
        let (target, d0, d1) = (0.037, 0.0, 0.037 / 3.0);
        let (s0, s1) = ((target - d0) / 3.0, (target - d1) / 3.0);
        let gain = secant_gain(d1, s1, Some((d0, s0)));
        assert!((d1 + gain * s1 - target).abs() < 1e-12, "{gain}");
        // No history, or a step that overshot: the plain step.
        assert_eq!(secant_gain(d1, s1, None), 1.0);
        assert_eq!(secant_gain(0.01, -0.005, Some((0.0, 0.01))), 1.0);
    }

    #[test]
    fn an_undetermined_offset_is_held_and_says_why() {
        let config = Config::default();
        let coarse = OffsetEstimate {
            offset_s: 0.04,
            correlation: 0.9,
            correlation_at_assumed: 0.5,
            runner_up_correlation: 0.2,
            runner_up_offset_s: 3.0,
            rivals: [(f64::NAN, f64::NAN); lidarcal_sync::offset::MAX_RIVALS],
            overlap_s: 50.0,
            step_s: 0.1,
        };
        // No information: held at the coarse value, its variance a grid step squared.
        let anchor = Anchor::of_coarse(Some(&coarse), &config);
        let lim = (&anchor, step_limit(Some(&coarse)));
        let Round::Hold(t) = after_round(0.04, 1, None, None, lim, Some(&coarse), &config) else {
            panic!("held")
        };
        assert_eq!(t.offset_s, 0.04);
        assert!((t.variance_s2() - 0.01).abs() < 1e-15);
        assert!(matches!(t.status, TimeStatus::Unobservable { .. }));
        // Converged but too uncertain: held too; without a trusted coarse value, at the
        // configured offset with the "unknown" variance.
        let unknown = Anchor::of_coarse(None, &config);
        let Round::Hold(t) = after_round(
            0.5,
            3,
            Some(&step(0.0, 0.05)),
            None,
            (&unknown, step_limit(None)),
            None,
            &config,
        ) else {
            panic!("held")
        };
        assert_eq!((t.offset_s, t.variance_s2()), (0.0, UNKNOWN_VARIANCE));
        // Converged and certain: done at this round's offset.
        let Round::Done(t) = after_round(
            0.037,
            2,
            Some(&step(1e-7, 1e-4)),
            None,
            lim,
            Some(&coarse),
            &config,
        ) else {
            panic!("done")
        };
        assert_eq!(t.offset_s, 0.037);
        assert!(matches!(
            t.status,
            TimeStatus::Estimated {
                converged: true,
                ..
            }
        ));
        // A large step is limited to two grid steps.
        let Round::Next(d) = after_round(
            0.0,
            1,
            Some(&step(1.0, 1e-3)),
            None,
            lim,
            Some(&coarse),
            &config,
        ) else {
            panic!("next")
        };
        assert!((d - 0.2).abs() < 1e-12, "{d}");
    }
}
