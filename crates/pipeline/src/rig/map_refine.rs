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

use crate::diagnostics::{Diagnostics, Kind};
use lidarcal_core::{se3, Pose, Trajectory, Vec6};
use lidarcal_odometry::ScanSource;
use lidarcal_refine::{refine, Clock, Mat7, Refined, Scans, Vec7};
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

/// Refine `other`'s extrinsic `ref_from_k` (its stamps on the reference's clock by `clock`)
/// against `reference`; `None`,
/// with a warning, when the maps do not determine it.
pub(crate) fn refine_lidar(
    reference: &LidarScans,
    other: &LidarScans,
    (ref_from_k, clock, held): (&Pose, Clock, &[Vec6]),
    (odometry, params): (
        &lidarcal_odometry::OdometryParams,
        &lidarcal_refine::RefineParams,
    ),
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
        (ref_from_k, clock, held),
        odometry,
        params,
        reference.random_access && other.random_access,
    );
    let (a, b) = (reference.name, other.name);
    match refined {
        Ok(r) => {
            if let (n, Some(first)) = &r.unreadable {
                let kind = Kind::RefineScansUnreadable {
                    lidar: b.into(),
                    reference: a.into(),
                    first: first.clone(),
                };
                diagnostics.push(*n, kind);
            }
            if let Some(search) = r.search.as_ref().filter(|s| s.adopted) {
                searched(search, (a, b), diagnostics);
            }
            if r.no_match > 0 {
                let kind = Kind::KeyframesUnregistered {
                    lidar: b.into(),
                    reference: a.into(),
                    keyframes: r.keyframes,
                };
                diagnostics.push(r.no_match, kind);
            }
            Some(r)
        }
        Err(e) => {
            let kind = Kind::RefineSkipped {
                lidar: b.into(),
                reference: a.into(),
                error: e.to_string(),
            };
            diagnostics.push(1, kind);
            None
        }
    }
}

/// What the global search of `b`'s keyframes against `a`'s map did, in words: where it moved
/// the start (a notice when it stayed in the motion's basin, see [`Kind::level`]), and a
/// rival basin.
fn searched(
    search: &lidarcal_refine::GlobalSearch,
    (a, b): (&str, &str),
    diagnostics: &mut Diagnostics,
) {
    let basin = &search.basin;
    let kind = Kind::MapSearched {
        lidar: b.into(),
        reference: a.into(),
        agree: basin.agree,
        searched: basin.searched,
        moved_deg: search.moved_deg,
        moved_m: search.moved_m,
        registered: search.registered,
    };
    diagnostics.push(1, kind);
    if let Some((rival, count)) = &basin.rival {
        let apart = basin.a_from_b.inverse() * rival;
        let kind = Kind::MapAmbiguous {
            lidar: b.into(),
            reference: a.into(),
            agree: basin.agree,
            rival: *count,
            searched: basin.searched,
            apart_deg: apart.rotation.angle().to_degrees(),
            apart_m: apart.translation.vector.norm(),
        };
        diagnostics.push(1, kind);
    }
}

/// The rig's state for the fusion: each non-reference lidar's `ref_from_k` and offset, and the
/// joint covariance of their 7-blocks (right perturbation, then the offset).
#[derive(Clone)]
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
    pub(crate) fn fuse(&mut self, k: usize, refined: &Refined, held: &[Vec6]) -> Option<Fused> {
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
        let measured = (measured + measured.transpose()) * 0.5;
        // The motion's and the map's estimates of lidar k, compared before they are fused.
        let motion = Mat7::from_fn(|r, c| self.covariance[(o + r, o + c)]);
        let disagreement = mahalanobis_kept(&delta, &(motion + measured), &keep)?;
        let dof = disagreement.1;
        // Birge's ratio (the Particle Data Group's scale factor S^2 = chi^2 / dof): when the
        // two disagree by more than they expect on average, the motion's covariance is
        // scaled until they do not. Scaling only beyond the 99% quantile left a motion that
        // was overconfident by 2-3x (its own NEES 14-19 on the tunnel profiles) in charge
        // whenever its bias happened to fall inside the wide 99% region: measured on the
        // simulated handheld rig, the final yaw 12-19 mdeg off with the map's 7.
        let scale = if dof > 0 && disagreement.0 > dof as f64 {
            disagreement.0 / dof as f64
        } else {
            1.0
        };
        if scale > 1.0 {
            // Lidar k's rows and columns of the motion's covariance scaled by sqrt(scale):
            // its own block by `scale`, its correlations with the others' kept.
            let f = scale.sqrt();
            for r in 0..dim {
                for c in 0..7 {
                    self.covariance[(r, o + c)] *= f;
                }
            }
            for r in 0..7 {
                for c in 0..dim {
                    self.covariance[(o + r, c)] *= f;
                }
            }
        }
        let c_inv = keep * measured.try_inverse()? * keep;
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
        Some(Fused {
            correction: Vec6::from_fn(|r, _| x[o + r]),
            disagreement: disagreement.0,
            dof,
            motion_scale: scale,
        })
    }
}

