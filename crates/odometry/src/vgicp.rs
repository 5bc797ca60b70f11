//! Scan-to-map registration on the Gaussian voxel map (VGICP, Koide et al. 2021, eq. 6): the
//! registration crate's GICP residual ([`lidarcal_registration::target`]) against the map as
//! a target, the voxel the nearest (in its own metric) of the eight around the point's nearest
//! voxel corner ([`GaussianMap::nearest_keyed`]); Geman-McClure weights on the Euclidean
//! distance with KISS-ICP's scale (sigma / 3) and correspondences beyond 3 sigma dropped;
//! Levenberg-Marquardt on the right perturbation ([`lidarcal_core::solver`]).
//!
//! Each linearisation forms a weighted least-squares model: the correspondences it found and
//! their weights `k W` (kernel weight, GICP weight matrix). Its step is taken only if that
//! model's cost falls ([`lidarcal_registration::target::model_cost`]); otherwise the damping
//! grows and the step shrinks, so a step cannot leave the region where the model holds (a
//! poor start, a scan that half matches). The next linearisation re-forms the model at the
//! new pose (iteratively reweighted least squares). The covariance
//! ([`clustered_covariance_kept`]) is formed from the same model at the estimate: the same
//! correspondences, the same kernel weights. The kernel acts on the Euclidean distance
//! (KISS-ICP's), and the GICP quadratic does not derive from it, so the reweighting is not
//! the descent of one robust cost; each step is the descent of its model's.

use crate::gaussian_map::GaussianMap;
use lidarcal_core::solver::{solve, Damping, LinearSolve, NormalEquations, Problem, SolverParams};
use lidarcal_core::{se3, Kernel, Mat3, Mat6, Pose, Vec3, Vec6};
use lidarcal_registration::reduction::Normal;
use lidarcal_registration::register::GAUSS_NEWTON_DAMPING;
use lidarcal_registration::target::{Kept, KernelOn, Linearization};
use lidarcal_registration::Factor;
use nalgebra::{DMatrix, DVector};

/// Parameters of [`register_to_map`].
#[derive(Clone, Debug, PartialEq)]
pub struct VgicpParams {
    /// Correspondences farther than this are dropped [m].
    pub max_correspondence_m: f64,
    /// Geman-McClure scale on the squared distance [m^2].
    pub kernel_scale_m2: f64,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Converged when the step norm is below this.
    pub step_tol: f64,
    /// Sum the correspondences on the rayon pool (the same sums either way).
    pub parallel: bool,
}

impl VgicpParams {
    /// The robust kernel: Geman-McClure on the squared Euclidean distance.
    pub fn kernel(&self) -> Kernel {
        Kernel::GemanMcClure(self.kernel_scale_m2)
    }
}

/// The registration result.
#[derive(Clone, Debug)]
pub struct MapMatch {
    /// `world_from_sensor`.
    pub world_from_sensor: Pose,
    /// Information (right perturbation) at the estimate.
    pub information: Mat6,
    /// Sum of `e^T W e` over correspondences.
    pub chi2: f64,
    /// Correspondences.
    pub count: usize,
    /// Iterations run.
    pub iterations: usize,
    /// Converged.
    pub converged: bool,
    /// The last step taken (right perturbation): its size is how far the estimate
    /// still moves when the iteration limit stops a match that has not converged.
    pub last_step: Vec6,
    /// Each point's voxel at the registration's last search (`None`: unmatched), for
    /// [`clustered_covariance_kept`].
    pub voxels: Vec<Option<Kept<[i32; 3]>>>,
    /// Steps whose model's cost rose, rejected and retried more damped.
    pub rejected_steps: usize,
}

impl VgicpParams {
    /// GICP residuals against the voxels' Gaussians, Geman-McClure on the squared distance.
    pub fn linearization(&self) -> Linearization {
        Linearization {
            factor: Factor::Gicp,
            kernel: self.kernel(),
            kernel_on: KernelOn::Euclidean,
            max_correspondence_m: self.max_correspondence_m,
            parallel: self.parallel,
        }
    }
}

fn linearize(
    map: &GaussianMap,
    points: &[Vec3],
    covs: &[Mat3],
    t: &Pose,
    p: &VgicpParams,
) -> Normal {
    lidarcal_registration::target::linearize(map, points, covs, t, &p.linearization())
}

