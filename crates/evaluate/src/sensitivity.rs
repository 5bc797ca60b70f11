//! How sharply the data pin each component: every metric with the lidar moved from an
//! estimate along each axis of the parent frame (translations, and rotations about the
//! parent's axes through the lidar's origin) and along its clock offset. A curve that does
//! not rise at either end is flat (the data do not pin that component); the curve's minimum
//! is an estimate of its own, independent of the optimiser's.

use crate::case::Case;
use crate::metrics::{Metric, Values};
use crate::stats::{compare, summarize, Comparison, Summary};
use crate::window::Placement;
use lidarcal_core::{so3, Vec3};
use serde::{Deserialize, Serialize};

/// An axis the lidar is moved along.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// Translation along the parent's x.
    X,
    /// Translation along the parent's y.
    Y,
    /// Translation along the parent's z.
    Z,
    /// Rotation about the parent's x.
    Roll,
    /// Rotation about the parent's y.
    Pitch,
    /// Rotation about the parent's z.
    Yaw,
    /// The clock offset.
    Offset,
}

impl Axis {
    /// The six axes of the extrinsic.
    pub const POSE: [Axis; 6] = [
        Axis::X,
        Axis::Y,
        Axis::Z,
        Axis::Roll,
        Axis::Pitch,
        Axis::Yaw,
    ];

    /// The axis's name.
    pub fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
            Axis::Roll => "roll",
            Axis::Pitch => "pitch",
            Axis::Yaw => "yaw",
            Axis::Offset => "offset",
        }
    }

    /// The unit its moves are stated in.
    pub fn unit(self) -> &'static str {
        match self {
            Axis::X | Axis::Y | Axis::Z => "m",
            Axis::Roll | Axis::Pitch | Axis::Yaw => "deg",
            Axis::Offset => "s",
        }
    }

    /// The moves along it, each taken with both signs: 0.5 to 4 cm, 0.25 to 2 degrees, 2 to
    /// 10 ms.
    pub fn steps(self) -> &'static [f64] {
        match self {
            Axis::X | Axis::Y | Axis::Z => &[0.005, 0.01, 0.02, 0.04],
            Axis::Roll | Axis::Pitch | Axis::Yaw => &[0.25, 0.5, 1.0, 2.0],
            Axis::Offset => &[0.002, 0.005, 0.01],
        }
    }

    /// The axis's index in x y z roll pitch yaw offset.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// `p` moved by `amount` (its axis's unit) along `axis`.
pub fn moved(p: &Placement, axis: Axis, amount: f64) -> Placement {
    let mut out = *p;
    let x = &mut out.reference_from_lidar;
    match axis {
        Axis::X | Axis::Y | Axis::Z => x.translation.vector[axis.index()] += amount,
        Axis::Roll | Axis::Pitch | Axis::Yaw => {
            let mut phi = Vec3::zeros();
            phi[axis.index() - 3] = amount.to_radians();
            x.rotation = so3::exp(&phi) * x.rotation;
        }
        Axis::Offset => out.offset_shift_s += amount,
    }
    out
}

/// One metric's curve along one axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricCurve {
    /// Each move's value over the windows (`None`: too few windows).
    pub values: Vec<Option<Summary>>,
    /// Each move against no move, window by window.
    pub against_estimate: Vec<Option<Comparison>>,
    /// Where the curve is lowest (the axis's unit, from the estimate; a parabola through the
    /// lowest move and its neighbours), `None` for a flat curve.
    pub minimum: Option<f64>,
    /// The minimum's bootstrap standard deviation (the windows resampled, the curve's
    /// minimum found again each time), the axis's unit.
    pub minimum_std: Option<f64>,
    /// The curve rises at neither end with 95% confidence: the data do not pin this axis.
    pub flat: bool,
}

/// Every metric's curve along one axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// The axis.
    pub axis: Axis,
    /// The moves, negative to positive, 0 included (the axis's unit).
    pub offsets: Vec<f64>,
    /// By metric, in [`Metric::ALL`]'s order.
    pub metrics: Vec<MetricCurve>,
}

/// A rise at a curve's end counts with this confidence.
const RISE_CONFIDENCE: f64 = 0.95;

/// The curves of `case` about `about` along `axes`.
pub fn curves(case: &Case, about: &Placement, axes: &[Axis], resamples: usize) -> Vec<Curve> {
    let base = case.values(about);
    axes.iter()
        .map(|&axis| {
            let mut offsets: Vec<f64> = axis.steps().iter().rev().map(|s| -s).collect();
            offsets.push(0.0);
            offsets.extend_from_slice(axis.steps());
            let values: Vec<Vec<Values>> = offsets
                .iter()
                .map(|&o| {
                    if o == 0.0 {
                        base.clone()
                    } else {
                        case.values(&moved(about, axis, o))
                    }
                })
                .collect();
            let metrics = Metric::ALL
                .iter()
                .map(|&m| metric_curve(m, &offsets, &values, resamples))
                .collect();
            Curve {
                axis,
                offsets,
                metrics,
            }
        })
        .collect()
}

