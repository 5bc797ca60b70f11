//! The seam between a registration and what it registers to: a [`Target`] finds, for a
//! source point moved into its frame, the element it corresponds to (a point of a kd-tree, a
//! voxel's Gaussian). The residual, its weight, the robust kernel and the reduction into
//! normal equations are written once here, for every target: [`linearize`] for the solver,
//! [`clustered_covariance`] for the estimate's covariance.
//!
//! The residual of one correspondence is `e = T p - mu` with Jacobian `J = [R, -R [p]x]` for
//! the right perturbation `T Exp([rho; phi])`, weighted by the [`Factor`]'s `W`
//! (GICP: `(C_mu + R C_p R^T)^-1`, Segal et al. 2009; VGICP when `mu`, `C_mu` are a voxel's,
//! Koide et al. 2021).

use crate::factor::Factor;
use crate::reduction::{reduce_parallel, reduce_serial, Normal};
use lidarcal_core::{so3, Kernel, Mat3, Mat6, Pose, Vec3, Vec6};
use rayon::prelude::*;

/// An element as a registration keeps it across iterations ([`linearize_kept`]): its key
/// and a copy of what the residual needs (the target does not change during a registration,
/// so the copy is exact and spares the search and the lookup).
#[derive(Clone, Copy, Debug)]
pub struct Kept<K> {
    /// The element's key.
    pub key: K,
    /// Its position [m].
    pub mean: Vec3,
    /// Its covariance.
    pub cov: Mat3,
    /// Its unit normal, when it has one.
    pub normal: Option<Vec3>,
    /// The point's weight `k W` (kernel weight times the residual's weight matrix) at the
    /// last linearisation, zero when the correspondence was dropped there: with the element,
    /// the weighted least-squares model that linearisation formed ([`model_cost`]).
    pub weight: Mat3,
}

impl<K: Copy> Kept<K> {
    fn of(el: &Element<'_, K>) -> Self {
        Self {
            key: el.key,
            mean: *el.mean,
            cov: *el.cov,
            normal: el.normal.copied(),
            weight: Mat3::zeros(),
        }
    }

    fn element(&self) -> Element<'_, K> {
        Element {
            key: self.key,
            mean: &self.mean,
            cov: &self.cov,
            normal: self.normal.as_ref(),
        }
    }
}

/// What a source point corresponds to.
#[derive(Clone, Copy, Debug)]
pub struct Element<'a, K> {
    /// Which element: points that share it share its error (the clustered covariance groups
    /// by it).
    pub key: K,
    /// Its position (a point, a voxel's mean) [m].
    pub mean: &'a Vec3,
    /// Its covariance (GICP).
    pub cov: &'a Mat3,
    /// Its unit normal (point-to-plane), when it has one.
    pub normal: Option<&'a Vec3>,
}

/// A registration target.
pub trait Target: Sync {
    /// The key of an element.
    type Key: Copy + Eq + std::hash::Hash + Send + Sync;
    /// The element the point `q` (target frame) corresponds to, if any.
    fn correspond(&self, q: &Vec3) -> Option<Element<'_, Self::Key>>;
}

/// What the robust kernel is applied to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelOn {
    /// The weighted squared residual `e^T W e`.
    Mahalanobis,
    /// The squared distance `|e|^2` (KISS-ICP's choice for its threshold-scaled kernel).
    Euclidean,
}

/// How correspondences become normal equations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linearization {
    /// The residual's weight.
    pub factor: Factor,
    /// The robust kernel.
    pub kernel: Kernel,
    /// What the kernel is applied to.
    pub kernel_on: KernelOn,
    /// Correspondences farther than this are dropped [m].
    pub max_correspondence_m: f64,
    /// Reduce on the rayon pool (equal to the serial sum up to rounding).
    pub parallel: bool,
}