/// Covariance of a registration at `t` clustered by map voxel (see
/// [`lidarcal_registration::target::clustered_covariance`]).
pub fn clustered_covariance(
    map: &GaussianMap,
    points: &[Vec3],
    covs: &[Mat3],
    t: &Pose,
    p: &VgicpParams,
) -> Option<Mat6> {
    lidarcal_registration::target::clustered_covariance(map, points, covs, t, &p.linearization())
}

/// [`clustered_covariance`] at the match `m`'s pose with the voxels its registration last
/// searched (no search again: at convergence they are the same), and, with `normals`, the
/// information along the voxels' normals.
pub fn clustered_covariance_kept(
    map: &GaussianMap,
    points: &[Vec3],
    covs: &[Mat3],
    m: &MapMatch,
    p: &VgicpParams,
    normals: bool,
) -> Option<lidarcal_registration::target::Clustered> {
    lidarcal_registration::target::clustered_covariance_kept(
        map,
        points,
        covs,
        &m.world_from_sensor,
        &p.linearization(),
        &m.voxels,
        normals,
    )
}

/// The scan-to-map match as a least-squares problem for the workspace's solver.
struct ScanToMap<'a> {
    map: &'a GaussianMap,
    points: &'a [Vec3],
    covs: &'a [Mat3],
    params: &'a VgicpParams,
    /// The last normal equations formed (see [`register_to_map`]).
    last: Option<Normal>,
    /// Each point's voxel at the last search, and the pose of that search.
    kept: Vec<Option<Kept<[i32; 3]>>>,
    searched_at: Option<Pose>,
    /// The farthest point's range [m].
    reach_m: f64,
}

/// The points keep the voxels of the last search while no point has moved more than this
/// fraction of a voxel since (the search, eight hash lookups a point, is most of a
/// linearisation's cost; the steps after the first two or three are below a millimetre). 5%
/// (5 cm of a 1 m voxel) cost 7% less CPU, but a registration then stops on voxels that old
/// (the first motion of the HDL-64E scans moved by 1.1 cm), and searching once more before
/// stopping cost as much as 2%.
const KEEP_VOXELS_WITHIN: f64 = 0.02;

impl ScanToMap<'_> {
    /// Whether the pose `t` is far enough from the last search to search again.
    fn must_search(&self, t: &Pose) -> bool {
        let Some(at) = &self.searched_at else {
            return true;
        };
        let d = se3::log(&(at.inverse() * t));
        let moved = d.fixed_rows::<3>(0).norm() + d.fixed_rows::<3>(3).norm() * self.reach_m;
        moved > KEEP_VOXELS_WITHIN * self.map.voxel_m()
    }
}

/// The isotropic damping, relative to the largest diagonal entry of the normal equations:
/// the registration crate's Gauss-Newton damping.
const ISOTROPIC_DAMPING: f64 = GAUSS_NEWTON_DAMPING;

/// Levenberg-Marquardt's first `lambda`: small, so that a well-posed match takes full
/// Gauss-Newton steps (and its result stays what it was under Gauss-Newton); each rejected step
/// multiplies it by ten, each accepted one divides it.
const INITIAL_LAMBDA: f64 = 1e-6;
/// Damped steps tried per linearisation before the match stops where it is (`lambda` up to
/// 1e2: a step of a few hundredths of the Gauss-Newton one).
const MAX_TRIES: usize = 8;

/// Fewest correspondences a step rests on (six unknowns).
const MIN_STEP_CORRESPONDENCES: usize = 6;

impl Problem for ScanToMap<'_> {
    type State = Pose;
    type Error = std::convert::Infallible;

    fn normal_equations(&mut self, t: &Pose) -> Result<Option<NormalEquations>, Self::Error> {
        let search = self.must_search(t);
        if search {
            self.searched_at = Some(*t);
        }
        let n = lidarcal_registration::target::linearize_kept(
            self.map,
            self.points,
            self.covs,
            t,
            &self.params.linearization(),
            &mut self.kept,
            search,
        );
        self.last = Some(n);
        Ok((n.count >= MIN_STEP_CORRESPONDENCES).then(|| {
            // Marquardt's damping scales with the diagonal, so it does not reach a direction
            // the surfaces leave free (a corridor's axis) that no axis is aligned with; a small
            // isotropic term keeps the system definite there.
            let mut h = DMatrix::from_column_slice(6, 6, n.h.as_slice());
            let floor = ISOTROPIC_DAMPING * n.h.diagonal().max().max(1e-12);
            for d in 0..6 {
                h[(d, d)] += floor;
            }
            (h, DVector::from_column_slice(n.g.as_slice()))
        }))
    }

    /// The last linearisation's model at `t` (its correspondences, its weights).
    fn cost(&mut self, t: &Pose) -> f64 {
        if self.last.is_none() {
            return linearize(self.map, self.points, self.covs, t, self.params).robust;
        }
        lidarcal_registration::target::model_cost(self.points, t, &self.kept, self.params.parallel)
    }

    fn model_cost(&self) -> Option<f64> {
        self.last.map(|n| n.robust)
    }

    fn retract(&self, t: &Pose, step: &DVector<f64>) -> Pose {
        let mut out = t * se3::exp(&Vec6::from_column_slice(step.as_slice()));
        out.rotation.renormalize_fast();
        out
    }

    fn is_small(&self, step: &DVector<f64>) -> bool {
        step.norm() < self.params.step_tol
    }
}

