//! Which directions of the extrinsic the motion determines.
//!
//! The information matrix `H` of the final problem (units 1/m^2 for translation, 1/rad^2 for
//! rotation) is made comparable across units by expressing rotation in `length_scale_m`
//! metres per radian; an eigen-direction of the scaled matrix is unobservable when its
//! standard deviation `1/sqrt(lambda)` exceeds `max_std` or its eigenvalue is a negligible
//! fraction of the largest. The reason is read off the rotation axes of the motion: when they
//! are all parallel (planar motion, or a single axis) the translation along that axis cannot
//! be seen, because `(R_A - I)` annihilates it.

use crate::residual::{log_mat, PairData};
use lidarcal_core::{Mat3, Mat6, Pose, Vec3, Vec6};
use nalgebra::DMatrix;

/// Parameters of [`analyse`].
#[derive(Clone, Debug, PartialEq)]
pub struct ObservabilityParams {
    /// Metres per radian used to compare rotation with translation [m/rad].
    pub length_scale_m: f64,
    /// A direction whose standard deviation exceeds this is unobservable [m, or m-equivalent].
    pub max_std: f64,
    /// ... or whose eigenvalue is below this fraction of the largest.
    pub relative_floor: f64,
    /// Rotation axes count as parallel when the spread of their directions is below this [deg].
    pub parallel_axes_deg: f64,
}

impl Default for ObservabilityParams {
    fn default() -> Self {
        Self { length_scale_m: 1.0, max_std: 0.05, relative_floor: 1e-9, parallel_axes_deg: 3.0 }
    }
}

/// One unobservable direction.
#[derive(Clone, Debug, PartialEq)]
pub struct Direction {
    /// Unit 6-vector (x y z rx ry rz, right perturbation of `a_from_b`).
    pub direction: Vec6,
    /// E.g. "translation along z".
    pub label: String,
    /// Why.
    pub reason: String,
    /// Standard deviation the data alone would give (scaled units; infinite when exactly 0).
    pub std: f64,
}

/// The verdict.
#[derive(Clone, Debug)]
pub struct ObservabilityReport {
    /// Unobservable directions.
    pub unobservable: Vec<Direction>,
    /// Eigenvalues of `H` (unscaled), ascending.
    pub information_eigenvalues: [f64; 6],
    /// Orthonormal basis (6 x k) of the observable directions.
    pub observable_basis: DMatrix<f64>,
}

/// Direction of the common rotation axis in frame a and the spread of axes [rad], from the
/// angle-weighted scatter of the rotation vectors of A.
pub fn common_axis(pairs: &[&PairData]) -> Option<(Vec3, f64)> {
    let mut s = Mat3::zeros();
    for p in pairs {
        let phi = log_mat(&p.ra);
        s += phi * phi.transpose();
    }
    let eig = s.symmetric_eigen();
    let (imax, lmax) = eig.eigenvalues.argmax();
    if !(lmax > 0.0) {
        return None;
    }
    let rest: f64 = eig.eigenvalues.sum() - lmax;
    let spread = (rest.max(0.0) / lmax).sqrt().atan();
    let mut axis: Vec3 = eig.eigenvectors.column(imax).into();
    let biggest = axis.iamax();
    if axis[biggest] < 0.0 {
        axis = -axis;
    }
    Some((axis, spread))
}

fn axis_name(v: &Vec3) -> String {
    let names = ["x", "y", "z"];
    let k = v.iamax();
    if v[k].abs() > 0.98 {
        format!("{}{}", if v[k] < 0.0 { "-" } else { "" }, names[k])
    } else {
        format!("({:.2}, {:.2}, {:.2})", v.x, v.y, v.z)
    }
}

