//! From a hand-eye solution to the `result.json` schema.

use lidarcal_core::result::{LoopConsistency, Observability, UnobservableDirection};
use lidarcal_core::CalibrationResult;
use lidarcal_handeye::HandEyeSolution;

/// Fill the result schema from a solution.
pub fn to_result(
    sol: &HandEyeSolution,
    method: &str,
    parent: &str,
    child: &str,
) -> CalibrationResult {
    let mut res = CalibrationResult::new(parent, child, &sol.a_from_b, method);
    res.set_covariance(&sol.covariance);
    res.observability = Observability {
        degenerate: !sol.observability.unobservable.is_empty(),
        unobservable: sol
            .observability
            .unobservable
            .iter()
            .map(|d| UnobservableDirection {
                direction: [
                    d.direction[0],
                    d.direction[1],
                    d.direction[2],
                    d.direction[3],
                    d.direction[4],
                    d.direction[5],
                ],
                label: d.label.clone(),
                reason: d.reason.clone(),
            })
            .collect(),
        information_eigenvalues: sol.observability.information_eigenvalues,
    };
    res.pairs = sol.counts;
    res.loop_consistency = LoopConsistency {
        rmse_rot_rad: sol.loop_final.rmse_rot_rad,
        rmse_trans_m: sol.loop_final.rmse_trans_m,
        weighted_rmse_rot: sol.loop_final.weighted_rmse_rot,
        weighted_rmse_trans: sol.loop_final.weighted_rmse_trans,
        initial: sol.loop_initial,
        r#final: sol.loop_final,
    };
    let init = CalibrationResult::new(parent, child, &sol.initial_a_from_b, method);
    res.initial_guess = Some(lidarcal_core::result::PoseJson {
        translation_m: init.translation_m,
        rotation_xyzw: init.rotation_xyzw,
    });
    res
}
