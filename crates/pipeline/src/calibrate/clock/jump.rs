//! A jump of b's clock during the recording: tested once the offset is estimated, and
//! estimated with it when the data show one.
//!
//! A clock that a time service sets while the sensors record (NTP stepping a host's clock
//! when it first syncs, chrony's `makestep`, a PTP master that changes) moves one sensor's
//! stamps by milliseconds at an instant. One constant offset then fits neither half: it
//! settles between the two, and a clock-rate test reads the jump as a rate (measured: a
//! 20 ms jump halfway through 100 s was stated as b's clock running +312 ppm fast).
//!
//! The test scans the times a jump could have happened: at each, the joint Gauss-Newton system
//! of the offset and a jump there ([`clock_system`] with [`ClockColumn::Jump`]) at the
//! constant-offset solution, and keeps the time whose jump explains the most (the largest
//! score). Its statistic is raised by how the offset, measured in windows of the recording
//! on its own, scatters about the two-level model (as the rate's test is, see
//! [`super::clock_rate`]). The jump is set against the rate's line (each judged by its own
//! scatter; the two have as many parameters): it is estimated when it is beyond [`JUMP_Z`]
//! standard deviations, explains more than the line by [`LINE_MARGIN`] in chi-square, and
//! the data place it in time ([`MAX_LEFT_OUT`]); a line that explains more by the margin is
//! left to the rate's test. Between the two, when either test shows a change, or when the
//! jump cannot be placed, it is shown, not estimated, and neither is the rate: one constant
//! offset, its variance raised by the change's spread. To estimate it, b's stamps before the jump are
//! moved onto the clock after it ([`jumped`]), the pairs that touch the times the data cannot
//! tell from the jump's are left out, and the rounds of the offset estimate run again, until
//! the jump's step vanishes; the offset is stated after the jump.

use super::joint as clock_joint;
use super::rate::{window_scatter, RATE_Z};
use super::terms::{jumped, spread_of};
use crate::calibrate::rounds::{Rounds, RoundsOutcome};
use crate::calibrate::Track;
use crate::clock::{Anchor, ClockCovariance, ClockJump, Finding, Term, TimeStatus, Unresolved};
use crate::config::Config;
use crate::error::PipelineError;
use lidarcal_handeye::time_offset::{
    clock_step, clock_system, offset_step_within, ClockColumn, ClockSystem,
};

/// A jump counts as shown when it is this many standard deviations from zero at its likeliest
/// time. Above the rate's 3.29 because the likeliest of [`COARSE_TIMES`] + [`FINE_TIMES`]
/// times is taken: about 0.1% two-sided over some 20 independent times.
pub const JUMP_Z: f64 = 4.0;

/// Times tried, evenly by the pairs between the [`EDGE`] and 1 - [`EDGE`] quantiles of their
/// middle times (at most one for every [`PAIRS_PER_TIME`] pairs) ...
const COARSE_TIMES: usize = 40;
/// ... so that neighbouring times differ by a few pairs.
const PAIRS_PER_TIME: usize = 3;
/// Fewer pairs with an offset rate than this are not scanned for a jump.
const MIN_PAIRS: usize = 20;
/// ... then this many between the best one's neighbours.
const FINE_TIMES: usize = 20;
/// A jump with fewer than this fraction of the pairs on one side is not looked for: that
/// side's offset is barely determined.
const EDGE: f64 = 0.05;
/// A jump must explain this much more of the residuals than a clock rate (a line in time,
/// with as many parameters) does, in chi-square, to be estimated, and a rate this much more
/// than the jump: a drift is a line, not a step.
const LINE_MARGIN: f64 = 4.0;
/// A jump whose time range touches more than this fraction of the pairs (which its estimate
/// leaves out) is shown but not placed: it is not estimated, and no clock rate is either (nor
/// when the jump and the line explain the change within [`LINE_MARGIN`] of each other). Measured: 16 s of a 60 s recording touched 30-35% of the 3 s pairs, and
/// the jump was estimated well (`bench/clock_jump_seeds.py`, seeds 1-10); a range of 76 s of
/// 100 s, four fifths, left 177 of 968 pairs and the extrinsic 5.7 sigma off.
const MAX_LEFT_OUT: f64 = 0.5;
/// The jump's score is the best of the times scanned, the line's is one fit: a jump at a time
/// chosen by the data explains this much more in chi-square than one at a time fixed
/// beforehand (about the expected excess of the best of a handful of correlated times), and
/// the line is read as a rate when it explains more than the jump less this by
/// [`LINE_MARGIN`].
const LOOK_ELSEWHERE: f64 = 3.0;
/// Rounds of (jump step -> offset rounds on the corrected clock) at most.
pub(crate) const MAX_JUMP_ROUNDS: usize = 8;
/// The jump's time range: the times whose fit is within this of the best in chi-square (the
/// scatter's factor applied), where the jump may be. A change point's profile is not
/// regular, and the residuals' errors are correlated in time: a weak jump's profile is flat
/// over tens of seconds with bumps of several units. Measured on trap `clock-jump-long` (5 ms
/// over 600 s, seeds 1-6): at 4 (two sigma of a regular parameter) the range missed the truth
/// on 3 of 8 estimated runs, at 9 on 1 (by 7 s).
const TIME_RANGE_CHI2: f64 = 16.0;
/// Windows of the recording for the scatter about the two-level model.
const WINDOWS: usize = 6;
/// Fewer windows say nothing about the scatter.
const MIN_WINDOWS: usize = 4;

