//! The clock offset of two trajectories from their angular speeds (frame independent: the
//! lidars of a rigid rig turn at the same rate whatever their mounting), after Furrer et al.
//! 2017: the lag that best correlates the two angular-speed signals on a common grid, searched
//! over every lag at which the recordings overlap enough (by FFT, [`crate::xcorr`]), refined
//! to a fraction of the grid step by a parabola through the peak.
//!
//! This is the coarse offset: good to a fraction of a sample period, found without any guess
//! (the two clocks may differ by minutes, so that the raw stamps do not overlap at all). The
//! fine offset is estimated jointly with the extrinsic by the hand-eye stage.

use crate::xcorr::{correlate_all, Gridded, LagScore};
use lidarcal_core::{so3, Trajectory};

/// What the angular speeds say about the clock offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetEstimate {
    /// `d` in the association's convention: b's stamp `t` was taken at `t - d` on a's clock
    /// [s].
    pub offset_s: f64,
    /// Normalised correlation of the two angular speeds at that lag (1: identical shape).
    pub correlation: f64,
    /// Normalised correlation at the lag the caller assumed (NaN where they do not overlap).
    pub correlation_at_assumed: f64,
    /// The highest other peak of the correlation (a local maximum beyond the chosen peak's hill
    /// and at least [`SEPARATE_PEAK_S`] from it): close to `correlation`, the motion repeats
    /// itself and the peak is ambiguous.
    pub runner_up_correlation: f64,
    /// The offset of that other peak [s] (NaN when there is none).
    pub runner_up_offset_s: f64,
    /// Every other peak within [`RIVAL_MARGIN`] of the best correlation, best first, at least
    /// [`SEPARATE_PEAK_S`] from the best and from each other: `(offset [s], correlation)`,
    /// NaN-padded. A repeating motion (a slalom, a periodic test pattern) has several.
    pub rivals: [(f64, f64); MAX_RIVALS],
    /// Time the two recordings share at the chosen lag [s].
    pub overlap_s: f64,
    /// The grid step [s] (the estimate is good to a fraction of it).
    pub step_s: f64,
}

/// Where the offset is searched.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetSearch {
    /// The offset assumed so far [s] (the centre of a narrowed search).
    pub assumed_s: f64,
    /// Search only within `assumed_s +- max_offset_s`; `None`: every lag.
    pub max_offset_s: Option<f64>,
    /// A lag counts only if the recordings share at least this fraction of the shorter one's
    /// samples there (a tiny overlap correlates well by chance).
    pub min_overlap_fraction: f64,
}

/// Why no offset was found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OffsetError {
    /// A trajectory has too few motions for a correlation.
    #[error("trajectory {which} has {samples} motion(s); the angular-speed correlation needs at least {MIN_SAMPLES}")]
    TooFewSamples {
        /// `a` or `b`.
        which: char,
        /// Its motions.
        samples: usize,
    },
    /// No lag in the search has enough overlap with varying angular speed on both sides.
    #[error("at no clock offset{range} do the two recordings share {needed_s:.1} s ({fraction:.0}% of the shorter) with varying angular speed on both: they have no common time, or one does not turn")]
    NoOverlap {
        /// Time needed in common [s].
        needed_s: f64,
        /// As a percentage of the shorter recording.
        fraction: f64,
        /// The searched range, for the message (empty for "any").
        range: String,
    },
}

/// A correlation over fewer samples than this is not trusted.
pub const MIN_SAMPLES: usize = 20;

/// Two peaks this far apart [s] are separate (the runner-up is sought beyond it).
pub const SEPARATE_PEAK_S: f64 = 0.5;

/// How many rival peaks [`OffsetEstimate::rivals`] keeps.
pub const MAX_RIVALS: usize = 6;

/// A peak whose correlation is within this of the best is a rival.
pub const RIVAL_MARGIN: f64 = 0.15;

