//! A clock that drifts and jumps: b's clock running at a rate (its own oscillator) and set by a
//! time service during the recording (NTP or chrony stepping it once the drift has grown).
//!
//! Estimated one after the other, the two go wrong together: the jump, fitted without the
//! rate, takes up the line's difference between its two sides (150 ppm with a jump at 60 s of
//! 100 s: the jump 7.5 ms too large), and the rate, fitted after the jump was undone, reads
//! that error as a rate of the opposite sign (trap `clock-drift-jump`, seeds 161-170: 11 of
//! 20 runs confidently wrong, jump 6-12 ms off at 4-8 sigma, rate -110 to -130 ppm against
//! +150).
//!
//! So where either test shows a change, each is tested given the other: the joint
//! Gauss-Newton system of the offset, a jump at its likeliest time and a rate
//! ([`clock_system`] with the three columns), its statistics raised by how the offset
//! measured in windows scatters about the line with the step. Both beyond their thresholds:
//! both are estimated together ([`estimate`]). A jump that is estimated is estimated with a
//! rate whether or not the data show one given it: fitted alone, the jump takes up a drift
//! the data cannot exclude, with a variance that does not hold it (seeds 161 and 164 of
//! `clock-drift-jump`, the rate below its test given the jump: the jump 7.5 ms off at 7 sigma
//! alone, 1.2 sigma with the rate). The rate is then stated as
//! estimated only when the data show it given the jump; otherwise it is alike, and the jump's
//! and the offset's variances are those of the three together. A short recording barely tells
//! a rate from a jump (60 s, a jump at 19-44 s: the jump's std 1.9-14 ms with the rate free,
//! against a rate the data cannot bound), so the rate has a prior, mean 0 and
//! `time.rate_prior_ppm` (100 ppm: two undisciplined crystal clocks differ by tens).

use super::rate::RATE_Z;
use super::terms::{jumped, rescaled};
use crate::calibrate::rounds::{Rounds, RoundsOutcome};
use crate::calibrate::Track;
use crate::clock::{
    Anchor, ClockCovariance, ClockJump, ClockRate, Finding, Term, TimeStatus, WindowScatter,
};
use crate::error::PipelineError;
use lidarcal_handeye::time_offset::{clock_system, offset_step_within, ClockColumn, ClockSystem};

/// Windows of the recording for the scatter about the line with the step (the window holding
/// the jump split there).
const WINDOWS: usize = 6;
/// The scatter needs this many windows beyond the model's three parameters.
const MIN_DOF: usize = 2;
/// Rounds of (jump and rate steps -> offset rounds on the corrected clock) at most.
const MAX_ROUNDS: usize = 8;

/// The columns of the joint system: the offset (after the jump, at `t_ref_s`), the jump at
/// `at_s`, the rate about `t_ref_s`.
fn columns(at_s: f64, t_ref_s: f64) -> [ClockColumn; 3] {
    [
        ClockColumn::Offset,
        ClockColumn::Jump { at_s },
        ClockColumn::Rate { t_ref_s },
    ]
}

/// The jump and the rate, each given the other, at the constant-offset solution `outcome`.
pub(crate) struct JointTest {
    /// The system (offset, jump, rate).
    pub(crate) system: ClockSystem,
    /// The jump's statistic given the rate, the scatter's factor applied.
    pub(crate) jump_z: f64,
    /// The rate's statistic given the jump, the scatter's factor applied.
    pub(crate) rate_z: f64,
    /// How the windows' offsets scatter about the line with the step.
    pub(crate) scatter: Option<WindowScatter>,
}

impl JointTest {
    fn factor(&self) -> f64 {
        self.scatter.map_or(1.0, |s| s.factor)
    }
}

/// The joint test for a jump at `at_s` and a rate about `t_ref_s`, the pairs spanning `span`.
pub(crate) fn test(
    outcome: &RoundsOutcome,
    config: &crate::config::Config,
    at_s: f64,
    t_ref_s: f64,
    span: (f64, f64),
) -> Option<JointTest> {
    let system = clock_system(
        &outcome.pairs,
        &outcome.solution,
        &config.handeye,
        &columns(at_s, t_ref_s),
    )?;
    let scatter = scatter(outcome, config, at_s, t_ref_s, span);
    let f = scatter.map_or(1.0, |s| s.factor).sqrt();
    Some(JointTest {
        jump_z: system.z(1) / f,
        rate_z: system.z(2) / f,
        system,
        scatter,
    })
}

