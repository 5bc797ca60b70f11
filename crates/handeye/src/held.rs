//! Holding what the motion does not determine, without it pulling what it does.
//!
//! The observability analysis splits the perturbations of the extrinsic into the determined
//! directions `B` (6 x k) and the held ones `U` (6 x m, orthonormal, `B^T U = 0`). The two
//! are orthogonal in the plain sense, but not in the information `H` of the solve: moving the
//! estimate along `u` changes the cost's gradient along `B` by `B^T H u`, so holding `u` at a
//! default and solving `B` again shifts the determined directions by
//! `(B^T H B)^-1 B^T H u` times the held value's error, an error the covariance of `B` does not
//! state (reported on a held-out trap motion, pure rotation about a point with 3 s pairs: a
//! translation 0.36 m off at 5.7 stated sigma, one direction held).
//!
//! Held along `Ũ = U - B (B^T H B)^-1 B^T H U` instead (each held direction with its
//! regression on the determined ones taken out), the gradient along `B` does not change:
//! whatever the held value, the determined directions keep the estimate the data give them,
//! and their covariance given the held ones is their marginal covariance. The held value's
//! uncertainty then lives along `Ũ`, and the stated covariance carries it there
//! (`Ũ var Ũ^T`): where `Ũ` reaches into a determined axis, that axis's stated uncertainty says
//! so.

use crate::mle::{normal_equations, refine};
use crate::noise::weights;
use crate::observability::ObservabilityReport;
use crate::params::{HandEyeParams, Kernel};
use crate::residual::{PairData, XData};
use crate::robust::Refined;
use lidarcal_core::{se3, Mat6, Pose, Vec3, Vec6};
use nalgebra::DMatrix;

/// A direction whose rotation part is larger than this (per unit length) is a coupled one.
const COUPLED_ROTATION: f64 = 0.05;

/// Each held direction of `report` with its regression on the determined directions, in the
/// information `h`, taken out: the direction a held value moves the estimate along without
/// moving the determined directions' optimum.
pub fn decoupled(report: &ObservabilityReport, h: &Mat6) -> Vec<Vec6> {
    let held: Vec<Vec6> = report.unobservable.iter().map(|d| d.direction).collect();
    decoupled_from(&report.observable_basis, &held, h)
}

/// [`decoupled`] for the determined basis `b` (6 x k) and the held directions `held`.
fn decoupled_from(b: &DMatrix<f64>, held: &[Vec6], h: &Mat6) -> Vec<Vec6> {
    if b.ncols() == 0 || held.is_empty() {
        return held.to_vec();
    }
    let hd = DMatrix::from_column_slice(6, 6, h.as_slice());
    let Some(reduced) = (b.transpose() * &hd * b).cholesky() else {
        return held.to_vec();
    };
    held.iter()
        .map(|u| {
            let ud = DMatrix::from_column_slice(6, 1, u.as_slice());
            let c = reduced.solve(&(b.transpose() * &hd * &ud));
            let t = ud - b * c;
            Vec6::from_column_slice(t.as_slice())
        })
        .collect()
}

/// The information of the solve at `x` (the robust cost's Gauss-Newton matrix), in which the
/// held directions are decoupled.
pub fn solve_information(used: &[&PairData], refined: &Refined, kernel: Kernel) -> Mat6 {
    let w = weights(used, &XData::new(&refined.a_from_b), &refined.model);
    normal_equations(used, &w, &refined.a_from_b, kernel).0
}

/// Hold the unobservable directions at the prior's pose (or, without one, the translation along them
/// at zero) and re-solve the observable ones; returns the estimate, the start it reports as
/// its initial guess, and whether the solve converged. The estimate is moved to the held
/// values along the decoupled directions ([`decoupled`]) from the free estimate, so that the
/// held values do not pull the determined directions.
pub fn hold_unobservable(
    used: &[&PairData],
    refined: &Refined,
    initial: &Pose,
    report: &ObservabilityReport,
    prior: Option<&Pose>,
    params: &HandEyeParams,
) -> (Pose, Pose, bool) {
    if report.unobservable.is_empty() {
        return (refined.a_from_b, *initial, refined.converged);
    }
    let h = solve_information(used, refined, params.kernel);
    let moves = decoupled(report, &h);
    let reported_start = prior.map_or_else(
        || zero_unobservable_translation(initial, report, None),
        |p| *p,
    );
    let start = match prior {
        Some(p) => {
            // The prior's offset from the free estimate along each held direction, applied
            // along its decoupled direction.
            let offset = se3::log(&(refined.a_from_b.inverse() * p));
            let step: Vec6 = report
                .unobservable
                .iter()
                .zip(&moves)
                .map(|(d, m)| m * d.direction.dot(&offset))
                .sum();
            refined.a_from_b * se3::exp(&step)
        }
        None => zero_unobservable_translation(&refined.a_from_b, report, Some(&moves)),
    };
    let w = weights(used, &XData::new(&start), &refined.model);
    let out = refine(
        used,
        &w,
        &start,
        &report.observable_basis,
        params.kernel,
        &params.lm,
    );
    // Refining the rotation turns the held direction a little: without a prior, zero the
    // held component again, so that it is exactly the stated default.
    let held = match prior {
        Some(_) => out.a_from_b,
        None => zero_unobservable_translation(&out.a_from_b, report, Some(&moves)),
    };
    (held, reported_start, out.converged)
}

