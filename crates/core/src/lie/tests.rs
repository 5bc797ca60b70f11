//! Law tests for SO(3) and SE(3) and central-difference checks of every analytic Jacobian,
//! near the identity, at moderate angles and near a half turn.

use super::{se3, so3, Mat3, Mat6, Pose, Vec3, Vec6};
use proptest::prelude::*;
use std::f64::consts::PI;

fn vec3() -> impl Strategy<Value = Vec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// Rotation vectors with angles spanning tiny, moderate and near-pi.
fn rotvec() -> impl Strategy<Value = Vec3> {
    let angle = prop_oneof![
        0.0..1e-7f64,
        1e-7..1e-3f64,
        1e-3..3.0f64,
        (PI - 1e-3)..(PI - 1e-7)
    ];
    (vec3(), angle).prop_map(|(v, a)| {
        let n = v.norm();
        if n < 1e-3 {
            Vec3::new(a, 0.0, 0.0)
        } else {
            v / n * a
        }
    })
}

fn tangent() -> impl Strategy<Value = Vec6> {
    (vec3(), rotvec()).prop_map(|(r, p)| se3::join(&(r * 3.0), &p))
}

fn rot_dist(a: &nalgebra::UnitQuaternion<f64>, b: &nalgebra::UnitQuaternion<f64>) -> f64 {
    so3::log(&(a.inverse() * b)).norm()
}

fn pose_dist(a: &Pose, b: &Pose) -> f64 {
    rot_dist(&a.rotation, &b.rotation) + (a.translation.vector - b.translation.vector).norm()
}

