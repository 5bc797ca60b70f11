//! Which directions of the extrinsic the motion determines.
//!
//! The information matrix `H` of the final problem (units 1/m^2 for translation, 1/rad^2 for
//! rotation) is made comparable across units by expressing rotation in `length_scale_m`
//! metres per radian; an eigen-direction of the scaled matrix is unobservable when its
//! standard deviation `1/sqrt(lambda)` exceeds `max_std` or its eigenvalue is a negligible
//! fraction of the largest. Before that, a geometric test: when the rotation axes are all
//! nearly parallel (planar motion, or a single axis) the translation along that axis is
//! declared unobservable, because `(R_A - I)` annihilates it and what little information the
//! small tilts give is dominated by model errors in practice.

pub use crate::params::ObservabilityParams;
use crate::residual::PairData;
use lidarcal_core::{so3, FramePair, Mat3, Mat6, Pose, Vec3, Vec6};
use nalgebra::DMatrix;

/// One unobservable direction.
#[derive(Clone, Debug, PartialEq)]
pub struct Direction {
    /// Unit 6-vector (x y z rx ry rz) of the right perturbation of `a_from_b`: in the child's
    /// (b's) frame, the coordinates of the covariance.
    pub direction: Vec6,
    /// The same direction in the parent's (a's) axes, the frame the label names (see
    /// [`lidarcal_core::Extrinsic::direction_in_parent`]).
    pub in_parent: Vec6,
    /// E.g. "translation along z of lidar_a" (in the parent's axes).
    pub label: String,
    /// Why.
    pub reason: String,
    /// Standard deviation the data alone would give (scaled units; infinite when exactly 0).
    pub std: f64,
    /// A translation that an undetermined rotation swings (see `swung_translations`): held
    /// where the estimate puts it, on the data's circle, never moved to a default (a
    /// translation moved off the circle no longer fits the motion).
    pub follows_rotation: bool,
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
        let phi = so3::log_matrix(&p.ra);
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
///
/// Two tests, in order. Geometric: when the rotation axes of all pairs stay within
/// `parallel_axes_deg` of a common axis (a ground vehicle), the translation along that axis is
/// unobservable: its only information comes from small tilts, which lidar odometry measures
/// poorly and model errors dominate, so a number for it would be confident and wrong.
/// Informational: on the remaining subspace, eigen-directions whose standard deviation
/// exceeds `max_std`, or whose eigenvalue is a negligible fraction of the largest.
pub fn analyse(
    information: &Mat6,
    pairs: &[&PairData],
    a_from_b: &Pose,
    frames: &FramePair,
    params: &ObservabilityParams,
) -> ObservabilityReport {
    let l = params.length_scale_m;
    let d = Mat6::from_diagonal(&Vec6::new(1.0, 1.0, 1.0, 1.0 / l, 1.0 / l, 1.0 / l));
    let axis = common_axis(pairs);
    let mut unobservable = Vec::new();
    if let Some((k, spread)) = axis {
        if spread < params.parallel_axes_deg.to_radians() {
            let k_b = a_from_b.rotation.inverse() * k;
            let dir = Vec6::new(k_b.x, k_b.y, k_b.z, 0.0, 0.0, 0.0);
            let info = (information * dir).dot(&dir);
            let std = if info > 0.0 {
                1.0 / info.sqrt()
            } else {
                f64::INFINITY
            };
            unobservable.push(describe(&dir, std, axis, a_from_b, frames, params, false));
        }
    }
    // Information test on the complement of what is already flagged.
    let flagged: Vec<Vec6> = unobservable
        .iter()
        .map(|u: &Direction| u.direction)
        .collect();
    let complement = complement_of(&flagged);
    let scaled = d * information * d;
    let c = DMatrix::from_fn(6, complement.ncols(), |r, k| complement[(r, k)]);
    let reduced = c.transpose() * DMatrix::from_column_slice(6, 6, scaled.as_slice()) * &c;
    let eig = reduced.symmetric_eigen();
    let lmax = eig.eigenvalues.iter().fold(1e-300f64, |m, v| m.max(*v));
    let mut dirs: Vec<Vec6> = flagged;
    for k in 0..eig.eigenvalues.len() {
        let lambda = eig.eigenvalues[k];
        let std = if lambda > 0.0 {
            1.0 / lambda.sqrt()
        } else {
            f64::INFINITY
        };
        let v = Vec6::from_iterator((&c * eig.eigenvectors.column(k)).iter().copied());
        let rotation_std = rotation_std_deg(&v, std, l);
        if std > params.max_std
            || rotation_std > params.max_rotation_std_deg
            || lambda < params.relative_floor * lmax
        {
            let dir = snap(&(d * v).normalize(), axis, a_from_b, params);
            // Information the noise alone explains was removed before (see
            // `noise_information`): what is left of such a direction is rounding.
            let from_noise = lambda < NOISE_ONLY * lmax;
            let mut desc = describe(&dir, std, axis, a_from_b, frames, params, from_noise);
            if std <= params.max_std && !from_noise {
                desc.reason = rotation_reason(rotation_std, params);
            }
            dirs.push(desc.direction);
            unobservable.push(desc);
        }
    }
    swung_translations(
        &mut unobservable,
        &mut dirs,
        information,
        axis,
        a_from_b,
        frames,
        params,
    );
    let basis = complement_of(&dirs);
    let mut ev: Vec<f64> = information
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .copied()
        .collect();
    ev.sort_by(f64::total_cmp);
    ObservabilityReport {
        unobservable,
        information_eigenvalues: [ev[0], ev[1], ev[2], ev[3], ev[4], ev[5]],
        observable_basis: basis,
    }
}

/// The rotation part's standard deviation [deg] along the unit direction `v` of the scaled
/// coordinates (rotation in `l` metres per radian) whose standard deviation there is `std`.
fn rotation_std_deg(v: &Vec6, std: f64, l: f64) -> f64 {
    (std * v.fixed_rows::<3>(3).norm() / l).to_degrees()
}

fn rotation_reason(rotation_std: f64, params: &ObservabilityParams) -> String {
    format!(
        "too little excitation in this direction: the data give its rotation a standard deviation of {rotation_std:.1} deg (limit {} deg), where the linearised cost no longer describes the error; more varied rotation is needed",
        params.max_rotation_std_deg
    )
}

/// The directions that the final covariance `covariance` (x y z rx ry rz, right
/// perturbation) leaves undetermined beyond those `report` flags: the information says what
/// the noise model allows, and the stated covariance can be wider (residuals correlated in
/// time, the recording's halves disagreeing: `why` says which). The same limits as
/// [`analyse`]; each new direction's reason ends with `why`. `None` when there is none.
pub fn widened(
    report: &ObservabilityReport,
    covariance: &Mat6,
    a_from_b: &Pose,
    frames: &FramePair,
    params: &ObservabilityParams,
    why: &str,
) -> Option<ObservabilityReport> {
    let l = params.length_scale_m;
    let d = Mat6::from_diagonal(&Vec6::new(1.0, 1.0, 1.0, 1.0 / l, 1.0 / l, 1.0 / l));
    let d_inv = Mat6::from_diagonal(&Vec6::new(1.0, 1.0, 1.0, l, l, l));
    let c = &report.observable_basis;
    let scaled = d_inv * covariance * d_inv;
    let reduced = c.transpose() * DMatrix::from_column_slice(6, 6, scaled.as_slice()) * c;
    let eig = reduced.symmetric_eigen();
    let mut unobservable = report.unobservable.clone();
    let mut dirs: Vec<Vec6> = unobservable.iter().map(|u| u.direction).collect();
    let before = unobservable.len();
    for k in 0..eig.eigenvalues.len() {
        let std = eig.eigenvalues[k].max(0.0).sqrt();
        let v = Vec6::from_iterator((c * eig.eigenvectors.column(k)).iter().copied());
        let rotation_std = rotation_std_deg(&v, std, l);
        if std > params.max_std || rotation_std > params.max_rotation_std_deg {
            let dir = snap(&(d * v).normalize(), None, a_from_b, params);
            let mut desc = describe(&dir, std, None, a_from_b, frames, params, false);
            if std <= params.max_std {
                desc.reason = rotation_reason(rotation_std, params);
            }
            desc.reason = format!("{} ({why})", desc.reason);
            dirs.push(desc.direction);
            unobservable.push(desc);
        }
    }
    if unobservable.len() == before {
        return None;
    }
    // What the covariance states as information, for the swung translations' text.
    let plain = c.transpose() * DMatrix::from_column_slice(6, 6, covariance.as_slice()) * c;
    let stated = plain
        .cholesky()
        .map(|ch| c * ch.inverse() * c.transpose())
        .map_or_else(Mat6::zeros, |m| Mat6::from_fn(|r, k| m[(r, k)]));
    swung_translations(
        &mut unobservable,
        &mut dirs,
        &stated,
        None,
        a_from_b,
        frames,
        params,
    );
    Some(ObservabilityReport {
        unobservable,
        information_eigenvalues: report.information_eigenvalues,
        observable_basis: complement_of(&dirs),
    })
}

/// A flagged direction that turns about an axis away from b's origin is a screw: moving along
/// it, b's origin runs round a circle about that axis. The information matrix sees only the
/// circle's tangent at the estimate (the translation coupled to the rotation in the
/// direction itself), but a rotation the motion does not determine can be anywhere, and
/// with it the origin anywhere on the circle: also along the normal to the tangent, towards
/// the axis, which the linearisation states as determined. A robot circling at a constant
/// rate with its lidar off the turn's axis, or the same trajectory given twice, put b half
/// a turn round that circle at "± 0.0000". So when the circle's diameter exceeds `max_std`,
/// that normal is flagged too.
fn swung_translations(
    unobservable: &mut Vec<Direction>,
    dirs: &mut Vec<Vec6>,
    information: &Mat6,
    axis: Option<(Vec3, f64)>,
    a_from_b: &Pose,
    frames: &FramePair,
    params: &ObservabilityParams,
) {
    let screws: Vec<Vec6> = dirs.clone();
    for v in screws {
        let (rho, phi): (Vec3, Vec3) = (v.fixed_rows::<3>(0).into(), v.fixed_rows::<3>(3).into());
        if phi.norm() < 1e-12 {
            continue;
        }
        // The screw's axis passes through p = phi x rho / |phi|^2 (in b's frame).
        let p = phi.cross(&rho) / phi.norm_squared();
        let diameter = 2.0 * p.norm();
        if !(diameter > params.max_std) {
            continue;
        }
        let u3 = p.normalize();
        let u = Vec6::new(u3.x, u3.y, u3.z, 0.0, 0.0, 0.0);
        let spanned = orthonormal(dirs);
        let mut rest = u;
        for c in 0..spanned.ncols() {
            let s = Vec6::from_iterator(spanned.column(c).iter().copied());
            rest -= s * s.dot(&u);
        }
        if rest.norm() < 0.5 {
            continue;
        }
        let info = (information * u).dot(&u);
        let data_std = if info > 0.0 {
            1.0 / info.sqrt()
        } else {
            f64::INFINITY
        };
        let mut d = describe(
            &u,
            data_std.max(diameter),
            axis,
            a_from_b,
            frames,
            params,
            false,
        );
        d.reason = format!(
            "the rotation flagged with it is not determined, and its axis passes {:.3} m from {}'s origin: as it turns, {}'s position runs round a circle {:.3} m wide, along this direction too (the linearisation alone would state it to {:.4})",
            p.norm(),
            frames.child,
            frames.child,
            diameter,
            data_std,
        );
        d.follows_rotation = true;
        dirs.push(u);
        unobservable.push(d);
    }
}

/// Orthonormal basis (6 x k) of the orthogonal complement of `dirs`.
fn complement_of(dirs: &[Vec6]) -> DMatrix<f64> {
    let spanning = orthonormal(dirs);
    let mut out: Vec<Vec6> = Vec::new();
    for k in 0..6 {
        let mut e = Vec6::zeros();
        e[k] = 1.0;
        for c in 0..spanning.ncols() {
            let u = Vec6::from_iterator(spanning.column(c).iter().copied());
            e -= u * u.dot(&e);
        }
        for o in &out {
            e -= o * o.dot(&e);
        }
        if e.norm() > 1e-6 {
            out.push(e.normalize());
        }
    }
    DMatrix::from_fn(6, out.len(), |r, c| out[c][r])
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

/// Clean an eigen-direction: when it is pure translation (or pure rotation) but for rounding,
/// drop the other block (a direction that couples the two, such as the rotation about a
/// constant turn's axis with the lever arm across it, keeps both: dropping its smaller block
/// would hold the wrong direction and state the dropped part as determined); when it is translation and the rotation axes are parallel, use the common axis
/// itself (the exact unobservable direction of planar motion), mapped into frame b.
fn snap(
    dir: &Vec6,
    axis: Option<(Vec3, f64)>,
    a_from_b: &Pose,
    params: &ObservabilityParams,
) -> Vec6 {
    let (t, r): (Vec3, Vec3) = (dir.fixed_rows::<3>(0).into(), dir.fixed_rows::<3>(3).into());
    const DOMINANT: f64 = 0.98;
    const PURE: f64 = 0.9998;
    if t.norm() >= PURE {
        let mut v = t.normalize();
        if let Some((k, spread)) = axis {
            let k_b = a_from_b.rotation.inverse() * k;
            if spread < params.parallel_axes_deg.to_radians() && k_b.dot(&v).abs() > DOMINANT {
                v = k_b * k_b.dot(&v).signum();
            }
        }
        return Vec6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0);
    }
    if r.norm() >= PURE {
        let v = r.normalize();
        return Vec6::new(0.0, 0.0, 0.0, v.x, v.y, v.z);
    }
    *dir
}

/// A direction whose smaller block is more than this fraction of its larger is named as
/// coupled.
const COUPLED: f64 = 0.05;

/// An eigenvalue below this fraction of the largest is what is left of a direction whose
/// information was all noise.
const NOISE_ONLY: f64 = 1e-9;

fn describe(
    dir: &Vec6,
    std: f64,
    axis: Option<(Vec3, f64)>,
    a_from_b: &Pose,
    frames: &FramePair,
    params: &ObservabilityParams,
    from_noise: bool,
) -> Direction {
    let (t, r): (Vec3, Vec3) = (dir.fixed_rows::<3>(0).into(), dir.fixed_rows::<3>(3).into());
    // The perturbation is in frame b; name it in frame a, where translation_m lives.
    let in_a = |v: &Vec3| (a_from_b.rotation * v).normalize();
    let is_translation = t.norm() >= r.norm() * params.length_scale_m;
    // A coupled direction names its smaller block too (scaled units, as judged).
    let (ts, rs) = (t.norm(), r.norm() * params.length_scale_m);
    let coupled = ts.min(rs) > COUPLED * ts.max(rs);
    let label = match (is_translation, coupled) {
        (true, false) => format!(
            "translation along {} of {}",
            axis_name(&in_a(&t)),
            frames.parent
        ),
        (true, true) => format!(
            "translation along {} of {} with rotation about {}",
            axis_name(&in_a(&t)),
            frames.parent,
            axis_name(&in_a(&r)),
        ),
        (false, false) => format!(
            "rotation about {} of {}",
            axis_name(&in_a(&r)),
            frames.parent
        ),
        (false, true) => format!(
            "rotation about {} of {} with translation along {}",
            axis_name(&in_a(&r)),
            frames.parent,
            axis_name(&in_a(&t)),
        ),
    };
    let std_text = if std.is_finite() {
        format!("{std:.3}")
    } else {
        "infinite".to_string()
    };
    let reason = match axis {
        _ if from_noise => "the motion pairs differ in this direction no more than their noise makes them: a constant turn, a constant velocity or one repeated motion makes every pair alike, and what information there is comes from the noise; turns of different rates and radii, about more than one axis, would determine it".to_string(),
        Some((k, spread)) if spread < params.parallel_axes_deg.to_radians() => {
            let motion = if is_translation { "planar motion or a single rotation axis" } else { "a single rotation axis with too little translation across it" };
            format!(
                "all rotation axes parallel to {} in {} (spread {:.2} deg): {motion}; the data alone give a standard deviation of {std_text} (limit {})",
                axis_name(&k),
                frames.parent,
                spread.to_degrees(),
                params.max_std
            )
        }
        _ => format!(
            "too little excitation in this direction: the data alone give a standard deviation of {std_text} (limit {}); more varied rotation is needed",
            params.max_std
        ),
    };
    let (ta, ra) = (a_from_b.rotation * t, a_from_b.rotation * r);
    Direction {
        direction: *dir,
        in_parent: Vec6::new(ta.x, ta.y, ta.z, ra.x, ra.y, ra.z),
        label,
        reason,
        std,
        follows_rotation: false,
    }
}
