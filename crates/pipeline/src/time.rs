//! b's clock offset for a pair of tracks: the coarse offset from the angular speeds (the sync
//! stage), then rounds of (pairs at the offset -> hand-eye -> joint offset step) until the step
//! vanishes (the hand-eye stage's [`lidarcal_handeye::time_offset`]).

use crate::config::Config;
use crate::diagnostics::Diagnostics;
use crate::error::PipelineError;
use lidarcal_core::{Mat6, Trajectory, Vec6, UNKNOWN_VARIANCE};
use lidarcal_handeye::time_offset::OffsetStep;
use lidarcal_sync::{coarse_offset, OffsetError, OffsetEstimate, OffsetSearch};

/// How the offset was settled.
#[derive(Clone, Debug, PartialEq)]
pub enum TimeStatus {
    /// Given (`time.estimate = false`): not estimated.
    Given,
    /// Estimated jointly with the extrinsic.
    Estimated {
        /// Rounds run.
        rounds: usize,
        /// The last step was below `time.tolerance_s`.
        converged: bool,
    },
    /// The data do not determine it: held where `reason` says.
    Unobservable {
        /// Why, and where it is held.
        reason: String,
    },
}

/// What was found about b's clock offset.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeEstimate {
    /// `d`: b's stamp `t` was taken at `t - d` on a's clock [s].
    pub offset_s: f64,
    /// Its variance [s^2] (0 when given; [`UNKNOWN_VARIANCE`] when nothing determines it).
    pub variance_s2: f64,
    /// Covariance of the extrinsic's right perturbation with the offset.
    pub cross: Vec6,
    /// How it was settled.
    pub status: TimeStatus,
    /// The coarse search's result, when it ran.
    pub coarse: Option<OffsetEstimate>,
    /// b's clock rate against a's, when it was tested (an estimated offset); `offset_s` holds
    /// at its reference time.
    pub rate: Option<ClockRate>,
    /// A jump of b's clock during the recording (a clock set by NTP, say), when the offset was
    /// tested for one; `offset_s` holds after it.
    pub jump: Option<ClockJump>,
}

/// A jump of b's clock against a's during the recording: b's stamps before `at_s` (a's clock)
/// carry the offset `d - size_s`, those after it `d` (the offset of [`TimeEstimate`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ClockJump {
    /// How far b's clock jumped ahead [s] (0 when not estimated).
    pub size_s: f64,
    /// Its variance; when not estimated, that of the test at the likeliest time [s^2].
    pub variance_s2: f64,
    /// The jump the test measured at its likeliest time, estimated or not [s].
    pub measured_s: f64,
    /// The likeliest time of the jump, a's clock [s].
    pub at_s: f64,
    /// The times the data do not tell from `at_s` (the jump's fit within 16 in chi-square of
    /// the best, the scatter's factor applied), a's clock [s].
    pub at_range_s: (f64, f64),
    /// The data showed a jump and it was estimated.
    pub estimated: bool,
    /// The data showed a jump (beyond the test's threshold, or a change that the rate's test
    /// shows and that a line does not explain clearly better), estimated or not: one that is
    /// shown but not estimated could not be placed in time, or told from a rate, and keeps
    /// the rate from being estimated too.
    pub shown: bool,
    /// Covariance of the extrinsic's right perturbation with the jump (zero when not
    /// estimated).
    pub cross: Vec6,
    /// Covariance of the offset with the jump [s^2].
    pub offset_covariance: f64,
    /// Covariance of the jump with the rate, when the two were estimated together (zero
    /// otherwise) [s].
    pub rate_covariance: f64,
}

impl ClockJump {
    /// Standard deviation [s].
    pub fn std_s(&self) -> f64 {
        self.variance_s2.max(0.0).sqrt()
    }
}

/// b's clock rate against a's: b's stamp `t` was taken at `t - d - r (t - d - t_ref)` on a's
/// clock, `d` the offset at `t_ref`.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockRate {
    /// `r`, as estimated (0 when not: the offset is one constant) [s/s].
    pub rate: f64,
    /// Its variance; when not estimated, that of the test [(s/s)^2].
    pub variance: f64,
    /// The rate the test measured, estimated or not [s/s].
    pub measured: f64,
    /// `t_ref`, a's clock [s].
    pub reference_s: f64,
    /// The data showed a rate and it was estimated.
    pub estimated: bool,
    /// Estimated with a jump (`calibrate::clock_joint`), shown or not: its uncertainty is in
    /// the extrinsic's, the offset's and the jump's even when it is alike.
    pub with_jump: bool,
    /// Covariance of the extrinsic's right perturbation with the rate (zero when neither
    /// estimated nor estimated with a jump).
    pub cross: Vec6,
    /// Covariance of the offset with the rate [s].
    pub offset_covariance: f64,
    /// How the offset measured in windows of the recording scattered about its line (the
    /// offset's and the rate's variances are raised by its factor); `None`: too few windows
    /// determine the offset.
    pub scatter: Option<WindowScatter>,
}