/// The offset measured in windows of the recording (the one holding `at_s` split there),
/// against the weighted least-squares line with a step at `at_s`: chi-square over its degrees
/// of freedom, and the factor (at least 1) the clock's variances are raised by. `None` when
/// too few windows determine the offset.
fn scatter(
    outcome: &RoundsOutcome,
    config: &crate::config::Config,
    at_s: f64,
    t_ref_s: f64,
    (lo, hi): (f64, f64),
) -> Option<WindowScatter> {
    let mut edges: Vec<f64> = (0..=WINDOWS)
        .map(|w| lo + (hi - lo) * w as f64 / WINDOWS as f64)
        .collect();
    edges.push(at_s);
    edges.sort_by(f64::total_cmp);
    // (levers: offset, step, rate) and the window's offset and variance.
    let points: Vec<([f64; 3], f64, f64)> = edges
        .windows(2)
        .filter_map(|w| {
            let s = offset_step_within(
                &outcome.pairs,
                &outcome.solution,
                &config.handeye,
                (w[0], w[1]),
            )?;
            let step = if w[0] >= at_s { 0.0 } else { -1.0 };
            let mid = 0.5 * (w[0] + w[1]) - t_ref_s;
            (s.variance_s2 > 0.0).then_some(([1.0, step, mid], s.delta_s, s.variance_s2))
        })
        .collect();
    if points.len() < 3 + MIN_DOF {
        return None;
    }
    let mut n = nalgebra::Matrix3::<f64>::zeros();
    let mut g = nalgebra::Vector3::<f64>::zeros();
    for (x, d, v) in &points {
        let x = nalgebra::Vector3::from(*x);
        n += x * x.transpose() / *v;
        g += x * (*d / *v);
    }
    let p = n.try_inverse()? * g;
    let chi2: f64 = points
        .iter()
        .map(|(x, d, v)| (d - nalgebra::Vector3::from(*x).dot(&p)).powi(2) / v)
        .sum();
    let ratio = chi2 / (points.len() - 3) as f64;
    Some(WindowScatter {
        windows: points.len(),
        ratio,
        factor: ratio.max(1.0),
    })
}

/// Estimate the jump `tested` (its time and range) and a rate about `t_ref_s` together with
/// the offset and the extrinsic, from the joint test's step: b's stamps before the jump moved
/// across it, then put on a clock running at a's rate, the pairs touching the jump's range left
/// out, the rounds run again until both steps vanish. The outcome and b's track as paired;
/// `None` when the estimate does not settle.
pub(crate) fn estimate(
    ctx: &Rounds<'_>,
    outcome: &RoundsOutcome,
    tested: &ClockJump,
    joint: &JointTest,
    t_ref_s: f64,
    half_span_s: f64,
) -> Result<Option<(RoundsOutcome, Track)>, PipelineError> {
    let config = ctx.config;
    let anchor = Anchor::of_coarse(ctx.coarse, config);
    let cols = columns(tested.at_s, t_ref_s);
    let prior = config.time.rate_prior_ppm * 1e-6;
    let s0 = with_rate_prior(&joint.system, 0.0, prior).unwrap_or_else(|| joint.system.clone());
    let (mut size, mut rate) = (s0.delta[1], s0.delta[2]);
    let mut d = outcome.time.offset_s + s0.delta[0];
    for _ in 0..MAX_ROUNDS {
        let trial = ClockJump {
            size_s: size,
            ..tested.clone()
        };
        let b = rescaled(&jumped(ctx.b, &trial, d, false), rate, d, t_ref_s);
        let here = Rounds {
            b: &b,
            excluded: Some(tested.at_range_s),
            ..*ctx
        };
        let mut o = here.run(d, &anchor)?;
        let (data, step) = match (
            &o.time.status,
            clock_system(&o.pairs, &o.solution, &config.handeye, &cols),
        ) {
            (TimeStatus::Estimated { .. }, Some(s)) => match with_rate_prior(&s, rate, prior) {
                Some(p) => (s, p),
                None => return Ok(None),
            },
            _ => return Ok(None),
        };
        let tol = config.time.tolerance_s;
        if step.delta[1].abs() < tol && step.delta[2].abs() * half_span_s < tol {
            let f = joint.factor();
            // The rate is stated as estimated when the data alone show it given the jump;
            // below its test it is alike, but its uncertainty stays in the extrinsic's, the
            // offset's and the jump's (the three were estimated together, the prior with
            // them): b's stamps were rescaled by it, and a drift it does not exclude moves
            // the motion pairs' times.
            let shown = rate.abs() > RATE_Z * (data.cov[(2, 2)] * f).sqrt();
            o.time.covariance = ClockCovariance::of_system(
                &[Term::Offset, Term::Jump, Term::Rate],
                &step.cov,
                &step.cross,
                f,
            );
            o.time.jump = Some(ClockJump {
                size_s: size,
                finding: Finding::Estimated,
                ..tested.clone()
            });
            o.time.rate = Some(ClockRate {
                rate: if shown { rate } else { 0.0 },
                measured: rate,
                test_variance: data.cov[(2, 2)] * f,
                reference_s: t_ref_s,
                span_s: 2.0 * half_span_s,
                finding: if shown {
                    Finding::Estimated
                } else {
                    Finding::Alike
                },
                given_jump: true,
                scatter: joint.scatter,
            });
            return Ok(Some((o, b)));
        }
        size += step.delta[1];
        rate += step.delta[2];
        d = o.time.offset_s + step.delta[0];
    }
    Ok(None)
}

/// `s` (the Gauss-Newton system of the offset, the jump and the rate, at the rate `rate`)
/// with the rate's prior, mean 0 and standard deviation `sigma`, added as one more
/// observation of the rate: the steps and the covariance of the three, and their covariance
/// with the extrinsic (whose regression on the clock's parameters the prior leaves as it is).
fn with_rate_prior(s: &ClockSystem, rate: f64, sigma: f64) -> Option<ClockSystem> {
    let info = s.cov.clone().try_inverse()?;
    let mut rhs = &info * &s.delta;
    let mut posterior = info.clone();
    posterior[(2, 2)] += sigma.powi(-2);
    rhs[2] -= rate * sigma.powi(-2);
    let cov = posterior.try_inverse()?;
    Some(ClockSystem {
        delta: &cov * rhs,
        cross: &s.cross * &info * &cov,
        cov,
        pairs_with_rate: s.pairs_with_rate,
    })
}
