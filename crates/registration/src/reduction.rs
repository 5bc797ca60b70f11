//! Reduction of per-correspondence contributions into the normal equations, serial or
//! parallel (rayon fold + reduce). The two are tested against each other.

use lidarcal_core::{Mat6, Vec6};
use rayon::prelude::*;

/// Sums over correspondences.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Normal {
    /// `sum w J^T W J`.
    pub h: Mat6,
    /// `sum w J^T W e`.
    pub g: Vec6,
    /// `sum e^T W e` (unweighted by the kernel).
    pub chi2: f64,
    /// Sum of squared Euclidean residuals [m^2].
    pub sq: f64,
    /// Correspondences used.
    pub count: usize,
}

impl std::ops::Add for Normal {
    type Output = Normal;
    fn add(self, o: Normal) -> Normal {
        Normal {
            h: self.h + o.h,
            g: self.g + o.g,
            chi2: self.chi2 + o.chi2,
            sq: self.sq + o.sq,
            count: self.count + o.count,
        }
    }
}

/// One correspondence's contribution, or `None` when it has none.
pub type Contribution = Option<Normal>;

/// Serial reduction over `0..n`.
pub fn reduce_serial(n: usize, f: impl Fn(usize) -> Contribution) -> Normal {
    (0..n).filter_map(f).fold(Normal::default(), |a, b| a + b)
}

/// Parallel reduction over `0..n` on the current rayon pool.
pub fn reduce_parallel(n: usize, f: impl Fn(usize) -> Contribution + Sync) -> Normal {
    (0..n)
        .into_par_iter()
        .with_min_len(256)
        .fold(Normal::default, |acc, i| match f(i) {
            Some(c) => acc + c,
            None => acc,
        })
        .reduce(Normal::default, |a, b| a + b)
}