/// The evidence for a change of b's clock that the rule reads: the jump's statistic at its
/// likeliest time and the line's (each raised by its own scatter), each given the other when
/// either shows a change, and how many of the pairs the jump's estimate would leave out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Evidence {
    /// The jump's statistic (its step over its standard deviation).
    pub jump_z: f64,
    /// The line's, when the rate is tested (`time.estimate_rate`); 0 otherwise.
    pub line_z: f64,
    /// The rate is tested.
    pub rate_tested: bool,
    /// (jump, rate) each given the other, when either shows a change and the rate is tested.
    pub given_other: Option<(f64, f64)>,
    /// The fraction of the pairs the jump's time range touches.
    pub left_out: f64,
}

/// What the rule makes of the evidence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Choice {
    /// No jump: one constant offset, the rate's test to follow.
    NoJump,
    /// A change that a jump and a rate explain about as well: neither is estimated.
    JumpOrRate,
    /// A jump the data do not place in time: not estimated, nor a rate.
    Unplaced,
    /// A jump, estimated (with the rate when the rate is tested).
    Jump,
}

/// The one rule: a jump beyond [`JUMP_Z`] that explains more than the line by [`LINE_MARGIN`]
/// (or both beyond their thresholds given each other) is a jump, estimated when the data place
/// it ([`MAX_LEFT_OUT`]); a line that explains more than the jump by the margin, the jump's
/// side lowered by [`LOOK_ELSEWHERE`], is left to the rate's test; between the two, when
/// either test shows a change, neither is estimated.
///
/// Measured: `clock-jump-long` seed 138 (a 5 ms jump at 4.65 sigma, the line at 4.56) was read
/// as a rate 4.6 sigma from the truth; `clock-jump-back` seed 147 with 3 s pairs (-8 ms at
/// 3.5 sigma, the line at 4.0) as -163 ± 41 ppm: hence the margin. With the look-elsewhere
/// allowance `clock-drift` with 3 s pairs kept 15 of 20 rate estimates, 4 of 20 without. A
/// line that beats the jump is left to the rate unless the two together show both: asking the
/// line to stay beyond its test given a shown jump turned down the simulated 400 ppm clock of
/// `cli_clock_rate`, where the data cannot tell the two readings apart and a rate is the
/// likelier one.
pub(crate) fn rule(e: &Evidence) -> Choice {
    let jump_shown = e.jump_z.abs() > JUMP_Z;
    let rate_shown = e.rate_tested && e.line_z.abs() > RATE_Z;
    if !(jump_shown || rate_shown) {
        return Choice::NoJump;
    }
    let both = e
        .given_other
        .is_some_and(|(j, r)| j.abs() > JUMP_Z && r.abs() > RATE_Z);
    let d = e.jump_z.powi(2) - e.line_z.powi(2);
    if d <= LOOK_ELSEWHERE - LINE_MARGIN && !both {
        return Choice::NoJump;
    }
    if !(both || (jump_shown && d > LINE_MARGIN)) {
        return Choice::JumpOrRate;
    }
    if e.left_out > MAX_LEFT_OUT {
        return Choice::Unplaced;
    }
    Choice::Jump
}