impl RigState {
    /// Lidar `k`'s state replaced by the map's measurement `refined` (its pose, offset and 7x7
    /// covariance; its cross-covariances with the other lidars dropped): for a motion whose
    /// answer lies in another basin than the one the map's search found, which no
    /// linearisation about it can fuse.
    pub(crate) fn replace(&mut self, k: usize, refined: &Refined) -> Fused {
        let o = 7 * (k - 1);
        let before = se3::log(&(self.ref_from[k - 1].inverse() * refined.a_from_b));
        self.ref_from[k - 1] = refined.a_from_b;
        self.offsets_s[k - 1] = refined.offset_s;
        let dim = self.covariance.nrows();
        for r in 0..dim {
            for c in 0..7 {
                self.covariance[(r, o + c)] = 0.0;
                self.covariance[(o + c, r)] = 0.0;
            }
        }
        let m = (refined.covariance_with_time + refined.covariance_with_time.transpose()) * 0.5;
        for r in 0..7 {
            for c in 0..7 {
                self.covariance[(o + r, o + c)] = m[(r, c)];
            }
        }
        // No directions compared, the motion's covariance not used: 0 for both says so.
        Fused {
            correction: before,
            disagreement: 0.0,
            dof: 0,
            motion_scale: 0.0,
        }
    }
}

/// What [`RigState::fuse`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Fused {
    /// The correction applied to the lidar's extrinsic (right perturbation).
    pub(crate) correction: Vec6,
    /// The squared Mahalanobis distance between the motion's and the map's estimates (the
    /// directions both determine), under the sum of their covariances ...
    pub(crate) disagreement: f64,
    /// ... over this many directions (chi-square with as many degrees of freedom when both
    /// are honest).
    pub(crate) dof: usize,
    /// The factor the motion's covariance of this lidar was scaled by before fusing (1: the
    /// disagreement is at most its expectation, `dof`).
    pub(crate) motion_scale: f64,
}

/// Chi-square 99% quantiles for 1..7 degrees of freedom: a disagreement beyond it is warned
/// about. Whenever the motion's and the map's estimates of a lidar disagree beyond the
/// disagreement's expected value (the number of directions), the motion's covariance of that
/// lidar is scaled until the disagreement is that value, and then fused:
/// the map is a direct measurement of the extrinsic whose systematic errors its floors bound
/// (measured against the simulator's truth: at most 16 mdeg and 1.4 mm with the odometry's
/// trajectories, hall and tunnel), while the motion sees the extrinsic through two
/// odometries whose systematic errors no step covariance holds (the simulated hall's
/// occluded lidar: its tilt 0.10-0.18 deg off at a stated 0.04 deg). So an inconsistency is
/// charged to the motion, and the fused covariance is about the map's.
pub(crate) const CHI2_99: [f64; 7] = [6.635, 9.210, 11.345, 13.277, 15.086, 16.812, 18.475];

