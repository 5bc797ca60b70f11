//! From a hand-eye solution to the `result.json` schema.

use crate::clock::{ClockModel, TimeStatus};
use lidarcal_core::result::{
    ClockCostJson, LoopConsistency, Observability, PoseJson, UnobservableDirection,
};
use lidarcal_core::{CalibrationResult, Mat6, Vec3, Vec6};
use lidarcal_handeye::HandEyeSolution;

/// The `observability` label of an undetermined clock offset (its direction vectors are zero:
/// it is not a direction of the extrinsic).
pub const TIME_OFFSET_LABEL: &str = "time offset";

/// Above this ratio of standard deviations the summary names the direction the clock widened
/// the most, and the motion that would separate them.
pub const CLOCK_COST_NOTED: f64 = 1.25;

/// What estimating the clock cost the extrinsic: `sol`'s covariance (which carries the
/// clock's share, [`ClockModel::extrinsic_increase`]) against itself without that share;
/// `None` when the clock was given or added nothing.
fn clock_cost(sol: &HandEyeSolution, time: &ClockModel) -> Option<ClockCostJson> {
    let increase = time.extrinsic_increase();
    if increase == Mat6::zeros() {
        return None;
    }
    let marginal = sol.observable_covariance;
    let w = lidarcal_handeye::bound::widening(&(marginal - increase), &marginal)?;
    let (in_parent, label) = named(&w.most, &sol.a_from_b, &sol.frames.parent);
    Some(ClockCostJson {
        rotation_ratio: w.rotation,
        translation_ratio: w.translation,
        most_widened_direction: in_parent,
        most_widened_label: label,
        most_widened_ratio: w.most_ratio,
    })
}

/// A perturbation direction of the child (x y z rx ry rz) in the parent's axes, and in words:
/// a translation when its translation part is the larger (per metre of rotation), else a
/// rotation, along its axis.
fn named(v: &Vec6, a_from_b: &lidarcal_core::Pose, parent: &str) -> ([f64; 6], String) {
    let t = a_from_b.rotation * Vec3::new(v[0], v[1], v[2]);
    let r = a_from_b.rotation * Vec3::new(v[3], v[4], v[5]);
    let axis = |u: &Vec3| {
        let u = u.normalize();
        let k = u.iamax();
        if u[k].abs() > 0.9 {
            format!(
                "{}{}",
                if u[k] < 0.0 { "-" } else { "" },
                ["x", "y", "z"][k]
            )
        } else {
            format!("({:.2}, {:.2}, {:.2})", u.x, u.y, u.z)
        }
    };
    let label = if t.norm() >= r.norm() {
        format!("translation along {} of {parent}", axis(&t))
    } else {
        format!("rotation about {} of {parent}", axis(&r))
    };
    ([t.x, t.y, t.z, r.x, r.y, r.z], label)
}

/// Fill the result schema from a solution (its frames name parent and child) and the run's
/// warnings.
pub fn to_result(
    sol: &HandEyeSolution,
    time: &ClockModel,
    method: &str,
    diagnostics: &crate::Diagnostics,
) -> CalibrationResult {
    let mut res = CalibrationResult::from_extrinsic(&sol.extrinsic(), method);
    res.set_time_offset(
        time.offset_s,
        time.variance_s2(),
        &time.covariance.cross(crate::clock::Term::Offset),
    );
    res.time_offset_coarse_s = time.coarse.map(|c| c.offset_s);
    res.clock_rate = time
        .rate
        .as_ref()
        .map(|r| lidarcal_core::result::ClockRateJson {
            rate_ppm: r.rate * 1e6,
            rate_std_ppm: time.rate_variance().unwrap_or(0.0).max(0.0).sqrt() * 1e6,
            measured_ppm: r.measured * 1e6,
            reference_time_s: r.reference_s,
            estimated: r.finding.estimated(),
            window_scatter: r.scatter.map(|w| w.ratio),
        });
    res.clock_jump = time
        .jump
        .as_ref()
        .map(|j| lidarcal_core::result::ClockJumpJson {
            size_ms: j.size_s * 1e3,
            size_std_ms: time.jump_variance_s2().unwrap_or(0.0).max(0.0).sqrt() * 1e3,
            measured_ms: j.measured_s * 1e3,
            at_s: j.at_s,
            at_range_s: [j.at_range_s.0, j.at_range_s.1],
            estimated: j.finding.estimated(),
            shown: j.finding.shown(),
        });
    res.clock_cost = clock_cost(sol, time);
    let array = |v: &lidarcal_core::Vec6| [v[0], v[1], v[2], v[3], v[4], v[5]];
    let mut unobservable: Vec<UnobservableDirection> = sol
        .observability
        .unobservable
        .iter()
        .map(|d| UnobservableDirection {
            direction: array(&d.in_parent),
            frame: sol.frames.parent.clone(),
            perturbation: array(&d.direction),
            label: d.label.clone(),
            reason: d.reason.clone(),
        })
        .collect();
    if let TimeStatus::Unobservable { reason } = &time.status {
        unobservable.push(UnobservableDirection {
            direction: [0.0; 6],
            frame: sol.frames.child.clone(),
            perturbation: [0.0; 6],
            label: TIME_OFFSET_LABEL.into(),
            reason: reason.clone(),
        });
    }
    res.observability = Observability {
        degenerate: !unobservable.is_empty(),
        unobservable,
        information_eigenvalues: sol.observability.information_eigenvalues,
    };
    res.pairs = sol.counts;
    res.warnings = diagnostics.warnings_only().map(|w| w.message()).collect();
    res.notices = diagnostics.notices().map(|w| w.message()).collect();
    res.loop_consistency = LoopConsistency {
        rmse_rot_rad: sol.loop_final.rmse_rot_rad,
        rmse_trans_m: sol.loop_final.rmse_trans_m,
        weighted_rmse_rot: sol.loop_final.weighted_rmse_rot,
        weighted_rmse_trans: sol.loop_final.weighted_rmse_trans,
        initial: sol.loop_initial,
        r#final: sol.loop_final,
    };
    let t = sol.initial_a_from_b.translation.vector;
    let q = sol.initial_a_from_b.rotation;
    res.initial_guess = Some(PoseJson {
        translation_m: [t.x, t.y, t.z],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    });
    res
}