/// Analyse `information` (at `a_from_b`) for the pairs in `pairs`.
pub fn analyse(information: &Mat6, pairs: &[&PairData], a_from_b: &Pose, params: &ObservabilityParams) -> ObservabilityReport {
    let l = params.length_scale_m;
    let d = Mat6::from_diagonal(&Vec6::new(1.0, 1.0, 1.0, 1.0 / l, 1.0 / l, 1.0 / l));
    let scaled = d * information * d;
    let eig = scaled.symmetric_eigen();
    let lmax = eig.eigenvalues.max().max(1e-300);
    let axis = common_axis(pairs);
    let mut unobservable = Vec::new();
    let mut unobservable_dirs: Vec<Vec6> = Vec::new();
    for k in 0..6 {
        let lambda = eig.eigenvalues[k];
        let std = if lambda > 0.0 { 1.0 / lambda.sqrt() } else { f64::INFINITY };
        if std > params.max_std || lambda < params.relative_floor * lmax {
            let dir = snap(&(d * eig.eigenvectors.column(k)).normalize(), axis, a_from_b, params);
            let desc = describe(&dir, std, axis, a_from_b, params);
            unobservable_dirs.push(desc.direction);
            unobservable.push(desc);
        }
    }
    // The observable basis is the orthogonal complement of the (snapped) unobservable set.
    let mut spanning = orthonormal(&unobservable_dirs);
    let mut observable: Vec<Vec6> = Vec::new();
    for k in 0..6 {
        let mut e = Vec6::zeros();
        e[k] = 1.0;
        for c in 0..spanning.ncols() {
            let u: Vec6 = Vec6::from_iterator(spanning.column(c).iter().copied());
            e -= u * u.dot(&e);
        }
        for o in &observable {
            e -= o * o.dot(&e);
        }
        if e.norm() > 1e-6 {
            observable.push(e.normalize());
        }
    }
    spanning = orthonormal(&observable);
    let basis = spanning;
    let mut ev: Vec<f64> = information.symmetric_eigen().eigenvalues.iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ObservabilityReport {
        unobservable,
        information_eigenvalues: [ev[0], ev[1], ev[2], ev[3], ev[4], ev[5]],
        observable_basis: basis,
    }
}

fn orthonormal(vectors: &[Vec6]) -> DMatrix<f64> {
    let mut cols: Vec<Vec6> = Vec::new();
    for v in vectors {
        let mut w = *v;
        for c in &cols {
            w -= c * c.dot(&w);
        }
        if w.norm() > 1e-9 {
            cols.push(w.normalize());
        }
    }
    DMatrix::from_fn(6, cols.len(), |r, c| cols[c][r])
}

/// Clean an eigen-direction: when it is almost pure translation (or pure rotation), drop the
/// other block; when it is translation and the rotation axes are parallel, use the common axis
/// itself (the exact unobservable direction of planar motion), mapped into frame b.
fn snap(dir: &Vec6, axis: Option<(Vec3, f64)>, a_from_b: &Pose, params: &ObservabilityParams) -> Vec6 {
    let (t, r): (Vec3, Vec3) = (dir.fixed_rows::<3>(0).into(), dir.fixed_rows::<3>(3).into());
    const DOMINANT: f64 = 0.98;
    if t.norm() >= DOMINANT {
        let mut v = t.normalize();
        if let Some((k, spread)) = axis {
            let k_b = a_from_b.rotation.inverse() * k;
            if spread < params.parallel_axes_deg.to_radians() && k_b.dot(&v).abs() > DOMINANT {
                v = k_b * k_b.dot(&v).signum();
            }
        }
        return Vec6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0);
    }
    if r.norm() >= DOMINANT {
        let v = r.normalize();
        return Vec6::new(0.0, 0.0, 0.0, v.x, v.y, v.z);
    }
    *dir
}

fn describe(dir: &Vec6, std: f64, axis: Option<(Vec3, f64)>, a_from_b: &Pose, params: &ObservabilityParams) -> Direction {
    let (t, r): (Vec3, Vec3) = (dir.fixed_rows::<3>(0).into(), dir.fixed_rows::<3>(3).into());
    // The perturbation is in frame b; name it in frame a, where translation_m lives.
    let in_a = |v: &Vec3| (a_from_b.rotation * v).normalize();
    let is_translation = t.norm() >= r.norm() * params.length_scale_m;
    let label = if is_translation {
        format!("translation along {} of lidar_a", axis_name(&in_a(&t)))
    } else {
        format!("rotation about {} of lidar_a", axis_name(&in_a(&r)))
    };
    let std_text = if std.is_finite() { format!("{std:.3}") } else { "infinite".to_string() };
    let reason = match axis {
        Some((k, spread)) if spread < params.parallel_axes_deg.to_radians() => {
            let motion = if is_translation { "planar motion or a single rotation axis" } else { "a single rotation axis with too little translation across it" };
            format!(
                "all rotation axes parallel to {} in lidar_a (spread {:.2} deg): {motion}; the data alone give a standard deviation of {std_text} (limit {})",
                axis_name(&k),
                spread.to_degrees(),
                params.max_std
            )
        }
        _ => format!(
            "too little excitation in this direction: the data alone give a standard deviation of {std_text} (limit {}); more varied rotation is needed",
            params.max_std
        ),
    };
    Direction { direction: *dir, label, reason, std }
}