/// The residual of `q` (`r p + tr`) against the element `el`: the residual, its squared
/// length, its weight matrix and kernel weight; `None` when it has none (too far, a singular
/// weight).
#[inline]
fn residual<K: Copy>(
    lin: &Linearization,
    r: &Mat3,
    q: &Vec3,
    c_p: &Mat3,
    el: &Element<'_, K>,
) -> Option<(K, Vec3, f64, Mat3, f64)> {
    let e = q - el.mean;
    let d2 = e.norm_squared();
    if d2 > lin.max_correspondence_m * lin.max_correspondence_m {
        return None;
    }
    let w = match lin.factor {
        Factor::PointToPoint => Mat3::identity(),
        Factor::PointToPlane => {
            let n = el.normal?;
            n * n.transpose()
        }
        Factor::Gicp => (el.cov + r * c_p * r.transpose()).try_inverse()?,
    };
    let k = match lin.kernel_on {
        KernelOn::Euclidean => lin.kernel.weight(d2),
        KernelOn::Mahalanobis => lin.kernel.weight(e.dot(&(w * e))),
    };
    Some((el.key, e, d2, w, k))
}

/// Add one correspondence (residual `e`, squared length `d2`, weight `w`, kernel weight `k`)
/// of a point at `q` (target frame) into `acc`, in the **left** perturbation
/// `Exp(delta) T`: `de/d[rho; phi] = [I, -[q]x]`. That needs no rotation per point (a third
/// of the multiplications of the right form); [`to_right`] turns the sum into the right
/// perturbation the solvers use, once per linearisation.
#[inline]
fn accumulate(acc: &mut Normal, q: &Vec3, (e, d2, w, k): (Vec3, f64, Mat3, f64)) {
    let wk = w * k;
    // P = W [q]x, column by column: [q]x e_j = q x e_j.
    let p = Mat3::from_columns(&[
        wk.column(1) * q.z - wk.column(2) * q.y,
        wk.column(2) * q.x - wk.column(0) * q.z,
        wk.column(0) * q.y - wk.column(1) * q.x,
    ]);
    // [q]x^T P = -[q]x P, whose column j is P_j x q.
    let hbb = Mat3::from_columns(&[
        p.column(0).cross(q),
        p.column(1).cross(q),
        p.column(2).cross(q),
    ]);
    {
        let mut h = acc.h.fixed_view_mut::<3, 3>(0, 0);
        h += wk;
    }
    {
        let mut h = acc.h.fixed_view_mut::<3, 3>(0, 3);
        h -= p;
    }
    // The lower-left block, `-P^T`, is the upper-right's transpose: summed in the same order,
    // it is that sum's transpose to the bit, so it is filled once at the end ([`mirrored`]).
    {
        let mut h = acc.h.fixed_view_mut::<3, 3>(3, 3);
        h += hbb;
    }
    let we = w * e;
    let wke = we * k;
    // -[q]x^T v = [q]x v = q x v.
    let gb = q.cross(&wke);
    acc.g += Vec6::new(wke.x, wke.y, wke.z, gb.x, gb.y, gb.z);
    acc.chi2 += e.dot(&we);
    acc.robust += k * e.dot(&we);
    acc.sq += d2;
    acc.count += 1;
}

/// A Hessian summed by [`accumulate`] with its lower-left block filled: the transpose of the
/// upper-right one.
fn mirrored(mut h: Mat6) -> Mat6 {
    let upper_right = h.fixed_view::<3, 3>(0, 3).transpose();
    h.fixed_view_mut::<3, 3>(3, 0).copy_from(&upper_right);
    h
}

/// Normal equations summed in the left perturbation at `(r, tr)` (by [`accumulate`]) turned
/// into the right one: `T Exp(xi) = Exp(Ad_T xi) T`, so `J_right = J_left Ad_T`, `H -> Ad^T H
/// Ad`, `g -> Ad^T g`.
fn to_right(mut n: Normal, r: &Mat3, tr: &Vec3) -> Normal {
    let ad = adjoint(r, tr);
    n.h = ad.transpose() * mirrored(n.h) * ad;
    n.g = ad.transpose() * n.g;
    n
}

