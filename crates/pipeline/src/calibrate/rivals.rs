//! A repeating motion: when the angular speeds correlate nearly as well at several clock
//! offsets, the hand-eye fit decides among them.
//!
//! The correlation of angular-speed magnitudes sees only the rotation rate: a slalom, a
//! periodic test pattern or a motion of commensurate frequencies correlates as well one period
//! off, where the motion pairs are misassociated. Each candidate (every rival peak and the
//! configured offset) is refined by the rounds of the joint estimate and scored by its final
//! residuals over every pair but the worst tenth, rotation and translation both (a motion
//! whose rotation repeats need not repeat its translation). When two candidates fit alike,
//! the data cannot tell them apart: if they give the same extrinsic, the extrinsic is
//! reported and the offset is not determined; if they do not, the run refuses and says what
//! to give.

use super::rounds::{Rounds, RoundsOutcome};
use crate::clock::{Anchor, TimeStatus};
use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use lidarcal_core::{se3, UNKNOWN_VARIANCE};
use lidarcal_handeye::residual::{residual, PairData, XData};
use lidarcal_sync::OffsetEstimate;

/// Two candidates fit alike when both residuals of one are within this factor of the other's:
/// a wrong association leaves residuals many times the noise, while two halves of the same
/// recording differ by a few tens of percent at most.
const ALIKE: f64 = 1.3;

/// A candidate with fewer than this fraction of the best's pairs is not counted as a rival
/// fit: a small overlap fits well by chance.
const MIN_PAIR_SHARE: f64 = 0.25;

/// Two extrinsics agree when their Mahalanobis distance (the two covariances summed) is within
/// the chi-square(6) 99.9% quantile.
const AGREE_CHI2: f64 = 22.46;

/// One candidate offset, refined and scored.
struct Fit {
    start_s: f64,
    outcome: RoundsOutcome,
    rot: f64,
    trans: f64,
}

/// Root-mean-square rotation [rad] and translation [m] residuals of the pairs at the
/// candidate's estimate, the rejected ones included (at a misassociating offset the robust
/// solve may reject the pairs that move and fit the still ones, which any extrinsic fits),
/// each without its largest [`TRIMMED`] share: a lidar whose odometry loses the map for a
/// stretch gives pairs tens of centimetres off at any offset, and squared they would decide
/// by which of them a candidate's overlap happens to hold (a wheeled run in the hall: an
/// offset a slalom's repeat 59 s off, holding half the pairs, won on its RMS by 1%, while the
/// right one's median pair fitted 1.5 times better).
fn rms_of_all(outcome: &RoundsOutcome) -> (f64, f64) {
    let x = XData::new(&outcome.solution.a_from_b);
    let (mut rot, mut trans): (Vec<f64>, Vec<f64>) = outcome
        .pairs
        .iter()
        .map(|p| {
            let r = residual(&PairData::new(p), &x);
            (
                r.fixed_rows::<3>(3).norm_squared(),
                r.fixed_rows::<3>(0).norm_squared(),
            )
        })
        .unzip();
    (trimmed_rms(&mut rot), trimmed_rms(&mut trans))
}

/// The share of the largest squared residuals [`rms_of_all`] leaves out.
const TRIMMED: f64 = 0.1;

/// The root mean of `squares` without their largest [`TRIMMED`] share (0 when empty).
fn trimmed_rms(squares: &mut [f64]) -> f64 {
    if squares.is_empty() {
        return 0.0;
    }
    squares.sort_by(f64::total_cmp);
    let kept = ((1.0 - TRIMMED) * squares.len() as f64).ceil().max(1.0) as usize;
    (squares[..kept].iter().sum::<f64>() / kept as f64).sqrt()
}

