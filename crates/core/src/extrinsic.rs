//! Frames with names, and the rig-level extrinsic between two of them.
//!
//! A rig is a set of named sensor frames. An [`Extrinsic`] says where `child` sits in
//! `parent` (`parent_from_child`: `p_parent = R p_child + t`), how sure we are (a covariance
//! whose frame is stated), and how the child's clock relates to the parent's. Stages return
//! it; the `result.json` schema ([`crate::CalibrationResult`]) is built from it.

use crate::{Mat6, Pose, Vec6};

/// The names of a parent and a child frame.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct FramePair {
    /// The frame the child's pose is given in (a calibration's reference lidar).
    pub parent: String,
    /// The frame whose pose is estimated.
    pub child: String,
}

impl FramePair {
    /// `child` in `parent`.
    pub fn new(parent: impl Into<String>, child: impl Into<String>) -> Self {
        Self {
            parent: parent.into(),
            child: child.into(),
        }
    }
}

impl Default for FramePair {
    /// `lidar_b` in `lidar_a`: the names a two-lidar run has when nobody named its frames.
    fn default() -> Self {
        Self::new("lidar_a", "lidar_b")
    }
}

/// Where `child` sits in `parent`, how sure we are, and how their clocks relate.
#[derive(Clone, Debug, PartialEq)]
pub struct Extrinsic {
    /// The two frames.
    pub frames: FramePair,
    /// `parent_from_child`.
    pub parent_from_child: Pose,
    /// Covariance of the right perturbation `parent_from_child * Exp(xi)`, `xi = [rho; phi]`
    /// (order x y z rx ry rz): both blocks are in the **child's** frame. See
    /// [`Extrinsic::covariance_in_parent`] for the same uncertainty in the parent's axes.
    pub covariance: Mat6,
    /// Clock offset `d`: a stamp `t` on the child's clock was taken at `t - d` on the
    /// parent's [s].
    pub time_offset_s: f64,
}

impl Extrinsic {
    /// The covariance with both blocks rotated into the parent's axes: of `(delta t, delta
    /// theta)` where the child's origin moves by `delta t` (parent axes) and its orientation
    /// by a rotation `delta theta` about parent axes applied on the child's side
    /// (`R Exp(phi) = Exp(R phi) R`). Its translation block is the uncertainty of
    /// `translation_m` itself.
    pub fn covariance_in_parent(&self) -> Mat6 {
        let r = self
            .parent_from_child
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let mut m = Mat6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        m * self.covariance * m.transpose()
    }

    /// Covariance of `(roll, pitch, yaw)` [rad^2] (`R = Rz(yaw) Ry(pitch) Rx(roll)`, as
    /// `result.json`'s `rotation_rpy_deg`), propagated from the rotation block through the
    /// Euler angles' Jacobian (central differences; near pitch = +-90 deg roll and yaw are
    /// not separable and their variances grow without bound, as they should).
    pub fn rpy_covariance(&self) -> crate::Mat3 {
        let q = self.parent_from_child.rotation;
        let rpy = |d: &crate::Vec3| {
            let (r, p, y) = (q * crate::so3::exp(d)).euler_angles();
            crate::Vec3::new(r, p, y)
        };
        let h = 1e-6;
        let base = rpy(&crate::Vec3::zeros());
        let wrap = |a: f64| {
            (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        };
        let mut j = crate::Mat3::zeros();
        for k in 0..3 {
            let mut d = crate::Vec3::zeros();
            d[k] = h;
            let (plus, minus) = (rpy(&d), rpy(&-d));
            for i in 0..3 {
                j[(i, k)] = (wrap(plus[i] - base[i]) - wrap(minus[i] - base[i])) / (2.0 * h);
            }
        }
        let c: crate::Mat3 = self.covariance.fixed_view::<3, 3>(3, 3).into();
        j * c * j.transpose()
    }

    /// A direction of the right perturbation (child's frame) in the parent's axes, as
    /// [`Extrinsic::covariance_in_parent`] maps it.
    pub fn direction_in_parent(&self, direction: &Vec6) -> Vec6 {
        let r = self.parent_from_child.rotation;
        let t = r * direction.fixed_rows::<3>(0).into_owned();
        let w = r * direction.fixed_rows::<3>(3).into_owned();
        Vec6::new(t.x, t.y, t.z, w.x, w.y, w.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3;

    #[test]
    fn the_parent_frame_covariance_is_that_of_the_translation_it_reports() {
        let pose = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.4, -0.3, 1.2));
        let cov = Mat6::from_diagonal(&Vec6::new(1e-4, 4e-4, 9e-4, 1e-6, 2e-6, 3e-6));
        let e = Extrinsic {
            frames: FramePair::default(),
            parent_from_child: pose,
            covariance: cov,
            time_offset_s: 0.0,
        };
        // Sample perturbations, and compare the spread of the translation in the parent
        // frame with the stated parent-frame block (first order, so small perturbations).
        let l = cov.cholesky().unwrap().l();
        let mut spread = crate::Mat3::zeros();
        let n = 2000;
        let mut state = 1u64;
        let mut gauss = || {
            // Box-Muller on a tiny LCG: deterministic, no dependency.
            let mut u = || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (u(), u());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        };
        for _ in 0..n {
            let z = Vec6::from_fn(|_, _| gauss());
            let p = pose * se3::exp(&(l * z));
            let d = p.translation.vector - pose.translation.vector;
            spread += d * d.transpose() / n as f64;
        }
        let stated = e.covariance_in_parent();
        for k in 0..3 {
            let ratio = spread[(k, k)] / stated[(k, k)];
            assert!((0.85..1.15).contains(&ratio), "axis {k}: {ratio}");
        }
        let dir = e.direction_in_parent(&Vec6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0));
        let z_in_parent = pose.rotation * crate::Vec3::z();
        assert!((dir.fixed_rows::<3>(0) - z_in_parent).norm() < 1e-12);
    }

    #[test]
    fn euler_angle_variances_follow_their_axes() {
        // Yaw 90 deg: roll is about the child's x, yaw about the parent's z (= the child's z).
        let pose = se3::exp(&Vec6::new(
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
        ));
        let cov = Mat6::from_diagonal(&Vec6::new(0.0, 0.0, 0.0, 1e-6, 4e-6, 9e-6));
        let e = Extrinsic {
            frames: FramePair::default(),
            parent_from_child: pose,
            covariance: cov,
            time_offset_s: 0.0,
        };
        let c = e.rpy_covariance();
        for (k, v) in [1e-6, 4e-6, 9e-6].iter().enumerate() {
            assert!(
                (c[(k, k)] - v).abs() < 1e-9 * v.max(1e-6),
                "{k}: {}",
                c[(k, k)]
            );
        }
    }
}