/// `Ad_T = [[R, [t]x R], [0, R]]` of `T = (r, tr)`.
fn adjoint(r: &Mat3, tr: &Vec3) -> Mat6 {
    let mut ad = Mat6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
    ad.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(so3::hat(tr) * r));
    ad
}

/// Normal equations of the source `points` (with covariances) against `target` at `t`
/// (`target_from_source`).
pub fn linearize<T: Target>(
    target: &T,
    points: &[Vec3],
    covs: &[Mat3],
    t: &Pose,
    lin: &Linearization,
) -> Normal {
    let r: Mat3 = t.rotation.to_rotation_matrix().into_inner();
    let tr = t.translation.vector;
    let one = |i: usize, acc: &mut Normal| {
        let q = r * points[i] + tr;
        let el = target.correspond(&q);
        if let Some((_, e, d2, w, k)) = el.and_then(|el| residual(lin, &r, &q, &covs[i], &el)) {
            accumulate(acc, &q, (e, d2, w, k));
        }
    };
    let left = if lin.parallel {
        reduce_parallel(points.len(), one)
    } else {
        reduce_serial(points.len(), one)
    };
    to_right(left, &r, &tr)
}

/// [`linearize`] that keeps each point's element in `kept` (`search`), or takes it from there
/// instead of searching (`!search`): once a registration's steps are far below the target's
/// resolution, the points keep their elements, and the search is most of a linearisation's
/// cost. Sums in the same fixed chunks
/// as [`reduce_parallel`], so the result does not depend on the thread count.
pub fn linearize_kept<T: Target>(
    target: &T,
    points: &[Vec3],
    covs: &[Mat3],
    t: &Pose,
    lin: &Linearization,
    kept: &mut Vec<Option<Kept<T::Key>>>,
    search: bool,
) -> Normal {
    let r: Mat3 = t.rotation.to_rotation_matrix().into_inner();
    let tr = t.translation.vector;
    kept.resize(points.len(), None);
    let chunk = |c: usize, slots: &mut [Option<Kept<T::Key>>]| {
        let mut acc = Normal::default();
        for (j, slot) in slots.iter_mut().enumerate() {
            let i = c * crate::reduction::CHUNK + j;
            let q = r * points[i] + tr;
            let el = if search {
                let el = target.correspond(&q);
                *slot = el.as_ref().map(Kept::of);
                el
            } else {
                slot.as_ref().map(Kept::element)
            };
            let res = el.and_then(|el| residual(lin, &r, &q, &covs[i], &el));
            if let Some(s) = slot.as_mut() {
                s.weight = res.map_or(Mat3::zeros(), |(_, _, _, w, k)| w * k);
            }
            if let Some((_, e, d2, w, k)) = res {
                accumulate(&mut acc, &q, (e, d2, w, k));
            }
        }
        acc
    };
    let sums: Vec<Normal> = if lin.parallel {
        kept.par_chunks_mut(crate::reduction::CHUNK)
            .enumerate()
            .map(|(c, slots)| chunk(c, slots))
            .collect()
    } else {
        kept.chunks_mut(crate::reduction::CHUNK)
            .enumerate()
            .map(|(c, slots)| chunk(c, slots))
            .collect()
    };
    let left = sums.into_iter().fold(Normal::default(), |a, b| a + b);
    to_right(left, &r, &tr)
}

