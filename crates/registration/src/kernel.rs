//! Robust kernels on the squared (Mahalanobis) residual `s`, as IRLS weights.

/// A robust kernel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kernel {
    /// Least squares.
    None,
    /// Huber with threshold `k` on the residual norm.
    Huber(f64),
    /// Geman-McClure with scale `sigma` (KISS-ICP's choice, sec. III-D).
    GemanMcClure(f64),
}

impl Kernel {
    /// IRLS weight `rho'(s)` at squared residual `s`.
    #[inline]
    pub fn weight(self, s: f64) -> f64 {
        match self {
            Kernel::None => 1.0,
            Kernel::Huber(k) => {
                if s <= k * k {
                    1.0
                } else {
                    k / s.sqrt()
                }
            }
            Kernel::GemanMcClure(sigma) => {
                let d = sigma + s;
                sigma * sigma / (d * d)
            }
        }
    }
}