/// The jump's test at the constant-offset estimate `outcome`: its record (not shown), the
/// evidence, its scan, the scatter's factor, and the joint test when it ran.
struct Tested {
    record: ClockJump,
    evidence: Evidence,
    scan: Scan,
    factor: f64,
    joint: Option<clock_joint::JointTest>,
    t_ref: f64,
}

fn test(outcome: &RoundsOutcome, config: &Config) -> Option<Tested> {
    let scan = scan(outcome, config)?;
    let at_s = scan.at_s;
    let factor = two_level_scatter(outcome, config, at_s).max(1.0);
    let jump_z = scan.system.z(1) / factor.sqrt();
    let range = scan.range(factor);
    // The line the rate's test fits, judged by its own scatter.
    let t_ref = 0.5 * (scan.span.0 + scan.span.1);
    let line_z =
        clock_step(&outcome.pairs, &outcome.solution, &config.handeye, t_ref).map_or(0.0, |s| {
            let f = window_scatter(outcome, config, scan.span, t_ref).map_or(1.0, |w| w.factor);
            s.delta[1] / (s.rate_std() * f.sqrt())
        });
    let rate_tested = config.time.estimate_rate;
    let changed = jump_z.abs() > JUMP_Z || (rate_tested && line_z.abs() > RATE_Z);
    // Each given the other (see [`super::joint`]): a rate the step's misfit hides from the
    // line's test, a jump the line's misfit hides.
    let joint = (changed && rate_tested)
        .then(|| clock_joint::test(outcome, config, at_s, t_ref, scan.span))
        .flatten();
    let touching = outcome
        .pairs
        .iter()
        .filter(|p| p.t1_s >= range.0 && p.t0_s <= range.1)
        .count();
    let record = ClockJump {
        size_s: 0.0,
        measured_s: scan.system.delta[1],
        test_variance_s2: scan.system.cov[(1, 1)] * factor,
        at_s,
        at_range_s: range,
        finding: Finding::NotShown,
        spread_s2: 0.0,
    };
    let evidence = Evidence {
        jump_z,
        line_z,
        rate_tested,
        given_other: joint.as_ref().map(|j| (j.jump_z, j.rate_z)),
        left_out: touching as f64 / outcome.pairs.len().max(1) as f64,
    };
    Some(Tested {
        record,
        evidence,
        scan,
        factor,
        joint,
        t_ref,
    })
}

/// One constant offset for a clock that changed by `jump.measured_s` at `jump.at_s` is wrong
/// by that change's spread over the pairs (a jump at the fraction p of them: `|size|`
/// sqrt(p (1 - p)) rms), which the motion noise's variance does not hold: added to the
/// offset's variance and kept with the jump's record.
fn unresolved(mut outcome: RoundsOutcome, mut jump: ClockJump, why: Unresolved) -> RoundsOutcome {
    jump.spread_s2 = spread_of(&outcome, &jump);
    jump.finding = Finding::Unresolved(why);
    outcome.time.covariance.add_offset_variance(jump.spread_s2);
    outcome.time.jump = Some(jump);
    outcome
}

/// Test b's clock for a jump at `outcome` (the constant-offset estimate of `ctx`), and
/// estimate it when the rule says so: the outcome, and b's track on its clock after the
/// jump when one was estimated alone (the rate's test runs on it).
pub(crate) fn settle(
    ctx: &Rounds<'_>,
    outcome: RoundsOutcome,
) -> Result<(RoundsOutcome, Option<Track>), PipelineError> {
    let config = ctx.config;
    if !config.time.estimate_jump || !matches!(outcome.time.status, TimeStatus::Estimated { .. }) {
        return Ok((outcome, None));
    }
    let Some(tested) = test(&outcome, config) else {
        return Ok((outcome, None));
    };
    let e = tested.evidence;
    let shown = ClockJump {
        finding: Finding::Estimated,
        ..tested.record.clone()
    };
    match rule(&e) {
        Choice::NoJump => {
            let mut outcome = outcome;
            outcome.time.jump = Some(tested.record);
            Ok((outcome, None))
        }
        Choice::JumpOrRate => {
            let why = Unresolved::JumpOrRate {
                jump_z: e.jump_z,
                line_z: e.line_z,
                given_other: e.given_other,
            };
            Ok((unresolved(outcome, shown, why), None))
        }
        Choice::Unplaced => Ok((unresolved(outcome, shown, Unresolved::Unplaced), None)),
        Choice::Jump => {
            // With the rate estimated too, whether the data show it given the jump or not:
            // fitted without it, the jump takes up a drift the data cannot exclude, with a
            // variance that does not hold it.
            if let Some(joint) = &tested.joint {
                let span = tested.scan.span;
                let half_span = 0.5 * (span.1 - span.0);
                if let Some((o, b)) =
                    clock_joint::estimate(ctx, &outcome, &shown, joint, tested.t_ref, half_span)?
                {
                    return Ok((o, Some(b)));
                }
                // Not settled: the jump alone, as without a rate.
            }
            match estimate_alone(ctx, &outcome, &shown, &tested)? {
                Some((o, b)) => Ok((o, Some(b))),
                None => Ok((unresolved(outcome, shown, Unresolved::Unsettled), None)),
            }
        }
    }
}

