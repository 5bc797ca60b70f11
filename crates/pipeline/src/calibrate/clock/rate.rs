//! b's clock rate against a's: tested once the offset is estimated, and estimated with it when
//! the data show one.
//!
//! Two clocks that nothing disciplines to each other (a lidar stamping with its own
//! oscillator, a second computer without PTP or chrony) drift apart by tens of parts per
//! million: 50 ppm is 30 ms over ten minutes, 1.8 deg of a motion pair's rotation at 60 deg/s.
//! A constant offset then fits the recording's middle and misses its ends, while its stated
//! uncertainty, drawn from the whole recording, is a fraction of a millisecond.
//!
//! The test is the joint Gauss-Newton system with the rate as one more unknown beside the
//! offset ([`clock_step`]), at the constant-offset solution. A rate beyond [`RATE_Z`] of its
//! standard deviations is estimated: b's stamps are put on a clock running at a's rate
//! ([`rescaled`]) and the rounds of the offset estimate run again, until the rate's step
//! vanishes. The offset is then stated at the reference time (the middle of the pairs), and
//! the extrinsic's covariance includes the rate's uncertainty. Below the threshold the offset
//! stays one constant and the test's resolution is reported with it.

use super::terms::rescaled;
use crate::calibrate::rounds::{Rounds, RoundsOutcome};
use crate::clock::{
    Anchor, ClockCovariance, ClockModel, ClockRate, Finding, Term, TimeStatus, Unresolved,
    WindowScatter,
};
use crate::error::PipelineError;
use lidarcal_handeye::time_offset::{clock_step, offset_step_within, ClockStep};
use nalgebra::{DMatrix, Matrix6xX};

/// A rate counts as shown when it is this many standard deviations from zero (two-sided
/// 0.1%: one run in a thousand of two clocks that run alike estimates a rate it need not).
pub const RATE_Z: f64 = 3.29;

/// Rounds of (rate step -> offset rounds on the rescaled clock) at most.
pub(crate) const MAX_RATE_ROUNDS: usize = 8;

/// Test b's clock rate at `outcome` (the constant-offset estimate of `ctx`, or the estimate
/// after a jump), and estimate it when the data show one: beyond [`RATE_Z`] standard
/// deviations, and no jump shown but not estimated (a change that a jump explains better
/// than a rate, but that could not be placed, is not read as a rate either). An offset that
/// was not estimated is left as it is.
pub(crate) fn settle(
    ctx: &Rounds<'_>,
    mut outcome: RoundsOutcome,
) -> Result<RoundsOutcome, PipelineError> {
    let config = ctx.config;
    if !config.time.estimate_rate || !matches!(outcome.time.status, TimeStatus::Estimated { .. }) {
        return Ok(outcome);
    }
    let Some((lo, hi)) = span(&outcome) else {
        return Ok(outcome);
    };
    let (t_ref, half_span) = (0.5 * (lo + hi), 0.5 * (hi - lo));
    let Some(test) = clock_step(&outcome.pairs, &outcome.solution, &config.handeye, t_ref) else {
        return Ok(outcome);
    };
    let measured = test.delta[1];
    // The offset measured window by window scatters about its line more than the motion
    // noise says on real recordings (Tango phones: 2.3-3.2x in std); both the test and the
    // offset's statement are raised to match. The spread of a jump shown, not estimated, is
    // no motion noise: it is not raised.
    let scatter = window_scatter(&outcome, config, (lo, hi), t_ref);
    let factor = scatter.map_or(1.0, |w| w.factor);
    let test = scaled(test, factor);
    let kept = outcome.time.jump.as_ref().map_or(0.0, |j| j.spread_s2);
    outcome.time.covariance.raise_offset(factor, kept);
    let shown = measured.abs() > RATE_Z * test.rate_std();
    let mut tested = ClockRate {
        rate: 0.0,
        measured,
        test_variance: test.cov[(1, 1)],
        reference_s: t_ref,
        span_s: 2.0 * half_span,
        finding: Finding::NotShown,
        given_jump: false,
        scatter,
    };
    if !shown {
        outcome.time.rate = Some(tested);
        return Ok(outcome);
    }
    if outcome.time.unresolved_jump() {
        tested.finding = Finding::Unresolved(Unresolved::BesideJump);
        outcome.time.rate = Some(tested);
        return Ok(outcome);
    }
    match estimate(ctx, &outcome, &tested, test.delta[0], (lo, hi))? {
        Some(o) => Ok(o),
        None => {
            tested.finding = Finding::Unresolved(Unresolved::Unsettled);
            outcome.time.rate = Some(tested);
            Ok(outcome)
        }
    }
}