/// The offset measured in windows of the recording, each on its own, against a line in time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowScatter {
    /// Windows that determined the offset.
    pub windows: usize,
    /// Their chi-square about the line over its degrees of freedom (1 where the motion
    /// noise explains the scatter).
    pub ratio: f64,
    /// The factor the clock's variances were raised by: the ratio, at least 1.
    pub factor: f64,
}

impl ClockRate {
    /// Standard deviation [s/s].
    pub fn std(&self) -> f64 {
        self.variance.max(0.0).sqrt()
    }
}

impl TimeEstimate {
    /// A given offset.
    pub fn given(offset_s: f64) -> Self {
        Self {
            offset_s,
            variance_s2: 0.0,
            cross: Vec6::zeros(),
            status: TimeStatus::Given,
            coarse: None,
            rate: None,
            jump: None,
        }
    }

    /// What the clock's uncertainty adds to the extrinsic's covariance given the clock (the
    /// marginal is the conditional plus this): the offset's, or with an estimated rate the
    /// offset's and the rate's together.
    pub fn extrinsic_increase(&self) -> Mat6 {
        if !(self.variance_s2 > 0.0) {
            return Mat6::zeros();
        }
        // The clock's estimated parameters: the offset, an estimated rate, an estimated jump
        // (their covariance nil unless the two were estimated together).
        let mut cols = vec![self.cross];
        let mut var = vec![self.variance_s2];
        let mut with_offset = vec![0.0];
        let rate = self
            .rate
            .as_ref()
            .filter(|r| (r.estimated || r.with_jump) && r.variance > 0.0);
        if let Some(r) = rate {
            cols.push(r.cross);
            var.push(r.variance);
            with_offset.push(r.offset_covariance);
        }
        let jump = self
            .jump
            .as_ref()
            .filter(|j| j.estimated && j.variance_s2 > 0.0);
        if let Some(j) = jump {
            cols.push(j.cross);
            var.push(j.variance_s2);
            with_offset.push(j.offset_covariance);
        }
        let m = cols.len();
        let mut cov = nalgebra::DMatrix::<f64>::from_diagonal(&nalgebra::DVector::from_vec(var));
        for c in 1..m {
            cov[(0, c)] = with_offset[c];
            cov[(c, 0)] = with_offset[c];
        }
        if let (Some(_), Some(j)) = (rate, jump) {
            cov[(1, 2)] = j.rate_covariance;
            cov[(2, 1)] = j.rate_covariance;
        }
        let cross = nalgebra::Matrix6xX::from_columns(&cols);
        cov.try_inverse()
            .map_or_else(Mat6::zeros, |inv| &cross * inv * cross.transpose())
    }

    /// Standard deviation [s].
    pub fn std_s(&self) -> f64 {
        self.variance_s2.sqrt()
    }

    /// The 7x7 covariance of (x y z rx ry rz dt) given the extrinsic's 6x6 (marginal) one.
    pub fn joint_covariance(&self, extrinsic: &Mat6) -> nalgebra::SMatrix<f64, 7, 7> {
        let mut c = nalgebra::SMatrix::<f64, 7, 7>::zeros();
        c.fixed_view_mut::<6, 6>(0, 0).copy_from(extrinsic);
        c.fixed_view_mut::<6, 1>(0, 6).copy_from(&self.cross);
        c.fixed_view_mut::<1, 6>(6, 0)
            .copy_from(&self.cross.transpose());
        c[(6, 6)] = self.variance_s2;
        c
    }
}

/// A trajectory and where it came from (for messages).
#[derive(Clone, Copy)]
pub struct Named<'a> {
    /// The trajectory.
    pub trajectory: &'a Trajectory,
    /// Its origin ("odometry of lidar_a", a file).
    pub origin: &'a str,
}

