//! Motion compensation of a spinning lidar's sweep with the constant-velocity model: a point
//! taken at normalised time `s` in `[0, 1]` of the sweep is moved by `Exp(s xi)` where `xi` is
//! the sweep's motion `Log(prev^-1 current)` (KISS-ICP sec. III-A), so that every point is
//! expressed in the sensor frame at one instant of the sweep.
//!
//! The odometry deskews to the sweep's middle ([`deskew_to`] with 0.5), as KISS-ICP does: an
//! error in the assumed velocity then distorts the two halves of the sweep in opposite
//! directions and does not shift the registered pose, whereas deskewed to the start, half of
//! the velocity error lands in the pose as a bias (measured in the simulated tunnel: a 2-4 cm
//! systematic hand-eye error between two lidars, 0.4-1.4 cm without motion distortion).

use lidarcal_core::{se3, Vec3, Vec6};
use nalgebra::Point3;

/// Deskew `points` taken at times `time_s` (seconds, any origin) given the motion over one
/// sweep `sweep_motion` (`Log` of start-to-end, right perturbation), into the frame at the
/// sweep's start.
pub fn deskew(points: &[Vec3], time_s: &[f64], sweep_motion: &Vec6) -> Vec<Vec3> {
    deskew_to(points, time_s, sweep_motion, 0.0)
}

/// Deskew into the frame at fraction `at` of the sweep (0 start, 0.5 middle, 1 end).
pub fn deskew_to(points: &[Vec3], time_s: &[f64], sweep_motion: &Vec6, at: f64) -> Vec<Vec3> {
    let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
    for t in time_s {
        t0 = t0.min(*t);
        t1 = t1.max(*t);
    }
    deskew_over(points, time_s, (t0, t1 - t0), sweep_motion, at)
}

/// [`deskew_to`] for a sweep that started at `t0_s` and lasted `span_s` (the points may be a
/// part of it, or centroids of it with their mean times: see
/// [`lidarcal_registration::voxel::voxel_downsample_timed`]).
pub fn deskew_over(
    points: &[Vec3],
    time_s: &[f64],
    (t0, span): (f64, f64),
    sweep_motion: &Vec6,
    at: f64,
) -> Vec<Vec3> {
    if !(span > 0.0) {
        return points.to_vec();
    }
    if points.len() <= EXACT_BELOW {
        return points
            .iter()
            .zip(time_s)
            .map(|(p, t)| {
                let s = (t - t0) / span - at;
                (se3::exp(&(sweep_motion * s)) * Point3::from(*p)).coords
            })
            .collect();
    }
    // The constant-velocity motions form a one-parameter group, `Exp(a xi) Exp(b xi) =
    // Exp((a + b) xi)`, so each bin's motion is the last one's times the motion over one bin:
    // one 3x3 product a bin instead of an exponential (2048 of them were 6% of the odometry's
    // instructions); the products' rounding stays near 1e-13 over the sweep.
    let parts = |m: lidarcal_core::Pose| {
        (
            m.rotation.to_rotation_matrix().into_inner(),
            m.translation.vector,
        )
    };
    let first = 0.5 / DESKEW_BINS as f64 - at;
    let (mut r, mut tr) = parts(se3::exp(&(sweep_motion * first)));
    let (dr, dt) = parts(se3::exp(&(sweep_motion / DESKEW_BINS as f64)));
    let mut table: Vec<(nalgebra::Matrix3<f64>, Vec3)> = Vec::with_capacity(DESKEW_BINS);
    for _ in 0..DESKEW_BINS {
        table.push((r, tr));
        tr += r * dt;
        r *= dr;
    }
    points
        .iter()
        .zip(time_s)
        .map(|(p, t)| {
            let k = ((((t - t0) / span) * DESKEW_BINS as f64).max(0.0)) as usize;
            let (r, tr) = &table[k.min(DESKEW_BINS - 1)];
            r * p + tr
        })
        .collect()
}

/// Bins of a sweep's time that share one motion when a sweep has many points: a point is moved
/// by the motion at its bin's middle, at most half a bin (1/4096 of the sweep: 24 us at 10 Hz)
/// from its own time, which moves it by at most 1/4096 of the sweep's motion (0.25 mm of a
/// metre, 1.5 mm at 20 m of a 0.3 rad turn).
const DESKEW_BINS: usize = 2048;