/// Estimate the jump `jump` alone with the offset: b's stamps before it moved across it, the
/// pairs touching its time range left out (b's stamps there may sit on the wrong side of it;
/// dropping b's poses there instead leaves a gap that pairs span, tens of seconds long, at the
/// noise of one), the rounds run again until the jump's step vanishes. `None` when it does
/// not settle in [`MAX_JUMP_ROUNDS`].
fn estimate_alone(
    ctx: &Rounds<'_>,
    outcome: &RoundsOutcome,
    jump: &ClockJump,
    tested: &Tested,
) -> Result<Option<(RoundsOutcome, Track)>, PipelineError> {
    let config = ctx.config;
    let at_s = jump.at_s;
    let anchor = Anchor::of_coarse(ctx.coarse, config);
    let system = &tested.scan.system;
    let (mut size, mut d) = (system.delta[1], outcome.time.offset_s + system.delta[0]);
    for _ in 0..MAX_JUMP_ROUNDS {
        let trial = ClockJump {
            size_s: size,
            ..jump.clone()
        };
        let b = jumped(ctx.b, &trial, d, false);
        let here = Rounds {
            b: &b,
            excluded: Some(jump.at_range_s),
            ..*ctx
        };
        let mut o = here.run(d, &anchor)?;
        let columns = [ClockColumn::Offset, ClockColumn::Jump { at_s }];
        let step = match (
            &o.time.status,
            clock_system(&o.pairs, &o.solution, &config.handeye, &columns),
        ) {
            (TimeStatus::Estimated { .. }, Some(s)) => s,
            _ => return Ok(None),
        };
        if step.delta[1].abs() < config.time.tolerance_s {
            o.time.covariance = ClockCovariance::of_system(
                &[Term::Offset, Term::Jump],
                &step.cov,
                &step.cross,
                tested.factor,
            );
            o.time.jump = Some(trial);
            return Ok(Some((o, b)));
        }
        size += step.delta[1];
        d = o.time.offset_s + step.delta[0];
    }
    Ok(None)
}

/// The jump's likeliest time and its system there.
struct Scan {
    at_s: f64,
    system: ClockSystem,
    /// Each time tried, in order, with its jump's score (z squared) ...
    profile: Vec<(f64, f64)>,
    /// ... and the best's place there.
    best: usize,
    /// First start and last end of the pairs [s].
    span: (f64, f64),
}