/// The cost at `t` of the weighted least-squares model that the last [`linearize_kept`] formed:
/// `sum k e^T W e` over the points' kept elements with their kept weights `k W`
/// ([`Kept::weight`]), nothing searched or re-weighted. It equals that linearisation's
/// [`Normal::robust`] at its own pose, and is the cost a damped solver checks the model's step
/// against: the correspondences and weights are re-formed at the next linearisation, so a step
/// is judged by the model it was computed from. Summed in the same fixed chunks as
/// [`linearize_kept`] (the same at any thread count).
pub fn model_cost<K: Copy + Send + Sync>(
    points: &[Vec3],
    t: &Pose,
    kept: &[Option<Kept<K>>],
    parallel: bool,
) -> f64 {
    let r: Mat3 = t.rotation.to_rotation_matrix().into_inner();
    let tr = t.translation.vector;
    let chunk = |c: usize, slots: &[Option<Kept<K>>]| {
        slots
            .iter()
            .enumerate()
            .filter_map(|(j, s)| s.as_ref().map(|s| (c * crate::reduction::CHUNK + j, s)))
            .map(|(i, s)| {
                let e = r * points[i] + tr - s.mean;
                e.dot(&(s.weight * e))
            })
            .sum::<f64>()
    };
    let sums: Vec<f64> = if parallel {
        kept.par_chunks(crate::reduction::CHUNK)
            .enumerate()
            .map(|(c, s)| chunk(c, s))
            .collect()
    } else {
        kept.chunks(crate::reduction::CHUNK)
            .enumerate()
            .map(|(c, s)| chunk(c, s))
            .collect()
    };
    sums.into_iter().sum()
}

/// Covariance of a registration at `t` that clusters the residuals by target element: the
/// sandwich `H^-1 M H^-1` with `M = sum_v g_v g_v^T`, `g_v` the sum of the scores
/// `J_i^T W_i k_i e_i` of the source points matched to element `v`.
///
/// The Hessian alone (`sigma^2 H^-1`) counts every correspondence as independent. Source
/// points that fall on one element (a voxel) share its Gaussian, so whatever is wrong with it
/// (too few points, a rough or curved surface, the map's own pose error) moves them together;
/// and a sensor whose points crowd into few elements (a lidar beside a wall, the rest of its
/// view blocked) is then no better determined than those few allow. The clustered sandwich
/// measures this from the residuals themselves (a cluster-robust covariance); with independent
/// residuals it equals `sigma^2 H^-1` on average. `None` when `H` is singular.
pub fn clustered_covariance<T: Target>(
    target: &T,
    points: &[Vec3],
    covs: &[Mat3],
    t: &Pose,
    lin: &Linearization,
) -> Option<Mat6> {
    clustered(points, covs, t, lin, false, |_, q| target.correspond(q)).map(|c| c.covariance)
}

/// [`clustered_covariance`] with each point's element taken from `kept` (as
/// [`linearize_kept`] left it at the registration's last search) instead of searched again:
/// at a converged registration they are the same elements, and the search is most of the cost.
/// With `normals`, also the information along the elements' normals ([`Clustered`]).
pub fn clustered_covariance_kept<T: Target>(
    target: &T,
    points: &[Vec3],
    covs: &[Mat3],
    t: &Pose,
    lin: &Linearization,
    kept: &[Option<Kept<T::Key>>],
    normals: bool,
) -> Option<Clustered> {
    if kept.len() != points.len() {
        return clustered(points, covs, t, lin, normals, |_, q| target.correspond(q));
    }
    clustered(points, covs, t, lin, normals, |i, _| {
        kept[i].as_ref().map(Kept::element)
    })
}

/// What [`clustered_covariance_kept`] measures of a converged registration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clustered {
    /// The clustered sandwich covariance (right perturbation).
    pub covariance: Mat6,
    /// The information the residuals' components along their elements' normals carry
    /// (point-to-plane: `sum w_n a a^T` with `a = J^T n`, `w_n = 1 / n^T (C_mu + R C_p R^T) n`,
    /// over the normals' residual variance per degree of freedom; right perturbation). The
    /// full GICP residual also has in-plane components, pulling a point towards its voxel's
    /// mean: they carry the sampling of the surface, not its position, and along a direction
    /// no normal sees (a corridor's axis) they alone make the Hessian regular and the sandwich
    /// small. This one is zero there.
    /// `None` when not asked for.
    pub normal_information: Option<Mat6>,
}