#[test]
fn convention_is_pinned() {
    // Translation first, rotation second: exp([0,0,0, 1,0,0]) is 1 rad about x, no translation.
    let r = se3::exp(&Vec6::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0));
    assert!(r.translation.vector.norm() < 1e-15);
    let expected = nalgebra::UnitQuaternion::from_axis_angle(&Vec3::x_axis(), 1.0);
    assert!(rot_dist(&r.rotation, &expected) < 1e-15);
    let t = se3::exp(&Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    assert_eq!(t.translation.vector, Vec3::new(1.0, 0.0, 0.0));
    assert!(t.rotation.angle() < 1e-15);
    // Right perturbation in the local frame: T * Exp(rho) moves along T's own x axis.
    let t_rot = se3::exp(&Vec6::new(0.0, 0.0, 0.0, 0.0, 0.0, PI / 2.0));
    let moved = t_rot * se3::exp(&Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    assert!((moved.translation.vector - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
}

#[test]
fn log_is_accurate_at_half_turn() {
    let phi = Vec3::new(0.0, 0.0, PI);
    assert!((so3::log(&so3::exp(&phi)).norm() - PI).abs() < 1e-12);
    let near = Vec3::new(0.3, -0.2, 0.9).normalize() * (PI - 1e-9);
    assert!((so3::log(&so3::exp(&near)) - near).norm() < 1e-8);
}

proptest! {
    #[test]
    fn so3_exp_log_round_trip(phi in rotvec()) {
        let back = so3::log(&so3::exp(&phi));
        prop_assert!((back - phi).norm() < 1e-9 || (phi.norm() > PI - 1e-6));
        prop_assert!(rot_dist(&so3::exp(&back), &so3::exp(&phi)) < 1e-9);
    }

    #[test]
    fn so3_hat_vee(v in vec3(), w in vec3()) {
        prop_assert!((so3::vee(&so3::hat(&v)) - v).norm() < 1e-15);
        prop_assert!((so3::hat(&v) * w - v.cross(&w)).norm() < 1e-15);
    }

    #[test]
    fn se3_exp_log_round_trip(xi in tangent()) {
        let t = se3::exp(&xi);
        prop_assert!(pose_dist(&se3::exp(&se3::log(&t)), &t) < 1e-8);
        if xi.fixed_rows::<3>(3).norm() < PI - 1e-3 {
            prop_assert!((se3::log(&t) - xi).norm() < 1e-8);
        }
    }

    #[test]
    fn se3_hat_vee(xi in tangent()) {
        prop_assert!((se3::vee(&se3::hat(&xi)) - xi).norm() < 1e-15);
    }

    #[test]
    fn se3_associativity_and_inverse(a in tangent(), b in tangent(), c in tangent()) {
        let (ta, tb, tc) = (se3::exp(&a), se3::exp(&b), se3::exp(&c));
        prop_assert!(pose_dist(&((ta * tb) * tc), &(ta * (tb * tc))) < 1e-9);
        prop_assert!(pose_dist(&(ta * ta.inverse()), &Pose::identity()) < 1e-12);
    }

    #[test]
    fn adjoint_matches_conjugation(a in tangent(), xi in tangent()) {
        let t = se3::exp(&a);
        let small = xi * 0.1;
        let lhs = t * se3::exp(&small) * t.inverse();
        let rhs = se3::exp(&(se3::adjoint(&t) * small));
        prop_assert!(pose_dist(&lhs, &rhs) < 1e-9);
    }

    #[test]
    fn interpolation_endpoints_and_midpoint(a in tangent(), b in tangent()) {
        let (ta, tb) = (se3::exp(&(a * 0.5)), se3::exp(&(b * 0.5)));
        prop_assert!(pose_dist(&se3::interpolate(&ta, &tb, 0.0), &ta) < 1e-9);
        prop_assert!(pose_dist(&se3::interpolate(&ta, &tb, 1.0), &tb) < 1e-8);
        let mid = se3::interpolate(&ta, &tb, 0.5);
        let avg = se3::average(&[ta, tb]).unwrap();
        prop_assert!(pose_dist(&mid, &avg) < 1e-7);
    }
}

/// Central-difference derivative of `f` at 0, column by column.
fn numeric3(f: impl Fn(&Vec3) -> Vec3) -> Mat3 {
    let h = 1e-6;
    let mut m = Mat3::zeros();
    for k in 0..3 {
        let mut d = Vec3::zeros();
        d[k] = h;
        m.set_column(k, &((f(&d) - f(&-d)) / (2.0 * h)));
    }
    m
}

fn numeric6(f: impl Fn(&Vec6) -> Vec6) -> Mat6 {
    let h = 1e-6;
    let mut m = Mat6::zeros();
    for k in 0..6 {
        let mut d = Vec6::zeros();
        d[k] = h;
        m.set_column(k, &((f(&d) - f(&-d)) / (2.0 * h)));
    }
    m
}

fn jacobian_cases() -> Vec<Vec3> {
    let axis = Vec3::new(0.4, -0.7, 0.3).normalize();
    [0.0, 1e-7, 1e-3, 0.5, 2.0, PI - 1e-2, PI - 1e-4]
        .iter()
        .map(|a| axis * *a)
        .collect()
}

#[test]
fn so3_jacobians_match_central_differences() {
    for phi in jacobian_cases() {
        // Exp(phi + d) = Exp(J_l d) Exp(phi)  =>  J_l = d/dd Log(Exp(phi + d) Exp(phi)^-1)
        let r = so3::exp(&phi);
        let num_l = numeric3(|d| so3::log(&(so3::exp(&(phi + d)) * r.inverse())));
        assert!(
            (num_l - so3::left_jacobian(&phi)).norm() < 1e-6,
            "J_l at {phi}"
        );
        let num_r = numeric3(|d| so3::log(&(r.inverse() * so3::exp(&(phi + d)))));
        assert!(
            (num_r - so3::right_jacobian(&phi)).norm() < 1e-6,
            "J_r at {phi}"
        );
        let il = so3::left_jacobian_inverse(&phi) * so3::left_jacobian(&phi);
        assert!((il - Mat3::identity()).norm() < 1e-9, "J_l^-1 at {phi}");
        let ir = so3::right_jacobian_inverse(&phi) * so3::right_jacobian(&phi);
        assert!((ir - Mat3::identity()).norm() < 1e-9, "J_r^-1 at {phi}");
        // Log's derivative: Log(Exp(d) R) = phi + J_l^-1(phi) d
        let num_log = numeric3(|d| so3::log(&(so3::exp(d) * r)));
        assert!(
            (num_log - so3::left_jacobian_inverse(&phi)).norm() < 1e-5,
            "dLog at {phi}"
        );
    }
}

#[test]
fn se3_jacobians_match_central_differences() {
    let rho = Vec3::new(0.8, -1.5, 2.2);
    for phi in jacobian_cases() {
        let xi = se3::join(&rho, &phi);
        let t = se3::exp(&xi);
        let num_l = numeric6(|d| se3::log(&(se3::exp(&(xi + d)) * t.inverse())));
        assert!(
            (num_l - se3::left_jacobian(&xi)).norm() < 1e-5,
            "J_l at {xi}"
        );
        let num_r = numeric6(|d| se3::log(&(t.inverse() * se3::exp(&(xi + d)))));
        assert!(
            (num_r - se3::right_jacobian(&xi)).norm() < 1e-5,
            "J_r at {xi}"
        );
        let il = se3::left_jacobian_inverse(&xi) * se3::left_jacobian(&xi);
        assert!((il - Mat6::identity()).norm() < 1e-8, "J_l^-1 at {xi}");
        let ir = se3::right_jacobian_inverse(&xi) * se3::right_jacobian(&xi);
        assert!((ir - Mat6::identity()).norm() < 1e-8, "J_r^-1 at {xi}");
    }
}

#[test]
fn averages() {
    let q = [0.1, -0.2, 0.15].map(|a| so3::exp(&Vec3::new(a, 0.0, 0.0)));
    let mean = so3::average(&q, None).unwrap();
    assert!((so3::log(&mean) - Vec3::new(0.05 / 3.0 * 1.0, 0.0, 0.0)).norm() < 1e-12);
    assert!(so3::average(&[], None).is_none());
    assert!(se3::average(&[]).is_none());
}

#[test]
fn log_matrix_matches_quaternion_log_everywhere() {
    let axis = Vec3::new(0.3, -0.8, 0.52).normalize();
    for angle in [
        0.0,
        1e-9,
        1e-5,
        1e-4,
        2e-4,
        0.01,
        1.0,
        2.9,
        3.0,
        3.1,
        std::f64::consts::PI - 1e-6,
    ] {
        let q = so3::exp(&(axis * angle));
        let m = q.to_rotation_matrix().into_inner();
        assert!(
            (so3::log_matrix(&m) - so3::log(&q)).norm() < 1e-12,
            "{angle}"
        );
    }
}

#[test]
fn procrustes_recovers_a_rotation_from_rotated_vectors() {
    let r = so3::exp(&Vec3::new(0.4, -1.1, 2.0))
        .to_rotation_matrix()
        .into_inner();
    let betas = [
        Vec3::x(),
        Vec3::new(0.2, 1.0, -0.3),
        Vec3::new(-0.5, 0.1, 0.9),
    ];
    let h: Mat3 = betas.iter().map(|b| (r * b) * b.transpose()).sum();
    assert!((so3::procrustes(&h).unwrap() - r).norm() < 1e-12);
}

#[test]
fn align_recovers_a_rigid_motion_from_corresponding_points() {
    let t = se3::exp(&Vec6::new(0.3, -1.2, 0.5, 0.4, -0.2, 1.9));
    let p: Vec<Vec3> = (0..20)
        .map(|i| Vec3::new((i as f64).sin(), (0.7 * i as f64).cos(), 0.1 * i as f64))
        .collect();
    let q: Vec<Vec3> = p
        .iter()
        .map(|a| (t * nalgebra::Point3::from(*a)).coords)
        .collect();
    let fit = se3::align(&p, &q).unwrap();
    assert!(se3::log(&(t.inverse() * fit)).norm() < 1e-10);
    assert!(se3::align(&p[..2], &q[..2]).is_none());
}
