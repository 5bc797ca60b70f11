//! Combining a lidar's scenes: the ones off the others left out, their mean on SE(3), and
//! the covariance of the mean from their spread.

use super::{SceneMatch, MIN_SCENES_FOR_COVARIANCE, SCENE_OUTLIER_DEG, SCENE_OUTLIER_M};
use crate::Config;
use lidarcal_core::{se3, Mat6, Pose, Vec6};

/// Leave out the scenes farther than [`SCENE_OUTLIER_M`] / [`SCENE_OUTLIER_DEG`] from the
/// medoid of the unambiguous ones (a scene whose match fell into another basin).
pub(super) fn leave_out_outliers(scenes: &mut [SceneMatch]) {
    let kept: Vec<usize> = (0..scenes.len())
        .filter(|&i| scenes[i].left_out.is_none())
        .collect();
    if kept.len() < 3 {
        return;
    }
    let gap = |a: &Pose, b: &Pose| {
        let d = a.inverse() * b;
        (d.translation.vector.norm(), d.rotation.angle().to_degrees())
    };
    let cost = |i: usize| {
        kept.iter()
            .map(|&j| {
                let (t, r) = gap(&scenes[i].a_from_b, &scenes[j].a_from_b);
                t / SCENE_OUTLIER_M + r / SCENE_OUTLIER_DEG
            })
            .sum::<f64>()
    };
    let medoid = *kept
        .iter()
        .min_by(|a, b| cost(**a).total_cmp(&cost(**b)))
        .unwrap_or(&kept[0]);
    let centre = scenes[medoid].a_from_b;
    for &i in &kept {
        let (t, r) = gap(&centre, &scenes[i].a_from_b);
        if t > SCENE_OUTLIER_M || r > SCENE_OUTLIER_DEG {
            scenes[i].left_out = Some(format!(
                "{:.1} cm / {:.2} deg from the other scenes' estimates (limits {} cm, {} deg): its match found another pose",
                100.0 * t,
                r,
                100.0 * SCENE_OUTLIER_M,
                SCENE_OUTLIER_DEG
            ));
        }
    }
}

/// The scenes' mean on SE(3) and, from [`MIN_SCENES_FOR_COVARIANCE`] scenes, the covariance
/// of the mean: each axis's sample variance over the number of scenes, plus the refinement's
/// systematic floors.
pub(super) fn combine(kept: &[&SceneMatch], config: &Config) -> (Pose, Option<Mat6>) {
    let mut mean = kept[0].a_from_b;
    for _ in 0..10 {
        let step: Vec6 = kept
            .iter()
            .map(|s| se3::log(&(mean.inverse() * s.a_from_b)))
            .sum::<Vec6>()
            / kept.len() as f64;
        mean *= se3::exp(&step);
        if step.norm() < 1e-12 {
            break;
        }
    }
    let n = kept.len();
    if n < MIN_SCENES_FOR_COVARIANCE {
        return (mean, None);
    }
    let deviations: Vec<Vec6> = kept
        .iter()
        .map(|s| se3::log(&(mean.inverse() * s.a_from_b)))
        .collect();
    let r = &config.refine;
    let floors = [
        r.systematic_translation_m.powi(2),
        r.systematic_translation_m.powi(2),
        r.systematic_translation_m.powi(2),
        r.systematic_rotation_deg.to_radians().powi(2),
        r.systematic_rotation_deg.to_radians().powi(2),
        r.systematic_rotation_deg.to_radians().powi(2),
    ];
    let widen = student_widening(n - 1).powi(2);
    let mut covariance = Mat6::zeros();
    for (j, floor) in floors.iter().enumerate() {
        let var = deviations.iter().map(|d| d[j] * d[j]).sum::<f64>() / (n - 1) as f64;
        covariance[(j, j)] = widen * var / n as f64 + floor;
    }
    (mean, Some(covariance))
}

/// The factor on a standard deviation estimated with `dof` degrees of freedom that makes
/// +-1.96 of it cover 95%, as Student's t interval does: `t(0.975, dof) / 1.96` (2.2 for
/// three scenes, 1.4 for five, 1.04 for thirty-one). A spread of three scenes is itself
/// uncertain by about half.
pub fn student_widening(dof: usize) -> f64 {
    const T975: [(usize, f64); 13] = [
        (2, 4.303),
        (3, 3.182),
        (4, 2.776),
        (5, 2.571),
        (6, 2.447),
        (7, 2.365),
        (8, 2.306),
        (9, 2.262),
        (10, 2.228),
        (12, 2.179),
        (15, 2.131),
        (20, 2.086),
        (30, 2.042),
    ];
    let t = match T975.iter().position(|(d, _)| *d >= dof) {
        Some(0) => T975[0].1,
        Some(k) => {
            // Linear in 1/dof between the table's neighbours.
            let ((d0, t0), (d1, t1)) = (T975[k - 1], T975[k]);
            let (x0, x1, x) = (1.0 / d0 as f64, 1.0 / d1 as f64, 1.0 / dof as f64);
            t0 + (t1 - t0) * (x - x0) / (x1 - x0)
        }
        None => {
            // Beyond 30: towards the normal's 1.96 as 1/dof.
            let (d0, t0) = T975[T975.len() - 1];
            1.96 + (t0 - 1.96) * d0 as f64 / dof as f64
        }
    };
    t / 1.96
}

#[cfg(test)]
mod tests {
    use super::student_widening;

    #[test]
    fn the_widening_follows_students_t() {
        assert!((student_widening(2) - 4.303 / 1.96).abs() < 1e-12);
        assert!((student_widening(10) - 2.228 / 1.96).abs() < 1e-12);
        assert!((student_widening(11) - student_widening(10)) < 0.0);
        assert!(student_widening(11) > student_widening(12));
        assert!((student_widening(60) - (1.96 + 0.082 / 2.0) / 1.96).abs() < 1e-12);
        assert!(student_widening(100_000) > 1.0 && student_widening(100_000) < 1.0001);
    }
}
