//! The clock offset of two trajectories from their angular speeds (frame independent: the
//! lidars of a rigid rig turn at the same rate whatever their mounting), after Furrer et al.
//! 2017: the lag that best correlates the two angular-speed signals on a common grid, refined
//! to a fraction of the grid step by a parabola through the peak.

use lidarcal_core::{so3, Trajectory};

/// What the angular speeds say about the clock offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffsetEstimate {
    /// `d` in the association's convention: b's stamp `t` was taken at `t - d` on a's clock
    /// [s].
    pub offset_s: f64,
    /// Normalised correlation of the two angular speeds at that lag (1: identical shape).
    pub correlation: f64,
    /// Normalised correlation at the lag the caller assumed.
    pub correlation_at_assumed: f64,
    /// The grid step [s] (the estimate is good to a fraction of it).
    pub step_s: f64,
}

/// Angular speed [rad/s] at the midpoints of consecutive poses.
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
        .collect()
}

/// Linear interpolation of a sorted `(t, v)` series at `t`, `None` outside it.
fn sample(series: &[(f64, f64)], t: f64) -> Option<f64> {
    let k = series.partition_point(|s| s.0 < t);
    if k == 0 || k >= series.len() {
        return (series.get(k).is_some_and(|s| s.0 == t)).then(|| series[k].1);
    }
    let (a, b) = (series[k - 1], series[k]);
    Some(a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0))
}

/// Normalised correlation of `x` and `y` where both are present.
fn correlation(pairs: impl Iterator<Item = (f64, f64)>) -> Option<(f64, usize)> {
    let v: Vec<(f64, f64)> = pairs.collect();
    let n = v.len();
    if n < 20 {
        return None;
    }
    let (mx, my) = v.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + p.0 / n as f64, a.1 + p.1 / n as f64)
    });
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in &v {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx).powi(2);
        syy += (y - my).powi(2);
    }
    (sxx > 0.0 && syy > 0.0).then(|| (sxy / (sxx * syy).sqrt(), n))
}

/// The offset within `assumed_s +- max_offset_s` that best lines up the angular speeds of `a`
/// and `b`; `None` when they do not overlap enough or do not turn.
pub fn angular_speed_offset(
    a: &Trajectory,
    b: &Trajectory,
    assumed_s: f64,
    max_offset_s: f64,
) -> Option<OffsetEstimate> {
    let (wa, wb) = (angular_speed(a), angular_speed(b));
    if wa.len() < 20 || wb.len() < 20 {
        return None;
    }
    let median_dt = |w: &[(f64, f64)]| {
        let mut d: Vec<f64> = w.windows(2).map(|p| p[1].0 - p[0].0).collect();
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    };
    let step = median_dt(&wa).min(median_dt(&wb));
    if !(step > 0.0) {
        return None;
    }
    let (a0, a1) = (wa[0].0, wa[wa.len() - 1].0);
    let grid: Vec<f64> = (0..)
        .map(|j| a0 + j as f64 * step)
        .take_while(|&t| t <= a1)
        .collect();
    let at_lag = |d: f64| {
        correlation(
            grid.iter()
                .filter_map(|&t| Some((sample(&wa, t)?, sample(&wb, t + d)?))),
        )
        .map(|(c, _)| c)
    };
    let lags = (max_offset_s / step).ceil() as i64;
    let scores: Vec<(i64, f64)> = (-lags..=lags)
        .filter_map(|l| at_lag(assumed_s + l as f64 * step).map(|c| (l, c)))
        .collect();
    let &(best, c_best) = scores.iter().max_by(|x, y| x.1.total_cmp(&y.1))?;
    let around = |l: i64| scores.iter().find(|s| s.0 == l).map(|s| s.1);
    // A parabola through the peak and its neighbours.
    let frac = match (around(best - 1), around(best + 1)) {
        (Some(cm), Some(cp)) => {
            let den = cm - 2.0 * c_best + cp;
            if den < 0.0 {
                (0.5 * (cm - cp) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        }
        _ => 0.0,
    };
    Some(OffsetEstimate {
        offset_s: assumed_s + (best as f64 + frac) * step,
        correlation: c_best,
        correlation_at_assumed: around(0).unwrap_or(f64::NAN),
        step_s: step,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::trajectory::StampedPose;
    use lidarcal_core::{se3, Vec6};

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
                        0.2 * (0.7 * s).cos(),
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
}
