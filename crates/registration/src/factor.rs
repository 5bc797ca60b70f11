//! Residual factors: how a correspondence's residual `e = T p - q` is weighted, `W` the
//! identity (point-to-point, Besl & McKay 1992, the seed's ICP), `n n^T` (point-to-plane,
//! Chen & Medioni 1992) or `(C_q + R C_p R^T)^-1` (GICP, Segal et al. 2009, eq. 2). The
//! residual, its Jacobian and the reduction are written once, in [`crate::target`].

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