/// Without a prior, an unobservable translation is held at zero: `pose` has its component
/// along each unobservable translation direction (in frame a) removed, moving along `moves`
/// (the decoupled directions, one per unobservable direction; `None`: the directions
/// themselves), so that the held value is a stated default rather than noise.
pub fn zero_unobservable_translation(
    pose: &Pose,
    report: &ObservabilityReport,
    moves: Option<&[Vec6]>,
) -> Pose {
    // The translation directions: moving along one changes the translation along the others
    // (they need not be orthogonal), so the amounts are solved jointly. A coupled direction
    // (a rotation with its lever arm) is left where it is: zeroing a translation of metres
    // along it would turn the extrinsic by radians; so is a translation such a rotation
    // swings (`follows_rotation`).
    let dirs: Vec<(Vec6, Vec3)> = report
        .unobservable
        .iter()
        .enumerate()
        .filter(|(_, d)| !d.follows_rotation)
        .map(|(k, d)| (k, d.direction, d.direction.fixed_rows::<3>(0).into_owned()))
        .filter(|(_, u, ut)| ut.norm() > 0.5 && u.fixed_rows::<3>(3).norm() < COUPLED_ROTATION)
        .map(|(k, u, ut)| {
            // Along the decoupled direction unless that turns the extrinsic as it moves it
            // (then along the direction itself, as the default is stated).
            let along = moves
                .map(|m| m[k])
                .filter(|m| {
                    m.fixed_rows::<3>(3).norm() < COUPLED_ROTATION * m.fixed_rows::<3>(0).norm()
                })
                .unwrap_or(u);
            (along, ut)
        })
        .collect();
    let mut pose = *pose;
    if dirs.is_empty() {
        return pose;
    }
    for _ in 0..3 {
        // Translation along each direction's translation part (in frame a), and how a move
        // along each direction changes it (right perturbation: t += R m_t s).
        let r = pose.rotation;
        let normals: Vec<Vec3> = dirs.iter().map(|(_, ut)| (r * ut) / ut.norm()).collect();
        let b = DMatrix::from_fn(dirs.len(), 1, |k, _| {
            -normals[k].dot(&pose.translation.vector)
        });
        let j = DMatrix::from_fn(dirs.len(), dirs.len(), |k, m| {
            normals[k].dot(&(r * dirs[m].0.fixed_rows::<3>(0).into_owned()))
        });
        let Ok(s) = j.svd(true, true).solve(&b, 1e-9) else {
            break;
        };
        let step: Vec6 = dirs.iter().zip(s.iter()).map(|((m, _), s)| m * *s).sum();
        pose *= se3::exp(&step);
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the quadratic cost `d^T H d / 2` about the free estimate, moving to a held value
    /// along the decoupled direction leaves the determined directions at their optimum, where
    /// moving along the held direction itself pulls them by `(B^T H B)^-1 B^T H u`.
    #[test]
    fn a_held_value_does_not_pull_the_determined_directions() {
        // An information with the held direction (z translation) coupled to x and to the
        // rotation about y, as a weakly excited lever arm couples them.
        let mut h = Mat6::from_diagonal(&Vec6::new(4e4, 3e4, 50.0, 9e4, 8e4, 7e4));
        h[(2, 0)] = 900.0;
        h[(0, 2)] = 900.0;
        h[(2, 4)] = -1500.0;
        h[(4, 2)] = -1500.0;
        let b = DMatrix::from_fn(6, 5, |r, c| {
            let axis = if c < 2 { c } else { c + 1 };
            f64::from(u8::from(r == axis))
        });
        let u = Vec6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
        let m = decoupled_from(&b, &[u], &h)[0];
        let hd = DMatrix::from_column_slice(6, 6, h.as_slice());
        // The gradient along the determined directions after a move of 0.5 along each.
        let pull = |d: &Vec6| {
            let g = b.transpose() * &hd * DMatrix::from_column_slice(6, 1, (d * 0.5).as_slice());
            g.norm()
        };
        assert!(pull(&m) < 1e-9 * pull(&u), "{} vs {}", pull(&m), pull(&u));
        // The decoupled direction still moves the held coordinate one for one.
        assert!((m.dot(&u) - 1.0).abs() < 1e-12);
        // Uncoupled, it is the held direction itself.
        let plain = Mat6::from_diagonal(&Vec6::new(4e4, 3e4, 50.0, 9e4, 8e4, 7e4));
        assert!((decoupled_from(&b, &[u], &plain)[0] - u).norm() < 1e-12);
    }
}