/// `delta^T (K S K)^+ delta` over the range of the projector `keep` (K), and that rank.
fn mahalanobis_kept(delta: &Vec7, s: &Mat7, keep: &Mat7) -> Option<(f64, usize)> {
    let d = keep * delta;
    let m = keep * ((s + s.transpose()) * 0.5) * keep;
    let eig = m.symmetric_eigen();
    let top = eig.eigenvalues.max();
    if !(top > 0.0) || !top.is_finite() {
        return None;
    }
    let mut sum = 0.0;
    let mut rank = 0;
    for i in 0..7 {
        let l = eig.eigenvalues[i];
        if l > 1e-12 * top {
            let v = eig.eigenvectors.column(i);
            sum += v.dot(&d).powi(2) / l;
            rank += 1;
        }
    }
    Some((sum, rank))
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
            clock_rounds: 1,
            search: None,
            measurements: Vec::new(),
        };
        let fused = state
            .fuse(1, &refined, &[Vec6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0)])
            .expect("well-posed");
        assert_eq!(fused.motion_scale, 1.0, "{fused:?}");
        let step = fused.correction;
        assert!(step[2].abs() < 1e-9, "the held z is left to the motion");
        assert!((step[0] - 0.001).abs() < 1e-6, "x halfway");
        assert!((state.offsets_s[0] - 0.037 - 0.0005).abs() < 1e-6);
        assert!((state.covariance[(2, 2)] - 1e2).abs() < 1e-6);
        assert!((state.covariance[(0, 0)] - 0.5e-6).abs() < 1e-9);
    }

    /// A map found in another basin replaces lidar 2's state (pose, offset, covariance) and
    /// drops its correlations with lidar 1, whose state stays.
    #[test]
    fn a_map_from_another_basin_replaces_the_motion() {
        let one = se3::exp(&Vec6::new(-0.5, 0.32, 0.0, 0.0, 0.0, 1.0));
        let two = se3::exp(&Vec6::new(0.3, 0.0, -0.45, 0.0, 0.15, 0.0));
        let mut p = DMatrix::<f64>::from_element(14, 14, 1e-7);
        for r in 0..14 {
            p[(r, r)] = 1.0;
        }
        let mut state = RigState {
            ref_from: vec![one, two],
            offsets_s: vec![0.0, 2.2],
            covariance: p,
        };
        let found = two * se3::exp(&Vec6::new(0.0, 0.0, 0.0, 3.0, 0.0, 0.0));
        let refined = Refined {
            a_from_b: found,
            covariance: Mat6::identity() * 4e-6,
            offset_s: 0.02,
            covariance_with_time: Mat7::identity() * 4e-6,
            keyframes: 30,
            used: 20,
            no_match: 10,
            uncovered: 0,
            outliers: 0,
            unreadable: (0, None),
            clock_rounds: 1,
            search: None,
            measurements: Vec::new(),
        };
        let fused = state.replace(2, &refined);
        assert_eq!((fused.dof, fused.motion_scale), (0, 0.0));
        assert_eq!(state.ref_from, vec![one, found]);
        assert_eq!(state.offsets_s, vec![0.0, 0.02]);
        for r in 0..14 {
            for c in 7..14 {
                let want = if r >= 7 && r == c { 4e-6 } else { 0.0 };
                assert_eq!(state.covariance[(r, c)], want, "{r} {c}");
            }
        }
        assert_eq!(state.covariance[(0, 0)], 1.0);
    }

    /// A map 10 mm from the motion in x, both stating 1 mm: the disagreement (50 over 7
    /// directions) is beyond the 99% quantile, so the motion's covariance is scaled by 50/7
    /// and the fused x lands 7.14/8.14 of the way to the map, with about the map's variance.
    #[test]
    fn an_inconsistent_motion_yields_to_the_map() {
        let start = se3::exp(&Vec6::new(-0.5, 0.32, 0.0, 0.0, 0.0, 1.0));
        let p = DMatrix::<f64>::identity(7, 7) * 1e-6;
        let mut state = RigState {
            ref_from: vec![start],
            offsets_s: vec![0.037],
            covariance: p,
        };
        let refined = Refined {
            a_from_b: start * se3::exp(&Vec6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0)),
            covariance: Mat6::identity() * 1e-6,
            offset_s: 0.037,
            covariance_with_time: Mat7::identity() * 1e-6,
            keyframes: 60,
            used: 60,
            no_match: 0,
            uncovered: 0,
            outliers: 0,
            unreadable: (0, None),
            clock_rounds: 1,
            search: None,
            measurements: Vec::new(),
        };
        let fused = state.fuse(1, &refined, &[]).expect("well-posed");
        assert_eq!(fused.dof, 7);
        assert!((fused.disagreement - 50.0).abs() < 1e-6, "{fused:?}");
        let scale = 50.0 / 7.0;
        assert!((fused.motion_scale - scale).abs() < 1e-9);
        let expected = 0.01 * scale / (scale + 1.0);
        assert!((fused.correction[0] - expected).abs() < 1e-9, "{fused:?}");
        let variance = 1e-6 * scale / (scale + 1.0);
        assert!((state.covariance[(0, 0)] - variance).abs() < 1e-15);
        // Within the expectation (3 mm: 4.5 over 7), nothing is scaled.
        let mut state = RigState {
            ref_from: vec![start],
            offsets_s: vec![0.037],
            covariance: DMatrix::<f64>::identity(7, 7) * 1e-6,
        };
        let agreeing = Refined {
            a_from_b: start * se3::exp(&Vec6::new(0.003, 0.0, 0.0, 0.0, 0.0, 0.0)),
            ..refined.clone()
        };
        let fused = state.fuse(1, &agreeing, &[]).expect("well-posed");
        assert_eq!(fused.motion_scale, 1.0);
        assert!((fused.correction[0] - 0.0015).abs() < 1e-9);
        // Above it but inside the 99% quantile (5 mm: 12.5 over 7), scaled by 12.5 / 7.
        let mut state = RigState {
            ref_from: vec![start],
            offsets_s: vec![0.037],
            covariance: DMatrix::<f64>::identity(7, 7) * 1e-6,
        };
        let mild = Refined {
            a_from_b: start * se3::exp(&Vec6::new(0.005, 0.0, 0.0, 0.0, 0.0, 0.0)),
            ..refined
        };
        let fused = state.fuse(1, &mild, &[]).expect("well-posed");
        let scale = 12.5 / 7.0;
        assert!((fused.motion_scale - scale).abs() < 1e-9, "{fused:?}");
        assert!((fused.correction[0] - 0.005 * scale / (scale + 1.0)).abs() < 1e-9);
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
            clock_rounds: 1,
            search: None,
            measurements: Vec::new(),
        };
        state.fuse(1, &refined, &[]).expect("well-posed");
        let expected = 0.037 + 0.0015 * 1e-6 / (1e-6 + 1e-8);
        assert!((state.offsets_s[0] - expected).abs() < 1e-9);
        p[(6, 6)] = 1.0 / (1e6 + 1e8);
        assert!((state.covariance[(6, 6)] - p[(6, 6)]).abs() < 1e-15);
    }
}
