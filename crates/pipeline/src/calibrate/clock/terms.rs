//! What the clock's terms do to b's stamps and to the offset's variance: shared by the rate,
//! the jump and the two together (`rate`, `jump`, `joint`), which import this leaf.

use crate::calibrate::rounds::RoundsOutcome;
use crate::calibrate::Track;
use crate::clock::ClockJump;

/// b's track with the stamps before the jump moved onto b's clock after it: with the offset
/// `offset_after_s` after `jump`'s jump (at its time on a's clock), a stamp `t` with
/// `t - (offset_after_s - size_s) < at_s` becomes `t + size_s`. With `drop_unclear`, the
/// poses within the times the data cannot tell from the jump's (`jump.at_range_s`) are
/// dropped; stamps that the move puts on or before an earlier one (a jump back by more than
/// a sample period) always are.
pub(crate) fn jumped(
    b: &Track,
    jump: &ClockJump,
    offset_after_s: f64,
    drop_unclear: bool,
) -> Track {
    let (size_s, at_s, (lo, hi)) = (jump.size_s, jump.at_s, jump.at_range_s);
    let before = |t: f64| t - (offset_after_s - size_s) < at_s;
    let map = |t: f64| if before(t) { t + size_s } else { t };
    let unclear = |t: f64| drop_unclear && (lo..=hi).contains(&(t - offset_after_s));
    let mut out = b.clone();
    let mut last = f64::NEG_INFINITY;
    let mut kept = Vec::new();
    out.trajectory.poses.retain_mut(|p| {
        p.t_s = map(p.t_s);
        let keep = p.t_s > last && !unclear(p.t_s);
        if keep {
            last = p.t_s;
            kept.push(p.t_s);
        }
        keep
    });
    if let Some((_, rows)) = &mut out.covariances {
        for r in rows.iter_mut() {
            r.t_s = map(r.t_s);
        }
        // A row belongs to the motion ending at its stamp: rows of dropped poses go.
        rows.retain(|r| kept.binary_search_by(|t| t.total_cmp(&r.t_s)).is_ok());
    }
    out
}

/// b's track with its stamps on a clock running at a's rate: a stamp `t` becomes
/// `t - rate (t - offset - t_ref)`, the covariance rows alike (they are matched to the poses
/// by stamp).
pub(crate) fn rescaled(b: &Track, rate: f64, offset_s: f64, t_ref_s: f64) -> Track {
    let map = |t: f64| t - rate * (t - offset_s - t_ref_s);
    let mut out = b.clone();
    for p in &mut out.trajectory.poses {
        p.t_s = map(p.t_s);
    }
    if let Some((_, rows)) = &mut out.covariances {
        for r in rows.iter_mut() {
            r.t_s = map(r.t_s);
        }
    }
    out
}

/// A jump's spread over the pairs of `outcome` [s^2].
pub(crate) fn spread_of(outcome: &RoundsOutcome, jump: &ClockJump) -> f64 {
    let n = outcome.pairs.len().max(1) as f64;
    let before = outcome
        .pairs
        .iter()
        .filter(|p| 0.5 * (p.t0_s + p.t1_s) < jump.at_s)
        .count() as f64;
    let p = before / n;
    jump.measured_s.powi(2) * p * (1.0 - p)
}
