//! Motion compensation of a spinning lidar's sweep with the constant-velocity model: a point
//! taken at normalised time `s` in `[0, 1]` of the sweep is moved by `Exp(s xi)` where `xi` is
//! the sweep's motion `Log(prev^-1 current)` (KISS-ICP sec. III-A), so that every point is
//! expressed in the sensor frame at the sweep's start, the stamp's frame.

use lidarcal_core::{se3, Vec3, Vec6};
use nalgebra::Point3;

/// Deskew `points` taken at times `time_s` (seconds, any origin) given the motion over one
/// sweep `sweep_motion` (`Log` of start-to-end, right perturbation).
pub fn deskew(points: &[Vec3], time_s: &[f64], sweep_motion: &Vec6) -> Vec<Vec3> {
    let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in time_s {
        t0 = t0.min(*t);
        t1 = t1.max(*t);
    }
    let span = t1 - t0;
    if !(span > 0.0) {
        return points.to_vec();
    }
    points
        .iter()
        .zip(time_s)
        .map(|(p, t)| {
            let s = (t - t0) / span;
            (se3::exp(&(sweep_motion * s)) * Point3::from(*p)).coords
        })
        .collect()
}
