//! From a hand-eye solution to the `result.json` schema.

use lidarcal_core::result::{LoopConsistency, Observability, PoseJson, UnobservableDirection};
use lidarcal_core::CalibrationResult;
use lidarcal_handeye::HandEyeSolution;

/// Fill the result schema from a solution (its frames name parent and child) and the run's
/// warnings.
pub fn to_result(
    sol: &HandEyeSolution,
    method: &str,
    diagnostics: &crate::Diagnostics,
) -> CalibrationResult {
    let mut res = CalibrationResult::from_extrinsic(&sol.extrinsic(), method);
    let array = |v: &lidarcal_core::Vec6| [v[0], v[1], v[2], v[3], v[4], v[5]];
    res.observability = Observability {
        degenerate: !sol.observability.unobservable.is_empty(),
        unobservable: sol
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
            .collect(),
        information_eigenvalues: sol.observability.information_eigenvalues,
    };
    res.pairs = sol.counts;
    res.warnings = diagnostics.iter().map(|w| w.message.clone()).collect();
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