/// Register sensor-frame `points` (with covariances) to `map` from `initial`.
pub fn register_to_map(
    map: &GaussianMap,
    points: &[Vec3],
    covs: &[Mat3],
    initial: &Pose,
    p: &VgicpParams,
) -> MapMatch {
    let solver = SolverParams {
        max_iterations: p.max_iterations,
        // Convergence by the step's size (`step_tol`), not by the cost's decrease; the last,
        // small step taken as Gauss-Newton took it (where no step is rejected, the match is
        // Gauss-Newton's to the last bit but for the damping's 1e-6 of the diagonal).
        damping: Damping::LevenbergMarquardt {
            initial_lambda: INITIAL_LAMBDA,
            max_tries: MAX_TRIES,
            relative_decrease: 0.0,
            take_small_step: true,
        },
        linear: LinearSolve::Cholesky,
    };
    let mut problem = ScanToMap {
        map,
        points,
        covs,
        params: p,
        last: None,
        kept: Vec::new(),
        searched_at: None,
        reach_m: points.iter().map(|q| q.norm()).fold(0.0, f64::max),
    };
    let Ok(out) = solve(&mut problem, *initial, &solver);
    let t = out.state;
    let last_step = if out.last_step.len() == 6 {
        Vec6::from_column_slice(out.last_step.as_slice())
    } else {
        Vec6::zeros()
    };
    // At a minimum (the last step below `step_tol`, 0.3 mm / 0.017 deg, or no damped step
    // lowering the model's cost) the estimate is within that step of the last
    // linearisation's point, so its normal equations stand for the estimate's (one
    // linearisation of the seven or so of a registration saved); otherwise they are formed at
    // the estimate.
    let n = match (out.termination.at_minimum(), problem.last.take()) {
        (true, Some(n)) => n,
        _ => linearize(map, points, covs, &t, p),
    };
    MapMatch {
        world_from_sensor: t,
        information: n.h,
        chi2: n.chi2,
        count: n.count,
        iterations: out.iterations,
        converged: out.termination.at_minimum(),
        last_step,
        voxels: problem.kept,
        rejected_steps: out.rejected,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Points on the floor, the ceiling and four walls of a 9 m box, `n` per face (planes
    /// off the voxel boundaries, so that 1 cm of noise does not move a point to another voxel).
    fn box_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<(Vec3, Vec3)> {
        let mut out = Vec::new();
        for face in 0..6 {
            for _ in 0..n {
                let (u, v) = (rng.gen_range(-4.5..4.5), rng.gen_range(-4.5..4.5));
                let (p, normal) = match face {
                    0 => (Vec3::new(u, v, -2.3), Vec3::z()),
                    1 => (Vec3::new(u, v, 2.7), Vec3::z()),
                    2 => (Vec3::new(-4.6, u, v * 0.5), Vec3::x()),
                    3 => (Vec3::new(4.6, u, v * 0.5), Vec3::x()),
                    4 => (Vec3::new(u, -4.6, v * 0.5), Vec3::y()),
                    _ => (Vec3::new(u, 4.6, v * 0.5), Vec3::y()),
                };
                out.push((p, normal));
            }
        }
        out
    }

    fn plane_cov(normal: &Vec3) -> Mat3 {
        // Plane-regularised: 1e-3 of the in-plane spread along the normal.
        (Mat3::identity() - normal * normal.transpose()) * 0.01 + normal * normal.transpose() * 1e-5
    }

    /// Over repeated noisy scans, the clustered covariance matches the spread of the
    /// registered poses, both when the points' errors are independent and when every point of
    /// a voxel shares its voxel's error (where the noise-scaled Hessian is far too small).
    #[test]
    fn clustered_covariance_matches_the_spread_of_the_estimates() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let voxel = 1.0;
        let mut map = GaussianMap::new(voxel, 1000);
        let reference = box_points(&mut rng, 20_000);
        let (pts, covs): (Vec<Vec3>, Vec<Mat3>) =
            reference.iter().map(|(p, n)| (*p, plane_cov(n))).unzip();
        map.insert(&pts, &covs, &Pose::identity());
        let params = VgicpParams {
            max_correspondence_m: 1.0,
            kernel_scale_m2: 1.0,
            max_iterations: 10,
            step_tol: 1e-10,
            parallel: true,
        };
        let noise = Normal::new(0.0, 0.01).unwrap();
        let scan = box_points(&mut rng, 1500);
        let covs: Vec<Mat3> = scan.iter().map(|(_, n)| plane_cov(n)).collect();
        for shared in [false, true] {
            let trials = 40;
            let (mut spread, mut stated, mut hessian) = (0.0, 0.0, 0.0);
            for _ in 0..trials {
                let mut offsets: rustc_hash::FxHashMap<[i32; 3], f64> = Default::default();
                let noisy: Vec<Vec3> = scan
                    .iter()
                    .map(|(p, n)| {
                        let o = if shared {
                            let key = lidarcal_registration::voxel::voxel_of(p, voxel);
                            *offsets.entry(key).or_insert_with(|| noise.sample(&mut rng))
                        } else {
                            noise.sample(&mut rng)
                        };
                        p + n * o
                    })
                    .collect();
                let m = register_to_map(&map, &noisy, &covs, &Pose::identity(), &params);
                spread += m.world_from_sensor.translation.vector.norm_squared();
                let c = clustered_covariance(&map, &noisy, &covs, &m.world_from_sensor, &params)
                    .expect("well-posed");
                stated += c.fixed_view::<3, 3>(0, 0).trace();
                let sigma2 = m.chi2 / (m.count as f64 - 6.0);
                let h = m.information.try_inverse().expect("full rank") * sigma2;
                hessian += h.fixed_view::<3, 3>(0, 0).trace();
            }
            let ratio = stated / spread;
            eprintln!(
                "shared {shared}: clustered / spread {ratio:.2}, Hessian / spread {:.2}",
                hessian / spread
            );
            assert!(
                (0.5..2.0).contains(&ratio),
                "shared {shared}: stated {stated:e} against spread {spread:e}"
            );
            if shared {
                assert!(hessian < 0.2 * spread, "the Hessian misses shared errors");
            }
        }
    }

    /// The normals' information sees what the surfaces fix: in a box all six directions, in
    /// a corridor (the box without its two end walls) nothing along the axis, while the full
    /// clustered covariance, with the in-plane pull, still states the axis at millimetres.
    #[test]
    fn the_normals_information_is_blind_along_a_corridor() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let params = VgicpParams {
            max_correspondence_m: 1.0,
            kernel_scale_m2: 1.0,
            max_iterations: 10,
            step_tol: 1e-10,
            parallel: true,
        };
        let noise = Normal::new(0.0, 0.01).unwrap();
        for corridor in [false, true] {
            // Faces 2 and 3 are the planes x = -4.6 and x = 4.6.
            let keep = |i: usize, n: usize| !corridor || !(2 * n..4 * n).contains(&i);
            let reference = box_points(&mut rng, 20_000);
            let (pts, covs): (Vec<Vec3>, Vec<Mat3>) = reference
                .iter()
                .enumerate()
                .filter(|(i, _)| keep(*i, 20_000))
                .map(|(_, (p, n))| (*p, plane_cov(n)))
                .unzip();
            let mut map = GaussianMap::new(1.0, 1000);
            map.insert(&pts, &covs, &Pose::identity());
            let scan: Vec<(Vec3, Vec3)> = box_points(&mut rng, 1500)
                .into_iter()
                .enumerate()
                .filter(|(i, _)| keep(*i, 1500))
                .map(|(_, (p, n))| (p + n * noise.sample(&mut rng), n))
                .collect();
            let (points, covs): (Vec<Vec3>, Vec<Mat3>) =
                scan.iter().map(|(p, n)| (*p, plane_cov(n))).unzip();
            let m = register_to_map(&map, &points, &covs, &Pose::identity(), &params);
            let c = clustered_covariance_kept(&map, &points, &covs, &m, &params, true)
                .expect("regular");
            let info = c.normal_information.expect("asked for");
            let along = info[(0, 0)] / info[(1, 1)].max(info[(2, 2)]);
            eprintln!("corridor {corridor}: normals' x information / best {along:.2e}, stated x std {:.2} mm", c.covariance[(0, 0)].sqrt() * 1e3);
            if corridor {
                assert!(along < 1e-3, "{along}");
                assert!(
                    c.covariance[(0, 0)].sqrt() < 0.01,
                    "the full covariance is fooled"
                );
            } else {
                assert!(along > 0.1, "{along}");
            }
        }
    }

    /// One robust kernel for the optimiser and the covariance, so that outlier
    /// correspondences cannot shrink the stated covariance. A scan of the box with a third
    /// more points scattered through the room (dust, a person, multipath), each within reach
    /// of some voxel, with flat covariances as a few such points' neighbourhood would have
    /// (about a third of them find a voxel): the statement stays at least what the clean
    /// scan's is. Measured: it grows by 17% (translation) and 22% (rotation), the residuals'
    /// scatter entering the sandwich, while the kernel keeps them out of the information (the
    /// inverse Hessian 0.999 of the clean scan's) and the estimate (0.44 mm against 0.44 mm).
    #[test]
    fn outliers_do_not_shrink_the_stated_covariance() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut map = GaussianMap::new(1.0, 1000);
        let reference = box_points(&mut rng, 20_000);
        let (pts, covs): (Vec<Vec3>, Vec<Mat3>) =
            reference.iter().map(|(p, n)| (*p, plane_cov(n))).unzip();
        map.insert(&pts, &covs, &Pose::identity());
        let params = VgicpParams {
            max_correspondence_m: 1.0,
            kernel_scale_m2: 1.0,
            max_iterations: 10,
            step_tol: 1e-10,
            parallel: true,
        };
        let noise = Normal::new(0.0, 0.01).unwrap();
        let (mut clean, mut dirty) = (Mat6::zeros(), Mat6::zeros());
        let (mut clean_err, mut dirty_err) = (0.0, 0.0);
        // The inverse Hessian alone (no sandwich), for contrast: the outliers' flat
        // covariances pose as information.
        let mut hessian = [Mat6::zeros(), Mat6::zeros()];
        for _ in 0..10 {
            let scan = box_points(&mut rng, 1500);
            let (mut points, mut covs): (Vec<Vec3>, Vec<Mat3>) = scan
                .iter()
                .map(|(p, n)| (p + n * noise.sample(&mut rng), plane_cov(n)))
                .unzip();
            for (i, (c, err, add)) in [
                (&mut clean, &mut clean_err, 0),
                (&mut dirty, &mut dirty_err, 3000),
            ]
            .into_iter()
            .enumerate()
            {
                for _ in 0..add {
                    let p = Vec3::new(
                        rng.gen_range(-4.0..4.0),
                        rng.gen_range(-4.0..4.0),
                        rng.gen_range(-2.0..2.4),
                    );
                    // Flat, as a neighbourhood of a few such points looks: the worst case.
                    let n = Vec3::new(
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(-1.0..1.0),
                    )
                    .normalize();
                    points.push(p);
                    covs.push(plane_cov(&n));
                }
                let m = register_to_map(&map, &points, &covs, &Pose::identity(), &params);
                *err += se3::log(&m.world_from_sensor).norm();
                hessian[i] += m.information.try_inverse().expect("full rank");
                *c += clustered_covariance(&map, &points, &covs, &m.world_from_sensor, &params)
                    .expect("well-posed");
            }
        }
        for (name, r) in [("translation", 0), ("rotation", 3)] {
            let (a, b) = (
                clean.fixed_view::<3, 3>(r, r).trace(),
                dirty.fixed_view::<3, 3>(r, r).trace(),
            );
            let h = hessian[1].fixed_view::<3, 3>(r, r).trace()
                / hessian[0].fixed_view::<3, 3>(r, r).trace();
            eprintln!(
                "{name}: stated with outliers / without {:.3} (the inverse Hessian's: {h:.3})",
                b / a
            );
            assert!(b >= 0.9 * a, "{name}: {b:e} against {a:e}");
        }
        eprintln!(
            "error with outliers {:.2e}, without {:.2e}",
            dirty_err / 10.0,
            clean_err / 10.0
        );
    }
}