fn clustered<'t, K: Copy + Eq + std::hash::Hash + Send + Sync>(
    points: &[Vec3],
    covs: &[Mat3],
    t: &Pose,
    lin: &Linearization,
    normals: bool,
    element: impl Fn(usize, &Vec3) -> Option<Element<'t, K>> + Sync,
) -> Option<Clustered> {
    let r: Mat3 = t.rotation.to_rotation_matrix().into_inner();
    let tr = t.translation.vector;
    type Scores<K> = rustc_hash::FxHashMap<K, Vec6>;
    struct Part<K> {
        h: Mat6,
        scores: Scores<K>,
        hn: Mat6,
        chi2n: f64,
        n: usize,
    }
    // Fixed chunks, summed in order: the result does not depend on the thread schedule.
    // Hessian and scores in the left perturbation (see `accumulate`), turned to the right
    // one at the end.
    const CHUNK: usize = 1024;
    let parts: Vec<Part<K>> = points
        .par_chunks(CHUNK)
        .zip(covs.par_chunks(CHUNK))
        .enumerate()
        .map(|(c, (pts, cs))| {
            let mut acc = Normal::default();
            let mut part = Part {
                h: Mat6::zeros(),
                scores: Scores::default(),
                hn: Mat6::zeros(),
                chi2n: 0.0,
                n: 0,
            };
            for (j, (pt, cp)) in pts.iter().zip(cs).enumerate() {
                let q = r * pt + tr;
                let Some(el) = element(c * CHUNK + j, &q) else {
                    continue;
                };
                let Some((key, e, d2, w, k)) = residual(lin, &r, &q, cp, &el) else {
                    continue;
                };
                let g = acc.g;
                accumulate(&mut acc, &q, (e, d2, w, k));
                *part.scores.entry(key).or_insert_with(Vec6::zeros) += acc.g - g;
                if !normals {
                    continue;
                }
                // Along the element's normal only: a = J_left^T n = [n; q x n].
                let n = el
                    .normal
                    .copied()
                    .unwrap_or_else(|| crate::covariances::smallest_eigenvector(el.cov));
                let np = r.transpose() * n;
                let var_n = n.dot(&(el.cov * n)) + np.dot(&(cp * np));
                if var_n > 0.0 && var_n.is_finite() {
                    let qn = q.cross(&n);
                    let a = Vec6::new(n.x, n.y, n.z, qn.x, qn.y, qn.z);
                    let wn = k / var_n;
                    part.hn += a * a.transpose() * wn;
                    part.chi2n += wn * n.dot(&e).powi(2);
                    part.n += 1;
                }
            }
            part.h = acc.h;
            part
        })
        .collect();
    let (mut h, mut hn, mut chi2n, mut count_n) = (Mat6::zeros(), Mat6::zeros(), 0.0, 0);
    let mut scores = Scores::default();
    for p in parts {
        h += p.h;
        hn += p.hn;
        chi2n += p.chi2n;
        count_n += p.n;
        for (key, g) in p.scores {
            *scores.entry(key).or_insert_with(Vec6::zeros) += g;
        }
    }
    let meat: Mat6 = scores.values().map(|g| g * g.transpose()).sum();
    let ad = adjoint(&r, &tr);
    let h = ad.transpose() * mirrored(h) * ad;
    let meat = ad.transpose() * meat * ad;
    let hinv = h.try_inverse()?;
    let s2 = (chi2n / (count_n as f64 - 6.0).max(1.0)).max(f64::MIN_POSITIVE);
    Some(Clustered {
        covariance: hinv * meat * hinv,
        normal_information: normals.then(|| ad.transpose() * hn * ad / s2),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use lidarcal_core::se3;

    /// One fixed target point.
    struct OnePoint(Vec3, Mat3);

    impl Target for OnePoint {
        type Key = ();
        fn correspond(&self, _q: &Vec3) -> Option<Element<'_, ()>> {
            Some(Element {
                key: (),
                mean: &self.0,
                cov: &self.1,
                normal: None,
            })
        }
    }

    /// The model a linearisation forms is the one its normal equations describe: at its own
    /// pose [`model_cost`] is its kernel-weighted chi-square, its slope along a step `d` is
    /// `2 g^T d`, and along a translation (where the residual is linear) it is exactly the
    /// quadratic `2 g^T d + d^T H d` the solver's step minimises. So the damped solver checks
    /// each step against the cost of the model it came from.
    #[test]
    fn the_kept_model_is_the_quadratic_of_its_normal_equations() {
        let t = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.2, 0.5, -0.3));
        let p = [
            Vec3::new(1.0, 2.0, -0.5),
            Vec3::new(-0.4, 0.3, 0.9),
            Vec3::new(0.2, -1.1, 0.4),
        ];
        let c = [Mat3::from_diagonal(&Vec3::new(0.01, 0.02, 0.005)); 3];
        let target = OnePoint(Vec3::new(0.5, 0.5, 0.5), Mat3::identity() * 0.03);
        let lin = Linearization {
            factor: Factor::Gicp,
            kernel: Kernel::GemanMcClure(1.0),
            kernel_on: KernelOn::Euclidean,
            max_correspondence_m: 100.0,
            parallel: false,
        };
        let mut kept = Vec::new();
        let n = linearize_kept(&target, &p, &c, &t, &lin, &mut kept, true);
        assert_eq!(n.count, 3);
        assert!(
            n.robust < n.chi2,
            "the kernel down-weights: {} {}",
            n.robust,
            n.chi2
        );
        let at = model_cost(&p, &t, &kept, false);
        assert!(
            (at - n.robust).abs() < 1e-12 * n.robust,
            "{at} {}",
            n.robust
        );
        let cost = |d: &Vec6| model_cost(&p, &(t * se3::exp(d)), &kept, false);
        for k in 0..6 {
            let mut d = Vec6::zeros();
            d[k] = 1e-4;
            let slope = (cost(&d) - cost(&-d)) / 2.0;
            assert!(
                (slope - 2.0 * n.g.dot(&d)).abs() < 1e-9 * n.robust,
                "{k}: slope {slope} against {}",
                2.0 * n.g.dot(&d)
            );
        }
        // A translation: the residual moves linearly, so the model is its quadratic.
        let d = Vec6::new(0.05, -0.03, 0.02, 0.0, 0.0, 0.0);
        let quadratic = n.robust + 2.0 * n.g.dot(&d) + d.dot(&(n.h * d));
        assert!((cost(&d) - quadratic).abs() < 1e-9 * n.robust);
    }

    /// The gradient `g = J^T W e` is half the derivative of `e^T W e` along the right
    /// perturbation (so the Jacobian `[R, -R [p]x]` is right), for point-to-point and GICP.
    #[test]
    fn gradient_matches_central_differences_of_the_cost() {
        let t = se3::exp(&Vec6::new(0.3, -0.2, 0.1, 0.2, 0.5, -0.3));
        let p = [Vec3::new(1.0, 2.0, -0.5)];
        let c = [Mat3::from_diagonal(&Vec3::new(0.01, 0.02, 0.005))];
        let target = OnePoint(Vec3::new(0.5, 0.5, 0.5), Mat3::identity() * 0.03);
        for factor in [Factor::PointToPoint, Factor::Gicp] {
            let lin = Linearization {
                factor,
                kernel: Kernel::None,
                kernel_on: KernelOn::Mahalanobis,
                max_correspondence_m: 100.0,
                parallel: false,
            };
            let n = linearize(&target, &p, &c, &t, &lin);
            assert_eq!(n.count, 1);
            let h = 1e-6;
            for k in 0..6 {
                let mut d = Vec6::zeros();
                d[k] = h;
                let cost = |d: Vec6| linearize(&target, &p, &c, &(t * se3::exp(&d)), &lin).chi2;
                let num = (cost(d) - cost(-d)) / (2.0 * h);
                // GICP's weight changes with R too; its derivative is second order here
                // only in the translation block, so compare that block for GICP.
                if factor == Factor::PointToPoint || k < 3 {
                    assert!(
                        (num - 2.0 * n.g[k]).abs() < 1e-6,
                        "{factor:?} {k}: {num} {}",
                        n.g[k]
                    );
                }
            }
        }
    }
}