/// The moving mean over which each angular-speed series is gridded spans this many of the
/// coarser series' sample spacings (see `grid_of`).
const SMOOTHING_SPACINGS: f64 = 3.0;

/// The grid is coarsened so that it has at most this many samples (a 1-hour recording at 100
/// Hz has 360,000).
const MAX_GRID: usize = 1 << 21;

/// Angular speed [rad/s] at the midpoints of consecutive poses (repeated or decreasing stamps
/// skipped).
fn angular_speed(t: &Trajectory) -> Vec<(f64, f64)> {
    t.poses
        .windows(2)
        .filter_map(|w| {
            let dt = w[1].t_s - w[0].t_s;
            (dt > 0.0).then(|| {
                let r = w[0].world_from_sensor.rotation.inverse() * w[1].world_from_sensor.rotation;
                (0.5 * (w[0].t_s + w[1].t_s), so3::log(&r).norm() / dt)
            })
        })
        .filter(|s| s.1.is_finite())
        .collect()
}

fn median_spacing(w: &[(f64, f64)]) -> f64 {
    let mut d: Vec<f64> = w.windows(2).map(|p| p[1].0 - p[0].0).collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// A series on the grid `t0 + j * step` over its own span, each value the mean of the samples
/// within `window / 2` of the grid time (present when the window holds at least half the
/// samples its width should).
///
/// Why a moving mean rather than interpolation: interpolating a noisy series halfway between
/// its samples averages two noises, and at a sample it averages none, so the correlation of two
/// series of equal rates rises and falls with the lag's phase against the sample period (a comb
/// of period one sample, deep enough to move the peak by several samples on 10 Hz odometry). A
/// window of several samples averages about as many at every phase.
fn grid_of(series: &[(f64, f64)], t0: f64, step: f64, window: f64, spacing: f64) -> Gridded {
    let t1 = series[series.len() - 1].0;
    let n = ((t1 - t0) / step).floor() as usize + 1;
    let mut prefix = Vec::with_capacity(series.len() + 1);
    prefix.push(0.0);
    for s in series {
        prefix.push(prefix[prefix.len() - 1] + s.1);
    }
    let needed = (0.5 * window / spacing).floor().max(1.0) as usize;
    let (values, mask) = (0..n)
        .map(|j| {
            let t = t0 + j as f64 * step;
            let lo = series.partition_point(|s| s.0 < t - 0.5 * window);
            let hi = series.partition_point(|s| s.0 <= t + 0.5 * window);
            let inside = lo > 0 && hi < series.len();
            if inside && hi - lo >= needed {
                ((prefix[hi] - prefix[lo]) / (hi - lo) as f64, true)
            } else {
                (0.0, false)
            }
        })
        .unzip();
    Gridded {
        t0_s: t0,
        values,
        mask,
    }
}

/// The highest other peak: the best correlation outside the main peak's hill (the lags around
/// `best` down to the first rise on either side, and at least `separate` lags) at a lag that
/// is a local maximum, and its lag. A broad single peak (slow motion) has none: `-inf` (at the
/// best lag).
fn runner_up(scores: &[LagScore], best: i64, separate: i64) -> (f64, i64) {
    let at = |l: i64| scores.iter().find(|s| s.lag == l).map(|s| s.correlation);
    let edge = |dir: i64| {
        let mut l = best;
        while let (Some(c), Some(n)) = (at(l), at(l + dir)) {
            if n > c {
                break;
            }
            l += dir;
        }
        l
    };
    let (lo, hi) = (edge(-1).min(best - separate), edge(1).max(best + separate));
    scores
        .iter()
        .filter(|s| s.lag < lo || s.lag > hi)
        .filter(|s| {
            at(s.lag - 1).is_none_or(|c| c <= s.correlation)
                && at(s.lag + 1).is_none_or(|c| c <= s.correlation)
        })
        .map(|s| (s.correlation, s.lag))
        .fold(
            (f64::NEG_INFINITY, best),
            |m, c| if c.0 > m.0 { c } else { m },
        )
}

/// Local maxima outside the best peak's hill within [`RIVAL_MARGIN`] of `best_correlation`,
/// best first, each at least `separate` lags from the best and from each other.
fn rival_lags(scores: &[LagScore], best: &LagScore, separate: i64) -> Vec<(i64, f64)> {
    let at = |l: i64| scores.iter().find(|s| s.lag == l).map(|s| s.correlation);
    let mut maxima: Vec<(i64, f64)> = scores
        .iter()
        .filter(|s| s.correlation >= best.correlation - RIVAL_MARGIN)
        .filter(|s| {
            at(s.lag - 1).is_none_or(|c| c <= s.correlation)
                && at(s.lag + 1).is_none_or(|c| c <= s.correlation)
        })
        .map(|s| (s.lag, s.correlation))
        .collect();
    maxima.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    let mut kept: Vec<(i64, f64)> = Vec::new();
    for m in maxima {
        let apart = |l: i64| (m.0 - l).abs() >= separate;
        if apart(best.lag) && kept.iter().all(|k| apart(k.0)) {
            kept.push(m);
        }
        if kept.len() == MAX_RIVALS {
            break;
        }
    }
    kept
}

/// Every lag's correlation within `search`, and how a lag maps to an offset.
struct Scored {
    scores: Vec<LagScore>,
    /// b's grid start minus a's [s].
    origin_s: f64,
    step_s: f64,
    /// The lag of the assumed offset.
    assumed_lag: i64,
    min_overlap: usize,
}

impl Scored {
    fn offset_of(&self, lag: f64) -> f64 {
        self.origin_s + lag * self.step_s
    }
}

fn scored(a: &Trajectory, b: &Trajectory, search: &OffsetSearch) -> Result<Scored, OffsetError> {
    let (wa, wb) = (angular_speed(a), angular_speed(b));
    for (which, w) in [('a', &wa), ('b', &wb)] {
        if w.len() < MIN_SAMPLES {
            return Err(OffsetError::TooFewSamples {
                which,
                samples: w.len(),
            });
        }
    }
    let (sa, sb) = (median_spacing(&wa), median_spacing(&wb));
    let span = (wa[wa.len() - 1].0 - wa[0].0).max(wb[wb.len() - 1].0 - wb[0].0);
    let step = sa.min(sb).max(span / MAX_GRID as f64);
    let window = SMOOTHING_SPACINGS * sa.max(sb);
    let ga = grid_of(&wa, wa[0].0, step, window, sa);
    // b's grid is placed so that lag -shift is the assumed offset exactly.
    let shift = ((wb[0].0 - wa[0].0 - search.assumed_s) / step).ceil();
    let gb = grid_of(
        &wb,
        wa[0].0 + search.assumed_s + shift * step,
        step,
        window,
        sb,
    );
    let origin_s = gb.t0_s - ga.t0_s;
    let offset_of = |lag: f64| origin_s + lag * step;
    let shorter = ga.present().min(gb.present());
    let min_overlap =
        MIN_SAMPLES.max((search.min_overlap_fraction * shorter as f64).ceil() as usize);
    let in_range = |s: &LagScore| {
        search
            .max_offset_s
            .is_none_or(|m| (offset_of(s.lag as f64) - search.assumed_s).abs() <= m + 0.5 * step)
    };
    let scores: Vec<LagScore> = correlate_all(&ga, &gb, min_overlap)
        .into_iter()
        .filter(in_range)
        .collect();
    Ok(Scored {
        scores,
        origin_s,
        step_s: step,
        assumed_lag: -(shift as i64),
        min_overlap,
    })
}

/// The angular speeds' correlation at every lag within `search` that overlaps enough:
/// `(offset [s], correlation)` in the order of the offset (the curve the coarse offset is the
/// peak of, for a person to look at).
pub fn correlation_curve(
    a: &Trajectory,
    b: &Trajectory,
    search: &OffsetSearch,
) -> Result<Vec<(f64, f64)>, OffsetError> {
    let s = scored(a, b, search)?;
    let mut curve: Vec<(f64, f64)> = s
        .scores
        .iter()
        .map(|l| (s.offset_of(l.lag as f64), l.correlation))
        .collect();
    curve.sort_by(|x, y| x.0.total_cmp(&y.0));
    Ok(curve)
}

/// The clock offset that best lines up the angular speeds of `a` and `b` within `search`.
pub fn coarse_offset(
    a: &Trajectory,
    b: &Trajectory,
    search: &OffsetSearch,
) -> Result<OffsetEstimate, OffsetError> {
    let scored = scored(a, b, search)?;
    let (scores, step, min_overlap) = (&scored.scores, scored.step_s, scored.min_overlap);
    let offset_of = |lag: f64| scored.offset_of(lag);
    let Some(&best) = scores
        .iter()
        .max_by(|x, y| x.correlation.total_cmp(&y.correlation))
    else {
        return Err(OffsetError::NoOverlap {
            needed_s: min_overlap as f64 * step,
            fraction: 100.0 * search.min_overlap_fraction,
            range: search.max_offset_s.map_or(String::new(), |m| {
                format!(" within {} +- {m} s", search.assumed_s)
            }),
        });
    };
    let around = |l: i64| scores.iter().find(|s| s.lag == l).map(|s| s.correlation);
    // A parabola through the peak and its neighbours.
    let frac = match (around(best.lag - 1), around(best.lag + 1)) {
        (Some(cm), Some(cp)) => {
            let den = cm - 2.0 * best.correlation + cp;
            if den < 0.0 {
                (0.5 * (cm - cp) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        }
        _ => 0.0,
    };
    let (runner_up, runner_up_lag) =
        runner_up(scores, best.lag, (SEPARATE_PEAK_S / step).ceil() as i64);
    let mut rivals = [(f64::NAN, f64::NAN); MAX_RIVALS];
    for (slot, (lag, c)) in rivals.iter_mut().zip(rival_lags(
        scores,
        &best,
        (SEPARATE_PEAK_S / step).ceil() as i64,
    )) {
        *slot = (offset_of(lag as f64), c);
    }
    let at_assumed = scores
        .iter()
        .find(|s| s.lag == scored.assumed_lag)
        .map(|s| s.correlation);
    Ok(OffsetEstimate {
        offset_s: offset_of(best.lag as f64 + frac),
        correlation: best.correlation,
        correlation_at_assumed: at_assumed.unwrap_or(f64::NAN),
        runner_up_correlation: runner_up,
        runner_up_offset_s: if runner_up.is_finite() {
            offset_of(runner_up_lag as f64)
        } else {
            f64::NAN
        },
        rivals,
        overlap_s: best.overlap as f64 * step,
        step_s: step,
    })
}

/// The offset within `assumed_s +- max_offset_s` that best lines up the angular speeds of `a`
/// and `b` (any overlap of at least [`MIN_SAMPLES`]); `None` when they do not overlap enough or
/// do not turn.
pub fn angular_speed_offset(
    a: &Trajectory,
    b: &Trajectory,
    assumed_s: f64,
    max_offset_s: f64,
) -> Option<OffsetEstimate> {
    coarse_offset(
        a,
        b,
        &OffsetSearch {
            assumed_s,
            max_offset_s: Some(max_offset_s),
            min_overlap_fraction: 0.0,
        },
    )
    .ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::trajectory::StampedPose;
    use lidarcal_core::{se3, Vec6};

    /// A wobbling trajectory sampled at `rate` from `t0`, its pose at stamp `t` the motion's at
    /// `t - shift`.
    fn wobble(t0: f64, n: usize, rate: f64, shift: f64) -> Trajectory {
        Trajectory {
            poses: (0..n)
                .map(|k| {
                    let t = t0 + k as f64 / rate;
                    let s = t - shift;
                    let phi = Vec6::new(
                        s,
                        0.0,
                        0.0,
                        0.3 * (1.3 * s).sin(),
                        0.2 * (0.7 * s).cos() + 0.05 * (0.23 * s * s).sin(),
                        0.5 * (0.4 * s).sin() + 0.1 * (2.9 * s).sin(),
                    );
                    StampedPose {
                        t_s: t,
                        world_from_sensor: se3::exp(&phi),
                    }
                })
                .collect(),
        }
    }

    #[test]
    fn recovers_a_known_offset_to_a_fraction_of_the_step() {
        let a = wobble(0.0, 600, 30.0, 0.0);
        // b's stamps 50 ms late: its pose stamped t is a's at t - 0.05.
        let b = wobble(0.0, 500, 20.0, 0.05);
        let e = angular_speed_offset(&a, &b, 0.0, 1.0).unwrap();
        assert!((e.offset_s - 0.05).abs() < 0.01, "{e:?}");
        assert!(e.correlation > 0.95);
        let e = angular_speed_offset(&a, &a, 0.0, 1.0).unwrap();
        assert!(e.offset_s.abs() < 1e-3, "{e:?}");
    }

    /// Clocks minutes apart: the raw time ranges do not overlap, as for the Tango triplet.
    #[test]
    fn finds_an_offset_of_minutes_without_a_guess() {
        let a = wobble(0.0, 2400, 33.0, 0.0);
        let b = wobble(126.4, 2000, 25.0, 126.4 + 3.0);
        let search = OffsetSearch {
            assumed_s: 0.0,
            max_offset_s: None,
            min_overlap_fraction: 0.5,
        };
        let e = coarse_offset(&a, &b, &search).unwrap();
        assert!((e.offset_s - 129.4).abs() < 0.01, "{e:?}");
        assert!(
            e.correlation > 0.9 && e.runner_up_correlation < e.correlation - 0.1,
            "{e:?}"
        );
        assert!(e.correlation_at_assumed.is_nan());
        // Narrowed to a range that excludes it: the best there is not the truth.
        let narrow = OffsetSearch {
            max_offset_s: Some(1.0),
            ..search
        };
        assert!(matches!(
            coarse_offset(&a, &b, &narrow),
            Err(OffsetError::NoOverlap { .. })
        ));
    }

    /// Gaps and repeated stamps do not move the peak.
    #[test]
    fn gaps_and_duplicate_stamps_are_tolerated() {
        let a = wobble(0.0, 900, 30.0, 0.0);
        let mut b = wobble(0.0, 600, 20.0, -0.12);
        b.poses.drain(200..260);
        let dup = b.poses[100];
        b.poses.insert(100, dup);
        let search = OffsetSearch {
            assumed_s: 0.0,
            max_offset_s: None,
            min_overlap_fraction: 0.5,
        };
        let e = coarse_offset(&a, &b, &search).unwrap();
        assert!((e.offset_s + 0.12).abs() < 0.01, "{e:?}");
    }

    #[test]
    fn no_common_time_or_no_turning_is_an_error() {
        let a = wobble(0.0, 300, 30.0, 0.0);
        let short = wobble(0.0, 10, 30.0, 0.0);
        let search = OffsetSearch {
            assumed_s: 0.0,
            max_offset_s: None,
            min_overlap_fraction: 0.5,
        };
        assert!(matches!(
            coarse_offset(&a, &short, &search),
            Err(OffsetError::TooFewSamples { which: 'b', .. })
        ));
        // Driving straight at constant speed: the angular speed never varies.
        let straight = Trajectory {
            poses: (0..300)
                .map(|k| StampedPose {
                    t_s: k as f64 / 30.0,
                    world_from_sensor: se3::exp(&Vec6::new(
                        k as f64 * 0.1,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                    )),
                })
                .collect(),
        };
        let e = coarse_offset(&a, &straight, &search).unwrap_err();
        assert!(
            e.to_string()
                .contains("no common time, or one does not turn"),
            "{e}"
        );
    }
}