/// Sweeps of at most this many points are moved each by the motion at its own time (an
/// exponential a point). Beyond, the bins' table (built at the cost of about 250 exponentials,
/// see [`deskew_over`]) is the cheaper: a tunnel sweep's 1,100 centroids, deskewed point by
/// point, were 5% of the odometry's instructions.
const EXACT_BELOW: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::Pose;

    /// A sweep of more points than bins is moved by its bin's motion, built up bin by bin:
    /// at the bins' middles that is the exponential's own motion to rounding.
    #[test]
    fn the_bins_motions_are_the_exponentials() {
        let xi = Vec6::new(1.0, 0.2, -0.1, 0.3, 0.02, 0.5);
        let n = 3 * DESKEW_BINS;
        let points: Vec<Vec3> = (0..n)
            .map(|i| Vec3::new(20.0 * (i as f64).cos(), 20.0 * (i as f64).sin(), 1.0))
            .collect();
        // Times at the bins' middles over a sweep of 0.1 s from 2 s.
        let times: Vec<f64> = (0..n)
            .map(|i| 2.0 + ((i % DESKEW_BINS) as f64 + 0.5) / DESKEW_BINS as f64 * 0.1)
            .collect();
        let binned = deskew_over(&points, &times, (2.0, 0.1), &xi, 0.5);
        let worst = binned
            .iter()
            .zip(points.iter().zip(&times))
            .map(|(b, (p, t))| {
                let s = (t - 2.0) / 0.1 - 0.5;
                (b - (se3::exp(&(xi * s)) * Point3::from(*p)).coords).norm()
            })
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{worst} m");
    }

    #[test]
    fn deskewing_with_the_true_motion_restores_the_scene() {
        // A sensor moving with constant velocity xi per sweep measures a static scene: the point
        // taken at normalised time s is p_s = Exp(s xi)^-1 p (in the frame at time s).
        // Few points (see `EXACT_BELOW`): each moved by its own time's motion, exactly.
        let xi = Vec6::new(1.0, 0.2, 0.0, 0.0, 0.02, 0.3);
        let scene: Vec<Vec3> = (0..EXACT_BELOW)
            .map(|i| {
                Vec3::new(
                    (i as f64 * 0.7).sin() * 10.0,
                    (i as f64 * 0.3).cos() * 10.0,
                    (i % 5) as f64,
                )
            })
            .collect();
        let last = (EXACT_BELOW - 1) as f64;
        let times: Vec<f64> = (0..EXACT_BELOW)
            .map(|i| 5.0 + i as f64 * 0.1 / last)
            .collect();
        let measured: Vec<Vec3> = scene
            .iter()
            .zip(&times)
            .map(|(p, t)| {
                let s = (t - 5.0) / 0.1;
                let start_from_s: Pose = se3::exp(&(xi * s));
                (start_from_s.inverse() * Point3::from(*p)).coords
            })
            .collect();
        let distorted = measured
            .iter()
            .zip(&scene)
            .map(|(m, p)| (m - p).norm())
            .fold(0.0, f64::max);
        assert!(
            distorted > 0.5,
            "the sweep is visibly distorted ({distorted} m)"
        );
        let restored = deskew(&measured, &times, &xi);
        let err = restored
            .iter()
            .zip(&scene)
            .map(|(r, p)| (r - p).norm())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "{err}");
        // Into the middle: the start's frame moved by half the sweep.
        let mid = deskew_to(&measured, &times, &xi, 0.5);
        let half: Pose = se3::exp(&(xi * 0.5));
        let err = mid
            .iter()
            .zip(&scene)
            .map(|(r, p)| ((half * Point3::from(*r)).coords - p).norm())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "{err}");
        // Many points: the binned motion is within 1/4096 of the sweep's of the exact one.
        let many: Vec<Vec3> = (0..20_000)
            .map(|i| {
                let a = i as f64 * 0.013;
                Vec3::new(20.0 * a.cos(), 20.0 * a.sin(), (i % 16) as f64 - 8.0)
            })
            .collect();
        let times: Vec<f64> = (0..20_000)
            .map(|i| 5.0 + i as f64 * 0.1 / 19_999.0)
            .collect();
        let exact: Vec<Vec3> = many
            .iter()
            .zip(&times)
            .map(|(p, t)| {
                let s = (t - 5.0) / 0.1 - 0.5;
                (se3::exp(&(xi * s)) * Point3::from(*p)).coords
            })
            .collect();
        let binned = deskew_to(&many, &times, &xi, 0.5);
        let err = binned
            .iter()
            .zip(&exact)
            .map(|(b, e)| (b - e).norm())
            .fold(0.0, f64::max);
        // xi: 1 m and 0.3 rad per sweep, points 20-22 m away.
        assert!(err < (1.0 + 0.3 * 22.0) / 4096.0, "{err}");
        // Without time spread nothing moves.
        assert_eq!(deskew(&measured, &vec![1.0; 200], &xi), measured);
    }
}