fn metric_curve(
    m: Metric,
    offsets: &[f64],
    values: &[Vec<Values>],
    resamples: usize,
) -> MetricCurve {
    let series: Vec<Vec<Option<f64>>> = values
        .iter()
        .map(|w| w.iter().map(|v| v.get(m)).collect())
        .collect();
    let zero = offsets.iter().position(|o| *o == 0.0).expect("0 is a move");
    let summaries: Vec<Option<Summary>> = series.iter().map(|s| summarize(s, resamples)).collect();
    let against: Vec<Option<Comparison>> = series
        .iter()
        .map(|s| compare(s, &series[zero], resamples))
        .collect();
    let rises = |c: &Option<Comparison>| {
        c.is_some_and(|c| c.difference > 0.0 && c.confidence >= RISE_CONFIDENCE)
    };
    let flat = !(rises(&against[0]) || rises(&against[offsets.len() - 1]));
    let minimum = if flat {
        None
    } else {
        lowest(offsets, &summaries)
    };
    let minimum_std = minimum.and_then(|_| minimum_spread(offsets, &series, resamples));
    MetricCurve {
        values: summaries,
        against_estimate: against,
        minimum,
        minimum_std,
        flat,
    }
}

/// The bootstrap standard deviation of a curve's minimum: the windows resampled (the same
/// windows for every move), the minimum of the resampled means each time.
fn minimum_spread(x: &[f64], series: &[Vec<Option<f64>>], resamples: usize) -> Option<f64> {
    use rand::{Rng, SeedableRng};
    let windows = series.first()?.len();
    if windows < 3 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5e115);
    let mut minima = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        let pick: Vec<usize> = (0..windows).map(|_| rng.gen_range(0..windows)).collect();
        let means: Vec<Option<Summary>> = series
            .iter()
            .map(|s| {
                let v: Vec<f64> = pick.iter().filter_map(|&w| s[w]).collect();
                (!v.is_empty()).then(|| Summary {
                    value: v.iter().sum::<f64>() / v.len() as f64,
                    std: 0.0,
                    windows: v.len(),
                })
            })
            .collect();
        minima.extend(lowest(x, &means));
    }
    if minima.len() < 3 {
        return None;
    }
    let n = minima.len() as f64;
    let m = minima.iter().sum::<f64>() / n;
    Some((minima.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0)).sqrt())
}

/// The curve's minimum: a parabola's vertex through the lowest value and its neighbours
/// (kept between them), the end itself where the lowest is an end.
fn lowest(x: &[f64], v: &[Option<Summary>]) -> Option<f64> {
    let y: Vec<f64> = v.iter().map(|s| s.map_or(f64::NAN, |s| s.value)).collect();
    let i = (0..y.len())
        .filter(|&i| y[i].is_finite())
        .min_by(|&a, &b| y[a].total_cmp(&y[b]))?;
    if i == 0 || i + 1 == y.len() || !y[i - 1].is_finite() || !y[i + 1].is_finite() {
        return Some(x[i]);
    }
    let (x0, x1, x2) = (x[i - 1], x[i], x[i + 1]);
    let (y0, y1, y2) = (y[i - 1], y[i], y[i + 1]);
    let d = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / d;
    let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / d;
    if !(a > 0.0) {
        return Some(x1);
    }
    Some((-b / (2.0 * a)).clamp(x0, x2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_minimum_is_the_parabolas_vertex_between_neighbours() {
        let x = [-2.0, -1.0, 0.0, 1.0, 2.0];
        let s = |v: f64| {
            Some(Summary {
                value: v,
                std: 0.0,
                windows: 10,
            })
        };
        let v: Vec<Option<Summary>> = x.iter().map(|&x: &f64| s((x - 0.3) * (x - 0.3))).collect();
        assert!((lowest(&x, &v).unwrap() - 0.3).abs() < 1e-9);
        let v: Vec<Option<Summary>> = x.iter().map(|&x: &f64| s(-x)).collect();
        assert_eq!(lowest(&x, &v), Some(2.0));
    }

    #[test]
    fn moves_are_in_the_parents_axes() {
        let p = Placement::at(lidarcal_core::Pose::translation(1.0, 0.0, 0.0));
        let q = moved(&p, Axis::Z, 0.01);
        assert!((q.reference_from_lidar.translation.vector.z - 0.01).abs() < 1e-12);
        let r = moved(&p, Axis::Yaw, 90.0);
        // About the parent's z through the lidar's origin: the origin stays.
        assert!(
            (r.reference_from_lidar.translation.vector - p.reference_from_lidar.translation.vector)
                .norm()
                < 1e-12
        );
        let x_axis = r.reference_from_lidar.rotation * Vec3::x();
        assert!((x_axis - Vec3::y()).norm() < 1e-9);
        assert_eq!(moved(&p, Axis::Offset, 0.005).offset_shift_s, 0.005);
    }
}
