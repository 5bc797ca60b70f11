//! Robust kernels: one type for every least-squares problem of the workspace (registration,
//! the odometry's scan-to-map match, hand-eye), so that the optimiser, the covariance and the
//! outlier test of a problem all use the same function.
//!
//! A kernel acts on the squared (Mahalanobis or Euclidean) residual `s`: its cost `rho(s)`
//! replaces `s` in the sum, and its weight `rho'(s)` scales each residual's contribution to
//! the normal equations (iteratively re-weighted least squares).

use serde::{Deserialize, Serialize};

/// A robust kernel on the squared residual `s`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kernel {
    /// Least squares: `rho(s) = s`.
    None,
    /// Huber with threshold `k` on the residual norm: quadratic up to `sqrt(s) = k`, linear
    /// beyond.
    Huber(f64),
    /// Geman-McClure with scale `sigma` on the squared residual (KISS-ICP's choice, sec.
    /// III-D): `rho(s) = sigma s / (sigma + s)`.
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

    /// Cost `rho(s)` at squared residual `s` (equal to `s` near zero for every kernel).
    #[inline]
    pub fn cost(self, s: f64) -> f64 {
        match self {
            Kernel::None => s,
            Kernel::Huber(k) => {
                if s <= k * k {
                    s
                } else {
                    2.0 * k * s.sqrt() - k * k
                }
            }
            Kernel::GemanMcClure(sigma) => sigma * s / (sigma + s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The weight is the derivative of the cost, for every kernel.
    #[test]
    fn weight_is_the_derivative_of_the_cost() {
        for k in [Kernel::None, Kernel::Huber(2.0), Kernel::GemanMcClure(0.3)] {
            for s in [0.01, 0.5, 3.9, 4.1, 20.0] {
                let h = 1e-6 * s;
                let numeric = (k.cost(s + h) - k.cost(s - h)) / (2.0 * h);
                assert!(
                    (numeric - k.weight(s)).abs() < 1e-6,
                    "{k:?} at {s}: {numeric} against {}",
                    k.weight(s)
                );
            }
        }
    }
}
