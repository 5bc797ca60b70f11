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
    /// `sum k e^T W e`, `k` the kernel weight: the cost of the weighted least-squares model
    /// these normal equations are the Gauss-Newton form of, at the linearisation point
    /// ([`crate::target::model_cost`] evaluates the same model elsewhere).
    pub robust: f64,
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
            robust: self.robust + o.robust,
            sq: self.sq + o.sq,
            count: self.count + o.count,
        }
    }
}

impl std::ops::AddAssign for Normal {
    fn add_assign(&mut self, o: Normal) {
        self.h += o.h;
        self.g += o.g;
        self.chi2 += o.chi2;
        self.robust += o.robust;
        self.sq += o.sq;
        self.count += o.count;
    }
}

/// Serial reduction over `0..n`: `f(i, acc)` adds correspondence `i` into `acc` (or not).
pub fn reduce_serial(n: usize, f: impl Fn(usize, &mut Normal)) -> Normal {
    let mut acc = Normal::default();
    for i in 0..n {
        f(i, &mut acc);
    }
    acc
}

/// Correspondences per chunk of [`reduce_parallel`]: fixed, so that the sums do not depend on
/// the number of threads.
pub(crate) const CHUNK: usize = 512;

/// Parallel reduction over `0..n` on the current rayon pool, the same to the last bit at any
/// thread count: fixed chunks, each summed serially into a local accumulator (no per-element
/// copies of the 6x6 sums), then the chunk sums added in chunk order (a rayon `reduce` would
/// associate them in an order that depends on the scheduling).
pub fn reduce_parallel(n: usize, f: impl Fn(usize, &mut Normal) + Sync) -> Normal {
    let sums: Vec<Normal> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut acc = Normal::default();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                f(i, &mut acc);
            }
            acc
        })
        .collect();
    sums.into_iter().fold(Normal::default(), |a, b| a + b)
}