/// The offsets to start from: the correlation's best peak, each rival peak and the
/// configured offset, each refined to its own peak, one per sample period.
fn candidate_starts(ctx: &Rounds<'_>, coarse: &OffsetEstimate) -> Vec<f64> {
    // Each rival peak is a lag of the correlation's grid; it starts from its own peak found
    // to a fraction of a sample (as the best peak is), and the configured offset from the
    // peak near it (a peak among many near-equal ones need not be listed as a rival). A start
    // half a sample off can fail where the peak succeeds: planar motion, 3 s pairs, a 50 ms
    // offset, a rival at the grid's lag 0: sample consensus found no pair agreeing there, and
    // the one candidate left, 33 s off, was stated to 0.8 ms.
    let peak_near = |d: f64, within: f64| {
        lidarcal_sync::coarse_offset(
            &ctx.a.trajectory,
            &ctx.b.trajectory,
            &lidarcal_sync::OffsetSearch {
                assumed_s: d,
                max_offset_s: Some(within),
                min_overlap_fraction: ctx.config.time.min_overlap_fraction,
            },
        )
        .ok()
        .map(|e| e.offset_s)
        .filter(|e| e.is_finite() && (e - d).abs() <= within)
    };
    let half = 0.5 * lidarcal_sync::offset::SEPARATE_PEAK_S;
    let configured = ctx.config.association.time_offset_s;
    let mut candidates = vec![coarse.offset_s];
    for &(d, _) in coarse.rivals.iter().filter(|r| r.0.is_finite()) {
        candidates.push(peak_near(d, half).unwrap_or(d));
    }
    candidates.extend(peak_near(configured, 2.0 * half));
    candidates.push(configured);
    let mut starts: Vec<f64> = Vec::new();
    for d in candidates {
        if starts.iter().all(|s| (s - d).abs() > coarse.step_s) {
            starts.push(d);
        }
    }
    starts
}

/// Run the rounds from each start, each held (where the motion does not determine it) at its
/// start; the fits, and the last error when a start failed.
fn refine_each(
    ctx: &Rounds<'_>,
    coarse: &OffsetEstimate,
    starts: &[f64],
) -> (Vec<Fit>, Option<PipelineError>) {
    let list = starts
        .iter()
        .map(|d| format!("{d:.3}"))
        .collect::<Vec<_>>()
        .join(", ");
    let mut fits = Vec::new();
    let mut last_error = None;
    for &d in starts {
        let anchor = Anchor {
            offset_s: d,
            variance_s2: coarse.step_s * coarse.step_s,
            place: format!("held at {d:.4} s, of the correlation's peaks ({list} s) the one the hand-eye fits best (good to about one sample period, {:.1} ms)", coarse.step_s * 1e3),
        };
        match ctx.run(d, &anchor) {
            Ok(outcome) => {
                let (rot, trans) = rms_of_all(&outcome);
                fits.push(Fit {
                    start_s: d,
                    outcome,
                    rot,
                    trans,
                });
            }
            Err(e) => last_error = Some(e),
        }
    }
    (fits, last_error)
}

/// A fit's offset and residuals, for messages.
fn described(f: &Fit) -> String {
    format!(
        "{:.4} s ({:.3} deg, {:.1} mm)",
        f.outcome.time.offset_s,
        f.rot.to_degrees(),
        f.trans * 1e3
    )
}

/// A warning when the hand-eye fits another offset best than the correlation's first choice.
fn warn_if_first_choice_lost(
    fits: &[Fit],
    best: usize,
    coarse: &OffsetEstimate,
    diagnostics: &mut Diagnostics,
) {
    let best_fit = &fits[best];
    // Starts that refine to the same offset are one candidate (the configured offset a
    // sample period from the correlation's peak climbs to it): judged and listed by where
    // they ended, not where they began, so that a peak is not said to lose to itself.
    let first_choice = fits
        .iter()
        .find(|f| f.start_s == coarse.offset_s)
        .map(|f| f.outcome.time.offset_s);
    let lost =
        first_choice.is_none_or(|d| (d - best_fit.outcome.time.offset_s).abs() > coarse.step_s);
    if lost {
        let mut listed: Vec<&Fit> = Vec::new();
        for f in fits {
            if listed.iter().all(|l| {
                (l.outcome.time.offset_s - f.outcome.time.offset_s).abs() > 0.5 * coarse.step_s
            }) {
                listed.push(f);
            }
        }
        let kind = Kind::FirstChoiceLost {
            listed: listed
                .iter()
                .map(|f| described(f))
                .collect::<Vec<_>>()
                .join(", "),
            best_s: best_fit.outcome.time.offset_s,
            first_s: coarse.offset_s,
        };
        diagnostics.push(1, kind);
    }
}