/// Scan the times a jump could have happened for the one whose jump explains the most.
fn scan(outcome: &RoundsOutcome, config: &Config) -> Option<Scan> {
    let mut mids: Vec<f64> = outcome
        .solution
        .inliers
        .iter()
        .filter_map(|&i| outcome.pairs.get(i))
        .filter(|p| p.b_rate.is_some())
        .map(|p| 0.5 * (p.t0_s + p.t1_s))
        .collect();
    mids.sort_by(f64::total_cmp);
    let span = (
        outcome
            .pairs
            .iter()
            .map(|p| p.t0_s)
            .fold(f64::INFINITY, f64::min),
        outcome
            .pairs
            .iter()
            .map(|p| p.t1_s)
            .fold(f64::NEG_INFINITY, f64::max),
    );
    if mids.len() < MIN_PAIRS || !(span.1 > span.0) {
        return None;
    }
    let n_coarse = COARSE_TIMES.min(mids.len() / PAIRS_PER_TIME);
    let quantile = |q: f64| mids[((mids.len() - 1) as f64 * q).round() as usize];
    let columns = |at_s| [ClockColumn::Offset, ClockColumn::Jump { at_s }];
    let at = |t: f64| {
        clock_system(
            &outcome.pairs,
            &outcome.solution,
            &config.handeye,
            &columns(t),
        )
        .map(|s| (t, s.z(1).powi(2), s))
    };
    let coarse: Vec<f64> = (0..n_coarse)
        .map(|k| quantile(EDGE + (1.0 - 2.0 * EDGE) * k as f64 / (n_coarse - 1) as f64))
        .collect();
    let mut tried: Vec<(f64, f64, ClockSystem)> = coarse.iter().filter_map(|&t| at(t)).collect();
    let best = tried
        .iter()
        .enumerate()
        .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?
        .0;
    let k = coarse.iter().position(|&t| t == tried[best].0)?;
    let (f_lo, f_hi) = (
        coarse[k.saturating_sub(1)],
        coarse[(k + 1).min(coarse.len() - 1)],
    );
    for i in 1..FINE_TIMES {
        let t = f_lo + (f_hi - f_lo) * i as f64 / FINE_TIMES as f64;
        if let Some(s) = at(t) {
            tried.push(s);
        }
    }
    tried.sort_by(|a, b| a.0.total_cmp(&b.0));
    let best = tried
        .iter()
        .enumerate()
        .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?
        .0;
    let profile = tried.iter().map(|s| (s.0, s.1)).collect();
    let (at_s, _, system) = tried.swap_remove(best);
    Some(Scan {
        at_s,
        system,
        profile,
        best,
        span,
    })
}

impl Scan {
    /// The times whose fit is within [`TIME_RANGE_CHI2`] of the best, the chi-squares
    /// divided by the scatter's `factor` (at least the best's neighbours).
    fn range(&self, factor: f64) -> (f64, f64) {
        let p = &self.profile;
        let top = p[self.best].1;
        let near: Vec<f64> = p
            .iter()
            .filter(|s| (top - s.1) / factor <= TIME_RANGE_CHI2)
            .map(|s| s.0)
            .collect();
        let below = p[self.best.saturating_sub(1)].0;
        let above = p[(self.best + 1).min(p.len() - 1)].0;
        (
            near.first().map_or(below, |t| t.min(below)),
            near.last().map_or(above, |t| t.max(above)),
        )
    }
}

/// How the offset, measured in windows of the recording each on its own (the window holding
/// `at_s` split there), scatters about two levels, one either side of `at_s`: chi-square over
/// its degrees of freedom (1 where the motion noise explains it; 1 when too few windows
/// determine the offset).
fn two_level_scatter(outcome: &RoundsOutcome, config: &Config, at_s: f64) -> f64 {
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
    let mut edges: Vec<f64> = (0..=WINDOWS)
        .map(|w| lo + (hi - lo) * w as f64 / WINDOWS as f64)
        .collect();
    edges.push(at_s);
    edges.sort_by(f64::total_cmp);
    let points: Vec<(bool, f64, f64)> = edges
        .windows(2)
        .filter_map(|w| {
            let s = offset_step_within(
                &outcome.pairs,
                &outcome.solution,
                &config.handeye,
                (w[0], w[1]),
            )?;
            (s.variance_s2 > 0.0).then_some((w[0] >= at_s, s.delta_s, s.variance_s2))
        })
        .collect();
    if points.len() < MIN_WINDOWS {
        return 1.0;
    }
    let level = |after: bool| {
        let (sw, sd) = points
            .iter()
            .filter(|p| p.0 == after)
            .fold((0.0, 0.0), |(sw, sd), p| (sw + 1.0 / p.2, sd + p.1 / p.2));
        (sw > 0.0).then(|| sd / sw)
    };
    let (before, after) = (level(false), level(true));
    let levels = usize::from(before.is_some()) + usize::from(after.is_some());
    let chi2: f64 = points
        .iter()
        .map(|p| {
            let l = if p.0 { after } else { before };
            (p.1 - l.unwrap_or(0.0)).powi(2) / p.2
        })
        .sum();
    chi2 / (points.len() - levels) as f64
}
