//! `calibrate`'s map-based refinement: every lidar whose scans are at hand, with the
//! reference's, is registered into the reference's local maps along the recording
//! ([`lidarcal_refine`]), and that direct measurement of its extrinsic is fused with the motion
//! estimate (the joint one for three or more lidars) as an observation of the extrinsic's
//! components and of the clock offset (which the keyframes determine where the reference's
//! velocity varies; see `lidarcal_refine`), in information form, the other lidars' offsets
//! and extrinsics moving by their correlation with it. Directions the motion could not determine (the height of a planar rig) are
//! searched by each keyframe before it registers (`lidarcal_refine`'s held search: from the
//! motion's held value, 25 cm off in the simulated hall, the registration alone ended 10 cm
//! off), so the map speaks for the held translations: they are fused like the rest, and the
//! result no longer reports them unobservable but says the map determined them. Held
//! rotations stay where the motion held them.

use crate::diagnostics::Diagnostics;
use lidarcal_core::{se3, Pose, Trajectory, Vec6};
use lidarcal_odometry::ScanSource;
use lidarcal_refine::{refine, Mat7, Refined, Scans, Vec7};
use nalgebra::{DMatrix, DVector};

/// A lidar's scans for the refinement.
pub(crate) struct LidarScans<'a> {
    /// Its name.
    pub(crate) name: &'a str,
    /// Its scans.
    pub(crate) source: &'a dyn ScanSource,
    /// Any scan can be read cheaply (a folder; a recording is read as a stream).
    pub(crate) random_access: bool,
    /// Its trajectory.
    pub(crate) trajectory: &'a Trajectory,
}

/// Refine `other`'s extrinsic `ref_from_k` (offset `offset_s`) against `reference`; `None`,
/// with a warning, when the maps do not determine it.
pub(crate) fn refine_lidar(
    reference: &LidarScans,
    other: &LidarScans,
    (ref_from_k, offset_s, held): (&Pose, f64, &[Vec6]),
    config: &crate::config::Config,
    diagnostics: &mut Diagnostics,
) -> Option<Refined> {
    let refined = refine(
        &Scans {
            source: reference.source,
            trajectory: reference.trajectory,
        },
        &Scans {
            source: other.source,
            trajectory: other.trajectory,
        },
        (ref_from_k, offset_s, held),
        &config.odometry,
        &config.refine,
        reference.random_access && other.random_access,
    );
    let (a, b) = (reference.name, other.name);
    match refined {
        Ok(r) => {
            if let (n, Some(first)) = &r.unreadable {
                diagnostics.warn(*n, format!("map refinement of {b} against {a}: {n} scans could not be read and their keyframes were skipped (first: {first})"));
            }
            if r.no_match > 0 {
                diagnostics.warn(r.no_match, format!("map refinement of {b} against {a}: {} of {} keyframes did not register to {a}'s map and were left out", r.no_match, r.keyframes));
            }
            Some(r)
        }
        Err(e) => {
            diagnostics.warn(1, format!("map refinement of {b} against {a} skipped: {e}; the extrinsic is the motion estimate alone"));
            None
        }
    }
}

/// The rig's state for the fusion: each non-reference lidar's `ref_from_k` and offset, and the
/// joint covariance of their 7-blocks (right perturbation, then the offset).
pub(crate) struct RigState {
    /// `ref_from_k`, k = 1..n.
    pub(crate) ref_from: Vec<Pose>,
    /// Offsets [s], k = 1..n.
    pub(crate) offsets_s: Vec<f64>,
    /// Covariance, 7 (n - 1) square.
    pub(crate) covariance: DMatrix<f64>,
}