/// How far the extrinsics of the fits `alike` to `best` lie from its own, when any lies
/// beyond their summed covariances' chi-square(6) 99.9% quantile; `None` when all agree.
fn apart(best: &Fit, alike: &[&Fit]) -> Option<String> {
    let x = best.outcome.solution.a_from_b;
    let cov = best.outcome.solution.covariance;
    let disagree: Vec<&&Fit> = alike
        .iter()
        .filter(|f| {
            let s = &f.outcome.solution;
            let diff = se3::log(&(x.inverse() * s.a_from_b));
            let c = cov + s.covariance;
            c.cholesky()
                .is_none_or(|ch| diff.dot(&ch.solve(&diff)) > AGREE_CHI2)
        })
        .collect();
    if disagree.is_empty() {
        return None;
    }
    let apart = disagree
        .iter()
        .map(|f| {
            let d = x.inverse() * f.outcome.solution.a_from_b;
            format!(
                "{:.2} deg / {:.1} cm apart at {:.4} s",
                d.rotation.angle().to_degrees(),
                d.translation.vector.norm() * 100.0,
                f.outcome.time.offset_s
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    Some(apart)
}

/// Refine every candidate peak and keep the one the hand-eye fits best (see the module).
pub(crate) fn choose_among_peaks(
    ctx: &Rounds<'_>,
    coarse: &OffsetEstimate,
    diagnostics: &mut Diagnostics,
) -> Result<RoundsOutcome, PipelineError> {
    let starts = candidate_starts(ctx, coarse);
    let (mut fits, last_error) = refine_each(ctx, coarse, &starts);
    let (min_rot, min_trans) = fits.iter().fold((f64::INFINITY, f64::INFINITY), |m, f| {
        (m.0.min(f.rot), m.1.min(f.trans))
    });
    let score = |f: &Fit| f.rot / min_rot.max(1e-12) + f.trans / min_trans.max(1e-12);
    let Some(best) = (0..fits.len()).min_by(|&i, &j| score(&fits[i]).total_cmp(&score(&fits[j])))
    else {
        return Err(last_error.unwrap_or_else(|| {
            PipelineError::Input("no candidate clock offset gave a hand-eye estimate".into())
        }));
    };
    warn_if_first_choice_lost(&fits, best, coarse, diagnostics);
    let best_fit = &fits[best];
    let npairs = best_fit.outcome.pairs.len() as f64;
    let alike: Vec<&Fit> = fits
        .iter()
        .enumerate()
        .filter(|&(i, f)| {
            i != best
                && f.rot <= ALIKE * best_fit.rot.max(1e-12)
                && f.trans <= ALIKE * best_fit.trans.max(1e-12)
                && f.outcome.pairs.len() as f64 >= MIN_PAIR_SHARE * npairs
                && (f.outcome.time.offset_s - best_fit.outcome.time.offset_s).abs()
                    > 2.0 * coarse.step_s
        })
        .map(|(_, f)| f)
        .collect();
    if alike.is_empty() {
        return Ok(fits.swap_remove(best).outcome);
    }
    let offsets = std::iter::once(best_fit)
        .chain(alike.iter().copied())
        .map(described)
        .collect::<Vec<_>>()
        .join(", ");
    if let Some(apart) = apart(best_fit, &alike) {
        return Err(PipelineError::Input(format!("the motion repeats itself: the clock offsets {offsets} (offset, rotation and translation residual) fit the motion pairs alike, and the extrinsics they give are {apart}: these data cannot tell which is right. Give the offset if you know it (--time-offset S, association.time_offset_s with time.estimate = false) or narrow the search around it (--max-offset S, time.max_offset_s); a recording whose motion does not repeat (turns of different rates and lengths) avoids it")));
    }
    let mut chosen = fits.swap_remove(best);
    let d = chosen.outcome.time.offset_s;
    chosen
        .outcome
        .time
        .covariance
        .set_offset(UNKNOWN_VARIANCE, lidarcal_core::Vec6::zeros());
    chosen.outcome.time.status = TimeStatus::Unobservable {
        reason: format!("the motion repeats itself: the clock offsets {offsets} (offset, rotation and translation residual) fit the motion pairs alike, and give the same extrinsic: the data do not tell which is b's offset; held at {d:.4} s, the best fit; give --time-offset S if you know it"),
    };
    Ok(chosen.outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The worst tenth is left out: one pair a metre off among nine at a millimetre does not
    /// decide the score, and nine of ten at a metre still do.
    #[test]
    fn the_trimmed_rms_leaves_out_the_worst_tenth() {
        let mut one_off: Vec<f64> = [1e-3; 9].iter().chain(&[1.0]).map(|v| v * v).collect();
        assert!((trimmed_rms(&mut one_off) - 1e-3).abs() < 1e-12);
        let mut most_off: Vec<f64> = [1.0; 9].iter().chain(&[1e-3]).map(|v| v * v).collect();
        assert!(trimmed_rms(&mut most_off) > 0.9);
        assert_eq!(trimmed_rms(&mut []), 0.0);
    }
}