/// The first offset of the rounds: the coarse one when the angular speeds determine it, else
/// the configured one (with a warning saying why). An error when the two recordings share no
/// time at any offset.
pub fn starting_offset(
    a: Named<'_>,
    b: Named<'_>,
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<(f64, Option<OffsetEstimate>), PipelineError> {
    let assumed = config.association.time_offset_s;
    let t = &config.time;
    let search = OffsetSearch {
        assumed_s: assumed,
        max_offset_s: t.max_offset_s,
        min_overlap_fraction: t.min_overlap_fraction,
    };
    match coarse_offset(a.trajectory, b.trajectory, &search) {
        Ok(e) if e.correlation >= t.min_correlation => {
            if e.runner_up_correlation > e.correlation - AMBIGUOUS_MARGIN {
                diagnostics.warn(1, format!("the angular speeds of {} and {} correlate almost as well ({:.3} against {:.3}) at another peak, more than {} s from the best: the motion repeats itself, and the offset found ({:.3} s) may be off by a period; narrow the search (time.max_offset_s) if you know roughly where it is", a.origin, b.origin, e.runner_up_correlation, e.correlation, lidarcal_sync::offset::SEPARATE_PEAK_S, e.offset_s));
            }
            Ok((e.offset_s, Some(e)))
        }
        Ok(e) => {
            diagnostics.warn(1, format!("the angular speeds of {} and {} correlate at most {:.2} (below time.min_correlation = {}) at any clock offset: the coarse search does not determine it; starting from {assumed} s (association.time_offset_s)", a.origin, b.origin, e.correlation, t.min_correlation));
            Ok((assumed, Some(e)))
        }
        Err(e @ OffsetError::NoOverlap { .. }) => {
            let overlap = spans_overlap(a, b, assumed);
            if overlap {
                diagnostics.warn(1, format!("clock offset of {} against {}: {e}; starting from {assumed} s (association.time_offset_s)", b.origin, a.origin));
                Ok((assumed, None))
            } else {
                Err(PipelineError::Input(format!("{} and {} have no common time: {e}. Check that they are of the same recording, or give the offset (association.time_offset_s, --time-offset)", a.origin, b.origin)))
            }
        }
        Err(e) => {
            diagnostics.warn(1, format!("clock offset of {} against {}: {e}; starting from {assumed} s (association.time_offset_s)", b.origin, a.origin));
            Ok((assumed, None))
        }
    }
}

/// Two peaks of the correlation closer than this are ambiguous.
pub const AMBIGUOUS_MARGIN: f64 = 0.05;

impl TimeEstimate {
    /// Whether the coarse search's best peak had a rival nearly as good.
    pub fn ambiguous(coarse: &OffsetEstimate) -> bool {
        coarse.runner_up_correlation > coarse.correlation - AMBIGUOUS_MARGIN
    }
}

/// A step is limited to this many coarse grid steps (a linearisation is trusted that far).
const MAX_STEP_GRID: f64 = 2.0;

fn spans_overlap(a: Named<'_>, b: Named<'_>, d: f64) -> bool {
    match (a.trajectory.span_s(), b.trajectory.span_s()) {
        (Some((a0, a1)), Some((b0, b1))) => b0 - d < a1 && b1 - d > a0,
        _ => false,
    }
}

/// What a round's joint step says: the next offset, or the end of the rounds.
pub enum Round {
    /// Go on from this offset.
    Next(f64),
    /// Done: the estimate (at the offset of this round).
    Done(TimeEstimate),
    /// The offset is not determined: solve once more at the estimate's offset, and stop.
    Hold(TimeEstimate),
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

/// Where an offset the motion does not determine is held, and how well that place is known.
#[derive(Clone, Debug, PartialEq)]
pub struct Anchor {
    /// The offset [s].
    pub offset_s: f64,
    /// Its variance [s^2] ([`UNKNOWN_VARIANCE`] when nothing places it).
    pub variance_s2: f64,
    /// Where that is, in words ("held at ...").
    pub place: String,
}

impl Anchor {
    /// The configured offset, nothing known about it.
    pub fn configured(config: &Config) -> Self {
        Self {
            offset_s: config.association.time_offset_s,
            variance_s2: UNKNOWN_VARIANCE,
            place: format!(
                "held at association.time_offset_s = {} s",
                config.association.time_offset_s
            ),
        }
    }

    /// The coarse search's lag when it is trusted (correlates well, no rival nearly as good),
    /// good to a grid step; else the configured offset.
    pub fn of_coarse(coarse: Option<&OffsetEstimate>, config: &Config) -> Self {
        match coarse
            .filter(|c| c.correlation >= config.time.min_correlation && !TimeEstimate::ambiguous(c))
        {
            Some(c) => Self {
                offset_s: c.offset_s,
                variance_s2: c.step_s * c.step_s,
                place: format!("held at the angular speeds' best lag, {:.4} s (good to about one sample period, {:.1} ms)", c.offset_s, c.step_s * 1e3),
            },
            None => Self::configured(config),
        }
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
        Round::Hold(TimeEstimate {
            offset_s: anchor.offset_s,
            variance_s2: anchor.variance_s2,
            cross: Vec6::zeros(),
            status: TimeStatus::Unobservable {
                reason: format!("{why}; {}", anchor.place),
            },
            coarse: coarse.copied(),
            rate: None,
            jump: None,
        })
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
    Round::Done(TimeEstimate {
        offset_s: d,
        variance_s2: s.variance_s2,
        cross: s.cross,
        status: TimeStatus::Estimated {
            rounds: round,
            converged,
        },
        coarse: coarse.copied(),
        rate: None,
        jump: None,
    })
}

/// The step limit of the rounds: two grid steps of the coarse search (a linearisation is
/// trusted that far), 50 ms without one.
pub fn step_limit(coarse: Option<&OffsetEstimate>) -> f64 {
    coarse.map_or(0.05, |c| MAX_STEP_GRID * c.step_s)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!((t.variance_s2 - 0.01).abs() < 1e-15);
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
        assert_eq!((t.offset_s, t.variance_s2), (0.0, UNKNOWN_VARIANCE));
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
