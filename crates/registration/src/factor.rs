//! Residual factors: one correspondence (source point `p`, target point `q`) linearised at
//! `T = target_from_source`. The residual is `e = T p - q` (3-vector); its Jacobian for the
//! right perturbation `T Exp([rho; phi])` is `J = [R, -R [p]x]`; the weight `W` is the
//! identity (point-to-point, Besl & McKay 1992, the seed's ICP), `n n^T` (point-to-plane,
//! Chen & Medioni 1992) or `(C_q + R C_p R^T)^-1` (GICP, Segal et al. 2009, eq. 2).

use lidarcal_core::{so3, Mat3, Vec3};
use nalgebra::SMatrix;

/// The residual kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Factor {
    /// `|T p - q|^2`.
    PointToPoint,
    /// `(n_q . (T p - q))^2`.
    PointToPlane,
    /// `e^T (C_q + R C_p R^T)^-1 e`.
    Gicp,
}

/// One linearised correspondence.
pub struct Linear {
    /// Residual `T p - q` [m].
    pub e: Vec3,
    /// `de / d[rho; phi]`.
    pub j: SMatrix<f64, 3, 6>,
    /// Weight matrix.
    pub w: Mat3,
}

/// The data of one correspondence.
pub struct Correspondence<'a> {
    /// Source point (source frame).
    pub p: &'a Vec3,
    /// Source covariance (GICP).
    pub c_p: &'a Mat3,
    /// Target point.
    pub q: &'a Vec3,
    /// Target covariance (GICP).
    pub c_q: &'a Mat3,
    /// Target normal (point-to-plane).
    pub n_q: &'a Vec3,
}

impl Factor {
    /// Linearise one correspondence at `(r, t)`; `tp` is `T p`, already computed by the caller.
    #[inline]
    pub fn linearize(self, c: &Correspondence, r: &Mat3, tp: &Vec3) -> Linear {
        let e = tp - c.q;
        let mut j = SMatrix::<f64, 3, 6>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
        j.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-r * so3::hat(c.p)));
        let w = match self {
            Factor::PointToPoint => Mat3::identity(),
            Factor::PointToPlane => c.n_q * c.n_q.transpose(),
            Factor::Gicp => {
                let m = c.c_q + r * c.c_p * r.transpose();
                m.try_inverse().unwrap_or_else(Mat3::identity)
            }
        };
        Linear { e, j, w }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::{se3, Vec6};

    #[test]
    fn jacobian_matches_central_differences() {
        let t = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.2, 0.5, -0.3));
        let p = Vec3::new(1.0, 2.0, -0.5);
        let q = Vec3::new(0.5, 0.5, 0.5);
        let eye = Mat3::identity();
        let z = Vec3::z();
        let c = Correspondence {
            p: &p,
            c_p: &eye,
            q: &q,
            c_q: &eye,
            n_q: &z,
        };
        let r = t.rotation.to_rotation_matrix().into_inner();
        let lin = Factor::PointToPoint.linearize(&c, &r, &(t * nalgebra::Point3::from(p)).coords);
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Vec6::zeros();
            d[k] = h;
            let f = |d: Vec6| (t * se3::exp(&d) * nalgebra::Point3::from(p)).coords - q;
            let num = (f(d) - f(-d)) / (2.0 * h);
            assert!((num - lin.j.column(k)).norm() < 1e-8, "column {k}");
        }
    }
}