/// Estimate the rate `tested` with the offset (stepped by `offset_step_s` from the test):
/// b's stamps put on a clock running at a's rate ([`rescaled`]), the rounds run again until
/// the rate's step vanishes. `None` when it does not settle in [`MAX_RATE_ROUNDS`]. An
/// estimated jump of `outcome` stays in the model, its covariance with the rate nil.
fn estimate(
    ctx: &Rounds<'_>,
    outcome: &RoundsOutcome,
    tested: &ClockRate,
    offset_step_s: f64,
    (lo, hi): (f64, f64),
) -> Result<Option<RoundsOutcome>, PipelineError> {
    let config = ctx.config;
    let (t_ref, half_span) = (tested.reference_s, 0.5 * (hi - lo));
    let anchor = Anchor::of_coarse(ctx.coarse, config);
    let (mut rate, mut d) = (tested.measured, outcome.time.offset_s + offset_step_s);
    for _ in 0..MAX_RATE_ROUNDS {
        let b = rescaled(ctx.b, rate, d, t_ref);
        let here = Rounds { b: &b, ..*ctx };
        let mut o = here.run(d, &anchor)?;
        let step = match (
            &o.time.status,
            clock_step(&o.pairs, &o.solution, &config.handeye, t_ref),
        ) {
            (TimeStatus::Estimated { .. }, Some(s)) => s,
            _ => return Ok(None),
        };
        let scatter = window_scatter(&o, config, (lo, hi), t_ref);
        let step = scaled(step, scatter.map_or(1.0, |w| w.factor));
        if step.delta[1].abs() * half_span < config.time.tolerance_s {
            o.time.covariance = with_jump_of(&outcome.time, &step);
            o.time.rate = Some(ClockRate {
                rate,
                finding: Finding::Estimated,
                scatter,
                ..tested.clone()
            });
            o.time.jump = outcome.time.jump.clone();
            return Ok(Some(o));
        }
        rate += step.delta[1];
        d = o.time.offset_s + step.delta[0];
    }
    Ok(None)
}

/// The covariance of (offset, rate) from the rate's `step`, with the estimated jump of
/// `before` (the model the rate was tested at) kept: its variance, its covariance with the
/// offset and with the extrinsic; its covariance with the rate nil (the two were estimated
/// one after the other).
fn with_jump_of(before: &ClockModel, step: &ClockStep) -> ClockCovariance {
    let c = &before.covariance;
    let Some(jump_var) = c.variance(Term::Jump) else {
        return ClockCovariance::of_system(
            &[Term::Offset, Term::Rate],
            &DMatrix::from_column_slice(2, 2, step.cov.as_slice()),
            &Matrix6xX::from_columns(&[step.cross.column(0), step.cross.column(1)]),
            1.0,
        );
    };
    let oj = c.between(Term::Offset, Term::Jump);
    let cov = DMatrix::from_row_slice(
        3,
        3,
        &[
            step.cov[(0, 0)],
            step.cov[(0, 1)],
            oj,
            step.cov[(1, 0)],
            step.cov[(1, 1)],
            0.0,
            oj,
            0.0,
            jump_var,
        ],
    );
    let cross = Matrix6xX::from_columns(&[
        step.cross.column(0).into_owned(),
        step.cross.column(1).into_owned(),
        c.cross(Term::Jump),
    ]);
    ClockCovariance::of_system(&[Term::Offset, Term::Rate, Term::Jump], &cov, &cross, 1.0)
}

/// A scatter factor beyond this (1.4x in standard deviations) earns a warning.
pub(crate) const NOTED_SCATTER: f64 = 2.0;

/// Windows of the recording in which the offset is measured on its own.
const WINDOWS: usize = 6;

/// Fewer windows that determine the offset say nothing about its scatter.
const MIN_WINDOWS: usize = 4;

/// How the offset, measured in windows of the recording on its own, scatters about a line in
/// time against the motion noise's statement: the factor by which the clock's variances are
/// raised, at least 1 (a Birge ratio, chi-square over its degrees of freedom). `None` when
/// too few windows determine the offset.
pub(crate) fn window_scatter(
    outcome: &RoundsOutcome,
    config: &crate::config::Config,
    (lo, hi): (f64, f64),
    t_ref: f64,
) -> Option<WindowScatter> {
    let mut points = Vec::new();
    for w in 0..WINDOWS {
        let a = lo + (hi - lo) * w as f64 / WINDOWS as f64;
        let b = lo + (hi - lo) * (w + 1) as f64 / WINDOWS as f64;
        let step = offset_step_within(&outcome.pairs, &outcome.solution, &config.handeye, (a, b));
        if let Some(s) = step.filter(|s| s.variance_s2 > 0.0) {
            points.push((0.5 * (a + b) - t_ref, s.delta_s, s.variance_s2));
        }
    }
    if points.len() < MIN_WINDOWS {
        return None;
    }
    // The weighted line through the windows' offsets.
    let (mut sw, mut st, mut stt, mut sd, mut std) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(t, d, v) in &points {
        let w = 1.0 / v;
        sw += w;
        st += w * t;
        stt += w * t * t;
        sd += w * d;
        std += w * t * d;
    }
    let det = sw * stt - st * st;
    if !(det > 0.0) {
        return None;
    }
    let slope = (sw * std - st * sd) / det;
    let intercept = (stt * sd - st * std) / det;
    let chi2: f64 = points
        .iter()
        .map(|&(t, d, v)| (d - intercept - slope * t).powi(2) / v)
        .sum();
    let dof = points.len() - 2;
    Some(WindowScatter {
        windows: points.len(),
        ratio: chi2 / dof as f64,
        factor: (chi2 / dof as f64).max(1.0),
    })
}

/// The clock step with its variances raised by `factor`.
fn scaled(mut step: ClockStep, factor: f64) -> ClockStep {
    step.cov *= factor;
    step.cross *= factor;
    step
}

/// First start and last end of the outcome's pairs [s, a's clock].
fn span(outcome: &RoundsOutcome) -> Option<(f64, f64)> {
    let lo = outcome
        .pairs
        .iter()
        .map(|p| p.t0_s)
        .fold(f64::INFINITY, f64::min);
    let hi = outcome
        .pairs
        .iter()
        .map(|p| p.t1_s)
        .fold(f64::NEG_INFINITY, f64::max);
    (lo.is_finite() && hi > lo).then_some((lo, hi))
}