impl RigState {
    /// Fuse lidar `k`'s (k >= 1) map measurement `refined` (see the module doc), leaving the
    /// directions `held` (unit vectors of the right perturbation: those the motion could not
    /// determine) to the motion's hold. Returns the correction applied to lidar `k`.
    pub(crate) fn fuse(&mut self, k: usize, refined: &Refined, held: &[Vec6]) -> Option<Vec6> {
        let dim = self.covariance.nrows();
        let o = 7 * (k - 1);
        let pose = se3::log(&(self.ref_from[k - 1].inverse() * refined.a_from_b));
        let delta = Vec7::from_fn(|r, _| {
            if r < 6 {
                pose[r]
            } else {
                refined.offset_s - self.offsets_s[k - 1]
            }
        });
        let mut keep = Mat7::identity();
        for u in held {
            let u = u.normalize();
            let u = Vec7::from_fn(|r, _| if r < 6 { u[r] } else { 0.0 });
            keep -= u * u.transpose();
        }
        let measured = refined.covariance_with_time;
        let c_inv = keep * ((measured + measured.transpose()) * 0.5).try_inverse()? * keep;
        let info = sym_d(&self.covariance).try_inverse()?;
        let mut updated = info.clone();
        let mut rhs = DVector::zeros(dim);
        for r in 0..7 {
            for c in 0..7 {
                updated[(o + r, o + c)] += c_inv[(r, c)];
            }
        }
        let cd = c_inv * delta;
        for r in 0..7 {
            rhs[o + r] = cd[r];
        }
        let covariance = sym_d(&updated).try_inverse()?;
        let x = &covariance * rhs;
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        for m in 0..self.ref_from.len() {
            let b = 7 * m;
            let step = Vec6::from_fn(|r, _| x[b + r]);
            self.ref_from[m] *= se3::exp(&step);
            self.offsets_s[m] += x[b + 6];
        }
        self.covariance = sym_d(&covariance);
        Some(Vec6::from_fn(|r, _| x[o + r]))
    }
}

fn sym_d(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::Mat6;

    /// A direction the motion held (variance 1e2) stays held; a well-determined one moves by
    /// the information-weighted mean; the offset follows its correlation.
    #[test]
    fn fusion_moves_the_determined_directions_and_leaves_the_held_one() {
        let start = se3::exp(&Vec6::new(-0.5, 0.32, 0.0, 0.0, 0.0, 1.0));
        let mut p = DMatrix::<f64>::zeros(7, 7);
        for r in 0..6 {
            p[(r, r)] = 1e-6;
        }
        p[(2, 2)] = 1e2; // z held
        p[(6, 6)] = 1e-6;
        p[(0, 6)] = 0.5e-6; // x and the offset correlated
        p[(6, 0)] = 0.5e-6;
        let mut state = RigState {
            ref_from: vec![start],
            offsets_s: vec![0.037],
            covariance: p,
        };
        let moved = Vec6::new(0.002, 0.0, 0.3, 0.0, 0.0, 0.0);
        // The keyframes say nothing of the offset (a std of 1000 s).
        let mut with_time = Mat7::identity() * 1e-6;
        with_time[(6, 6)] = 1e6;
        let refined = Refined {
            a_from_b: start * se3::exp(&moved),
            covariance: Mat6::identity() * 1e-6,
            offset_s: 0.037,
            covariance_with_time: with_time,
            keyframes: 60,
            used: 60,
            no_match: 0,
            uncovered: 0,
            outliers: 0,
            unreadable: (0, None),
        };
        let step = state
            .fuse(1, &refined, &[Vec6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0)])
            .expect("well-posed");
        assert!(step[2].abs() < 1e-9, "the held z is left to the motion");
        assert!((step[0] - 0.001).abs() < 1e-6, "x halfway");
        assert!((state.offsets_s[0] - 0.037 - 0.0005).abs() < 1e-6);
        assert!((state.covariance[(2, 2)] - 1e2).abs() < 1e-6);
        assert!((state.covariance[(0, 0)] - 0.5e-6).abs() < 1e-9);
    }

    /// Keyframes that determine the offset (std 0.1 ms against the motion's 1 ms) move it
    /// to theirs, and its variance to about theirs.
    #[test]
    fn fusion_takes_the_offset_the_keyframes_determine() {
        let start = se3::exp(&Vec6::new(-0.5, 0.32, 0.0, 0.0, 0.0, 1.0));
        let mut p = DMatrix::<f64>::identity(7, 7) * 1e-6;
        let mut state = RigState {
            ref_from: vec![start],
            offsets_s: vec![0.037],
            covariance: p.clone(),
        };
        let mut with_time = Mat7::identity() * 1e-6;
        with_time[(6, 6)] = 1e-8;
        let refined = Refined {
            a_from_b: start,
            covariance: Mat6::identity() * 1e-6,
            offset_s: 0.0385,
            covariance_with_time: with_time,
            keyframes: 60,
            used: 60,
            no_match: 0,
            uncovered: 0,
            outliers: 0,
            unreadable: (0, None),
        };
        state.fuse(1, &refined, &[]).expect("well-posed");
        let expected = 0.037 + 0.0015 * 1e-6 / (1e-6 + 1e-8);
        assert!((state.offsets_s[0] - expected).abs() < 1e-9);
        p[(6, 6)] = 1.0 / (1e6 + 1e8);
        assert!((state.covariance[(6, 6)] - p[(6, 6)]).abs() < 1e-15);
    }
}
