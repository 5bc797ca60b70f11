//! SE(3): exponential, logarithm, hat/vee, adjoint, Jacobians, interpolation, averaging.
//!
//! Tangent `xi = [rho; phi]` (translation first), right perturbation `T * Exp(xi)`; see
//! [`super`] for the convention and Barfoot, *State Estimation for Robotics* (2017), sec. 7.1,
//! for the formulas (his `Q` matrix, eq. 7.86, gives the coupling block of the Jacobian).

use super::{so3, Mat3, Mat6, Pose, Vec3, Vec6};
use nalgebra::{Matrix4, Translation3, UnitQuaternion};

fn split(xi: &Vec6) -> (Vec3, Vec3) {
    (xi.fixed_rows::<3>(0).into(), xi.fixed_rows::<3>(3).into())
}

/// Stack `[rho; phi]`.
pub fn join(rho: &Vec3, phi: &Vec3) -> Vec6 {
    Vec6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// The 4x4 matrix `[[phi]x, rho; 0, 0]` of the Lie algebra.
pub fn hat(xi: &Vec6) -> Matrix4<f64> {
    let (rho, phi) = split(xi);
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&so3::hat(&phi));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
    m
}

/// Inverse of [`hat`].
pub fn vee(m: &Matrix4<f64>) -> Vec6 {
    let phi = so3::vee(&m.fixed_view::<3, 3>(0, 0).into_owned());
    join(&m.fixed_view::<3, 1>(0, 3).into_owned(), &phi)
}

/// `Exp([rho; phi]) = (Exp(phi), J_l(phi) rho)`.
pub fn exp(xi: &Vec6) -> Pose {
    let (rho, phi) = split(xi);
    let t = so3::left_jacobian(&phi) * rho;
    Pose::from_parts(Translation3::from(t), so3::exp(&phi))
}

/// `Log(T)`, inverse of [`exp`] for rotation angles below pi.
pub fn log(pose: &Pose) -> Vec6 {
    let phi = so3::log(&pose.rotation);
    let rho = so3::left_jacobian_inverse(&phi) * pose.translation.vector;
    join(&rho, &phi)
}

/// `Ad_T = [[R, [t]x R], [0, R]]`: `T Exp(xi) T^-1 = Exp(Ad_T xi)`.
pub fn adjoint(pose: &Pose) -> Mat6 {
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    let mut ad = Mat6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(so3::hat(&t) * r));
    ad
}

/// Barfoot's `Q(rho, phi)` (eq. 7.86), the top-right block of the left Jacobian.
fn q_block(rho: &Vec3, phi: &Vec3) -> Mat3 {
    let theta = phi.norm();
    let (p, r) = (so3::hat(phi), so3::hat(rho));
    let (c1, c2, c3) = if theta < 1e-4 {
        let t2 = theta * theta;
        (
            1.0 / 6.0 - t2 / 120.0,
            1.0 / 24.0 - t2 / 720.0,
            1.0 / 120.0 - t2 / 2520.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        let t2 = theta * theta;
        (
            (theta - s) / (t2 * theta),
            (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2),
            (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t2 * t2 * theta),
        )
    };
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    r * 0.5 + (pr + rp + prp) * c1 + (p * pr + rp * p - prp * 3.0) * c2 + (prp * p + p * prp) * c3
}

/// Left Jacobian of SE(3): `Exp(xi + d) ~= Exp(J_l(xi) d) Exp(xi)`.
pub fn left_jacobian(xi: &Vec6) -> Mat6 {
    let (rho, phi) = split(xi);
    let j = so3::left_jacobian(&phi);
    let mut out = Mat6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&j);
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
    out.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&q_block(&rho, &phi));
    out
}

/// Right Jacobian of SE(3): `Exp(xi + d) ~= Exp(xi) Exp(J_r(xi) d)`, `J_r(xi) = J_l(-xi)`.
pub fn right_jacobian(xi: &Vec6) -> Mat6 {
    left_jacobian(&-xi)
}

/// Inverse of [`left_jacobian`] in closed form.
pub fn left_jacobian_inverse(xi: &Vec6) -> Mat6 {
    let (rho, phi) = split(xi);
    let ji = so3::left_jacobian_inverse(&phi);
    let mut out = Mat6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&ji);
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&ji);
    out.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-ji * q_block(&rho, &phi) * ji));
    out
}

/// Inverse of [`right_jacobian`].
pub fn right_jacobian_inverse(xi: &Vec6) -> Mat6 {
    left_jacobian_inverse(&-xi)
}

/// Geodesic interpolation `a Exp(s Log(a^-1 b))`, `s` in `[0, 1]`.
pub fn interpolate(a: &Pose, b: &Pose, s: f64) -> Pose {
    a * exp(&(log(&(a.inverse() * b)) * s))
}

/// The rigid `T` minimising `sum_i |q_i - T p_i|^2` over corresponding points (Kabsch, by
/// [`super::so3::procrustes`]); `None` for fewer than three points or a failed SVD.
pub fn align(p: &[Vec3], q: &[Vec3]) -> Option<Pose> {
    if p.len() < 3 || p.len() != q.len() {
        return None;
    }
    let n = p.len() as f64;
    let (mp, mq) = (p.iter().sum::<Vec3>() / n, q.iter().sum::<Vec3>() / n);
    let h: Mat3 = q
        .iter()
        .zip(p)
        .map(|(b, a)| (b - mq) * (a - mp).transpose())
        .sum();
    let r = super::so3::procrustes(&h)?;
    let rotation =
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r));
    Some(Pose::from_parts(Translation3::from(mq - r * mp), rotation))
}

/// Iterative (Karcher) mean on SE(3) with right perturbations; `None` for an empty set.
pub fn average(poses: &[Pose]) -> Option<Pose> {
    let mut mean = *poses.first()?;
    for _ in 0..30 {
        let step: Vec6 = poses
            .iter()
            .map(|p| log(&(mean.inverse() * p)))
            .sum::<Vec6>()
            / poses.len() as f64;
        mean *= exp(&step);
        if step.norm() < 1e-13 {
            break;
        }
    }
    Some(mean)
}
